"""Benchmark speed-modulation policies on the same seeded operator episodes.

Runs every policy once per seed (seed i gives every policy the same operator), in
parallel over worker processes or on Ray (--backend ray [--address ADDR]), prints a
summary table per policy (mean ± std over seeds; the columns a safety engineer reads
first, all of them with --wide) and writes into --out: results.json, results.csv,
results.md, timelines.json, task_time.png, pareto.png (task time against violation
time, with the Pareto front), timeline_<policy>_seed<N>.png, with
--videos worst_<policy>.gif (the policy's worst episode run again and rendered) and,
with --html, report.html: the page a safety engineer attaches to a risk assessment.
--episodes N makes it a resumable sweep: N randomized episodes per policy, 95 %
confidence intervals in the table, every finished run appended to runs.jsonl and not run
again when the command is started again. docs/benchmark.md explains every file and key.
Exit status: 0 when every run (and video) finished, 1 when one failed, 2 for bad
arguments, 130 on Ctrl-C.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import os
import platform
import re
import sys
import traceback
from collections.abc import Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from hri_env import __version__
from hri_env.bench import journal as journal_file
from hri_env.bench.journal import RunJournal
from hri_env.bench.oracle import is_oracle
from hri_env.bench.records import RunRecord, Timeline
from hri_env.bench.runner import (
    CONTINUOUS_ENV_ID,
    DEFAULT_POLICIES,
    DISCRETE_ENV_ID,
    Backend,
    BenchmarkConfig,
    BenchmarkOutcome,
    RunFailure,
    has_rules,
    load_bench_policy,
    model_metadata,
    run_benchmark,
    unique_labels,
)
from hri_env.bench.stats import summarize
from hri_env.bench.tables import summary_table
from hri_env.bench.writers import csv_text, markdown_report, results_document, write_json
from hri_env.cell import DEFAULT_CELL_PATH, CellSpec, load_cell
from hri_env.commands.arguments import (
    add_out_argument,
    add_scene_arguments,
    add_video_arguments,
    positive_int,
    seed_list,
)
from hri_env.commands.benchmark_page import provenance, write_report_page
from hri_env.config import ConfigError
from hri_env.fileio import atomic_write
from hri_env.policies import load_policy_spec, resolve
from hri_env.policies.loading import NO_SHIELD, sweep_keys
from hri_env.policies.spec import policy_path

DEFAULT_OUT = Path("results/benchmark")

BACKENDS: tuple[str, ...] = ("process", "ray")
"""Where the runs go (``--backend``)."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the command's options."""
    parser.add_argument(
        "--policies",
        default=",".join(DEFAULT_POLICIES),
        metavar="LIST",
        help="comma-separated policy names or files (default: %(default)s)",
    )
    runs = parser.add_mutually_exclusive_group()
    runs.add_argument(
        "--seeds", type=positive_int, default=3, metavar="N", help="seeds 0..N-1 (default: 3)"
    )
    runs.add_argument(
        "--seed-list",
        type=seed_list,
        metavar="LIST",
        help="these seeds instead (10-14 or 0,3,7): e.g. seeds held out from the ones a "
        "model is reported on, to choose between models",
    )
    runs.add_argument(
        "--episodes",
        type=positive_int,
        metavar="N",
        help="a sweep: N randomized episodes (seeds 0..N-1) per policy, 95 %% confidence "
        "intervals in the table, finished runs kept in --out/runs.jsonl and skipped when "
        "the same sweep is started again",
    )
    parser.add_argument(
        "--cycles", type=positive_int, default=20, help="task cycles per episode (default: 20)"
    )
    add_scene_arguments(parser)
    parser.add_argument(
        "--jobs",
        type=positive_int,
        metavar="N",
        help="worker processes, or Ray actors (default: the number of CPUs; on a Ray "
        "cluster, its CPUs)",
    )
    parser.add_argument(
        "--num-envs",
        type=positive_int,
        default=8,
        metavar="N",
        help="cells of each worker's vector env: up to N runs of a policy step together "
        "(the same results, but the wall times) (default: %(default)s)",
    )
    parser.add_argument(
        "--backend",
        choices=BACKENDS,
        default="process",
        help="where runs go: a process pool, or Ray (the [ray] extra; a local Ray on "
        "127.0.0.1 unless --address names a cluster) (default: %(default)s)",
    )
    parser.add_argument(
        "--address",
        metavar="HOST:PORT",
        help="with --backend ray: the head of a running Ray cluster (ray start --head)",
    )
    parser.add_argument(
        "--shield",
        default=NO_SHIELD,
        metavar="NAME|FILE",
        help="wrap every policy in this policy's shield: its command is never faster than "
        "the shield's; the share of decisions it overrode is the 'shielded' column. A model "
        "trained under a shield keeps its own (default: none)",
    )
    add_out_argument(parser, DEFAULT_OUT)
    parser.add_argument(
        "--wide",
        action="store_true",
        help="print every column of the summary (results.md always has them all)",
    )
    parser.add_argument(
        "--timeline-seeds",
        type=seed_selection,
        default="all",
        metavar="all|N,M",
        help="the seeds whose timeline_<policy>_seed<N>.png are drawn (default: all; "
        "with --episodes, all is seed 0)",
    )
    parser.add_argument(
        "--sweep",
        type=sweep_range,
        metavar="KEY=A:B:N",
        help="run each policy whose file has KEY (rules: stage_factor, hold_time_s; "
        "ssm_dynamic: margin_m, hold_time_s, lookahead_s) at N values from A to B, as "
        "POLICY[KEY=VALUE]; pareto.png joins each policy's runs into a curve",
    )
    parser.add_argument(
        "--html",
        action="store_true",
        help="also write report.html: one self-contained page with the table (95 %% "
        "intervals, sortable), every figure, the stress tests under --out/stress, the cell "
        "(zones, stop data, coverage) and the provenance (commit, command line, file hashes)",
    )
    parser.add_argument(
        "--videos",
        action="store_true",
        help="also run each policy's worst episode (most violation time, then unsafe "
        "contacts) again and write it as worst_<policy>.gif (rendering costs: about a "
        "minute per policy for 20 cycles)",
    )
    add_video_arguments(parser)


