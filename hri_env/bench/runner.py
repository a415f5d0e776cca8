"""Run every policy on the same seeded episodes, in parallel over worker processes.

Seed ``i`` gives every policy the same operator schedule, so policies are compared on
identical situations. Each worker process builds one environment per env id and reuses it
for all its runs; it returns a :class:`~hri_env.bench.records.RunRecord` and a
decimated :class:`~hri_env.bench.records.Timeline` per run, or a
:class:`RunFailure` naming the run and the traceback. A failed run never blocks the
others, and a worker that dies outright (``BrokenProcessPool``) turns its unfinished runs
into failures instead of hanging.
"""

from __future__ import annotations

import math
import multiprocessing
import sys
import time
import traceback
import warnings
from collections.abc import Callable, Collection, Mapping, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray
from tqdm import tqdm

from hri_env.bench.episodes import (
    DEFAULT_TIMELINE_POINTS,
    EpisodeRun,
    RunOutcome,
    run_episode,
    run_episodes,
)
from hri_env.bench.oracle import ORACLES, GroundTruthOracle, is_oracle
from hri_env.bench.records import RunRecord, Timeline
from hri_env.cell import CellSpec, load_cell
from hri_env.human import OPERATOR_NAMES
from hri_env.human.learned import is_learned, model_path
from hri_env.human.motions import PREFIX as MOTIONS_PREFIX
from hri_env.human.motions import clip_files, is_motions
from hri_env.keypoints import HUMAN_KEYPOINTS, ROBOT_KEYPOINTS
from hri_env.policies import Policy, load_policy_spec, policy_kind, resolve
from hri_env.policies.loading import NO_SHIELD, is_model_path, load_shielded
from hri_env.presets import SENSOR_PRESETS
from hri_env.robot.command import ActionKind
from hri_env.robot.stop_data import StaleStopDataWarning

if TYPE_CHECKING:
    from hri_env.envs.vector_env import IiwaCellVectorEnv

if TYPE_CHECKING:
    pass

DISCRETE_ENV_ID = "hri_env/IiwaCell-v3"
"""Env for policies that command a regime (``Discrete(3)``)."""

CONTINUOUS_ENV_ID = "hri_env/IiwaCellContinuous-v3"
"""Env for policies that command a speed override in [0, 1]."""

DEFAULT_POLICIES: tuple[str, ...] = (
    "full",
    "reduced",
    "scenario1",
    "scenario2",
    "scenario3",
    "scenario4",
    "scenario5",
)
"""The two baselines and the method's five scenarios."""

SENSORS: tuple[str, ...] = SENSOR_PRESETS
"""Sensor presets of the env (besides them, the path of a sensor file)."""


def unique_labels(arguments: Sequence[str], names: Sequence[str]) -> tuple[str, ...]:
    """A distinct, readable label per policy: its name, or with its folders where names clash.

    Two trained models both called ``model.zip`` are both named ``model``: each clashing
    name gets the fewest trailing folders of its path that tell them apart
    (``a/model``, ``b/model``, with the shield's ``+NAME`` kept).

    Args:
        arguments: The policy arguments (names or file paths), distinct.
        names: The policies' own names, one per argument.

    Raises:
        ValueError: If two arguments are the same, or clashing ones cannot be told apart.

    Example:
        >>> unique_labels(["runs/a/model.zip", "runs/b/model.zip", "ssm_dynamic"],
        ...               ["model+ssm_dynamic", "model+ssm_dynamic", "ssm_dynamic"])
        ('a/model+ssm_dynamic', 'b/model+ssm_dynamic', 'ssm_dynamic')
    """
    if len(set(arguments)) != len(arguments):
        duplicate = next(a for a in arguments if list(arguments).count(a) > 1)
        raise ValueError(f"policy '{duplicate}' is given twice in --policies")
    labels = list(names)
    clashing = [k for k, name in enumerate(names) if list(names).count(name) > 1]
    parts = {k: Path(arguments[k]).resolve().parent.parts for k in clashing}
    for depth in range(1, max((len(p) for p in parts.values()), default=0) + 1):
        for k in clashing:
            folders = "/".join(parts[k][-depth:])
            labels[k] = f"{folders}/{names[k]}" if folders else names[k]
        if len({labels[k] for k in clashing}) == len(clashing):
            return tuple(labels)
    if clashing:
        raise ValueError(f"policies {[arguments[k] for k in clashing]} cannot be told apart")
    return tuple(labels)


