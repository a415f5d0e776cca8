"""Train a speed-modulation policy with stable-baselines3 from a TOML config.

Writes into --out: model.zip (the final model, its metadata inside), best_model.zip
(the best evaluation in safety-first order: fewest unsafe contacts, then least violation
time, then shortest task time), evaluations.json, checkpoints/ and TensorBoard logs in
tb/. --set KEY=VALUE overrides any key of the config (dotted names, TOML values:
--set cost.mode=lagrangian --set cost.budget=0.5). docs/training.md has the schema.
Exit status: 0 when done, 2 for a bad config or arguments.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from hri_env.commands.arguments import add_out_argument, positive_int
from hri_env.config import ConfigError

DEFAULT_OUT = Path("results/train")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the command's options."""
    parser.add_argument("config", type=Path, metavar="CONFIG.toml", help="training config file")
    parser.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        dest="overrides",
        help="override a config key (dotted, e.g. hyperparameters.learning_rate=1e-4); repeatable",
    )
    parser.add_argument(
        "--timesteps", type=positive_int, metavar="N", help="steps to train (default: the config's)"
    )
    add_out_argument(parser, DEFAULT_OUT)
    parser.add_argument(
        "--resume", action="store_true", help="continue from the latest checkpoint in --out"
    )
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bar")


def run(args: argparse.Namespace) -> int:
    """Train; 0 when done, 2 for a bad config or arguments."""
    from hri_env.training.config import load_train_config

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
    try:
        trainer = Trainer(config, args.out, progress=not args.no_progress)
        result = trainer.run(args.timesteps, resume=args.resume)
    except (ConfigError, FileNotFoundError) as exc:
        print(f"hri-env train: error: {exc}", file=sys.stderr)
        return 2
    last = result.evaluations[-1]
    print(
        f"trained {result.timesteps} steps ({result.steps_per_s:.0f} env steps/s); "
        f"last evaluation: x{last['task_time_over_full']:.2f} full task time, "
        f"{last['violation_time_s']:.2f} s violation, {last['unsafe_contacts']:g} unsafe contacts"
        + (
            f", shield {config.shield} overrode {last['shield_intervention_share']:.0%} of "
            "the decisions"
            if "shield_intervention_share" in last
            else ""
        )
    )
    print(f"wrote {result.model_path}" + (f" and {result.best_path}" if result.best_path else ""))
    return 0