def sweep_range(text: str) -> tuple[str, tuple[float, ...]]:
    """``--sweep KEY=A:B:N``: the key and its N values, evenly from A to B.

    Example:
        >>> sweep_range("stage_factor=0.6:1.4:5")
        ('stage_factor', (0.6, 0.8, 1.0, 1.2, 1.4))
    """
    key, _, span = text.partition("=")
    parts = span.split(":")
    try:
        low, high, count = float(parts[0]), float(parts[1]), int(parts[2])
    except (ValueError, IndexError):
        count = 0
    if not key.isidentifier() or len(parts) != 3 or count < 2:
        raise argparse.ArgumentTypeError(
            f"must be KEY=A:B:N with numbers A, B and N >= 2 values, got '{text}'"
        )
    values = [low + (high - low) * k / (count - 1) for k in range(count)]
    return key, tuple(round(v, 10) for v in values)


def swept(names: tuple[str, ...], sweep: tuple[str, tuple[float, ...]] | None) -> tuple[str, ...]:
    """The policy arguments with each one whose file has the swept key as its variants.

    Raises:
        ValueError: When no policy has the key.
    """
    if sweep is None:
        return names
    key, values = sweep
    out: list[str] = []
    for name in names:
        if is_oracle(name) or key not in sweep_keys(name):
            out.append(name)
            continue
        out += [f"{name}[{key}={value:g}]" for value in values]
    if len(out) == len(names):
        raise ValueError(
            f"--sweep {key}: none of the policies has it (rule policies: "
            "stage_factor, hold_time_s; ssm_dynamic: margin_m, hold_time_s, "
            "lookahead_s)"
        )
    return tuple(out)


def seed_selection(text: str) -> tuple[int, ...] | None:
    """``--timeline-seeds``: None for ``all``, else the distinct seeds of a comma list."""
    if text.strip().lower() == "all":
        return None
    parts = [p.strip() for p in text.split(",")]
    if not parts or not all(p.isdigit() for p in parts):
        raise argparse.ArgumentTypeError(
            f"must be 'all' or a comma-separated list of seeds >= 0, got '{text}'"
        )
    return tuple(dict.fromkeys(int(p) for p in parts))


