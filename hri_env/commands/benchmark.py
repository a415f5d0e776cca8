"""Benchmark speed-modulation policies on the same seeded operator episodes.

Runs every policy once per seed (seed i gives every policy the same operator), in
parallel over worker processes, prints a summary table per policy (mean ± std over
seeds) and writes into --out: results.json, results.csv, results.md, timelines.json,
task_time.png and timeline_<policy>.png. docs/benchmark.md explains every file and key.
Exit status: 0 when every run finished, 1 when a run failed, 2 for bad arguments.
"""

from __future__ import annotations

import argparse
import os
import platform
import re
import sys
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from hri_env import __version__
from hri_env.bench.results import (
    RunRecord,
    csv_text,
    markdown_report,
    results_document,
    summarize,
    summary_table,
    write_json,
)
from hri_env.bench.runner import (
    CONTINUOUS_ENV_ID,
    DEFAULT_POLICIES,
    DISCRETE_ENV_ID,
    BenchmarkConfig,
    BenchmarkOutcome,
    model_metadata,
    run_benchmark,
)
from hri_env.cell import CellSpec, load_cell
from hri_env.commands.arguments import add_scene_arguments, positive_int
from hri_env.config import ConfigError
from hri_env.fileio import atomic_write
from hri_env.policies import load, load_policy_spec, resolve
from hri_env.policies.loading import is_model_path

DEFAULT_OUT = Path("results/benchmark")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the command's options."""
    parser.add_argument(
        "--policies",
        default=",".join(DEFAULT_POLICIES),
        metavar="LIST",
        help="comma-separated policy names or files (default: %(default)s)",
    )
    parser.add_argument(
        "--seeds", type=positive_int, default=3, metavar="N", help="seeds 0..N-1 (default: 3)"
    )
    parser.add_argument(
        "--cycles", type=positive_int, default=20, help="task cycles per episode (default: 20)"
    )
    add_scene_arguments(parser)
    parser.add_argument(
        "--jobs",
        type=positive_int,
        default=os.cpu_count() or 1,
        metavar="N",
        help="worker processes (default: the number of CPUs)",
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=DEFAULT_OUT,
        metavar="DIR",
        help=f"output folder (default: {DEFAULT_OUT})",
    )


def _policy_list(text: str) -> tuple[str, ...]:
    names = tuple(p.strip() for p in text.split(","))
    if not names or not all(names):
        raise ValueError(f"--policies must be a comma-separated list of names, got '{text}'")
    return names


def _check_policies(
    names: tuple[str, ...], cell: CellSpec, models: dict[str, Any] | None = None
) -> dict[str, str]:
    """Policy argument -> the name its runs are recorded under; loads each once.

    Trained models' metadata goes into ``models`` (label -> metadata) when given.
    """
    labels: dict[str, str] = {}
    for name in names:
        policy = load(name, cell)
        label = policy.name
        if label in labels.values() or name in labels:
            raise ValueError(f"policy '{label}' is given twice in --policies")
        labels[name] = label
        metadata = model_metadata(policy)
        if models is not None and metadata is not None:
            models[label] = metadata
    return labels


def _file_stem(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name)


def run(args: argparse.Namespace) -> int:
    """Run the benchmark; 0 when every run finished, 1 if any failed, 2 for bad arguments."""
    from hri_env.sim.cell_sim import CellSimulation, SimulationConfig  # loaded only to run

    try:
        cell = load_cell(args.cell)
        models: dict[str, Any] = {}
        labels = _check_policies(_policy_list(args.policies), cell, models)
        config = BenchmarkConfig(
            policies=tuple(labels),
            seeds=tuple(range(args.seeds)),
            cycles=args.cycles,
            operator=args.operator,
            sensor=args.sensor,
            cell=str(cell.path),
            jobs=args.jobs,
        )
        # Build the scene once here, so a bad cell, URDF or operator fails before any run.
        CellSimulation(cell, SimulationConfig(cycles=1, operator=args.operator, sensor=args.sensor))
        args.out.mkdir(parents=True, exist_ok=True)
    except (ConfigError, ValueError, OSError) as exc:
        print(f"hri-env benchmark: error: {exc}", file=sys.stderr)
        return 2
    started = datetime.now(UTC).isoformat(timespec="seconds")
    finished: list[RunRecord] = []
    try:
        outcome = run_benchmark(
            config, on_result=lambda r: finished.append(r) if isinstance(r, RunRecord) else None
        )
    except KeyboardInterrupt:
        _write_partial(args.out, finished, config, labels, started)
        return 130
    summaries = summarize(outcome.records)
    meta = {**_config_document(config, labels, outcome, started), "models": models}
    if summaries:
        print(summary_table(summaries), end="")
    write_json(args.out / "results.json", _with_failures(outcome, summaries, meta))
    atomic_write(args.out / "results.csv", csv_text(outcome.records))
    atomic_write(args.out / "results.md", markdown_report(summaries, meta))
    write_json(args.out / "timelines.json", [t.as_dict() for t in outcome.timelines], indent=None)
    _plots(args.out, outcome, summaries, labels, cell)
    print(f"wrote {args.out}/results.json, results.csv, results.md and plots", file=sys.stderr)
    for failure in outcome.failures:
        print(
            f"hri-env benchmark: run failed: policy '{failure.policy}' seed {failure.seed}:\n"
            f"{failure.error.rstrip()}",
            file=sys.stderr,
        )
    return 1 if outcome.failures else 0


def _write_partial(
    out: Path,
    records: list[RunRecord],
    config: BenchmarkConfig,
    labels: dict[str, str],
    started: str,
) -> None:
    """On an interrupt, keep the runs that finished (results.json and results.csv)."""
    partial = BenchmarkOutcome(records=records, timelines=[], failures=[], wall_time_s=0.0)
    meta = {**_config_document(config, labels, partial, started), "interrupted": True}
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
    sim_s = sum(float(r.metrics.get("task_time_s", 0.0)) for r in outcome.records)
    run_wall_s = sum(r.wall_time_s for r in outcome.records)
    return {
        "policies": list(labels.values()),
        "policy_args": list(labels),
        "seeds": list(config.seeds),
        "cycles": config.cycles,
        "operator": config.operator,
        "sensor": config.sensor,
        "cell": config.cell,
        "env_ids": {"discrete": DISCRETE_ENV_ID, "continuous": CONTINUOUS_ENV_ID},
        "jobs": config.jobs,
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
) -> None:
    from hri_env.bench.plots import plot_task_time, plot_timeline, threshold_ranges  # matplotlib

    if summaries and all("task_time_s" in s.stats for s in summaries.values()):
        plot_task_time(summaries, out / "task_time.png")
    plotted: set[str] = set()
    for timeline in outcome.timelines:
        if timeline.policy in plotted or not len(timeline):
            continue
        plotted.add(timeline.policy)
        arg = next(a for a, label in labels.items() if label == timeline.policy)
        thresholds: dict[str, tuple[float, float]] = {}
        description = ""
        if not is_model_path(arg):
            policy = resolve(load_policy_spec(arg), cell)
            thresholds, description = threshold_ranges(policy), policy.description
        plot_timeline(
            timeline,
            thresholds,
            out / f"timeline_{_file_stem(timeline.policy)}.png",
            description=description,
        )
