"""Argument types, help formatting and small output helpers shared by the subcommands.

It imports only the lowest layer, so building a subcommand's parser stays cheap.
"""

from __future__ import annotations

import argparse
import re
import textwrap
from collections.abc import Callable
from pathlib import Path

from hri_env.presets import OPERATOR_NAMES, SENSOR_PRESETS

_ROLE = re.compile(r":[a-z]+(?::[a-z]+)?:`(~?)([^`]+)`")
_LITERAL = re.compile(r"``(.+?)``")


def plain_text(text: str) -> str:
    """``text`` without reStructuredText markup, for ``--help``.

    ``:class:`~a.b.C``` becomes ``C``, ``:func:`a.b``` becomes ``a.b`` and a double
    backquoted literal loses its backquotes.
    """

    def role(match: re.Match[str]) -> str:
        tilde, target = match.groups()
        return target.rsplit(".", 1)[-1] if tilde else target

    return _LITERAL.sub(r"\1", _ROLE.sub(role, text))


class HelpFormatter(argparse.HelpFormatter):
    """Wraps each paragraph and ``- `` item of a description; shows every option's default.

    ``(default: ...)`` is appended once, unless the help already mentions the default or
    there is none (None, False, an empty string: an optional file, a flag).
    """

    def _fill_text(self, text: str, width: int, indent: str) -> str:
        blocks = []
        for block in text.strip().split("\n\n"):
            items = re.split(r"\n\s*(?=- )", block.strip())
            blocks.append(
                "\n".join(
                    textwrap.fill(
                        " ".join(item.split()),
                        width,
                        initial_indent=indent,
                        subsequent_indent=indent + ("  " if item.startswith("- ") else ""),
                    )
                    for item in items
                )
            )
        return "\n\n".join(blocks)

    def _split_lines(self, text: str, width: int) -> list[str]:
        """Wrap at spaces only: a long default (a path, a list) is not cut mid-word."""
        return textwrap.wrap(
            " ".join(text.split()), width, break_long_words=False, break_on_hyphens=False
        )

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        default = action.default
        nothing = default is None or default is False or default == "" or default == ()
        if "default" in text or nothing or default is argparse.SUPPRESS:
            return text
        if not action.option_strings:
            return text
        return f"{text} (default: %(default)s)"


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


def seed_list(text: str) -> tuple[int, ...]:
    """An argparse ``type`` for seeds: ``0-4``, ``0,3,7`` or both (``0-2,9``), distinct.

    Example:
        >>> seed_list("0-2,9")
        (0, 1, 2, 9)
    """
    seeds: list[int] = []
    for part in text.split(","):
        low, dash, high = part.strip().partition("-")
        if not low.isdigit() or (dash and not high.isdigit()):
            raise argparse.ArgumentTypeError(
                f"must be seeds >= 0 as a list and ranges (0-4,7), got '{text}'"
            )
        first, last = int(low), int(high) if dash else int(low)
        if last < first:
            raise argparse.ArgumentTypeError(f"the range '{part.strip()}' runs backwards")
        seeds += range(first, last + 1)
    if len(set(seeds)) != len(seeds):
        raise argparse.ArgumentTypeError(f"a seed is given twice in '{text}'")
    return tuple(seeds)


def sensor_spec(text: str) -> str:
    """An argparse ``type`` for ``--sensor``: a preset name, or a sensor file it validates.

    A file comes back as its absolute path, so that workers, logs and a later judge of
    the run read the same file. Only a file loads the sensor model's modules.
    """
    if text in SENSOR_PRESETS:
        return text
    path = Path(text)
    if not path.is_file():
        raise argparse.ArgumentTypeError(
            f"'{text}' is neither a sensor preset ({', '.join(SENSOR_PRESETS)}) nor a "
            "sensor file (TOML)"
        )
    from hri_env.perception.sensor_file import load_sensor_file  # numpy: only for a file

    try:
        load_sensor_file(path)
    except ValueError as exc:  # ConfigError: names the file and the key
        raise argparse.ArgumentTypeError(str(exc)) from None
    return str(path.resolve())