def _policy_list(text: str) -> tuple[str, ...]:
    names = tuple(p.strip() for p in text.split(","))
    if not names or not all(names):
        raise ValueError(f"--policies must be a comma-separated list of names, got '{text}'")
    return names


def _check_policies(
    names: tuple[str, ...],
    cell: CellSpec,
    models: dict[str, Any] | None = None,
    shield: str = NO_SHIELD,
) -> dict[str, str]:
    """Policy argument -> the name its runs are recorded under; loads each once.

    The name is the policy's own, with its folders where two would clash
    (:func:`~hri_env.bench.runner.unique_labels`). Trained models' metadata goes into
    ``models`` (label -> metadata) when given.
    """
    policies = [load_bench_policy(name, shield, cell) for name in names]
    labels = dict(zip(names, unique_labels(names, [p.name for p in policies]), strict=True))
    for name, policy in zip(names, policies, strict=True):
        metadata = model_metadata(policy)
        if models is not None and metadata is not None:
            models[labels[name]] = metadata
    return labels


def indistinguishable(records: Sequence[RunRecord]) -> list[str]:
    """The policies that all ran alike: the same task and violation time on every seed.

    The constant ``reduced`` baseline is left out (it never runs as the others do). Empty
    when fewer than two policies are left or any of them differs on a seed.

    Example:
        >>> runs = [RunRecord(p, 0, {"task_time_s": 7.7, "violation_time_s": 0.63})
        ...         for p in ("full", "scenario5")]
        >>> indistinguishable(runs)
        ['full', 'scenario5']
    """
    by_seed: dict[int, set[tuple[Any, Any]]] = {}
    policies = []
    for record in records:
        if record.policy == "reduced":
            continue
        if record.policy not in policies:
            policies.append(record.policy)
        key = (record.metrics.get("task_time_s"), record.metrics.get("violation_time_s"))
        by_seed.setdefault(record.seed, set()).add(key)
    if len(policies) < 2 or any(len(keys) > 1 for keys in by_seed.values()):
        return []
    return policies


def _file_stem(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name)


def run(args: argparse.Namespace) -> int:
    """Run the benchmark; 0 when every run and video finished, 1 if any failed, 2 for bad args."""
    with contextlib.ExitStack() as stack:
        return _run(args, stack)


