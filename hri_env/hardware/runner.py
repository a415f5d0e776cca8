"""The deploy loop: keypoint datagrams in, a policy's speed command out through FRI.

Two loops, apart:

- the *decision* thread, per keypoint frame: datagram -> the cell's camera
  extrinsics (camera to base) -> the tracker of the simulation -> the observation
  (robot keypoints from the measured joints, pinocchio) -> the policy under a
  deadline (:class:`~hri_env.hardware.policy_worker.PolicyWorker`, watched by the
  FRI loop every cycle) -> the command handed to the FRI loop;
- the *FRI* loop (the caller's thread), per monitoring message: the latest
  command to the executor behind the :class:`~hri_env.hardware.fri.client.FriClient`,
  the watchdogs, one step of the client, one log record.

Watchdogs (each latches the client's category-2 stop, which then holds):

- no accepted keypoint frame for more than ``missing_frames`` frame periods (armed
  by the first frame; before it the robot holds);
- a frame older than ``max_age_s`` on arrival (the receiver drops it; the stop follows);
- the policy raised, answered an invalid command or missed its deadline;

A shielded policy (:class:`~hri_env.policies.shield.ShieldedPolicy`) runs as any other
in the decision thread; each decision record says whether its shield intervened (``sh``).
- a stop request (Ctrl-C, SIGTERM): category-2 stop, then the loop ends once the
  robot is at rest (or after ``stop_grace_s``).

Malformed datagrams and NaN keypoints are missing keypoints (the tracker predicts,
then loses them; the policy's ``on_missing`` decides); FRI anomalies are the
client's own (quality, safety state, decode errors, timeouts, the guard).
"""

from __future__ import annotations

import gc
import math
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import cast

import numpy as np

from hri_env.hardware.fri import messages_pb2 as pb
from hri_env.hardware.fri.client import FriClient
from hri_env.hardware.keypoint_stream import KeypointReceiver, Received
from hri_env.hardware.log import CycleLog, command_value
from hri_env.hardware.policy_worker import PolicyFailure, PolicyWorker
from hri_env.hardware.task_motion import TaskMotion
from hri_env.keypoints import HUMAN_KEYPOINT_COCO_INDEX, ROBOT_KEYPOINTS
from hri_env.observation import (
    ROBOT_MOTION_KEYS,
    STOP_KEYS,
    StopData,
    closest_pair,
    make_observation,
)
from hri_env.perception.camera import PinholeCamera
from hri_env.perception.lost_keypoints import LostKeypoints
from hri_env.perception.tracker import KeypointTracker, TrackerConfig
from hri_env.policies.base import Policy, observation_keys
from hri_env.policies.shield import ShieldedPolicy
from hri_env.robot.command import SpeedCommand
from hri_env.robot.model import RobotModel
from hri_env.robot.motion import JointState
from hri_env.type_aliases import BoolArray

_OBSERVED = np.array(HUMAN_KEYPOINT_COCO_INDEX)
_ROBOT_STILL = np.zeros((len(ROBOT_KEYPOINTS), 3))
SWITCH_INTERVAL_S = 0.0002
"""The interpreter's thread switch interval while the loop runs (default 5 ms: a whole FRI
period that the FRI loop could wait for the GIL after its datagram arrived)."""


