"""Train a learned operator (a worker or an adversary) with stable-baselines3.

The person in the cell is the agent (hri_env/IiwaCellOperator-v1), the robot runs the fixed
policy --against (a name, policy file or model, as for the benchmark). --kind worker is
rewarded for objects fetched and replaced; --kind adversary for the judge's violation
time, near misses and unsafe contacts, minus a penalty for implausible motion. The config
is a training config (docs/training.md) with a [reward] table; docs/learned-operators.md
has the details. Writes what hri-env train writes into --out; the models load as
--operator learned:MODEL.zip wherever an operator is chosen.
Exit status: 0 when done, 2 for a bad config or arguments.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from hri_env.commands.arguments import add_config_arguments, add_out_argument
from hri_env.config import ConfigError

DEFAULT_OUT = Path("results/train_operator")
KINDS = ("worker", "adversary")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the command's options."""
    add_config_arguments(parser, "reward.violation_weight=50")
    parser.add_argument(
        "--kind", choices=KINDS, help="the operator's reward (default: the config's kind)"
    )
    parser.add_argument(
        "--against",
        metavar="POLICY",
        help="the robot's fixed policy: a name (scenario5), policy file or model "
        "(default: the config's against)",
    )
    parser.add_argument(
        "--max-minutes",
        type=float,
        metavar="MIN",
        help="stop learning after this many wall-clock minutes, then evaluate and save "
        "(default: no limit)",
    )
    add_out_argument(parser, DEFAULT_OUT)
    parser.add_argument(
        "--resume", action="store_true", help="continue from the latest checkpoint in --out"
    )
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bar")


def run(args: argparse.Namespace) -> int:
    """Train; 0 when done, 2 for a bad config or arguments."""
    try:
        from hri_env.training.operator import OperatorTrainer, load_operator_config
    except ImportError as exc:
        print(
            f"hri-env train-operator: error: {exc}; training needs the [rl] extra "
            "(pip install 'hri_env[rl]')",
            file=sys.stderr,
        )
        return 2
    try:
        config = load_operator_config(
            args.config, args.overrides or (), kind=args.kind, against=args.against
        )
        trainer = OperatorTrainer(config, args.out, progress=not args.no_progress)
        if args.max_minutes is not None and not args.max_minutes > 0:
            raise ValueError(f"--max-minutes must be > 0, got {args.max_minutes}")
        limit_s = None if args.max_minutes is None else 60.0 * args.max_minutes
        result = trainer.run(args.timesteps, resume=args.resume, max_learn_s=limit_s)
    except (ConfigError, FileNotFoundError, ValueError) as exc:
        print(f"hri-env train-operator: error: {exc}", file=sys.stderr)
        return 2
    last = result.evaluations[-1]
    print(f"learned for {result.learn_wall_s:.0f} s")
    print(
        f"trained a {config.kind} against {config.against}: {result.timesteps} steps "
        f"({result.steps_per_s:.0f} env steps/s); last evaluation: "
        f"{last['violation_time_s']:.2f} s violation, {last['unsafe_contacts']:g} unsafe "
        f"contacts, robot task time x{last['task_time_over_full']:.2f} full"
    )
    print(f"wrote {result.model_path}" + (f" and {result.best_path}" if result.best_path else ""))
    return 0
