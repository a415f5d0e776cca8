"""Decision latency by stage: keypoint datagram in -> speed command, in one thread.

    python benchmarks/decision_latency.py --frames 600 --policies scenario5,ssm_dynamic

The deploy runner's decision path (``DeployRunner._decide``) stage by stage on datagrams
of the simulated operator and sensor (nominal, ``replace_object``) while the executor runs
the task at full speed, reduced speed and stopped in turn (2 s, 2 s, 1 s): decode,
camera to base, tracker ingest and prediction, robot keypoints, the lost keypoints' sets,
the stop data, the observation, the policy. No FRI loop and no other thread
compete here, so this is the chain's own cost; ``hri-env deploy`` and ``report`` measure
the same span inside a live run (``latency_p50_us``/``latency_p99_us``), where the
scheduler and the FRI loop add theirs. ``--period-ms 33`` pauses after each datagram as a
30 Hz camera does: the same code then starts every decision with cold caches, which is
what a live run sees. Prints p50/p99 per stage and the total per policy
against the issue's aim (p99 under 1 ms).
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from hri_env.cell import load_cell
from hri_env.hardware.dry_run import task_stop_data
from hri_env.hardware.fri.bench import set_realtime
from hri_env.hardware.keypoint_stream import KeypointSender, decode
from hri_env.hardware.sim_source import SimulatedOperator
from hri_env.hardware.watchdogs import WatchdogConfig
from hri_env.keypoints import ROBOT_KEYPOINTS
from hri_env.observation import ROBOT_MOTION_KEYS, STOP_KEYS
from hri_env.perception.lost_keypoints import lost_keypoints_for
from hri_env.perception.person_estimate import PersonEstimate, PersonEstimator
from hri_env.perception.sensor import SensorConfig
from hri_env.policies import load
from hri_env.policies.base import observation_keys
from hri_env.robot.command import Regime
from hri_env.robot.model import RobotModel
from hri_env.robot.motion import SpeedExecutor
from hri_env.robot.task import PickPlaceTask

AIM_P99_US = 1000.0
"""The issue's aim for the whole chain at the 99th percentile."""

CONTROL_PERIOD_S = 0.005
FRAME_AGE_S = SensorConfig.nominal().latency_s
"""The age of the frame decided on (the nominal sensor's latency)."""
ROBOT_STILL = np.zeros((len(ROBOT_KEYPOINTS), 3))
STAGES = (
    "decode",
    "to_base",
    "tracker_ingest",
    "tracker_predict",
    "robot_keypoints",
    "lost_keypoints",
    "stop_data",
    "observation",
    "policy",
    "total",
)


COMMAND_CYCLE = ((2.0, Regime.FULL), (2.0, Regime.REDUCED), (1.0, Regime.STOP))
"""The executor's commands in turn (s, command): the stop data cost most off full speed."""


def command_at(t_s: float) -> Regime:
    """The command of :data:`COMMAND_CYCLE` at ``t_s`` into the cycle."""
    for duration_s, command in COMMAND_CYCLE:
        if t_s < duration_s:
            return command
        t_s -= duration_s
    return COMMAND_CYCLE[-1][1]


def datagrams(cell, frames: int, seed: int) -> tuple[list[bytes], list, object]:
    """``frames`` datagrams of the simulated sensor, the executor's state at each, camera."""
    source = SimulatedOperator(cell, "replace_object", seed=seed, sensor="nominal")
    model = RobotModel(cell.robot.urdf_path)
    task = PickPlaceTask.from_cell(cell, model, cycles=100)
    executor = SpeedExecutor(task.timing, control_period_s=CONTROL_PERIOD_S, passes=100)
    executor.set_command(Regime.FULL)
    schedule_s = sum(duration for duration, _ in COMMAND_CYCLE)
    sender = KeypointSender(("127.0.0.1", 9), source.camera)  # encodes only; sends nothing
    out: list[bytes] = []
    states = []
    t = 0.0
    state = executor.step()
    while len(out) < frames:
        t += CONTROL_PERIOD_S
        executor.set_command(command_at(t % schedule_s))
        state = executor.step()
        if source.sensor.due(t):
            keypoints = source.keypoints_at(t)
            human = source.body.capsules(keypoints)
            source.sensor.capture(t, keypoints, (human,), (source.body.keypoint_parts,))
        for frame in source.sensor.pop_available(t):
            out.append(sender.datagram(frame, frame.t_capture_s))
            states.append(state)
    sender.close()
    return out[:frames], states[:frames], source.camera


