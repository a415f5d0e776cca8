"""Does the cost teach? The same PPO trained with and without the judge's cost, side by side.

    python benchmarks/cost_signal.py --modes none,lagrangian,shaping --timesteps 50000 \
        --out results/cost_signal

One ``hri-env train configs/ppo_discrete.toml`` per cost mode (``--set cost.mode=...``,
one env each, same seed and steps), the trainings in parallel processes; then every final
``model.zip`` with ``full`` and ``scenario5`` in one benchmark (``--seeds``, as the
benchmark's: 0..N-1; the trainings evaluated on seeds 100000 and up). Writes OUT/<mode>/
(each training's folder), OUT/ppo_<mode>.zip (its final model, named for the benchmark),
OUT/benchmark/ (the benchmark's files), OUT/cost_signal.md (the table) and
OUT/learning_curves.png (each training's evaluations: violation time and task time over
full against steps). A finished training (OUT/<mode>/model.zip) is not run again.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter

from hri_env.cli import main
from hri_env.fileio import atomic_write
from hri_env.training.config import load_train_config

CONFIG = Path(__file__).parent.parent / "configs" / "ppo_discrete.toml"

COLUMNS = (
    ("task_time_s", "task time s", 1),
    ("task_time_ratio", "x full", 2),
    ("violation_time_s", "viol time s", 2),
    ("unsafe_contacts", "unsafe", 1),
)


def train_all(args: argparse.Namespace) -> None:
    """One training per cost mode, in parallel processes (skipped when done)."""
    running = []
    for mode in args.modes:
        out = args.out / mode
        if (out / "model.zip").is_file():
            continue
        command = [
            sys.executable, "-m", "hri_env.cli", "train", str(CONFIG), "--out", str(out),
            "--timesteps", str(args.timesteps), "--set", f"cost.mode='{mode}'",
            "--set", "n_envs=1", "--set", f"evaluation.every_steps={args.eval_every}",
            "--no-progress",
        ]  # fmt: skip
        out.mkdir(parents=True, exist_ok=True)
        log = (out / "train.log").open("w")
        running.append((mode, subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT)))
    for mode, process in running:
        if process.wait() != 0:
            raise SystemExit(f"training with cost.mode={mode} failed: {args.out / mode}")


def benchmark(args: argparse.Namespace) -> dict:
    """full, scenario5 and each final model on held-out seeds; the benchmark's summary."""
    paths = [args.out / f"ppo_{mode}.zip" for mode in args.modes]
    for mode, path in zip(args.modes, paths, strict=True):  # the benchmark names a model
        shutil.copyfile(args.out / mode / "model.zip", path)  # by its file: ppo_<mode>
    models = ",".join(str(path) for path in paths)
    out = args.out / "benchmark"
    status = main(
        ["benchmark", "--policies", f"full,scenario5,{models}", "--seeds", args.seeds,
         "--cycles", str(args.cycles), "--timeline-seeds", "0", "--out", str(out)]
    )  # fmt: skip
    if status != 0:
        raise SystemExit(f"benchmark failed with status {status}")
    return json.loads((out / "results.json").read_text("utf-8"))["summary"]


def plot_curves(args: argparse.Namespace, path: Path) -> Path:
    """Each training's evaluations: violation time and task time over full against steps."""
    figure = Figure(figsize=(9.0, 3.8), layout="constrained")
    violation, speed = figure.subplots(1, 2)
    for mode in args.modes:
        history = json.loads((args.out / mode / "evaluations.json").read_text("utf-8"))
        steps = [e["timesteps"] for e in history]
        violation.plot(steps, [e["violation_time_s"] for e in history], marker="o", label=mode)
        speed.plot(steps, [e["task_time_over_full"] for e in history], marker="o", label=mode)
    violation.set(xlabel="training steps", ylabel="violation time s (held-out seeds)")
    speed.set(xlabel="training steps", ylabel="task time / full speed")
    violation.legend(title="cost.mode", fontsize=8)
    for ax in (violation, speed):
        ax.grid(alpha=0.3)
        ax.xaxis.set_major_formatter(FuncFormatter(lambda x, _: f"{x / 1000:g}k"))
    env = load_train_config(CONFIG).env_id.removeprefix("hri_env/")
    figure.suptitle(f"PPO on {env}: evaluations during training")
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=110)
    return path


def _cell(stats: dict | None, digits: int) -> str:
    if not stats or stats.get("mean") is None:
        return "-"
    mean, std = stats["mean"], stats.get("std")
    return f"{mean:.{digits}f}" if not std else f"{mean:.{digits}f} ± {std:.{digits}f}"


def table(summary: dict) -> str:
    """Mean ± std over the seeds per policy."""
    lines = ["| policy | " + " | ".join(label for _, label, _ in COLUMNS) + " |"]
    lines.append("|---" * (len(COLUMNS) + 1) + "|")
    for policy, stats in summary.items():
        cells = [_cell(stats.get(key), digits) for key, _, digits in COLUMNS]
        lines.append(f"| {policy} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def main_cli(argv: list[str] | None = None) -> int:
    """Train, benchmark, tabulate and plot."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--modes", type=lambda s: s.split(","), default=["none", "lagrangian"])
    parser.add_argument("--timesteps", type=int, default=50_000)
    parser.add_argument("--eval-every", type=int, default=10_000)
    parser.add_argument("--seeds", default="5", help="benchmark seeds 0..N-1")
    parser.add_argument("--cycles", type=int, default=2)
    parser.add_argument("--out", type=Path, default=Path("results/cost_signal"))
    args = parser.parse_args(argv)
    train_all(args)
    summary = benchmark(args)
    plot_curves(args, args.out / "learning_curves.png")
    text = (
        f"PPO ({CONFIG.name}, one env, {args.timesteps} steps, seed 0) per cost mode, final "
        f"models; benchmark seeds 0-{int(args.seeds) - 1} x {args.cycles} cycles, nominal sensor, "
        f"replace_object. Load average at the end {os.getloadavg()[0]:.1f}.\n\n" + table(summary)
    )
    atomic_write(args.out / "cost_signal.md", text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main_cli())
