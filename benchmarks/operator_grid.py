"""Every policy against every operator variant: one ``hri-env benchmark`` per operator, one table.

    python benchmarks/operator_grid.py --policies full,scenario5,ssm_dynamic --seeds 5 \
        --cycles 3 --out results/operator_grid
    python benchmarks/operator_grid.py --out results/operator_grid --tabulate-only
    python benchmarks/operator_grid.py --policies a.zip,b.zip --seed-list 10-14 \
        --out results/selection   # held-out seeds, to choose a model

Writes OUT/<operator>/ (the benchmark's own files), OUT/grid.md (per operator and policy:
task time, x full, violation time and unsafe contacts, mean +- std over the seeds) and
OUT/grid.png. A finished operator (its
results.json exists) is not run again. ``--criteria`` also writes OUT/criteria.md: for
every other policy of the table, per operator, issue 11's bar for a shipped learned
policy (task time below scenario 5's, violation time no higher than the best of
scenarios 1-5 and ssm_dynamic, unsafe contacts no more than scenario 5's).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from hri_env.commands.arguments import seed_list
from hri_env.fileio import atomic_write
from hri_env.presets import SCRIPTED_VARIANTS

BASELINES = ("scenario1", "scenario2", "scenario3", "scenario4", "scenario5", "ssm_dynamic")
"""The policies a shipped learned policy is measured against (issue 11)."""

COLUMNS = (
    ("task_time_s", "task time s", 1),
    ("violation_time_s", "viol time s", 2),
    ("unsafe_contacts", "unsafe", 1),
)


def run_operator(args: argparse.Namespace, operator: str) -> None:
    """One benchmark of every policy against ``operator`` (skipped when already done)."""
    from hri_env.cli import main

    out = args.out / operator
    if (out / "results.json").is_file():
        return
    status = main(
        ["benchmark", "--policies", args.policies, *_seed_arguments(args), "--cycles",
         str(args.cycles), "--operator", operator, "--sensor", args.sensor, "--jobs",
         str(args.jobs), "--timeline-seeds", str(_first_seed(args)), "--out", str(out)]
    )  # fmt: skip
    if status != 0:
        raise SystemExit(f"benchmark of {operator} failed with status {status}")


def _seed_arguments(args: argparse.Namespace) -> list[str]:
    """The benchmark's seed options: ``--seed-list`` when given, else ``--seeds``."""
    if args.seed_list:
        return ["--seed-list", ",".join(map(str, args.seed_list))]
    return ["--seeds", str(args.seeds)]


def _first_seed(args: argparse.Namespace) -> int:
    """The seed whose timelines are drawn: the first one run."""
    return args.seed_list[0] if args.seed_list else 0


def _cell(stats: dict | None, digits: int) -> str:
    if not stats or stats.get("mean") is None:
        return "-"
    mean, std = stats["mean"], stats.get("std")
    return f"{mean:.{digits}f}" if not std else f"{mean:.{digits}f} ± {std:.{digits}f}"


def tabulate(
    out: Path, operators: tuple[str, ...], also: tuple[Path, ...] = ()
) -> tuple[str, dict]:
    """The markdown table over every finished operator, and the per-operator summaries.

    Policies of the grids under ``also`` (other runs of the same operators) join each
    operator's rows.
    """
    summaries: dict[str, dict] = {}
    for operator in operators:
        for folder in (out, *also):
            path = folder / operator / "results.json"
            if path.is_file():
                summary = json.loads(path.read_text())["summary"]
                summaries.setdefault(operator, {}).update(summary)
    lines = [
        "| operator | policy | task time s | x full | viol time s | unsafe |",
        "|---|---|---|---|---|---|",
    ]
    for operator, summary in summaries.items():
        full = summary.get("full", {}).get("task_time_s", {}).get("mean")
        for policy, stats in summary.items():
            task = stats["task_time_s"]["mean"]
            ratio = f"{task / full:.2f}" if full and task is not None else "-"
            cells = [_cell(stats.get(key), digits) for key, _, digits in COLUMNS]
            lines.append(
                f"| {operator} | {policy} | {cells[0]} | {ratio} | {cells[1]} | {cells[2]} |"
            )
    return "\n".join(lines) + "\n", summaries