def _run(args: argparse.Namespace, stack: contextlib.ExitStack) -> int:
    from hri_env.sim.cell_sim import CellSimulation, SimulationConfig  # loaded only to run

    sweep = args.episodes is not None
    try:
        if args.address is not None and args.backend != "ray":
            raise ValueError("--address needs --backend ray")
        if args.backend == "ray":
            from hri_env.bench.ray_backend import MISSING_RAY, ray_available

            if not ray_available():
                raise ImportError(MISSING_RAY)
        cell = load_cell(args.cell)
        models: dict[str, Any] = {}
        names = swept(_policy_list(args.policies), args.sweep)
        labels = _check_policies(names, cell, models, args.shield)
        config = BenchmarkConfig(
            policies=tuple(labels),
            seeds=args.seed_list or tuple(range(args.episodes if sweep else args.seeds)),
            cycles=args.cycles,
            operator=args.operator,
            sensor=args.sensor,
            cell=str(cell.path),
            jobs=args.jobs or 1,
            num_envs=args.num_envs,
            shield=args.shield,
            labels=tuple(labels.values()),
        )
        timeline_seeds = _timeline_seeds(args.timeline_seeds, config.seeds, sweep)
        if args.videos:
            from hri_env.sim.video import missing_video_support

            problem = missing_video_support(args.out / "worst.gif")
            if problem:
                raise ValueError(problem)
        # Build the scene once here, so a bad cell, URDF or operator fails before any run.
        scene = CellSimulation(
            cell, SimulationConfig(cycles=1, operator=args.operator, sensor=args.sensor)
        )
        backend, jobs = _backend(args, stack)
        config = dataclasses.replace(config, jobs=jobs)
        args.out.mkdir(parents=True, exist_ok=True)
        journal = _journal(args.out, config, labels) if sweep else None
        done = _resumed(journal, labels, config) if journal else {}
    except (ConfigError, ValueError, OSError, ImportError, RuntimeError) as exc:
        print(f"hri-env benchmark: error: {exc}", file=sys.stderr)
        return 2
    if done:
        print(
            f"hri-env benchmark: resuming: {len(done)} finished runs from "
            f"{args.out / journal_file.FILE_NAME} are not run again",
            file=sys.stderr,
        )
    started = datetime.now(UTC).isoformat(timespec="seconds")
    finished: list[RunRecord] = [record for record, _ in done.values()]

    def record(task: tuple[str, int], result: Any) -> None:
        if isinstance(result, RunFailure):
            return
        finished.append(result[0])
        if journal is not None:
            journal.append(result[0], result[1] if task[1] in timeline_seeds else None)

    try:
        outcome = run_benchmark(
            config,
            on_run=record,
            backend=backend,
            finished=done,
            timeline_seeds=timeline_seeds,
        )
    except KeyboardInterrupt:
        _write_partial(args.out, finished, config, labels, started, _run_options(args, done))
        return 130
    summaries = summarize(outcome.records)
    new_runs = len(outcome.records) + len(outcome.failures) - len(done)
    meta = {
        **_config_document(config, labels, outcome, started),
        **_run_options(args, done),
        "new_runs": new_runs,
        "runs_per_s": new_runs / outcome.wall_time_s if outcome.wall_time_s > 0 else None,
        "models": models,
        "provenance": provenance(
            getattr(args, "_argv", None),
            cell,
            list(labels),
            labels,
            sensor=config.sensor,
            operator=config.operator,
            shield=config.shield,
        ),
    }
    if summaries:
        print(summary_table(summaries, wide=args.wide, ci=sweep), end="")
    notes = []
    same = indistinguishable(outcome.records)
    if same:
        notes.append(
            f"{', '.join(same)} gave the same task and violation "
            f"time on every seed: the operator may never have come near enough for a policy "
            f"to act in {config.cycles} cycle(s) (a reacting operator waits for the robot to "
            "move; ask for more cycles), or the policies act alike here"
        )
    for note in notes:
        print(f"hri-env benchmark: warning: {note}", file=sys.stderr)
    document = _with_failures(outcome, summaries, meta)
    write_json(args.out / "results.json", document)
    atomic_write(args.out / "results.csv", csv_text(outcome.records))
    atomic_write(args.out / "results.md", markdown_report(summaries, meta, ci=sweep))
    write_json(args.out / "timelines.json", [t.as_dict() for t in outcome.timelines], indent=None)
    _plots(args.out, outcome, summaries, labels, cell, timeline_seeds, config.operator)
    print(f"wrote {args.out}/results.json, results.csv, results.md and plots", file=sys.stderr)
    videos_ok = _videos(args, config, outcome, labels) if args.videos else True
    if args.html:
        page = write_report_page(document, args.out, cell, scene.task.timing, list(labels), notes)
        print(f"wrote {page}", file=sys.stderr)
    for failure in outcome.failures:
        print(
            f"hri-env benchmark: run failed: policy '{failure.policy}' seed {failure.seed}:\n"
            f"{failure.error.rstrip()}",
            file=sys.stderr,
        )
    return 1 if outcome.failures or not videos_ok else 0


def _backend(args: argparse.Namespace, stack: contextlib.ExitStack) -> tuple[Backend | None, int]:
    """The backend of ``--backend`` and the jobs it runs; a Ray session is opened here."""
    if args.backend == "process":
        return None, args.jobs or os.cpu_count() or 1
    from hri_env.bench.ray_backend import RayBackend, cluster_cpus, ray_session

    num_cpus = None if args.address else args.jobs or os.cpu_count() or 1
    ray = stack.enter_context(ray_session(args.address, num_cpus))
    return RayBackend(args.address, num_cpus), args.jobs or cluster_cpus(ray)


