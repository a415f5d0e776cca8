"""Measure how fast the simulation runs: real-time factor, frame rate and env step rate.

Three measurements, each the median over --repeats interleaved runs in this process.
The simulation is single-threaded Python and numpy on small arrays (no BLAS threading
matters at these sizes), so it uses one core; --pin also pins the process to one CPU,
which on a loaded machine can make it share the busy one.

- simulation: :class:`~hri_env.sim.cell_sim.CellSimulation` at full speed for --cycles
  task cycles with --operator and --sensor (operator, body model, sensor, tracker,
  executor and ground truth all on): simulated seconds per wall second and frames per
  wall second, from reset to the last frame (construction is reported apart);
- baseline: the same with operator "none" and the perfect sensor, the cheapest
  configuration; the simulation's real-time factor is also given relative to it;
- env: ``gymnasium.make("hri_env/IiwaCell-v3")`` with the same settings driven by the
  scenario4 rule policy (observation, policy and judge included): steps per wall second;
- vector env (``--num-envs 1,16,64``): the native vector env
  (``gym.make_vec(..., vectorization_mode="vector_entry_point")``) of each N cells driven
  by a :class:`~hri_env.policies.batch.PolicyBatch` of scenario4 for ``--vector-steps``
  steps: cell steps per wall second, the ratio to the env's figure of this run, the real
  time factor of all cells together, and the memory a cell holds (Python's and numpy's
  allocations, traced over a separate build, reset and 5 steps of the N cells); with
  --processes P, also each N in P processes at once (all their cell steps per second,
  both cores of this box with P = 2); with --stages, a cell step's microseconds by
  stage (:mod:`hri_env.bench.vector_speed`).

With --profile FILE, one simulation run is profiled with cProfile (FILE gets the raw
stats, readable with ``pstats``) and the top 15 functions by cumulative and by own time
are printed (to stderr with --json). Exit status: 0, or 2 for bad arguments.
"""

from __future__ import annotations

import argparse
import contextlib
import cProfile
import io
import json
import os
import platform
import pstats
import statistics
import sys
import time
from collections.abc import Iterator
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np

from hri_env.bench.vector_speed import ENV_ID, ENV_POLICY, Scene, Timing, measure_vector
from hri_env.cell import CellSpec, load_cell
from hri_env.commands.arguments import add_scene_arguments, positive_int
from hri_env.config import ConfigError
from hri_env.policies import load
from hri_env.robot.command import Regime

if TYPE_CHECKING:
    from hri_env.sim.cell_sim import SimulationConfig

