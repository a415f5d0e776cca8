"""How fast the native vector env steps: per number of cells, on one core or several.

``hri-env speed --num-envs 1,16,64`` reports these. Each figure drives the vector env of
N cells with a :class:`~hri_env.policies.batch.PolicyBatch` of scenario 4:

- cell steps per wall second in this process (one core), the real-time factor of all
  cells together, and the memory a cell holds (``tracemalloc``);
- with ``processes`` > 1, the same vector env in that many processes at once (one per
  core), started together behind a barrier: all their cell steps over the slowest's
  wall time;
- with ``stages``, where a cell step's time goes: one run under cProfile, each stage's
  cumulative time per cell step scaled to the unprofiled run's time (cProfile inflates
  Python more than compiled code, so the split is a guide, the total is measured).
"""

from __future__ import annotations

import cProfile
import gc
import multiprocessing
import pstats
import statistics
import time
import tracemalloc
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from tqdm import tqdm

from hri_env.cell import load_cell
from hri_env.policies import load
from hri_env.policies.batch import PolicyBatch

ENV_ID = "hri_env/IiwaCell-v3"
"""The env the speed figures are of."""
ENV_POLICY = "scenario4"
"""The policy that drives it."""

STAGES: dict[str, tuple[str, str]] = {
    "executor": ("sim/cell_sim.py", "move"),
    "kinematics": ("sim/cell_sim.py", "robot_at"),
    "operator": ("sim/cell_sim.py", "_human_at_frame_end"),
    "ground truth": ("sim/ground_truth.py", "advance_all"),
    "sensor": ("perception/sensor.py", "capture"),
    "tracker and lost sets": ("perception/person_estimate.py", "estimate"),
    "stop data": ("robot/stop_bound.py", "stop_data_many"),
    "judge": ("envs/judging.py", "judge_frames"),
    "observation": ("observation.py", "observations_of"),
    "info": ("envs/cell_env.py", "_info"),
    "vector infos": ("envs/vector_env.py", "stack_infos"),
    "vector observations": ("envs/vector_env.py", "_stepped_observations"),
    "policy": ("policies/batch.py", "act"),
}
"""A stage of a cell step, by the (file, function) whose cumulative time it is."""


@dataclass(frozen=True)
class Timing:
    """One timed run.

    Attributes:
        simulated_s: Simulated time covered (of all cells together).
        wall_s: Wall time taken.
        steps: Frames (env steps; of all cells together) taken.
    """

    simulated_s: float
    wall_s: float
    steps: int


@dataclass(frozen=True)
class VectorTiming:
    """One timed vector env run.

    Attributes:
        timing: Simulated time of all cells together, wall time, and cell steps.
        construction_s: Building the vector env and the policy batch.
    """

    timing: Timing
    construction_s: float


@dataclass(frozen=True)
class Scene:
    """What every cell runs: the cell file, cycles, operator and sensor."""

    cell: str | None
    cycles: int
    operator: str
    sensor: str


def _vector_env(scene: Scene, num_envs: int) -> Any:
    return gym.make_vec(
        ENV_ID,
        num_envs=num_envs,
        vectorization_mode="vector_entry_point",
        cell=scene.cell,
        cycles=scene.cycles,
        operator=scene.operator,
        sensor=scene.sensor,
    )


def _policies(scene: Scene, num_envs: int) -> PolicyBatch:
    return PolicyBatch(load(ENV_POLICY, load_cell(scene.cell)), num_envs)


def _run(envs: Any, policies: PolicyBatch, steps: int) -> None:
    """Reset and step ``envs`` ``steps`` times under ``policies`` (restarted with their cells)."""
    obs, _ = envs.reset(seed=0)
    policies.reset(seed=0)
    ended = np.zeros(envs.num_envs, dtype=np.bool_)
    for _ in range(steps):
        obs, _, terminated, truncated, _ = envs.step(policies.act(obs))
        policies.reset(np.flatnonzero(ended))  # next-step autoreset restarted these
        ended = terminated | truncated


def time_vector_env(scene: Scene, num_envs: int, steps: int) -> VectorTiming:
    """Step a vector env of ``num_envs`` cells ``steps`` times under scenario 4 batches."""
    start = time.perf_counter()
    envs = _vector_env(scene, num_envs)
    policies = _policies(scene, num_envs)
    built = time.perf_counter()
    try:
        _run(envs, policies, steps)
        wall_s = time.perf_counter() - built
    finally:
        envs.close()
    period_s = 1.0 / float(envs.metadata["render_fps"])
    return VectorTiming(
        Timing(num_envs * steps * period_s, wall_s, num_envs * steps), built - start
    )


def memory_per_cell_mb(scene: Scene, num_envs: int) -> float:
    """The memory (MB) each of ``num_envs`` cells holds after a reset and 5 steps.

    Python's and numpy's allocations as ``tracemalloc`` traces them (the process's
    resident size would count memory freed by earlier runs and reused).
    """
    gc.collect()
    tracemalloc.start()
    try:
        envs = _vector_env(scene, num_envs)
        _run(envs, _policies(scene, num_envs), 5)
        held, _ = tracemalloc.get_traced_memory()
        envs.close()
    finally:
        tracemalloc.stop()
    return held / 1e6 / num_envs