@dataclass(frozen=True)
class WatchdogConfig:
    """Limits of the deploy loop's watchdogs.

    Attributes:
        frame_period_s: The keypoint stream's frame period.
        missing_frames: Stop after this many frame periods without an accepted frame
            (3 at 30 Hz: 100 ms, the cell's reaction time t_r).
        max_age_s: Stop on a frame captured longer ago than this on arrival (the
            nominal pipeline latency is 67 ms).
        policy_deadline_s: Longest a decision may take.
        stop_grace_s: After a stop request, longest the loop waits for the robot to rest.
    """

    frame_period_s: float = 1.0 / 30.0
    missing_frames: int = 3
    max_age_s: float = 0.15
    policy_deadline_s: float = 0.02
    stop_grace_s: float = 3.0

    def __post_init__(self) -> None:
        for name in ("frame_period_s", "max_age_s", "policy_deadline_s", "stop_grace_s"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ValueError(f"WatchdogConfig.{name} must be a number > 0, got {value!r}")
        if not (isinstance(self.missing_frames, int) and self.missing_frames >= 1):
            raise ValueError(f"missing_frames must be an integer >= 1, got {self.missing_frames}")

    @property
    def missing_timeout_s(self) -> float:
        """Longest time without an accepted frame."""
        return self.missing_frames * self.frame_period_s


@dataclass
class DeployOutcome:
    """What a deploy run did.

    Attributes:
        cycles: FRI cycles stepped.
        decisions: Policy decisions made.
        stop_reason: The latched anomaly, if any (a watchdog, the client, a stop request).
        finished: Whether every task cycle was done.
        latencies_us: Datagram in to command handed over, per decision.
        events: Watchdog and session events, in order.
    """

    cycles: int = 0
    decisions: int = 0
    stop_reason: str | None = None
    finished: bool = False
    latencies_us: list[float] = field(default_factory=list)
    events: list[str] = field(default_factory=list)


class DeployRunner:
    """Runs a policy on a robot behind an FRI client, fed by a keypoint receiver.

    Args:
        client: The FRI client (its motion a :class:`TaskMotion`).
        receiver: The keypoint receiver.
        policy: The policy (reset here).
        camera: The cell's camera (its extrinsics map keypoints into the base frame).
        model: The robot (keypoints from the measured joints).
        config: The watchdog limits.
        log: Where every cycle, decision and event goes (None: nowhere).
        on_active: Called once with the wall time when commanding first becomes active.
        stop_data: The observation's stop data of an executor state on the task path and
            the age of the frame decided on (:func:`~hri_env.hardware.dry_run.task_stop_data`);
            None, or a robot off the task path: unknown, the worst case
            (:meth:`StopData.unknown`).
        lost_keypoints: The sets of the keypoints the tracker has lost, as in the
            simulation (:func:`~hri_env.perception.lost_keypoints.lost_keypoints_for` of
            the cell, its camera and sensor).
    """

    def __init__(
        self,
        client: FriClient,
        receiver: KeypointReceiver,
        policy: Policy,
        camera: PinholeCamera,
        model: RobotModel,
        config: WatchdogConfig | None = None,
        *,
        log: CycleLog | None = None,
        on_active: Callable[[float], None] | None = None,
        stop_data: Callable[[JointState, float], StopData] | None = None,
        lost_keypoints: LostKeypoints,
    ) -> None:
        if not isinstance(client.motion, TaskMotion):
            raise TypeError("the client's motion must be a TaskMotion")
        self.client = client
        self.motion: TaskMotion = client.motion
        self.receiver = receiver
        self.config = config = WatchdogConfig() if config is None else config
        self.camera = camera
        self.model = model
        self.log = log
        self.on_active = on_active
        self.stop_data = stop_data
        self.lost_keypoints = lost_keypoints
        lost_keypoints.reset()
        policy.reset()
        self.worker = PolicyWorker(policy, config.policy_deadline_s)
        self._shielded = policy if isinstance(policy, ShieldedPolicy) else None
        # Work for keys the policy never reads is skipped (a rule reads distances only).
        keys = observation_keys(policy)
        self._reads_stop = not keys.isdisjoint(STOP_KEYS)
        self._reads_robot_motion = not keys.isdisjoint(ROBOT_MOTION_KEYS)
        self.tracker = KeypointTracker(TrackerConfig())
        self.outcome = DeployOutcome()
        self.stop_requested = threading.Event()
        self._done = threading.Event()
        self._lock = threading.Lock()
        self._pending: tuple[SpeedCommand, int] | None = None
        self._robot: tuple[np.ndarray, np.ndarray, JointState | None] | None = None
        self._t0_s = time.time()
        self._last_frame_s: float | None = None
        self._stale_seen = 0
        self._failure: str | None = None
        self._active_seen = False
        self.robot_q_sink: Callable[[np.ndarray], None] | None = None
        """Called with every measured position (a simulated camera's occlusion)."""
        self.end_monotonic_s: float | None = None
        """An earlier end (``time.monotonic()``), e.g. when a simulated source ends."""

    # ------------------------------------------------------------ decisions

    def _decisions(self) -> None:
        """The decision thread: one decision per accepted keypoint frame."""
        while not self._done.is_set():
            got = self.receiver.receive(0.02)
            if got is None or self._failure is not None:
                continue
            self._last_frame_s = got.t_received_s
            try:
                self._decide(got)
            except PolicyFailure as error:
                self._failure = str(error)

    def _decide(self, got: Received) -> None:
        robot = self._robot
        if robot is None:
            return  # no measured position yet: nothing to relate the person to
        t0 = self._t0_s
        frame = got.datagram.to_base(self.camera, got.datagram.t_capture_s - t0)
        tracker = self.tracker
        if tracker.time_s is not None and frame.t_capture_s < tracker.time_s:
            return  # a capture time that went back (a new sender clock): missing
        tracker.ingest(frame)
        now = time.time() - t0
        t_estimate = max(now, frame.t_capture_s)
        human_p, human_v = tracker.positions_at(t_estimate, _OBSERVED)
        q, qdot, state = robot
        robot_p = self.model.keypoint_positions(q)
        tracked = cast(BoolArray, np.isfinite(human_p).all(axis=1))  # (12,)
        self.lost_keypoints.update(t_estimate, human_p, tracked, tracker.last_measured_s(_OBSERVED))
        lost = self.lost_keypoints.worst(t_estimate, tracked, robot_p)
        age = self.lost_keypoints.age_s(t_estimate)
        stop_data, on_task = self.stop_data, not self.motion.off_task
        stop = (
            stop_data(state, now - frame.t_capture_s)
            if self._reads_stop and on_task and state is not None and stop_data is not None
            else None
        )
        observation = make_observation(
            human_p,
            human_v,
            robot_p,
            self.model.keypoint_velocities(q, qdot) if self._reads_robot_motion else _ROBOT_STILL,
            state.speed_fraction if state is not None else 0.0,
            max(now, 0.0),
            stop=stop,
            lost=lost,
            age_s=age,
        )
        policy_ns = time.perf_counter_ns()
        command = self.worker.decide(observation)
        handed_ns = time.perf_counter_ns()
        with self._lock:
            self._pending = (command, handed_ns)
        latency_us = (handed_ns - got.received_ns) / 1000.0
        self.outcome.decisions += 1
        self.outcome.latencies_us.append(latency_us)
        if self.log is not None:
            distance, _, _ = closest_pair(observation["distances_m"], observation["visible"])
            record = {
                "k": "d",
                "f": got.datagram.frame,
                "t": got.t_received_s,
                "cmd": command_value(command),
                "dmin": float(distance),
                "vis": int(observation["visible"].sum()),
                "lat_us": round(latency_us, 1),
                "pol_us": round((handed_ns - policy_ns) / 1000.0, 1),
            }
            if self._shielded is not None:
                record["sh"] = int(self._shielded.last_intervened)
            self.log.write(record)

    # ------------------------------------------------------------ the FRI loop

    def _event(self, what: str) -> None:
        self.outcome.events.append(what)
        if self.log is not None:
            self.log.write({"k": "e", "t": time.time(), "what": what})

    def _stop(self, reason: str) -> None:
        if self.client.anomaly is None:
            self._event(f"stop: upstream: {reason}")
        self.client.report_anomaly(reason)

    def _watch(self, now_s: float) -> None:
        if self.client.anomaly is not None:
            return
        failure = self._failure or self.worker.overdue()
        if failure is not None:
            self._stop(failure)
            return
        stale = self.receiver.stats.stale
        if stale > self._stale_seen:
            self._stale_seen = stale
            self._stop(f"keypoint frame older than {self.config.max_age_s * 1000:g} ms")
            return
        last = self._last_frame_s
        if last is not None and now_s - last > self.config.missing_timeout_s:
            self._stop(f"no keypoint frame for {(now_s - last) * 1000:.0f} ms")

    def _apply_pending(self) -> None:
        with self._lock:
            pending, self._pending = self._pending, None
        if pending is not None:
            self.client.set_command(pending[0])

    def run(self, duration_s: float) -> DeployOutcome:
        """Run for ``duration_s`` (or until the task is done, the session ends, or a stop).

        A bounded loop: every client step waits at most its receive timeout.
        """
        if not (math.isfinite(duration_s) and duration_s > 0.0):
            raise ValueError(f"duration_s must be > 0, got {duration_s}")
        thread = threading.Thread(target=self._decisions, name="decisions", daemon=True)
        switch_interval = sys.getswitchinterval()
        sys.setswitchinterval(SWITCH_INTERVAL_S)
        # Move every object alive now out of the collector's reach: a full collection of a
        # large heap (a long-lived process, a test session) stalls every thread for tens of
        # milliseconds, several FRI periods. Young objects are still collected.
        gc.collect()
        gc.freeze()
        thread.start()
        client, motion, outcome = self.client, self.motion, self.outcome
        end = time.monotonic() + duration_s
        stopping_until: float | None = None
        previous_state: int | None = None
        try:
            while time.monotonic() < min(end, self.end_monotonic_s or end):
                now = time.monotonic()
                if self.stop_requested.is_set() and stopping_until is None:
                    self._stop("stop requested (signal)")
                    stopping_until = now + self.config.stop_grace_s
                self._apply_pending()
                self._watch(time.time())
                before = motion.state if client.session_state == pb.COMMANDING_ACTIVE else None
                latched = client.anomaly
                result = client.step()
                outcome.cycles += 1
                if latched is None and client.anomaly is not None:  # the client's own
                    self._event(f"stop: {client.anomaly}")
                state = result.state
                if state is not None and state != previous_state:
                    self._event(f"session {pb.FRISessionState.Name(state)}")
                    previous_state = state
                if state == pb.COMMANDING_ACTIVE and not self._active_seen:
                    self._active_seen = True
                    if self.on_active is not None:
                        self.on_active(time.time())
                self._record(result.received, before)
                if state == pb.IDLE:
                    break
                if motion.finished and before is not None and before.sdot_radps == 0.0:
                    outcome.finished = True
                    self._event("task finished")
                    break
                if stopping_until is not None:
                    at_rest = before is None or before.sdot_radps == 0.0  # as logged
                    if at_rest or time.monotonic() > stopping_until:
                        break
        finally:
            self._done.set()
            thread.join(timeout=1.0)
            gc.unfreeze()
            sys.setswitchinterval(switch_interval)
        outcome.stop_reason = client.anomaly
        return outcome

    def _record(self, received: bool, before: JointState | None) -> None:
        client = self.client
        measured = client.measured_rad
        if not received or measured is None:
            return
        q = np.array(measured)
        sample_s = client.sample_time_s or 0.005
        previous = self._robot
        qdot = (q - previous[0]) / sample_s if previous is not None else np.zeros_like(q)
        self._robot = (q, qdot, self.motion.state)
        if self.robot_q_sink is not None:
            self.robot_q_sink(q)
        if self.log is None:
            return
        record: dict[str, object] = {
            "k": "c",
            "t": client.controller_time_s,
            "st": client.session_state,
            "q": [round(v, 9) for v in measured],
        }
        if before is not None:
            record.update(
                s=before.s_rad,
                sd=before.sdot_radps,
                pi=before.pass_index,
                qd=[round(float(v), 9) for v in before.qdot_radps],
                ee=before.ee_speed_mps,
                sf=before.speed_fraction,
                cmd=command_value(before.command),
                pend=[command_value(c) for c in before.pending],
            )
        self.log.write(record)


def percentile_us(values: list[float], q: float) -> float:
    """The q-th percentile of ``values`` (NaN when empty)."""
    return float(np.percentile(values, q)) if values else math.nan