def add_sensor_argument(parser: argparse.ArgumentParser, what: str = "sensor") -> None:
    """Register ``--sensor NAME|FILE`` (default ``nominal``), see :func:`sensor_spec`.

    Args:
        parser: The command's parser.
        what: What the sensor is for, the start of the help.
    """
    parser.add_argument(
        "--sensor",
        type=sensor_spec,
        default="nominal",
        metavar="NAME|FILE",
        help=f"{what}: a preset ({', '.join(SENSOR_PRESETS)}) or a sensor file (TOML: "
        "SensorConfig fields, the rest nominal; docs/perception.md) (default: %(default)s)",
    )


def add_scene_arguments(parser: argparse.ArgumentParser) -> None:
    """Register ``--operator``, ``--sensor`` and ``--cell``, shared by every run command."""
    parser.add_argument(
        "--operator",
        default="replace_object",
        metavar="NAME|FILE|motions:DIR|learned:MODEL.zip",
        help=f"{', '.join(OPERATOR_NAMES)}, a recording file, motions:DIR for the BVH clips "
        "of a folder, randomized per episode, or learned:MODEL.zip for an operator trained by "
        "hri-env train-operator (default: %(default)s)",
    )
    add_sensor_argument(parser)
    add_cell_argument(parser)


def add_cell_argument(parser: argparse.ArgumentParser) -> None:
    """Register ``--cell``; without it the commands load the shipped ``paper.toml``."""
    parser.add_argument(
        "--cell", metavar="FILE", help="cell file (default: the method's cell, paper.toml)"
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


def video_size(text: str) -> tuple[int, int]:
    """An argparse ``type`` for ``WIDTHxHEIGHT`` in pixels (even, 16 to 1280 each)."""
    from hri_env.sim.video import MAX_SIDE_PX

    parts = text.lower().split("x")
    sizes = [int(p) for p in parts if p.isdigit()] if len(parts) == 2 else []
    if len(sizes) != 2 or not all(16 <= v <= MAX_SIDE_PX and v % 2 == 0 for v in sizes):
        raise argparse.ArgumentTypeError(
            f"must be WIDTHxHEIGHT with even sizes in [16, {MAX_SIDE_PX}], got '{text}'"
        )
    return sizes[0], sizes[1]


def add_video_arguments(parser: argparse.ArgumentParser) -> None:
    """Register ``--video-stride`` and ``--video-size`` (how a video is rendered)."""
    from hri_env.sim.video import DEFAULT_MAX_FRAMES, DEFAULT_SIZE, DEFAULT_STRIDE

    parser.add_argument(
        "--video-stride",
        type=positive_int,
        default=DEFAULT_STRIDE,
        metavar="K",
        help="render every K-th 30 Hz frame; a video keeps at most "
        f"{DEFAULT_MAX_FRAMES} frames (the stride doubles when more would come) "
        "(default: %(default)s)",
    )
    parser.add_argument(
        "--video-size",
        type=video_size,
        default=f"{DEFAULT_SIZE[0]}x{DEFAULT_SIZE[1]}",
        metavar="WxH",
        help="video frame size in pixels (default: %(default)s)",
    )


def add_config_arguments(parser: argparse.ArgumentParser, example: str) -> None:
    """A training command's ``CONFIG.toml``, ``--set KEY=VALUE`` and ``--timesteps``.

    Args:
        parser: The command's parser.
        example: An override shown in the help (``hyperparameters.learning_rate=1e-4``).
    """
    parser.add_argument("config", type=Path, metavar="CONFIG.toml", help="training config file")
    parser.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        dest="overrides",
        help=f"override a config key (dotted, e.g. {example}); repeatable",
    )
    parser.add_argument(
        "--timesteps", type=positive_int, metavar="N", help="steps to train (default: the config's)"
    )


def add_out_argument(parser: argparse.ArgumentParser, default: Path) -> None:
    """Register ``--out DIR``, the output folder of a command."""
    parser.add_argument(
        "--out",
        type=Path,
        default=default,
        metavar="DIR",
        help=f"output folder (default: {default})",
    )
