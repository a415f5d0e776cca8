"""Argument types and small output helpers shared by the subcommands."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path

from hri_env.human.scripted import OPERATOR_NAMES
from hri_env.sim.cell_sim import SENSOR_PRESETS


def int_at_least(minimum: int) -> Callable[[str], int]:
    """An argparse ``type`` accepting integers >= ``minimum`` with a clear message."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"must be an integer >= {minimum}, got '{text}'"
            ) from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be an integer >= {minimum}, got {value}")
        return value

    return parse


positive_int = int_at_least(1)
"""Integers >= 1 (cycles, seeds, repeats, jobs)."""

non_negative_int = int_at_least(0)
"""Integers >= 0 (a random seed)."""


def add_scene_arguments(parser: argparse.ArgumentParser) -> None:
    """Register ``--operator``, ``--sensor`` and ``--cell``, shared by every run command."""
    parser.add_argument(
        "--operator",
        default="replace_object",
        metavar="NAME|FILE",
        help=f"{', '.join(OPERATOR_NAMES)} or a recording file (default: %(default)s)",
    )
    parser.add_argument(
        "--sensor",
        choices=SENSOR_PRESETS,
        default="nominal",
        help="sensor preset (default: nominal)",
    )
    parser.add_argument(
        "--cell", metavar="FILE", help="cell file (default: assets/cells/paper.toml)"
    )


def display_path(path: Path) -> str:
    """``path`` relative to the working directory when inside it, else absolute."""
    absolute = path.resolve()
    try:
        return str(absolute.relative_to(Path.cwd()))
    except ValueError:
        return str(absolute)


def host_port(text: str) -> tuple[str, int]:
    """An argparse ``type`` for ``HOST:PORT`` (an IPv4 address or name, port 1-65535)."""
    host, sep, port = text.rpartition(":")
    try:
        number = int(port)
    except ValueError:
        number = -1
    if not sep or not host or not 1 <= number <= 65535:
        raise argparse.ArgumentTypeError(f"expected HOST:PORT with a port 1-65535, got '{text}'")
    return host, number