@dataclass(frozen=True)
class BenchmarkConfig:
    """What to run.

    Attributes:
        policies: Policy names or files (``policies.load`` accepts them).
        seeds: Episode seeds; each policy runs once per seed.
        cycles: Task cycles per episode.
        operator: Operator name (``hri_env.human.OPERATOR_NAMES``), ``motions:DIR``,
            ``learned:MODEL.zip`` or a recording file.
        sensor: Sensor preset (one of :data:`SENSORS`) or the path of a sensor file.
        cell: Cell file; the default cell when None.
        jobs: Worker processes (1 runs in this process).
        num_envs: Cells of a worker's vector env: up to this many runs of a policy
            step together (1: each run in a single env, one after another); the
            records and timelines are the same either way, but the wall times.
        timeline_points: About how many steps each timeline keeps.
        shield: A shield every policy is wrapped in (a policy name or file), or ``none``;
            a model that carries its own shield keeps it inside.
        labels: The names the policies' runs are recorded under, one per policy
            (:func:`unique_labels`); empty: each policy's own name.

    Raises:
        ValueError: For an empty policy or seed list, a duplicate seed, cycles, jobs,
            num_envs or timeline_points < 1, an unknown sensor or operator; ConfigError (a
            ValueError) for an invalid sensor file.
    """

    policies: tuple[str, ...] = DEFAULT_POLICIES
    seeds: tuple[int, ...] = (0, 1, 2)
    cycles: int = 20
    operator: str = "replace_object"
    sensor: str = "nominal"
    cell: str | None = None
    jobs: int = 1
    num_envs: int = 1
    timeline_points: int = DEFAULT_TIMELINE_POINTS
    shield: str = NO_SHIELD
    labels: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if not self.policies:
            raise ValueError("policies must name at least one policy")
        if self.labels and (
            len(self.labels) != len(self.policies) or len(set(self.labels)) != len(self.labels)
        ):
            raise ValueError(
                f"labels must name each of the {len(self.policies)} policies once, "
                f"got {self.labels}"
            )
        if not self.seeds or len(set(self.seeds)) != len(self.seeds):
            raise ValueError(
                f"seeds must be a non-empty list of distinct integers, got {self.seeds}"
            )
        for name in ("cycles", "jobs", "num_envs", "timeline_points"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
        from hri_env.perception.sensor_file import sensor_model  # filterpy: not to parse

        sensor_model(self.sensor)  # a bad preset name or sensor file fails here
        if is_motions(self.operator):
            clip_files(self.operator[len(MOTIONS_PREFIX) :])
        elif is_learned(self.operator):
            model_path(self.operator)
        elif self.operator not in OPERATOR_NAMES and not Path(self.operator).is_file():
            raise ValueError(
                f"unknown operator '{self.operator}'; choose one of {', '.join(OPERATOR_NAMES)}, "
                "motions:DIR, learned:MODEL.zip or give the path of a recording file"
            )

    def env_kwargs(self) -> dict[str, Any]:
        """Keyword arguments for ``gymnasium.make``."""
        return {
            "cell": self.cell,
            "cycles": self.cycles,
            "operator": self.operator,
            "sensor": self.sensor,
        }


@dataclass(frozen=True)
class RunFailure:
    """A run that raised instead of finishing.

    Attributes:
        policy: The policy as given in the config.
        seed: The seed.
        error: The formatted traceback (or why the worker died).
    """

    policy: str
    seed: int
    error: str

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready form (``failures`` in ``results.json``)."""
        return {"policy": self.policy, "seed": self.seed, "error": self.error}


@dataclass
class BenchmarkOutcome:
    """Everything a benchmark produced.

    Attributes:
        records: Per-run records, in config order (policy, then seed).
        timelines: The matching timelines.
        failures: Runs that failed.
        wall_time_s: Wall-clock seconds of the whole benchmark.
    """

    records: list[RunRecord] = field(default_factory=list)
    timelines: list[Timeline] = field(default_factory=list)
    failures: list[RunFailure] = field(default_factory=list)
    wall_time_s: float = 0.0


Result = tuple[RunRecord, Timeline] | RunFailure
"""What one run gives: its record and timeline, or why it failed."""

Finish = Callable[[tuple[str, int], Result], None]
"""Called by a backend in this process with each (policy, seed) task and its result."""

Backend = Callable[[BenchmarkConfig, list[tuple[str, int]], Finish], None]
"""Runs the tasks of a config somewhere and calls ``finish`` with each result as it comes
(every task exactly once); :func:`run_process_pool` is the default, the Ray backend is
:class:`hri_env.bench.ray_backend.RayBackend`."""


def load_bench_policy(name_or_path: str, shield: str, cell: CellSpec) -> Policy:
    """A policy the benchmark runs: an oracle by its name, else a loaded policy.

    An oracle (:mod:`~hri_env.bench.oracle`) is never shielded; anything else goes
    through :func:`~hri_env.policies.loading.load_shielded`, and raises as it does.
    """
    if is_oracle(name_or_path):
        return GroundTruthOracle(foresight=name_or_path == ORACLES[0])
    return load_shielded(name_or_path, shield, cell)


def has_rules(name_or_path: str) -> bool:
    """Whether a policy argument is a rule-policy file (not a model, an oracle or another kind)."""
    if is_oracle(name_or_path) or is_model_path(name_or_path):
        return False
    return policy_kind(name_or_path) == "rules"


def watched_pairs(name_or_path: str, cell: CellSpec) -> NDArray[np.bool_]:
    """(12, 9) mask of the pairs a policy's rules look at; all pairs for a policy without rules.

    Trained models (``.zip``, rl-zoo3 folders) and the oracles see every pair, so they get
    the full mask too.
    """
    everything = np.ones((len(HUMAN_KEYPOINTS), len(ROBOT_KEYPOINTS)), dtype=bool)
    if not has_rules(name_or_path):
        return everything
    thresholds = resolve(load_policy_spec(name_or_path), cell).thresholds_m
    if not thresholds:
        return everything
    return np.logical_or.reduce([m > 0.0 for m in thresholds.values()])


ENV_ID_OF: dict[ActionKind, str] = {
    ActionKind.DISCRETE: DISCRETE_ENV_ID,
    ActionKind.CONTINUOUS: CONTINUOUS_ENV_ID,
}
"""The env each kind of policy runs in."""


def model_metadata(policy: Policy) -> dict[str, Any] | None:
    """The metadata of a trained model as JSON-ready data (None for other policies).

    ``results.json`` records it per model; the normalization statistics are left out.
    """
    metadata = getattr(policy, "metadata", None)
    if metadata is None or not hasattr(metadata, "as_dict"):
        return None
    data = metadata.as_dict()
    data["normalization"] = data["normalization"] is not None
    data["source"] = metadata.source
    return data


def env_id_for(policy: Policy) -> str:
    """The env a policy runs in, by the action kind it declares."""
    return ENV_ID_OF[policy.action_kind]


Task = tuple[str, int]
"""One run: a policy as given in the config, and a seed."""


class _Worker:
    """Per-process state: the cell, its envs by env id, loaded policies and their masks."""

    def __init__(self, config: BenchmarkConfig) -> None:
        self.config = config
        self.cell = load_cell(config.cell)
        self.envs: dict[str, gym.Env] = {}
        self.vector_envs: dict[tuple[str, int], IiwaCellVectorEnv] = {}
        self.policies: dict[str, tuple[Policy, NDArray[np.bool_]]] = {}

    def run(self, tasks: Sequence[Task]) -> list[Result]:
        """Each task's result, in order.

        One run at a time in a single env, or, with ``num_envs`` above 1, the runs of
        each env id together in the cells of a vector env.
        """
        runs: list[EpisodeRun | RunFailure] = []
        for task in tasks:
            try:
                runs.append(self._episode_run(*task))
            except Exception:
                runs.append(RunFailure(*task, traceback.format_exc()))
        results: list[Result | None] = [
            run if isinstance(run, RunFailure) else None for run in runs
        ]
        groups: dict[str, list[int]] = {}
        for k, run in enumerate(runs):
            if not isinstance(run, RunFailure):
                groups.setdefault(env_id_for(run.policy), []).append(k)
        for env_id, members in groups.items():
            batch = [cast("EpisodeRun", runs[k]) for k in members]
            for k, result in zip(members, self._run_group(env_id, batch), strict=True):
                results[k] = (
                    RunFailure(*tasks[k], "".join(traceback.format_exception(result)))
                    if isinstance(result, BaseException)
                    else result
                )
        return cast("list[Result]", results)

    def _episode_run(self, policy_arg: str, seed: int) -> EpisodeRun:
        if policy_arg not in self.policies:
            policy = load_bench_policy(policy_arg, self.config.shield, self.cell)
            self.policies[policy_arg] = (policy, watched_pairs(policy_arg, self.cell))
        policy, watched = self.policies[policy_arg]
        config = self.config
        label = config.labels[config.policies.index(policy_arg)] if config.labels else None
        return EpisodeRun(policy, seed, watched, label)

    def _run_group(self, env_id: str, runs: list[EpisodeRun]) -> list[RunOutcome]:
        config = self.config
        if config.num_envs == 1:
            if env_id not in self.envs:
                self.envs[env_id] = gym.make(
                    env_id, disable_env_checker=True, **config.env_kwargs()
                )
            outcomes: list[RunOutcome] = []
            for run in runs:
                try:
                    outcome: RunOutcome = run_episode(
                        self.envs[env_id], run, config.cycles, config.timeline_points
                    )
                except Exception as error:
                    outcome = error
                outcomes.append(outcome)
            return outcomes
        key = (env_id, len(runs))
        if key not in self.vector_envs:
            self.vector_envs[key] = cast(
                "IiwaCellVectorEnv",
                gym.make_vec(
                    env_id,
                    num_envs=len(runs),
                    vectorization_mode="vector_entry_point",
                    autoreset_mode="Disabled",
                    **config.env_kwargs(),
                ),
            )
        return run_episodes(self.vector_envs[key], runs, config.cycles, config.timeline_points)

    def close(self) -> None:
        for env in self.envs.values():
            env.close()
        for vector_env in self.vector_envs.values():
            vector_env.close()
        self.envs.clear()
        self.vector_envs.clear()


_WORKER: _Worker | None = None
_WORKER_ERROR: str | None = None


def init_worker(config: BenchmarkConfig) -> None:
    """Build this process's worker state (a pool initializer, a Ray actor's constructor).

    Remembers the traceback if it could not be built; :func:`run_in_worker` returns it.
    A worker does not repeat the warning of a cell's knowingly stated stop data: it is
    the starting process's to give (``hri-env benchmark`` builds a simulation on the
    cell first), once, not once per worker; stale stop data still fail every run.
    """
    global _WORKER, _WORKER_ERROR
    warnings.filterwarnings("ignore", category=StaleStopDataWarning)
    try:
        _WORKER = _Worker(config)
    except Exception:
        _WORKER_ERROR = traceback.format_exc()


def run_in_worker(tasks: Sequence[Task]) -> list[Result]:
    """A chunk of runs (:func:`task_chunks`) on this process's worker state.

    Returns a result per task; an exception comes back as a failure.
    """
    if _WORKER is None:
        error = _WORKER_ERROR or "worker was not initialised"
        return [RunFailure(*task, error) for task in tasks]
    try:
        return _WORKER.run(tasks)
    except Exception:
        error = traceback.format_exc()
        return [RunFailure(*task, error) for task in tasks]


def task_chunks(config: BenchmarkConfig, tasks: Sequence[Task]) -> list[list[Task]]:
    """The tasks in the chunks a worker runs at once.

    One task a chunk, or with ``num_envs`` above 1, a policy's seeds together: up to
    ``num_envs`` a chunk, and no more than the ``jobs`` workers share evenly.
    """
    if config.num_envs == 1:
        return [[task] for task in tasks]
    order = {policy: k for k, policy in enumerate(config.policies)}
    ordered = sorted(tasks, key=lambda task: (order[task[0]], config.seeds.index(task[1])))
    size = min(config.num_envs, math.ceil(len(ordered) / config.jobs))
    return [ordered[k : k + size] for k in range(0, len(ordered), size)]


def _context() -> multiprocessing.context.BaseContext:
    method = "forkserver" if "forkserver" in multiprocessing.get_all_start_methods() else "spawn"
    return multiprocessing.get_context(method)


def run_benchmark(
    config: BenchmarkConfig,
    *,
    progress: bool = True,
    on_result: Callable[[RunRecord | RunFailure], None] | None = None,
    backend: Backend | None = None,
    finished: Mapping[tuple[str, int], tuple[RunRecord, Timeline | None]] | None = None,
    on_run: Finish | None = None,
    timeline_seeds: Collection[int] | None = None,
) -> BenchmarkOutcome:
    """Run every policy of ``config`` on every seed.

    Args:
        config: What to run.
        progress: Show a tqdm progress bar over runs on stderr.
        on_result: Called in this process with each record or failure as it arrives.
        backend: Where the runs go; None: :func:`run_process_pool`.
        finished: Runs done before, by (policy as in the config, seed), with their timeline
            if one was kept: not run again, and in the outcome as if they had run.
        on_run: Called in this process with each new run's task and full result (a
            resumable sweep records it).
        timeline_seeds: Keep the timelines of these seeds only (None: of every seed); a
            sweep of thousands of episodes keeps a few.

    Returns:
        Records and timelines sorted by (policy, seed) in config order, and the failures.
    """
    finished = finished or {}
    tasks = [(p, s) for s in config.seeds for p in config.policies if (p, s) not in finished]
    start = time.perf_counter()
    results: dict[tuple[str, int], Result | tuple[RunRecord, Timeline | None]] = dict(finished)
    bar = tqdm(
        total=len(config.seeds) * len(config.policies),
        initial=len(results),
        desc="benchmark",
        unit="run",
        file=sys.stderr,
        disable=not progress,
    )

    def finish(task: tuple[str, int], result: Result) -> None:
        keep = timeline_seeds is None or task[1] in timeline_seeds
        failed = isinstance(result, RunFailure)
        item: RunRecord | RunFailure
        if isinstance(result, RunFailure):
            results[task] = item = result
        else:
            results[task] = result if keep else (result[0], None)
            item = result[0]
        bar.set_postfix_str(f"{task[0]} seed {task[1]}{' FAILED' if failed else ''}")
        bar.update()
        if on_run is not None:
            on_run(task, result)
        if on_result is not None:
            on_result(item)

    try:
        if tasks:
            (backend or run_process_pool)(config, tasks, finish)
    finally:
        bar.close()
    outcome = BenchmarkOutcome(wall_time_s=time.perf_counter() - start)
    for policy_arg in config.policies:
        for seed in config.seeds:
            result = results[(policy_arg, seed)]
            if isinstance(result, RunFailure):
                outcome.failures.append(result)
                continue
            outcome.records.append(result[0])
            if result[1] is not None:
                outcome.timelines.append(result[1])
    return outcome


def run_process_pool(config: BenchmarkConfig, tasks: list[Task], finish: Finish) -> None:
    """The default :data:`Backend`: ``config.jobs`` worker processes (1: this process).

    Each runs a chunk of :func:`task_chunks` at a time.
    """
    chunks = task_chunks(config, tasks)
    if config.jobs == 1 or len(chunks) == 1:
        _run_inline(config, chunks, finish)
    else:
        _run_pool(config, chunks, finish)


def _run_inline(config: BenchmarkConfig, chunks: list[list[Task]], finish: Finish) -> None:
    try:
        worker = _Worker(config)
    except Exception:
        error = traceback.format_exc()
        for chunk in chunks:
            for task in chunk:
                finish(task, RunFailure(*task, error))
        return
    try:
        for chunk in chunks:
            try:
                results = worker.run(chunk)
            except Exception:
                error = traceback.format_exc()
                results = [RunFailure(*task, error) for task in chunk]
            for task, result in zip(chunk, results, strict=True):
                finish(task, result)
    finally:
        worker.close()


def _run_pool(config: BenchmarkConfig, chunks: list[list[Task]], finish: Finish) -> None:
    executor = ProcessPoolExecutor(
        max_workers=min(config.jobs, len(chunks)),
        mp_context=_context(),
        initializer=init_worker,
        initargs=(config,),
    )
    futures: dict[Future, list[Task]] = {}
    try:
        futures = {executor.submit(run_in_worker, chunk): chunk for chunk in chunks}
        for future in as_completed(futures):
            chunk = futures[future]
            try:
                results = future.result()
            except Exception as exc:
                results = [RunFailure(*task, f"worker process failed: {exc!r}") for task in chunk]
            for task, result in zip(chunk, results, strict=True):
                finish(task, result)
    finally:
        executor.shutdown(wait=True, cancel_futures=True)
