"""Train a speed-modulation policy with stable-baselines3 from a TOML config.

Writes into --out: model.zip (the final model, its metadata inside), best_model.zip
(the best evaluation in safety-first order: fewest unsafe contacts, then least violation
time, then shortest task time), evaluations.json, checkpoints/ and TensorBoard logs in
tb/. --set KEY=VALUE overrides any key of the config (dotted names, TOML values:
--set cost.mode=lagrangian --set cost.budget=0.5). --seeds 0-4 trains each seed into
--out/seed_<N>/, one after another or side by side on Ray (--backend ray [--address ADDR]).
docs/training.md has the schema. Ctrl-C saves the model and a checkpoint at that step
(--resume goes on from it). Exit status: 0 when done, 1 when a seed failed, 2 for a
bad config or arguments, 130 on Ctrl-C.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from hri_env.commands.arguments import add_config_arguments, add_out_argument, seed_list
from hri_env.config import ConfigError

DEFAULT_OUT = Path("results/train")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the command's options."""
    add_config_arguments(parser, "hyperparameters.learning_rate=1e-4")
    add_out_argument(parser, DEFAULT_OUT)
    parser.add_argument(
        "--resume", action="store_true", help="continue from the latest checkpoint in --out"
    )
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    parser.add_argument(
        "--seeds",
        type=seed_list,
        metavar="LIST",
        help="train these seeds (0-4, 0,3,7), each into --out/seed_<N>/ (default: the "
        "config's seed, into --out)",
    )
    parser.add_argument(
        "--backend",
        choices=("process", "ray"),
        default="process",
        help="with --seeds: one seed after another, or side by side on Ray (the [ray] "
        "extra; a local Ray on 127.0.0.1 unless --address names a cluster) "
        "(default: %(default)s)",
    )
    parser.add_argument(
        "--address",
        metavar="HOST:PORT",
        help="with --backend ray: the head of a running Ray cluster (ray start --head)",
    )


def run(args: argparse.Namespace) -> int:
    """Train; 0 when done, 1 when a seed failed, 2 for a bad config or arguments."""
    from hri_env.training.config import load_train_config

    problem = None
    if args.seeds is None and (args.backend != "process" or args.address):
        problem = "--backend and --address need --seeds"
    elif args.address is not None and args.backend != "ray":
        problem = "--address needs --backend ray"
    if problem:
        print(f"hri-env train: error: {problem}", file=sys.stderr)
        return 2
    try:
        config = load_train_config(args.config, args.overrides or ())
    except ConfigError as exc:
        print(f"hri-env train: error: {exc}", file=sys.stderr)
        return 2
    try:
        from hri_env.training.trainer import Trainer
    except ImportError as exc:
        print(
            f"hri-env train: error: {exc}; training needs the [rl] extra "
            "(pip install 'hri_env[rl]')",
            file=sys.stderr,
        )
        return 2
    if args.seeds is not None:
        return _run_seeds(args, config)
    try:
        trainer = Trainer(config, args.out, progress=not args.no_progress)
        result = trainer.run(args.timesteps, resume=args.resume)
    except (ConfigError, FileNotFoundError) as exc:
        print(f"hri-env train: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # before learning began: nothing was trained
        print("hri-env train: interrupted before training began", file=sys.stderr)
        return 130
    if result.interrupted:
        print(_interrupted(result, args.out), file=sys.stderr)
        return 130
    print(_summary(result, config.shield))
    print(f"wrote {result.model_path}" + (f" and {result.best_path}" if result.best_path else ""))
    return 0


def _interrupted(result: Any, out: Path) -> str:
    return (
        f"hri-env train: interrupted at step {result.timesteps}: saved {result.model_path} "
        f"and a checkpoint there (--resume with the same --out {out} goes on from it)"
    )


def _summary(result: Any, shield: str) -> str:
    last = result.evaluations[-1]
    return (
        f"trained {result.timesteps} steps ({result.steps_per_s:.0f} env steps/s); "
        f"last evaluation: x{last['task_time_over_full']:.2f} full task time, "
        f"{last['violation_time_s']:.2f} s violation, {last['unsafe_contacts']:g} unsafe contacts"
        + (
            f", shield {shield} overrode {last['shield_intervention_share']:.0%} of the decisions"
            if "shield_intervention_share" in last
            else ""
        )
    )


def _run_seeds(args: argparse.Namespace, config: Any) -> int:
    """``--seeds``: every seed into its folder; 1 when one failed."""
    from hri_env.training.seeds import train_seeds

    try:
        runs = train_seeds(
            config,
            args.seeds,
            args.out,
            timesteps=args.timesteps,
            resume=args.resume,
            backend=args.backend,
            address=args.address,
            progress=not args.no_progress,
        )
    except (ImportError, RuntimeError, ValueError, ConnectionError) as exc:
        print(f"hri-env train: error: {exc}", file=sys.stderr)
        return 2
    for run in runs:
        if run.result is None:
            print(f"seed {run.seed}: FAILED ({run.out}):\n{run.error}", file=sys.stderr)
        elif run.result.interrupted:
            print(f"seed {run.seed}: {_interrupted(run.result, run.out)}", file=sys.stderr)
        else:
            summary = _summary(run.result, config.shield)
            print(f"seed {run.seed}: {summary}; wrote {run.result.model_path}")
    if any(run.result is not None and run.result.interrupted for run in runs):
        return 130
    return 1 if any(run.result is None for run in runs) else 0