def _journal(out: Path, config: BenchmarkConfig, labels: dict[str, str]) -> RunJournal:
    """The sweep's ``runs.jsonl``: runs are keyed by policy, seed and these settings.

    The cell, a sensor file and each policy (with its shield) are keyed by their files'
    contents, not their paths: a moved checkout resumes, and an edited file runs again.
    A sensor preset is keyed by its name.
    """
    from hri_env.perception.sensor_file import is_preset

    sensor = config.sensor if is_preset(config.sensor) else journal_file.digest(config.sensor)
    identity = {
        "operator": config.operator,
        "cell": journal_file.digest(config.cell or DEFAULT_CELL_PATH),  # load_cell's default
        "sensor": sensor,
        "cycles": config.cycles,
    }
    shield = [] if config.shield == NO_SHIELD else [policy_path(config.shield)]
    sources = {
        label: journal_file.digest(policy_path(arg), *shield) for arg, label in labels.items()
    }
    return RunJournal(out / journal_file.FILE_NAME, identity, sources)


def _resumed(
    journal: RunJournal, labels: dict[str, str], config: BenchmarkConfig
) -> dict[tuple[str, int], tuple[RunRecord, Timeline | None]]:
    """The runs of this sweep already in the journal, by (policy argument, seed)."""
    arg_of = {label: arg for arg, label in labels.items()}
    seeds = set(config.seeds)
    return {
        (arg_of[policy], seed): run
        for (policy, seed), run in journal.load().items()
        if policy in arg_of and seed in seeds
    }


def _run_options(args: argparse.Namespace, done: dict[tuple[str, int], Any]) -> dict[str, Any]:
    """How the runs were made: ``backend``, ``address``, ``episodes``, ``resumed_runs``."""
    return {
        "backend": args.backend,
        "address": args.address,
        "episodes": args.episodes,
        "resumed_runs": len(done),
    }


def _timeline_seeds(
    chosen: tuple[int, ...] | None, seeds: tuple[int, ...], sweep: bool = False
) -> set[int]:
    if chosen is None:
        return {seeds[0]} if sweep else set(seeds)
    unknown = [seed for seed in chosen if seed not in seeds]
    if unknown:
        contiguous = seeds == tuple(range(seeds[0], seeds[-1] + 1))
        run = f"{seeds[0]}..{seeds[-1]}" if contiguous else ",".join(map(str, seeds))
        raise ValueError(
            f"--timeline-seeds {','.join(map(str, unknown))}: not among the seeds run ({run})"
        )
    return set(chosen)


def _videos(
    args: argparse.Namespace,
    config: BenchmarkConfig,
    outcome: BenchmarkOutcome,
    labels: dict[str, str],
) -> bool:
    """Run each policy's worst episode again and write it as ``worst_<policy>.gif``.

    Returns:
        False when a video failed (the error is on stderr; the other videos are written).
    """
    from tqdm import tqdm

    from hri_env.bench.video import badness, record_episode, replay_differs, worst_runs

    failed = False
    worst = worst_runs(outcome.records)
    arg_of = {label: arg for arg, label in labels.items()}
    for policy, record in tqdm(
        worst.items(), desc="videos", unit="video", file=sys.stderr, leave=False
    ):
        path = args.out / f"worst_{_file_stem(policy)}.gif"
        try:
            replay = record_episode(
                config,
                arg_of[policy],
                record.seed,
                path,
                size=args.video_size,
                stride=args.video_stride,
            )
        except Exception:
            failed = True
            tqdm.write(
                f"hri-env benchmark: video of '{policy}' seed {record.seed} failed:\n"
                f"{traceback.format_exc().rstrip()}",
                file=sys.stderr,
            )
            continue
        violation_s, unsafe = badness(record)
        tqdm.write(
            f"wrote {path} (seed {record.seed}: {violation_s:.2f} s violation, "
            f"{unsafe:.0f} unsafe contacts)",
            file=sys.stderr,
        )
        differ = replay_differs(record, replay)
        if differ:
            tqdm.write(
                f"hri-env benchmark: warning: the replay of '{policy}' seed {record.seed} "
                f"differs from its run: {'; '.join(differ)}",
                file=sys.stderr,
            )
    return not failed


