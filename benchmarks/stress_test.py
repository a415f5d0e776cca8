"""The stress-test table: each rule policy against each operator, scripted, recorded, learned.

Usage:
    .venv/bin/python benchmarks/stress_test.py run --out results/stress \\
        [--operators NAME,...] [--policies LIST] [--seeds 2] [--cycles 2] [--jobs 1]
    .venv/bin/python benchmarks/stress_test.py table --out results/stress [--png FILE]
    .venv/bin/python benchmarks/stress_test.py gap --out results/oracle [--png FILE]

``run`` calls ``hri-env benchmark`` once per operator (``--operator NAME``) into
``OUT/<label>/`` and skips an operator whose ``results.json`` is there already (so runs can
be added later, e.g. a learned adversary when its training is done). ``table`` reads
every ``OUT/*/results.json`` and prints the markdown table of the judge's violation time
and unsafe contacts (mean over seeds) per policy and operator, and writes a heat map PNG.
docs/results.md (section 6) has the figures. ``gap`` reads runs that had the ``oracle``
among their policies and prints, per policy and operator, the task time over full speed,
its gap to the oracle's and the violation time; ``--png`` writes the Pareto plot of every
operator's runs pooled (each operator's own is its folder's ``pareto.png``).
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
from pathlib import Path

POLICIES = "scenario1,scenario2,scenario3,scenario4,scenario5"
OPERATORS = (
    "replace_object",
    "lean_in",
    "reach_across",
    "walk_past",
    "lean_over",
    "reach_into_path",
    "handover_early",
    "motions:assets/motions/PickPlaceCloseHuman",
    "motions:assets/motions/HumanRobotHandover",
)


def label(operator: str) -> str:
    """A folder name for an operator."""
    if operator.startswith("learned:"):
        return "learned_" + Path(operator[len("learned:") :]).stem
    if operator.startswith("motions:"):
        return "motions_" + Path(operator[len("motions:") :]).name
    return re.sub(r"[^A-Za-z0-9_.-]", "_", operator)


def run(args: argparse.Namespace) -> int:
    operators = args.operators.split(",") if args.operators else OPERATORS
    for operator in operators:
        out = args.out / label(operator)
        if (out / "results.json").is_file():
            print(f"{operator}: done already ({out})", file=sys.stderr)
            continue
        command = [
            sys.executable,
            "-m",
            "hri_env.cli",
            "benchmark",
            "--operator",
            operator,
            "--policies",
            args.policies,
            "--seeds",
            str(args.seeds),
            "--cycles",
            str(args.cycles),
            "--jobs",
            str(args.jobs),
            "--out",
            str(out),
        ]
        print(" ".join(command[2:]), file=sys.stderr)
        subprocess.run(command, check=True)
    return 0


def _load(folder: Path) -> tuple[str, dict, float]:
    data = json.loads((folder / "results.json").read_text(encoding="utf-8"))
    return data["config"]["operator"], data["summary"], data["config"]["wall_time_s"]


def table(args: argparse.Namespace) -> int:
    found = sorted(p.parent for p in args.out.glob("*/results.json"))
    if not found:
        print(f"no results under {args.out}", file=sys.stderr)
        return 1
    order = {label(o): i for i, o in enumerate(OPERATORS)}
    found.sort(key=lambda p: (order.get(p.name, len(order)), p.name))
    columns = [(p.name, *_load(p)) for p in found]
    policies = list(columns[0][2])
    header = "| policy | " + " | ".join(name for name, *_ in columns) + " |"
    print(header)
    print("|" + "---|" * (len(columns) + 1))
    grid = []
    for policy in policies:
        cells, row = [], []
        for _, _, summary, _ in columns:
            stats = summary.get(policy)
            if stats is None:
                cells.append("-")
                row.append(float("nan"))
                continue
            violation = stats["violation_time_s"]["mean"]
            unsafe = stats["unsafe_contacts"]["mean"]
            done = f"{stats['completed']}/{stats['runs']}"
            cells.append(f"{violation:.2f} / {unsafe:g} ({done})")
            row.append(violation)
        grid.append(row)
        print(f"| {policy} | " + " | ".join(cells) + " |")
    walls = ", ".join(f"{name} {wall:.0f} s" for name, _, _, wall in columns)
    print(f"\nwall times: {walls}")
    if args.png:
        _plot(args.png, policies, [name for name, *_ in columns], grid)
        print(f"wrote {args.png}")
    return 0


def _plot(path: Path, policies: list[str], operators: list[str], grid: list[list[float]]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    values = np.array(grid)
    fig, ax = plt.subplots(figsize=(1.1 * len(operators) + 2.5, 0.55 * len(policies) + 2.2))
    image = ax.imshow(values, cmap="magma_r", aspect="auto")
    ax.set_xticks(range(len(operators)), operators, rotation=35, ha="right")
    ax.set_yticks(range(len(policies)), policies)
    for (i, j), value in np.ndenumerate(values):
        if np.isfinite(value):
            dark = value > 0.6 * np.nanmax(values)
            ax.text(j, i, f"{value:.2f}", ha="center", va="center", color="w" if dark else "k")
    fig.colorbar(image, ax=ax, label="violation time s (mean over seeds)")
    ax.set_title("Stress test: the judge's violation time per policy and operator")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def gap(args: argparse.Namespace) -> int:
    from hri_env.bench.plots import plot_pareto
    from hri_env.bench.records import RunRecord
    from hri_env.bench.stats import summarize

    found = sorted(p.parent for p in args.out.glob("*/results.json"))
    columns = [
        (p.name, json.loads((p / "results.json").read_text(encoding="utf-8"))) for p in found
    ]
    columns = [(name, doc) for name, doc in columns if "oracle" in doc["summary"]]
    if not columns:
        print(f"no results with the oracle under {args.out}", file=sys.stderr)
        return 1
    policies = list(dict.fromkeys(p for _, doc in columns for p in doc["summary"]))
    print("| policy | " + " | ".join(name for name, _ in columns) + " |")
    print("|" + "---|" * (len(columns) + 1))
    for policy in policies:
        cells = []
        for _, doc in columns:
            stats = doc["summary"].get(policy)
            if stats is None or "task_time_ratio" not in stats:
                cells.append("-")
                continue
            ratio = stats["task_time_ratio"]["mean"]
            oracle = doc["summary"]["oracle"]["task_time_ratio"]["mean"]
            violation = stats["violation_time_s"]["mean"]
            unsafe = stats["unsafe_contacts"]["mean"]
            done = f"{stats['completed']}/{stats['runs']}"
            gap = ratio - oracle
            cells.append(f"x{ratio:.2f} ({gap:+.2f}), {violation:.2f} s, {unsafe:g} unsafe, {done}")
        print(f"| {policy} | " + " | ".join(cells) + " |")
    if args.png:
        records = []  # every operator's runs, seeds apart so that each pairs with its own full
        for k, (_, doc) in enumerate(columns):
            for row in doc["results"]:
                metrics = {
                    key: value
                    for key, value in row.items()
                    if key not in ("policy", "seed", "completed", "steps", "wall_time_s")
                    and isinstance(value, int | float)
                }
                records.append(RunRecord(row["policy"], 1000 * k + row["seed"], metrics))
        names = ", ".join(name for name, _ in columns)
        plot_pareto(summarize(records), args.png, title=f"all operators ({names})")
        print(f"wrote {args.png}")
    return 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="mode", required=True)
    go = sub.add_parser("run")
    go.add_argument("--out", type=Path, default=Path("results/stress"))
    go.add_argument("--operators", help="comma-separated (default: scripted and recorded)")
    go.add_argument("--policies", default=POLICIES)
    go.add_argument("--seeds", type=int, default=2)
    go.add_argument("--cycles", type=int, default=2)
    go.add_argument("--jobs", type=int, default=1)
    show = sub.add_parser("table")
    show.add_argument("--out", type=Path, default=Path("results/stress"))
    show.add_argument("--png", type=Path)
    gaps = sub.add_parser("gap")
    gaps.add_argument("--out", type=Path, default=Path("results/oracle"))
    gaps.add_argument("--png", type=Path)
    args = parser.parse_args()
    return {"run": run, "table": table, "gap": gap}[args.mode](args)


if __name__ == "__main__":
    raise SystemExit(main())