class Chain:
    """One policy's decision path (``DeployRunner._decide``), stage by stage."""

    def __init__(self, cell, policy_name: str, camera) -> None:
        self.model = model = RobotModel(cell.robot.urdf_path)
        task = PickPlaceTask.from_cell(cell, model, cycles=1)
        max_age_s = WatchdogConfig().max_age_s
        self.stop_data = task_stop_data(task, model, cell, max_age_s, CONTROL_PERIOD_S)
        self.policy = load(policy_name, cell)
        self.policy.reset()
        keys = observation_keys(self.policy)  # as the runner, skip what no key read needs
        self.reads_stop = not keys.isdisjoint(STOP_KEYS)
        self.reads_robot_motion = not keys.isdisjoint(ROBOT_MOTION_KEYS)
        self.perception = PersonEstimator(lost_keypoints_for(cell, camera, SensorConfig.nominal()))
        self.perception.reset()
        self.camera = camera
        self.stages: dict[str, list[float]] = {name: [] for name in STAGES}

    def decide(self, datagram_bytes: bytes, state, timed: bool = True) -> None:
        """One decision; each stage's duration (us) appended to :attr:`stages` if ``timed``."""
        clock = time.perf_counter_ns
        marks = [clock()]
        datagram = decode(datagram_bytes)
        marks.append(clock())
        frame = datagram.to_base(self.camera, datagram.t_capture_s)
        marks.append(clock())
        self.perception.ingest(frame)
        marks.append(clock())
        t_estimate = frame.t_capture_s + FRAME_AGE_S
        human_p, human_v, tracked = self.perception.track(t_estimate)
        marks.append(clock())
        robot_p = self.model.keypoint_positions(state.q_rad)
        robot_v = (
            self.model.keypoint_velocities(state.q_rad, state.qdot_radps)
            if self.reads_robot_motion
            else ROBOT_STILL
        )
        marks.append(clock())
        lost, age = self.perception.bound(t_estimate, human_p, tracked, robot_p)
        marks.append(clock())
        stop = self.stop_data(state, FRAME_AGE_S) if self.reads_stop else None
        marks.append(clock())
        estimate = PersonEstimate(human_p, human_v, lost, age)
        observation = estimate.observation(robot_p, robot_v, state.speed_fraction, state.t_s, stop)
        marks.append(clock())
        self.policy.act(observation)
        marks.append(clock())
        if not timed:
            return
        for name, start, end in zip(self.stages, marks, marks[1:], strict=False):
            self.stages[name].append((end - start) / 1000.0)
        self.stages["total"].append((marks[-1] - marks[0]) / 1000.0)


def time_chains(
    cell, policy_names: list[str], data: list[bytes], states: list, camera, period_s: float = 0.0
) -> dict:
    """Per policy, per-stage durations (us) over the datagrams.

    Back to back (``period_s`` 0) the policies take turns datagram by datagram, so that
    each sees the same machine: this VM's speed drifts by up to 2x within a minute, which
    one policy after another would turn into differences between them. With a period,
    the chain sleeps that long after each datagram, as it waits for a camera's next
    frame when deployed, and times one policy per datagram in turn, the first to run
    after the pause (the others still decide, untimed, to keep their trackers current).
    """
    chains = list(Chain(cell, name, camera) for name in policy_names)
    for i, (datagram_bytes, state) in enumerate(zip(data, states, strict=True)):
        first = i % len(chains) if period_s > 0.0 else None
        order = chains if first is None else chains[first:] + chains[:first]
        for k, chain in enumerate(order):
            chain.decide(datagram_bytes, state, timed=first is None or k == 0)
        if period_s > 0.0:
            time.sleep(period_s)
    return {name: chain.stages for name, chain in zip(policy_names, chains, strict=True)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--frames", type=int, default=600)
    parser.add_argument("--policies", default="scenario5,ssm_dynamic")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--realtime", action="store_true", help="SCHED_FIFO (as deployed)")
    parser.add_argument(
        "--period-ms",
        type=float,
        default=0.0,
        help="pause after each datagram, as between a camera's frames (33 at 30 Hz); "
        "0: back to back",
    )
    args = parser.parse_args()
    if args.realtime and not set_realtime():
        raise SystemExit("--realtime: SCHED_FIFO needs root or CAP_SYS_NICE")
    cell = load_cell()
    data, states, camera = datagrams(cell, args.frames, args.seed)
    print(
        f"{len(data)} datagrams ({len(data[0])} bytes each), load average "
        f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs"
        f"{', SCHED_FIFO' if args.realtime else ''}; us per decision, the policies in turn "
        "datagram by datagram, "
        + (f"a pause of {args.period_ms:g} ms after each" if args.period_ms else "back to back")
        + "; the first 30 decisions of each left out (the tracker's start)"
    )
    names = args.policies.split(",")
    timed = time_chains(cell, names, data, states, camera, args.period_ms / 1000.0)
    for name, stages in timed.items():
        print(f"\n{name}\n| stage | p50 | p99 |\n|---|---|---|")
        for stage, values in stages.items():
            kept = np.array(values[30:])
            print(f"| {stage} | {np.percentile(kept, 50):.0f} | {np.percentile(kept, 99):.0f} |")
        total_p99 = float(np.percentile(stages["total"][30:], 99))
        verdict = "meets" if total_p99 < AIM_P99_US else "misses"
        print(f"total p99 {total_p99:.0f} us {verdict} the aim of {AIM_P99_US:.0f} us")


if __name__ == "__main__":
    main()