def _write_partial(
    out: Path,
    records: list[RunRecord],
    config: BenchmarkConfig,
    labels: dict[str, str],
    started: str,
    options: dict[str, Any],
) -> None:
    """On an interrupt, keep the runs that finished (results.json and results.csv)."""
    partial = BenchmarkOutcome(records=records, timelines=[], failures=[], wall_time_s=0.0)
    meta = {**_config_document(config, labels, partial, started), **options, "interrupted": True}
    summaries = summarize(records)
    write_json(out / "results.json", _with_failures(partial, summaries, meta))
    atomic_write(out / "results.csv", csv_text(records))
    print(
        f"hri-env benchmark: interrupted; kept {len(records)} finished runs in {out}/results.json",
        file=sys.stderr,
    )


def _with_failures(
    outcome: BenchmarkOutcome, summaries: dict, meta: dict[str, Any]
) -> dict[str, Any]:
    document = results_document(outcome.records, summaries, meta)
    document["failures"] = [f.as_dict() for f in outcome.failures]
    return document


def _config_document(
    config: BenchmarkConfig, labels: dict[str, str], outcome: BenchmarkOutcome, started: str
) -> dict[str, Any]:
    from hri_env.cell import load_cell
    from hri_env.perception.sensor_file import sensor_fields
    from hri_env.sim.cell_sim import SimulationConfig  # loaded only to run

    simulation = SimulationConfig(sensor=config.sensor)
    cell = load_cell(config.cell)
    sim_s = sum(float(r.metrics.get("task_time_s", 0.0)) for r in outcome.records)
    run_wall_s = sum(r.wall_time_s for r in outcome.records)
    return {
        "policies": list(labels.values()),
        "policy_args": list(labels),
        "seeds": list(config.seeds),
        "cycles": config.cycles,
        "operator": config.operator,
        "sensor": config.sensor,
        "sensor_model": sensor_fields(simulation.sensor_config()),
        "cell": config.cell,
        "shield": config.shield,
        "env_ids": {"discrete": DISCRETE_ENV_ID, "continuous": CONTINUOUS_ENV_ID},
        "judge_reaction_time_s": simulation.reaction_time_s,
        "judge_reaction_jitter_s": cell.timing.reaction_jitter_s,
        "judge_commands": cell.judge.commands,
        "jobs": config.jobs,
        "num_envs": config.num_envs,
        "hri_env_version": __version__,
        "started_utc": started,
        "wall_time_s": outcome.wall_time_s,
        "simulated_time_s": sim_s,
        "real_time_factor": sim_s / run_wall_s if run_wall_s > 0 else None,
        "machine": {
            "platform": platform.platform(),
            "machine": platform.machine(),
            "processor": platform.processor(),
            "cpu_count": os.cpu_count(),
            "python": platform.python_version(),
        },
    }


def _plots(
    out: Path,
    outcome: BenchmarkOutcome,
    summaries: dict,
    labels: dict[str, str],
    cell: CellSpec,
    timeline_seeds: set[int],
    operator: str,
) -> None:
    from hri_env.bench.plots import (  # matplotlib
        plot_pareto,
        plot_task_time,
        plot_timeline,
        threshold_ranges,
    )

    if summaries and all("task_time_s" in s.stats for s in summaries.values()):
        plot_task_time(summaries, out / "task_time.png")
        plot_pareto(summaries, out / "pareto.png", title=f"operator {operator}")
    policies: dict[str, tuple[dict[str, tuple[float, float]], str]] = {}
    for timeline in outcome.timelines:
        if timeline.seed not in timeline_seeds or not len(timeline):
            continue
        if timeline.policy not in policies:
            arg = next(a for a, label in labels.items() if label == timeline.policy)
            policies[timeline.policy] = ({}, "")
            if has_rules(arg):
                policy = resolve(load_policy_spec(arg), cell)
                policies[timeline.policy] = (threshold_ranges(policy), policy.description)
        thresholds, description = policies[timeline.policy]
        plot_timeline(
            timeline,
            thresholds,
            out / f"timeline_{_file_stem(timeline.policy)}_seed{timeline.seed}.png",
            description=description,
        )
