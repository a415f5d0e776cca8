"""The deploy log: one JSON line per FRI cycle, decision and watchdog event, and the run's file.

``cycles.jsonl`` is appended and flushed line by line, so that it is readable
after a crash (a torn last line is skipped on reading); ``run.json`` (the
settings, written at the start) and ``summary.json`` (the outcome, at the end)
are written atomically (:func:`hri_env.fileio.atomic_write`).

Record kinds (key ``k``):

- ``"c"`` an FRI cycle: ``t`` controller time (s, epoch), ``st`` session state,
  ``q`` measured joints (rad), and the executor state that produced them
  (``s``, ``sd``, ``pi``, ``qd``, ``ee``, ``sf``, ``cmd``, ``pend``; absent while
  the controller holds the robot);
- ``"d"`` a decision: ``f`` frame counter, ``t`` wall time, ``cmd``, ``dmin``
  closest observed pair (m, null when nobody is visible), ``vis`` keypoints
  visible, ``lat_us`` datagram in to command handed over, ``pol_us`` the
  policy's own time;
- ``"e"`` a watchdog or session event: ``t``, ``what``.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from hri_env.fileio import atomic_write
from hri_env.robot.command import Regime, SpeedCommand

CYCLES_FILE = "cycles.jsonl"
RUN_FILE = "run.json"
SUMMARY_FILE = "summary.json"


def command_value(command: SpeedCommand) -> str | float:
    """A command in the log: a regime name or an override."""
    return command.name.lower() if isinstance(command, Regime) else float(command)


def parse_command_value(value: str | float) -> SpeedCommand:
    """The command of :func:`command_value`."""
    return Regime.parse(value) if isinstance(value, str) else float(value)


def _finite(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


class CycleLog:
    """An append-only JSON-lines log, flushed after every record.

    Args:
        folder: The log folder (created).
    """

    def __init__(self, folder: str | Path) -> None:
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self._file = (self.folder / CYCLES_FILE).open("w", encoding="utf-8")

    def write(self, record: dict[str, Any]) -> None:
        """Append one record and flush it to the OS."""
        clean = {key: _finite(value) for key, value in record.items()}
        self._file.write(json.dumps(clean, separators=(",", ":")) + "\n")
        self._file.flush()

    def close(self) -> None:
        """Close the file."""
        self._file.close()


def write_document(folder: str | Path, name: str, document: dict[str, Any]) -> Path:
    """Write ``run.json`` or ``summary.json`` atomically (NaN and inf as null)."""
    from hri_env.bench.writers import jsonable

    text = json.dumps(jsonable(document), indent=2, allow_nan=False)
    return atomic_write(Path(folder) / name, text + "\n")


def read_log(folder: str | Path) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """``run.json`` and the records of ``cycles.jsonl`` (a torn last line skipped).

    Raises:
        ValueError: when the folder holds no deploy log (the message names the file).
    """
    folder = Path(folder)
    run_path, cycles_path = folder / RUN_FILE, folder / CYCLES_FILE
    if not run_path.is_file() or not cycles_path.is_file():
        raise ValueError(f"{folder}: not a deploy log (expected {RUN_FILE} and {CYCLES_FILE})")
    try:
        run = json.loads(run_path.read_text())
    except json.JSONDecodeError as error:
        raise ValueError(f"{run_path}: {error}") from None
    records = []
    lines = cycles_path.read_text(encoding="utf-8").split("\n")
    for number, line in enumerate(lines, start=1):
        if not line:
            continue
        try:
            records.append(json.loads(line))
        except json.JSONDecodeError:
            if number >= len(lines) - 1:  # the torn last line of a crash
                break
            raise ValueError(f"{cycles_path}:{number}: not a JSON record") from None
    return run, records
