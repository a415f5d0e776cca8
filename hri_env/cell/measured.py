"""Write measured stopping data into a copy of a cell file.

``hri-env characterize-stop`` measures the three speed transitions on the robot
model and calls :func:`write_measured_stopping`; the rest of the cell file (text and
comments) is kept as it is, only the ``[stopping_measured]`` table is replaced or appended.
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

from hri_env.cell.loader import load_cell
from hri_env.cell.spec import TRANSITIONS, MeasuredStopping
from hri_env.config import ConfigError, read_toml
from hri_env.fileio import atomic_path

_HEADER = re.compile(r"^\s*\[")
_MEASURED_HEADER = re.compile(r"^\s*\[\s*stopping_measured\s*[\].]")
_ROBOT_HEADER = re.compile(r"^\s*\[\s*robot\s*\]")
_URDF_LINE = re.compile(r"^(\s*urdf\s*=\s*)(\"[^\"]*\"|'[^']*')(.*)$", re.DOTALL)
_TRIVIA = re.compile(r"^\s*(#.*)?$")


def format_measured_stopping(measured: MeasuredStopping) -> str:
    """The ``[stopping_measured]`` TOML block for ``measured``."""
    lines = [
        "[stopping_measured]",
        "# Written by hri-env characterize-stop; replaced on the next run.",
        f"source = {json.dumps(measured.source)}",
    ]
    for name in TRANSITIONS:
        stop = measured.transition(name)
        lines += ["", f"[stopping_measured.{name}]"]
        lines += [f"time_s = {stop.time_s!r}", f"distance_m = {stop.distance_m!r}"]
    return "\n".join(lines) + "\n"


def _without_measured(lines: list[str]) -> tuple[list[str], int | None]:
    """Drop every ``stopping_measured`` table; return the lines and where the first one was.

    Comment and blank lines right above the next foreign header stay: they belong to it.
    """
    kept: list[str] = []
    first: int | None = None
    i = 0
    while i < len(lines):
        if not _MEASURED_HEADER.match(lines[i]):
            kept.append(lines[i])
            i += 1
            continue
        first = len(kept) if first is None else first
        end = i + 1
        while end < len(lines) and not (
            _HEADER.match(lines[end]) and not _MEASURED_HEADER.match(lines[end])
        ):
            end += 1
        tail = end
        while tail > i + 1 and _TRIVIA.match(lines[tail - 1]):
            tail -= 1
        kept.extend(lines[tail:end])
        i = end
    return kept, first


def _rebase_urdf(lines: list[str], urdf_path: Path, dst_dir: Path) -> list[str]:
    """Point the ``robot.urdf`` line at ``urdf_path``, relative to ``dst_dir``."""
    new = json.dumps(Path(os.path.relpath(urdf_path, dst_dir)).as_posix())
    in_robot = False
    out = []
    for line in lines:
        if _HEADER.match(line):
            in_robot = bool(_ROBOT_HEADER.match(line))
        match = _URDF_LINE.match(line) if in_robot else None
        out.append(f"{match[1]}{new}{match[3]}" if match else line)
    return out


def write_measured_stopping(
    src_cell_path: str | Path, dst_path: str | Path, measured: MeasuredStopping
) -> Path:
    """Write a copy of a cell file with its ``[stopping_measured]`` table set to ``measured``.

    The copy is validated with :func:`~hri_env.cell.loader.load_cell` before it replaces
    ``dst_path`` (temp file in the same folder, then ``os.replace``). A relative
    ``robot.urdf`` is rewritten when the copy lives in another folder.

    Args:
        src_cell_path: A valid cell file.
        dst_path: Where to write the copy (may equal ``src_cell_path``).
        measured: The measured transitions.

    Returns:
        ``dst_path`` as a Path.

    Raises:
        ConfigError: if the source is invalid, holds ``stopping_measured`` in a form
            other than a table header, or the result does not load.
    """
    src, dst = Path(src_cell_path), Path(dst_path)
    cell = load_cell(src)
    data = read_toml(src)
    lines, first = _without_measured(src.read_text(encoding="utf-8").splitlines(keepends=True))
    if first is None and "stopping_measured" in data:
        raise ConfigError(
            src, "stopping_measured", "must be a [stopping_measured] table to be replaced"
        )
    moved = src.parent.resolve() != dst.parent.resolve()
    if moved and not Path(data["robot"]["urdf"]).is_absolute():
        lines = _rebase_urdf(lines, cell.robot.urdf_path, dst.parent.resolve())
    if lines and not lines[-1].endswith("\n"):
        lines[-1] += "\n"
    block = format_measured_stopping(measured)
    if first is None:
        lines += ["\n", block]
    else:
        lines.insert(first, block + ("\n" if first < len(lines) else ""))
    with atomic_path(dst) as temp:
        temp.write_text("".join(lines), encoding="utf-8")
        load_cell(temp)  # the copy must load before it replaces anything
    return dst