def criteria(summaries: dict) -> str:
    """Issue 11's bar per operator for every policy that is not full, reduced or a baseline.

    Needs every baseline in each operator's summary (``--also`` a grid that ran them).
    """
    lines = [
        "| policy | operator | task s (scenario5) | violation s (best baseline) | "
        "unsafe (scenario5) | meets |",
        "|---|---|---|---|---|---|",
    ]
    verdicts: dict[str, bool] = {}
    for operator, summary in summaries.items():
        if not all(name in summary for name in BASELINES):
            raise SystemExit(f"--criteria: {operator} lacks a run of {', '.join(BASELINES)}")
        mean = {
            name: {key: stats[key]["mean"] for key, _, _ in COLUMNS}
            for name, stats in summary.items()
        }
        s5 = mean["scenario5"]
        best, best_violation = min(
            ((name, mean[name]["violation_time_s"]) for name in BASELINES), key=lambda x: x[1]
        )
        for policy, m in mean.items():
            if policy in (*BASELINES, "full", "reduced"):
                continue
            meets = (
                m["task_time_s"] < s5["task_time_s"]
                and m["violation_time_s"] <= best_violation
                and m["unsafe_contacts"] <= s5["unsafe_contacts"]
            )
            verdicts[policy] = verdicts.get(policy, True) and meets
            lines.append(
                f"| {policy} | {operator} | {m['task_time_s']:.2f} ({s5['task_time_s']:.2f}) | "
                f"{m['violation_time_s']:.3f} ({best} {best_violation:.3f}) | "
                f"{m['unsafe_contacts']:g} ({s5['unsafe_contacts']:g}) | "
                f"{'yes' if meets else '**no**'} |"
            )
    lines.append("")
    lines += [
        f"{policy}: {'meets the bar on every operator' if ok else 'misses the bar'}"
        for policy, ok in verdicts.items()
    ]
    return "\n".join(lines) + "\n"


def plot(summaries: dict, path: Path) -> None:
    """Task time over full speed against violation time, one panel per operator."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    count = len(summaries)
    columns = min(4, count)
    rows = math.ceil(count / columns)
    figure, axes = plt.subplots(rows, columns, figsize=(4 * columns, 3.4 * rows), squeeze=False)
    for axis, (operator, summary) in zip(axes.flat, summaries.items(), strict=False):
        full = summary.get("full", {}).get("task_time_s", {}).get("mean") or 1.0
        for policy, stats in summary.items():
            x = stats["task_time_s"]["mean"] / full
            y = stats["violation_time_s"]["mean"]
            axis.scatter(x, y, s=30)
            axis.annotate(policy, (x, y), fontsize=7, xytext=(3, 3), textcoords="offset points")
        axis.set_title(operator, fontsize=9)
        axis.set_xlabel("task time / full")
        axis.set_ylabel("violation time s")
        axis.grid(alpha=0.3)
    for axis in list(axes.flat)[count:]:
        axis.axis("off")
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)


def main(argv: list[str] | None = None) -> int:
    """Run the grid (unless ``--tabulate-only``) and write the table and the plot."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policies", default="full,scenario4,scenario5,ssm_dynamic")
    parser.add_argument("--operators", default=",".join(SCRIPTED_VARIANTS))
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument(
        "--seed-list",
        type=seed_list,
        help="these seeds instead (10-14): held out, to choose between models",
    )
    parser.add_argument("--cycles", type=int, default=3)
    parser.add_argument("--sensor", default="nominal")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--out", type=Path, default=Path("results/operator_grid"))
    parser.add_argument("--tabulate-only", action="store_true")
    parser.add_argument("--criteria", action="store_true", help="write OUT/criteria.md")
    parser.add_argument(
        "--also", type=Path, nargs="*", default=[], help="other grids whose policies join the table"
    )
    args = parser.parse_args(argv)
    operators = tuple(args.operators.split(","))
    if not args.tabulate_only:
        for operator in operators:
            run_operator(args, operator)
    table, summaries = tabulate(args.out, operators, tuple(args.also))
    if not summaries:
        print("no finished operator under", args.out, file=sys.stderr)
        return 1
    args.out.mkdir(parents=True, exist_ok=True)
    atomic_write(args.out / "grid.md", table)
    plot(summaries, args.out / "grid.png")
    print(table, end="")
    if args.criteria:
        verdict = criteria(summaries)
        atomic_write(args.out / "criteria.md", verdict)
        print(verdict, end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
