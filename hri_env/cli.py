"""The ``hri-env`` command: one entry point, one subcommand per job.

Each subcommand lives in the layer it belongs to and exposes
``add_arguments(parser)`` and ``run(args) -> int``; this module only wires them.
Only the subcommand being run is imported (``hri-env --help`` imports none), and
a command module imports its heavy dependencies (simulation, robot model, plots)
inside the functions that use them, so its parser and ``--help`` stay cheap.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Iterable, Sequence

from hri_env import __version__
from hri_env.commands.arguments import HelpFormatter, plain_text

SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "thresholds": ("hri_env.commands.thresholds", "print the ISO/TS 15066 threshold derivation"),
    "derive-radii": (
        "hri_env.commands.derive_radii",
        "derive the robot keypoint compensation radii from the collision geometry",
    ),
    "characterize-stop": (
        "hri_env.commands.characterize_stop",
        "measure the executor's stopping time and distance on the task",
    ),
    "audit-judge": (
        "hri_env.commands.audit_judge",
        "check the judge's stop bound against real stops of the executor",
    ),
    "coverage": (
        "hri_env.commands.coverage",
        "report the body surface beyond the tracked keypoints' spheres",
    ),
    "benchmark": ("hri_env.commands.benchmark", "benchmark policies on seeded operator runs"),
    "train": (
        "hri_env.commands.train",
        "train a speed-modulation policy with stable-baselines3 from a config file",
    ),
    "train-operator": (
        "hri_env.commands.train_operator",
        "train a learned operator (worker or adversary) against a fixed robot policy",
    ),
    "simulate": ("hri_env.commands.simulate", "run the cell at a fixed speed and report safety"),
    "speed": ("hri_env.commands.speed", "measure the simulation's real-time factor and step rate"),
    "import-motion": (
        "hri_env.commands.import_motion",
        "import a motion-capture clip (BVH) as an operator recording",
    ),
    "fri-emulator": (
        "hri_env.commands.fri_emulator",
        "run the KUKA controller emulator: FRI monitoring messages to a client over UDP",
    ),
    "fri-client": (
        "hri_env.commands.fri_client",
        "run the FRI client: hold the robot or move one joint through the SpeedExecutor",
    ),
    "fri-bench": (
        "hri_env.commands.fri_bench",
        "measure FRI reply times and missed cycles against the emulator; fuzz the codec",
    ),
    "deploy": (
        "hri_env.commands.deploy",
        "deploy a policy: live keypoints in, FRI out, watchdogs; --dry-run against the emulator",
    ),
    "report": (
        "hri_env.commands.report",
        "report a deploy log: the benchmark's metrics for the deployed chain, a timeline PNG",
    ),
}
"""Subcommand name -> (module with add_arguments/run, one-line help)."""


def build_parser(commands: Iterable[str] | None = None) -> argparse.ArgumentParser:
    """The argument parser; the subcommands in ``commands`` get their options.

    Args:
        commands: Subcommands whose modules are imported to register their options
            and ``run``; None for all. The others are listed with their help only.
    """
    wanted = set(SUBCOMMANDS if commands is None else commands)
    parser = argparse.ArgumentParser(
        prog="hri-env",
        description="Evaluate, train and deploy speed-modulation policies for an iiwa 7 cell.",
    )
    parser.add_argument(
        "--version", action="version", version=f"hri-env {__version__}", help="print the version"
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, (module_name, help_text) in SUBCOMMANDS.items():
        if name not in wanted:
            sub.add_parser(name, help=help_text)
            continue
        module = importlib.import_module(module_name)
        sub_parser = sub.add_parser(
            name,
            help=help_text,
            description=plain_text(module.__doc__ or help_text),
            formatter_class=HelpFormatter,
        )
        module.add_arguments(sub_parser)
        sub_parser.set_defaults(_run=module.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``hri-env`` with ``argv`` (defaults to ``sys.argv[1:]``)."""
    argv = sys.argv[1:] if argv is None else list(argv)
    # The top-level parser has no options but --help and --version, so the first word
    # names the command.
    command = next((word for word in argv if not word.startswith("-")), None)
    args = build_parser([command] if command in SUBCOMMANDS else []).parse_args(argv)
    args._argv = ("hri-env", *argv)  # the command line, as results record it
    return int(args._run(args))


if __name__ == "__main__":
    sys.exit(main())