_BARRIER: Any = None


def _hold_barrier(barrier: Any) -> None:
    global _BARRIER
    _BARRIER = barrier


def _timed_together(scene: Scene, num_envs: int, steps: int) -> tuple[int, float]:
    """A worker's run: build and warm up, wait for the others, then time ``steps`` steps."""
    envs = _vector_env(scene, num_envs)
    policies = _policies(scene, num_envs)
    try:
        _run(envs, policies, 3)
        _BARRIER.wait()
        start = time.perf_counter()
        _run(envs, policies, steps)
        return num_envs * steps, time.perf_counter() - start
    finally:
        envs.close()


def time_in_processes(scene: Scene, num_envs: int, steps: int, processes: int) -> float:
    """Cell steps per wall second of ``processes`` vector envs of ``num_envs`` cells at once."""
    context = multiprocessing.get_context(
        "forkserver" if "forkserver" in multiprocessing.get_all_start_methods() else "spawn"
    )
    barrier = context.Barrier(processes)
    with ProcessPoolExecutor(
        processes, mp_context=context, initializer=_hold_barrier, initargs=(barrier,)
    ) as pool:
        futures = [pool.submit(_timed_together, scene, num_envs, steps) for _ in range(processes)]
        runs = [future.result() for future in futures]
    return sum(count for count, _ in runs) / max(wall for _, wall in runs)


def stage_breakdown(scene: Scene, num_envs: int, steps: int, wall_s: float) -> dict[str, float]:
    """Microseconds per cell step of each of :data:`STAGES` (and ``other``).

    Args:
        scene: What the cells run.
        num_envs: Cells N.
        steps: Steps of the profiled run.
        wall_s: An unprofiled run's wall time for ``steps`` steps of N cells (scales the
            profile's times to it).
    """
    envs = _vector_env(scene, num_envs)
    policies = _policies(scene, num_envs)
    profiler = cProfile.Profile()
    try:
        profiler.runcall(_run, envs, policies, steps)
    finally:
        envs.close()
    stats = pstats.Stats(profiler).stats  # type: ignore[attr-defined]
    totals = dict.fromkeys(STAGES, 0.0)
    for (path, _, name), (_, _, _, cumulative, _) in stats.items():
        for stage, (suffix, function) in STAGES.items():
            if name == function and path.replace("\\", "/").endswith(suffix):
                totals[stage] += cumulative
    profiled_s = sum(
        cumulative
        for (path, _, name), (_, _, _, cumulative, _) in stats.items()
        if name == "_run" and path.endswith("bench/vector_speed.py")
    )
    scale = wall_s / profiled_s if profiled_s > 0 else 0.0
    per_step_us = {stage: 1e6 * t * scale / (num_envs * steps) for stage, t in totals.items()}
    per_step_us["other"] = 1e6 * wall_s / (num_envs * steps) - sum(per_step_us.values())
    return per_step_us


def measure_vector(
    scene: Scene,
    counts: tuple[int, ...],
    steps: int,
    repeats: int,
    env_steps_per_s: float,
    *,
    processes: int = 1,
    stages: bool = False,
) -> list[dict[str, Any]]:
    """The vector env's figures at each N (medians over ``repeats``), against the env's.

    Args:
        scene: What the cells run.
        counts: The numbers of cells N.
        steps: Steps of each run.
        repeats: Runs per figure.
        env_steps_per_s: The single env's rate in this run (the ratio's baseline).
        processes: Also time N cells in each of this many processes at once (> 1).
        stages: Also break a cell step's time down by stage.
    """
    rows = []
    for num_envs in tqdm(counts, desc="vector env", unit="N", disable=None, leave=False):
        runs = [time_vector_env(scene, num_envs, steps) for _ in range(repeats)]
        rate = statistics.median(r.timing.steps / r.timing.wall_s for r in runs)
        row: dict[str, Any] = {
            "num_envs": num_envs,
            "steps": steps,
            "steps_per_s": rate,
            "relative_to_env": rate / env_steps_per_s,
            "real_time_factor": statistics.median(
                r.timing.simulated_s / r.timing.wall_s for r in runs
            ),
            "mb_per_cell": memory_per_cell_mb(scene, num_envs),
            "construction_s": statistics.median(r.construction_s for r in runs),
            "wall_s": [r.timing.wall_s for r in runs],
        }
        if processes > 1:
            together = [
                time_in_processes(scene, num_envs, steps, processes) for _ in range(repeats)
            ]
            row["processes"] = processes
            row["steps_per_s_all_processes"] = statistics.median(together)
        if stages:
            wall_s = num_envs * steps / rate
            row["stages_us_per_cell_step"] = stage_breakdown(scene, num_envs, steps, wall_s)
        rows.append(row)
    return rows


__all__ = [
    "ENV_ID",
    "ENV_POLICY",
    "STAGES",
    "Scene",
    "Timing",
    "VectorTiming",
    "measure_vector",
    "memory_per_cell_mb",
    "stage_breakdown",
    "time_in_processes",
    "time_vector_env",
]
