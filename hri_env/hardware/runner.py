"""The deploy's decisions: keypoint datagrams in, a policy's speed command to the FRI process.

Two processes, apart (:mod:`~hri_env.hardware.fri_process`):

- this one, the *decisions*, per keypoint frame: datagram -> the cell's camera
  extrinsics (camera to base) -> the tracker of the simulation -> the observation
  (robot keypoints from the measured joints of the
  :class:`~hri_env.hardware.exchange.RobotSlot`, pinocchio) -> the policy under a
  deadline (:class:`~hri_env.hardware.policy_worker.PolicyWorker`) -> the command
  into the :class:`~hri_env.hardware.exchange.CommandSlot`;
- the *FRI* process, per monitoring message: the latest command to the executor
  behind its :class:`~hri_env.hardware.fri.client.FriClient`, the FRI-side
  watchdogs, one step of the client, one log record.

Before the FRI loop runs, a self-test times decisions on synthetic frames: if their
99th percentile, with the wait for the next FRI message, exceeds the cell's
reaction jitter (``[timing] reaction_jitter_s``, what the judge and the stop data allow
beyond the frame's age), the robot is held from the start
(:meth:`DeployRunner.self_test`). The watchdogs (:mod:`~hri_env.hardware.watchdogs`)
run in the FRI process except two that this side sees first: a frame older than
``max_age_s`` on arrival, and a policy that raises or answers nonsense. A stop request
(Ctrl-C, SIGTERM) asks the FRI process for the category-2 stop, then the end once the
robot is at rest (or after ``stop_grace_s``).

Malformed datagrams and NaN keypoints are missing keypoints (the tracker predicts,
then loses them; the policy's ``on_missing`` decides); FRI anomalies are the
client's own (quality, safety state, decode errors, timeouts, the guard).
"""

from __future__ import annotations

import gc
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from hri_env.hardware.exchange import RobotRecord
from hri_env.hardware.fri import messages_pb2 as pb
from hri_env.hardware.fri_process import FriOutcome, FriProcess
from hri_env.hardware.keypoint_stream import KeypointReceiver, Received
from hri_env.hardware.log import CycleLog, command_value
from hri_env.hardware.policy_worker import PolicyFailure, PolicyWorker
from hri_env.hardware.watchdogs import LatencyWatchdog, WatchdogConfig
from hri_env.human.anthropometry import Anthropometry
from hri_env.human.skeleton import Pose, synthesize_skeleton
from hri_env.keypoints import ROBOT_KEYPOINTS
from hri_env.observation import (
    ROBOT_MOTION_KEYS,
    STOP_KEYS,
    Observation,
    StopData,
    closest_pair,
    make_observation,
)
from hri_env.perception.camera import PinholeCamera
from hri_env.perception.lost_keypoints import LostKeypoints
from hri_env.perception.person_estimate import OBSERVED, PersonEstimator
from hri_env.perception.sensor import KeypointFrame
from hri_env.policies.base import Policy, observation_keys
from hri_env.policies.shield import ShieldedPolicy
from hri_env.robot.model import RobotModel
from hri_env.robot.motion import JointState
from hri_env.type_aliases import FloatArray

_ROBOT_STILL = np.zeros((len(ROBOT_KEYPOINTS), 3))
_RECEIVE_S = 0.01
"""Longest wait for a frame between heartbeats (and requests, and the FRI's messages)."""
_GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0
DECISION_PRIORITY = 10
"""SCHED_FIFO priority of the decision process under ``--realtime``: below the FRI
process's (:data:`~hri_env.hardware.fri.bench.REALTIME_PRIORITY`), above every process
of default scheduling."""
SELF_TEST_DECISIONS = 300
"""Decisions the start-up self-test times (10 s of a 30 Hz camera, done at once)."""