THREAD_VARIABLES = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")
PROFILE_TOP = 15


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the command's options."""
    parser.add_argument(
        "--cycles", type=positive_int, default=20, help="task cycles per run (default: 20)"
    )
    parser.add_argument(
        "--repeats", type=positive_int, default=3, help="runs per measurement (default: 3)"
    )
    add_scene_arguments(parser)
    parser.add_argument(
        "--num-envs",
        type=count_list,
        metavar="N,...",
        help="also time the native vector env at each number of cells (e.g. 1,16,64,256)",
    )
    parser.add_argument(
        "--vector-steps",
        type=positive_int,
        default=60,
        help="steps of each vector env run (default: 60, 2 s of every cell)",
    )
    parser.add_argument(
        "--processes",
        type=positive_int,
        default=1,
        metavar="P",
        help="with --num-envs: also run each N in P processes at once (one per core), "
        "e.g. 2 for both cores of a 2-core machine (default: 1)",
    )
    parser.add_argument(
        "--stages",
        action="store_true",
        help="with --num-envs: break a cell step's time down by stage (one cProfile run "
        "per N, scaled to the measured time)",
    )
    parser.add_argument(
        "--profile",
        metavar="FILE",
        help=f"cProfile one simulation run into FILE and print its top {PROFILE_TOP} functions",
    )
    parser.add_argument(
        "--pin",
        action="store_true",
        help="pin the process to one CPU (on a loaded machine that CPU may be the busy one)",
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def count_list(text: str) -> tuple[int, ...]:
    """An argparse ``type``: comma-separated integers >= 1 (``1,16,64``)."""
    parts = [part.strip() for part in text.split(",")]
    if not all(part.isdigit() and int(part) >= 1 for part in parts):
        raise argparse.ArgumentTypeError(f"must be integers >= 1 such as 1,16,64, got '{text}'")
    return tuple(int(part) for part in parts)


@contextlib.contextmanager
def one_cpu() -> Iterator[int | None]:
    """Pin this process's threads to one of its allowed CPUs; restore the affinity after.

    Yields:
        The CPU, or None where the OS has no affinity control (then nothing changes).
    """
    if not hasattr(os, "sched_setaffinity"):
        yield None
        return
    try:
        thread_ids = [int(tid) for tid in os.listdir("/proc/self/task")]
    except OSError:
        thread_ids = [0]
    cpu = min(os.sched_getaffinity(0))
    saved: dict[int, set[int]] = {}
    for tid in thread_ids:
        try:
            saved[tid] = os.sched_getaffinity(tid)
            os.sched_setaffinity(tid, {cpu})
        except OSError:
            continue  # a thread that ended meanwhile
    try:
        yield cpu
    finally:
        for tid, cpus in saved.items():
            try:
                os.sched_setaffinity(tid, cpus)
            except OSError:
                continue  # a thread that ended meanwhile


def time_simulation(cell: CellSpec, config: SimulationConfig, seed: int = 0) -> Timing:
    """Run ``config`` at full speed until every cycle is done; time reset to last frame."""
    from hri_env.sim.cell_sim import CellSimulation  # the simulation, loaded only to run

    sim = CellSimulation(cell, config)
    start = time.perf_counter()
    frame = sim.reset(np.random.default_rng(seed))
    steps = 0
    while not frame.finished:
        frame = sim.step(Regime.FULL)
        steps += 1
    return Timing(frame.t_s, time.perf_counter() - start, steps)


def time_env(cell: CellSpec, cycles: int, operator: str, sensor: str, seed: int = 0) -> Timing:
    """Run one env episode under the scenario4 rule policy; time reset to the last step."""
    env = gym.make(ENV_ID, cell=cell, cycles=cycles, operator=operator, sensor=sensor)
    policy = load(ENV_POLICY, cell)
    try:
        start = time.perf_counter()
        policy.reset(seed)
        obs, info = env.reset(seed=seed)
        steps = 0
        done = False
        while not done:
            obs, _, terminated, truncated, info = env.step(int(policy.act(obs)))
            steps += 1
            done = terminated or truncated
        return Timing(float(info["time_s"]), time.perf_counter() - start, steps)
    finally:
        env.close()


def _median(timings: list[Timing]) -> dict[str, Any]:
    rtf = statistics.median(t.simulated_s / t.wall_s for t in timings)
    rate = statistics.median(t.steps / t.wall_s for t in timings)
    return {
        "real_time_factor": rtf,
        "steps_per_s": rate,
        "simulated_s": timings[0].simulated_s,
        "steps": timings[0].steps,
        "wall_s": [t.wall_s for t in timings],
    }


def measure(
    cell: CellSpec, cycles: int, repeats: int, operator: str, sensor: str
) -> dict[str, Any]:
    """The three measurements (see the module docstring) as a JSON-ready dict.

    The repeats are interleaved (simulation, baseline, env, then again), so a change
    in the machine's load touches all three alike; the simulation/baseline ratio is
    the median of the per-repeat ratios.
    """
    from hri_env.sim.cell_sim import CellSimulation, SimulationConfig

    config = SimulationConfig(cycles=cycles, operator=operator, sensor=sensor)
    baseline_config = SimulationConfig(cycles=cycles, operator="none", sensor="perfect")
    start = time.perf_counter()
    CellSimulation(cell, config)
    build_s = time.perf_counter() - start
    runs: dict[str, list[Timing]] = {"simulation": [], "baseline": [], "env": []}
    for _ in range(repeats):
        runs["simulation"].append(time_simulation(cell, config))
        runs["baseline"].append(time_simulation(cell, baseline_config))
        runs["env"].append(time_env(cell, cycles, operator, sensor))
    simulation = _median(runs["simulation"])
    simulation["relative_to_baseline"] = statistics.median(
        (s.simulated_s / s.wall_s) / (b.simulated_s / b.wall_s)
        for s, b in zip(runs["simulation"], runs["baseline"], strict=True)
    )
    simulation["frame_rate_hz"] = config.frame_rate_hz
    simulation["wall_ms_per_frame"] = 1e3 / simulation["steps_per_s"]
    simulation["construction_s"] = build_s
    return {
        "simulation": {"operator": operator, "sensor": sensor, **simulation},
        "baseline": {"operator": "none", "sensor": "perfect", **_median(runs["baseline"])},
        "env": {"env_id": ENV_ID, "policy": ENV_POLICY, **_median(runs["env"])},
    }


def profile(cell: CellSpec, config: SimulationConfig, path: str) -> str:
    """Profile one simulation run with cProfile into ``path``; the top functions as text."""
    profiler = cProfile.Profile()
    profiler.runcall(time_simulation, cell, config)
    profiler.dump_stats(path)
    out = io.StringIO()
    stats = pstats.Stats(profiler, stream=out).strip_dirs()
    for key in ("cumulative", "tottime"):
        out.write(f"--- top {PROFILE_TOP} by {key} time ---\n")
        stats.sort_stats(key).print_stats(PROFILE_TOP)
    return out.getvalue()


def run(args: argparse.Namespace) -> int:
    """Measure and print; 2 with a message on stderr for bad arguments."""
    from hri_env.sim.cell_sim import CellSimulation, SimulationConfig

    try:
        cell = load_cell(args.cell)
        config = SimulationConfig(cycles=args.cycles, operator=args.operator, sensor=args.sensor)
        CellSimulation(cell, config)  # checks the operator before anything is timed
    except (ConfigError, ValueError, OSError) as exc:
        print(f"hri-env speed: error: {exc}", file=sys.stderr)
        return 2
    with one_cpu() if args.pin else contextlib.nullcontext() as cpu:
        data: dict[str, Any] = {
            "cycles": args.cycles,
            "repeats": args.repeats,
            "pinned_cpu": cpu,
            "threads": {name: os.environ.get(name) for name in THREAD_VARIABLES},
            "machine": {
                "platform": platform.platform(),
                "processor": platform.processor() or platform.machine(),
                "cpu_count": os.cpu_count(),
                "python": platform.python_version(),
                "numpy": np.__version__,
            },
            **measure(cell, args.cycles, args.repeats, args.operator, args.sensor),
        }
        if args.num_envs:
            data["vector_env"] = {
                "env_id": ENV_ID,
                "policy": ENV_POLICY,
                "runs": measure_vector(
                    Scene(str(cell.path), args.cycles, args.operator, args.sensor),
                    args.num_envs,
                    args.vector_steps,
                    args.repeats,
                    data["env"]["steps_per_s"],
                    processes=args.processes,
                    stages=args.stages,
                ),
            }
    if args.profile:
        try:
            text = profile(cell, config, args.profile)
        except OSError as exc:
            print(f"hri-env speed: error: {exc}", file=sys.stderr)
            return 2
        data["profile"] = args.profile
        print(text, file=sys.stderr if args.json else sys.stdout)
    print(json.dumps(data, indent=2) if args.json else render(data), end="\n" if args.json else "")
    return 0


def render(data: dict[str, Any]) -> str:
    """The plain-text output."""
    sim, base, env = data["simulation"], data["baseline"], data["env"]
    cpu = "not pinned" if data["pinned_cpu"] is None else f"pinned to CPU {data['pinned_cpu']}"
    lines = [
        f"{data['cycles']} cycles, median of {data['repeats']} runs, {cpu}, "
        f"{data['machine']['cpu_count']} CPUs, Python {data['machine']['python']}",
        f"simulation ({sim['operator']}, {sim['sensor']} sensor): "
        f"{sim['real_time_factor']:.1f}x real time, {sim['steps_per_s']:.0f} frames/s "
        f"({sim['wall_ms_per_frame']:.2f} ms per {sim['frame_rate_hz']:g} Hz frame), "
        f"{sim['simulated_s']:.1f} s simulated; construction {sim['construction_s']:.2f} s",
        f"baseline (operator none, perfect sensor): {base['real_time_factor']:.1f}x real time, "
        f"{base['steps_per_s']:.0f} frames/s; simulation / baseline = "
        f"{sim['relative_to_baseline']:.2f}",
        f"env {env['env_id']} + {env['policy']}: {env['steps_per_s']:.0f} steps/s, "
        f"{env['real_time_factor']:.1f}x real time ({env['steps']} steps, "
        f"{env['simulated_s']:.1f} s simulated)",
    ]
    if "vector_env" in data:
        vector = data["vector_env"]
        lines.append(
            f"vector env {vector['env_id']} + {vector['policy']} batches, one process "
            f"({vector['runs'][0]['steps']} steps per cell):"
        )
        lines.append(
            f"{'N':>6} {'steps/s':>9} {'x env':>7} {'real time':>10} {'MB/cell':>8} {'build s':>8}"
        )
        for row in vector["runs"]:
            lines.append(
                f"{row['num_envs']:>6} {row['steps_per_s']:>9.0f} {row['relative_to_env']:>7.2f}"
                f" {row['real_time_factor']:>9.1f}x {row['mb_per_cell']:>8.2f}"
                f" {row['construction_s']:>8.2f}"
            )
        for row in vector["runs"]:
            if "processes" in row:
                lines.append(
                    f"N = {row['num_envs']} in {row['processes']} processes at once: "
                    f"{row['steps_per_s_all_processes']:.0f} cell steps/s in all"
                )
        for row in vector["runs"]:
            if "stages_us_per_cell_step" in row:
                parts = ", ".join(
                    f"{stage} {us:.0f}" for stage, us in row["stages_us_per_cell_step"].items()
                )
                lines.append(f"N = {row['num_envs']}, us per cell step: {parts}")
    if "profile" in data:
        lines.append(f"wrote profile {data['profile']}")
    return "\n".join(lines) + "\n"
