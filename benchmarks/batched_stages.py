"""The batched core's stages, time per cell at N cells, against the one-cell path.

    .venv/bin/python benchmarks/batched_stages.py --cells 1,16,64,256,1024 --repeats 5

Each stage that runs over a leading cell axis (issue 29) is timed on N cells at once:
the executor's frame (``ExecutorBatch.run``: the 6-7 control periods of a 30 Hz frame
under random commands), the forward kinematics to the capsules, keypoints and keypoint
velocities at the frame end (``RobotModel`` on (N, 7)), and the 8 x 17 capsule distances
(``geometry.capsule_distances`` on (N, 8) x (N, 17) capsules). The baseline is the same
stage through the one-cell API (``SpeedExecutor.run_until``, ``RobotModel`` on (7,),
``capsule_distances`` on one cell's sets), called once per cell, in the same process.
Prints the median over the repeats of us per cell per frame, and the speed-up.
"""

from __future__ import annotations

import argparse
import statistics
import time
import warnings
from collections.abc import Callable

import numpy as np
from tqdm import tqdm

from hri_env.cell import load_cell
from hri_env.geometry import CapsuleSet, capsule_distances
from hri_env.human.body import BodyModel
from hri_env.resources import DEFAULT_CELL_PATH
from hri_env.robot import executor_kernel as kernel
from hri_env.robot.command import Regime
from hri_env.robot.model import RobotModel
from hri_env.robot.motion import ExecutorBatch, SpeedExecutor
from hri_env.robot.stop_data import StaleStopDataWarning
from hri_env.robot.task import PickPlaceTask

FRAME_STEPS = 7
"""Control periods in a frame (5 ms control, 30 Hz frames: 6 or 7)."""
WARM_FRAMES = 30


def _median_us(run: Callable[[], None], frames: int, repeats: int, cells: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(frames):
            run()
        times.append((time.perf_counter() - start) / frames / cells * 1e6)
    return statistics.median(times)


def _body(cells: int, rng: np.random.Generator) -> tuple[CapsuleSet, list[CapsuleSet]]:
    """Random upright bodies near the robot, one per cell, and their batch."""
    body = BodyModel(1.75)
    base = np.array(
        [[0.9, 0.0, 1.6], [0.9, 0.1, 1.4], [0.9, -0.1, 1.4], [0.7, 0.2, 1.2], [0.7, -0.2, 1.2]]
    )
    alone = []
    for _ in range(cells):
        keypoints = np.full((18, 3), np.nan)
        keypoints[:] = base.mean(axis=0)
        keypoints += rng.normal(0.0, 0.15, (18, 3))
        alone.append(body.capsules(keypoints))
    batch = CapsuleSet(
        alone[0].names,
        np.stack([c.start_m for c in alone]),
        np.stack([c.end_m for c in alone]),
        np.stack([np.asarray(c.radius_m) for c in alone]),
    )
    return batch, alone


Stage = tuple[Callable[[], None], Callable[[], None]]


def _stages(
    cells: int, task: PickPlaceTask, model: RobotModel, options: dict, rng: np.random.Generator
) -> dict[str, Stage]:
    """Each stage's (batched call over the cells, the one-cell calls over up to 64 cells)."""
    alone = min(cells, 64)
    batch = ExecutorBatch(task.timing, cells, **options)
    codes = rng.choice([int(Regime.REDUCED), int(Regime.FULL)], cells).astype(np.int64)
    batch.give(codes, np.zeros(cells))
    batch.run(WARM_FRAMES * FRAME_STEPS)
    singles = [SpeedExecutor(task.timing, **options) for _ in range(alone)]
    for single, code in zip(singles, codes, strict=False):
        single.set_command(Regime(int(code)))
        single.run(WARM_FRAMES * FRAME_STEPS)
    clock = [WARM_FRAMES]

    def single_frames() -> None:
        clock[0] += 1
        for single in singles:
            single.run_until(clock[0] / 30.0)

    q = batch.vectors[:, kernel.Q].copy()
    qdot = batch.vectors[:, kernel.QDOT].copy()

    def batched_kinematics() -> None:
        q[0, 0] += 1e-9  # a new configuration each frame: no cached result
        model.collision_capsules(q)
        model.keypoint_positions(q)
        model.keypoint_velocities(q, qdot)

    def single_kinematics() -> None:
        for i in range(alone):
            q[i, 0] += 1e-9
            model.collision_capsules(q[i])
            model.keypoint_positions(q[i])
            model.keypoint_velocities(q[i], qdot[i])

    robot = model.collision_capsules(q)
    human, humans = _body(cells, rng)
    robots = [model.collision_capsules(q[i]) for i in range(alone)]

    def single_distances() -> None:
        for robot_alone, human_alone in zip(robots, humans, strict=False):
            capsule_distances(robot_alone, human_alone)

    return {
        "executor frame": (lambda: batch.run(FRAME_STEPS), single_frames),
        "kinematics": (batched_kinematics, single_kinematics),
        "capsule distances": (lambda: capsule_distances(robot, human), single_distances),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cells", default="1,16,64,256,1024")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--cell-frames", type=int, default=20000, help="frames x cells per timing")
    args = parser.parse_args()
    warnings.simplefilter("ignore", StaleStopDataWarning)
    cell = load_cell(DEFAULT_CELL_PATH)
    model = RobotModel(cell.robot.urdf_path)
    task = PickPlaceTask.from_cell(cell, model, cycles=20)
    options = {"planning_time_s": cell.timing.planning_time_s, "dwell_s": task.grasp_dwell_s}
    options["passes"] = 20
    rng = np.random.default_rng(0)
    rows = []
    for cells in tqdm([int(n) for n in args.cells.split(",")], desc="cells"):
        frames = max(3, args.cell_frames // cells)
        for name, (batched, single) in _stages(cells, task, model, options, rng).items():
            per_cell = _median_us(batched, frames, args.repeats, cells)
            alone = _median_us(single, max(3, frames // 4), args.repeats, min(cells, 64))
            rows.append((name, cells, per_cell, alone))
    print(f"\n{'stage':<18} {'N':>5} {'batched us/cell':>16} {'one-cell us':>12} {'x':>7}")
    for name, cells, per_cell, alone in sorted(rows):
        print(f"{name:<18} {cells:>5} {per_cell:>16.2f} {alone:>12.2f} {alone / per_cell:>7.1f}")


if __name__ == "__main__":
    main()