@dataclass
class DeployOutcome:
    """What a deploy run did.

    Attributes:
        cycles: FRI cycles stepped.
        decisions: Policy decisions made.
        stop_reason: The latched anomaly, if any (a watchdog, the client, a stop request).
        finished: Whether every task cycle was done.
        ended_by: Why the run ended (:attr:`FriOutcome.ended_by`).
        latencies_us: Datagram in to command handed over, per decision.
        self_test_us: The self-test's decision times.
        events: Watchdog and session events, in order.
        fri: The FRI process's own account (reply times, applied latencies).
    """

    cycles: int = 0
    decisions: int = 0
    stop_reason: str | None = None
    finished: bool = False
    ended_by: str = "duration"
    latencies_us: list[float] = field(default_factory=list)
    self_test_us: list[float] = field(default_factory=list)
    events: list[str] = field(default_factory=list)
    fri: FriOutcome | None = None


class DeployRunner:
    """Runs a policy on keypoint frames against the FRI process's robot.

    Args:
        fri: The FRI process (started, not yet running).
        receiver: The keypoint receiver.
        policy: The policy (reset here).
        camera: The cell's camera (its extrinsics map keypoints into the base frame).
        model: The robot (keypoints from the measured joints).
        config: The watchdog limits.
        log: Where every decision and event goes (None: nowhere).
        on_active: Called once with the wall time when commanding first becomes active.
        stop_data: The observation's stop data of an executor state on the task path and
            the age of the frame decided on (:func:`~hri_env.hardware.dry_run.task_stop_data`);
            None, or a robot off the task path: unknown, the worst case
            (:meth:`StopData.unknown`).
        lost_keypoints: The sets of the keypoints the tracker has lost, as in the
            simulation (:func:`~hri_env.perception.lost_keypoints.lost_keypoints_for` of
            the cell, its camera and sensor).
        latency_budget_s: The cell's reaction jitter (the self-test's budget).
        home_rad: (7,) the task's home pose (the self-test's robot).
        send_period_s: The FRI send period (a command waits at most that long).
        session_start_s: Wall time the session started (events count from it; None: now).
    """

    def __init__(
        self,
        fri: FriProcess,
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
        latency_budget_s: float,
        home_rad: FloatArray,
        send_period_s: float,
        session_start_s: float | None = None,
    ) -> None:
        self.fri = fri
        self.receiver = receiver
        self.config = config = WatchdogConfig() if config is None else config
        self.camera = camera
        self.model = model
        self.log = log
        self.on_active = on_active
        self.stop_data = stop_data
        self.lost_keypoints = lost_keypoints
        self.latency_budget_s = latency_budget_s
        self.home_rad = np.asarray(home_rad, dtype=float)
        self.send_period_s = send_period_s
        self.policy = policy
        self.worker = PolicyWorker(policy, config.policy_deadline_s)
        self._shielded = policy if isinstance(policy, ShieldedPolicy) else None
        # Work for keys the policy never reads is skipped (a rule reads distances only).
        keys = observation_keys(policy)
        self._reads_stop = not keys.isdisjoint(STOP_KEYS)
        self._reads_robot_motion = not keys.isdisjoint(ROBOT_MOTION_KEYS)
        self.outcome = DeployOutcome()
        self.stop_requested = threading.Event()
        self._robot: RobotRecord | None = None
        self._qdot: FloatArray | None = None
        self._t0_s = time.time()
        self._session_start_s = self._t0_s if session_start_s is None else session_start_s
        self._stale_seen = 0
        self._stopped = False
        self._reset()
        # Compile (or load from the cache) the observation's kernel now, not in a decision.
        nobody = np.full((len(OBSERVED), 3), np.nan)
        make_observation(nobody, nobody, _ROBOT_STILL, _ROBOT_STILL, 0.0, 0.0)
        self.robot_q_sink: Callable[[np.ndarray], None] | None = None
        """Called with every new measured position (a simulated camera's occlusion)."""
        self.end_s: float | None = None
        """An earlier end (``time.perf_counter()``), e.g. when a simulated source ends."""

    def _reset(self) -> None:
        self.perception = PersonEstimator(self.lost_keypoints)
        self.perception.reset()
        self.tracker = self.perception.tracker
        self.policy.reset()

    @property
    def measured_rad(self) -> FloatArray | None:
        """The latest measured joints (None before the first measurement)."""
        robot = self._robot
        return None if robot is None else robot.measured_rad

    # ------------------------------------------------------------ decisions

    def _event(self, what: str) -> None:
        self.outcome.events.append(what)
        if self.log is not None:
            now = time.time()
            since = now - self._session_start_s
            self.log.write({"k": "e", "t": now, "what": what, "since_s": since})

    def _stop(self, reason: str) -> None:
        """Ask the FRI process for the category-2 stop (once)."""
        if not self._stopped:
            self._stopped = True
            self.fri.send("stop", reason)

    def _observe(
        self, frame: KeypointFrame, robot: RobotRecord, now: float, frame_age_s: float
    ) -> Observation:
        """The observation of one frame in the base frame, against the measured robot."""
        self.perception.ingest(frame)
        q, state = robot.measured_rad, robot.state
        robot_p = self.model.keypoint_positions(q)
        estimate = self.perception.estimate(max(now, frame.t_capture_s), robot_p)
        stop_data, on_task = self.stop_data, not robot.off_task
        stop = (
            stop_data(state, frame_age_s)
            if self._reads_stop and on_task and state is not None and stop_data is not None
            else None
        )
        return estimate.observation(
            robot_p,
            self.model.keypoint_velocities(q, robot.velocity_radps)
            if self._reads_robot_motion
            else _ROBOT_STILL,
            state.speed_fraction if state is not None else 0.0,
            max(now, 0.0),
            stop,
        )

    def _decide(self, got: Received) -> bool:
        """Decide on one frame; False when there was nothing to decide on."""
        robot = self._robot
        if robot is None:
            return False  # no measured position yet: nothing to relate the person to
        frame = got.datagram.to_base(self.camera, got.datagram.t_capture_s - self._t0_s)
        if self.tracker.time_s is not None and frame.t_capture_s < self.tracker.time_s:
            return False  # a capture time that went back (a new sender clock): missing
        now = time.time() - self._t0_s
        observation = self._observe(frame, robot, now, now - frame.t_capture_s)
        observed_s = time.perf_counter()
        policy_ns = time.perf_counter_ns()
        command = self.worker.decide(observation)
        handed_ns = time.perf_counter_ns()
        self.fri.commands.command(command, observed_s)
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
        return True

    def self_test(self, decisions: int = SELF_TEST_DECISIONS) -> bool:
        """Time ``decisions`` decisions on synthetic frames; hold the robot if over budget.

        A person walks toward the robot at the home pose; each decision runs the whole
        path (tracker, sets, stop data, observation, policy). Each time plus the wait for
        the next monitoring message (a frame arrives at any phase of the FRI period: the
        waits are spread evenly over it) is rated as the latency watchdog rates the run:
        more than 1 % over the cell's reaction jitter fails. Afterwards the tracker, the
        sets and the policy start afresh.

        Returns:
            Whether it passed.
        """
        home = self.home_rad
        robot = RobotRecord(
            1, home, np.zeros_like(home), None, pb.COMMANDING_ACTIVE, False, time.perf_counter()
        )
        body = Anthropometry(1.75)
        dog = LatencyWatchdog(self.latency_budget_s, decisions)
        times_us: list[float] = []
        with_wait_us: list[float] = []
        failed = False
        for k in range(decisions):
            t = k / 30.0
            pose = Pose(pelvis_xy_m=(3.0 - 2.0 * k / decisions, 0.1), yaw_rad=math.pi)
            points = synthesize_skeleton(pose, body, -0.75)
            frame = KeypointFrame(
                t, t, points, np.ones(len(points)), np.ones(len(points), dtype=bool)
            )
            started = time.perf_counter_ns()
            observation = self._observe(frame, robot, t, 0.067)
            self.policy.act(observation)
            times_us.append((time.perf_counter_ns() - started) / 1000.0)
            wait_s = self.send_period_s * ((k * _GOLDEN) % 1.0)  # evenly spread phases
            with_wait_us.append(times_us[-1] + wait_s * 1e6)
            failed |= dog.add(with_wait_us[-1] * 1e-6)
        # The log's closest pair is compiled code too: load or compile it now, not in the
        # first decision of the loop (that took longer than the 20 ms deadline).
        closest_pair(observation["distances_m"], observation["visible"])
        self._reset()
        self.outcome.self_test_us = times_us
        p99_ms = float(np.percentile(with_wait_us, 99)) / 1000.0
        budget_ms = self.latency_budget_s * 1000.0
        self._event(
            f"self-test: {decisions} decisions, p99 {p99_ms:.2f} ms with the wait for the "
            f"FRI period, {'over' if failed else 'within'} the {budget_ms:g} ms budget"
        )
        if failed:
            self._stop(f"self-test: {dog.describe()}")
        return not failed

    # ------------------------------------------------------------ the loop

    def _take_robot(self) -> None:
        record = self.fri.robot.read()
        if record.sequence == 0 or (self._robot and record.sequence == self._robot.sequence):
            return
        self._robot = record
        if self.robot_q_sink is not None:
            self.robot_q_sink(record.measured_rad)

    def _messages(self) -> None:
        fri = self.fri
        for message in fri.poll():
            if message[0] == "event":
                self.outcome.events.append(message[1])
            elif message[0] == "active" and self.on_active is not None:
                self.on_active(message[1])

    def run(self, duration_s: float) -> DeployOutcome:
        """Run for ``duration_s`` (or until the task is done, the session ends, or a stop).

        A bounded loop: every wait is at most :data:`_RECEIVE_S`.
        """
        if not (math.isfinite(duration_s) and duration_s > 0.0):
            raise ValueError(f"duration_s must be > 0, got {duration_s}")
        fri, commands, receiver = self.fri, self.fri.commands, self.receiver
        self.self_test()
        # Move every object alive now out of the collector's reach: a full collection of a
        # large heap (a long-lived process, a test session) stalls the decisions for tens
        # of milliseconds. Young objects are still collected.
        gc.collect()
        gc.freeze()
        fri.run(duration_s)
        asked_end = asked_end_at = False
        try:
            while not fri.done:
                self._messages()
                if self.stop_requested.is_set() and not asked_end:
                    asked_end = True  # the FRI process stops the robot and logs it
                    fri.send("end", "stop requested (signal)")
                if self.end_s is not None and not asked_end_at:
                    asked_end_at = True
                    fri.send("end_at", self.end_s)
                self._take_robot()
                got = receiver.receive(_RECEIVE_S)
                if receiver.stats.stale > self._stale_seen:
                    self._stale_seen = receiver.stats.stale
                    self._stop(f"keypoint frame older than {self.config.max_age_s * 1000:g} ms")
                if got is None:
                    commands.heartbeat()
                    continue
                commands.frame_received(got.received_ns * 1e-9)
                decided = False
                try:
                    decided = self._decide(got)
                except PolicyFailure as error:
                    self._stop(str(error))
                if not decided:
                    commands.decision_over()
        finally:
            gc.unfreeze()
        fri_outcome = fri.outcome
        assert fri_outcome is not None
        outcome = self.outcome
        outcome.fri = fri_outcome
        outcome.cycles = fri_outcome.cycles
        outcome.stop_reason = fri_outcome.stop_reason
        outcome.finished = fri_outcome.finished
        outcome.ended_by = fri_outcome.ended_by
        self._event(f"ended: {fri_outcome.ended_by}")
        if self.log is not None:
            stats = receiver.stats
            self.log.write(
                {
                    "k": "r",
                    "t": time.time(),
                    "datagrams": stats.datagrams,
                    "accepted": stats.accepted,
                    "malformed": stats.malformed,
                    "duplicates": stats.duplicates,
                    "reordered": stats.reordered,
                    "stale": stats.stale,
                    "restarts": stats.restarts,
                    "errors": stats.errors[:5],
                }
            )
        return outcome


def percentile_us(values: list[float], q: float) -> float:
    """The q-th percentile of ``values`` (NaN when empty)."""
    return float(np.percentile(values, q)) if values else math.nan
