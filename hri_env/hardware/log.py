"""The deploy log: one JSON line per FRI cycle, decision and watchdog event, and the run's file.

``cycles.jsonl`` is appended line by line (by the decision process and the FRI
process, each record one write), so that it is readable after a crash (a torn
last line is skipped on reading); ``run.json`` (the settings, written at the
start) and ``summary.json`` (the outcome, at the end) are written atomically
(:func:`hri_env.fileio.atomic_write`).

Record kinds (key ``k``):

- ``"c"`` an FRI cycle: ``t`` controller time (s, epoch), ``st`` session state,
  ``q`` measured joints (rad), and the executor state that produced them
  (``s``, ``sd``, ``pi``, ``qd``, ``ee``, ``sf``, ``cmd``, ``pend``; absent while
  the controller holds the robot); ``rep_us`` the client's reply time (message
  in to reply out); on the cycle that applied a new decision, ``in_us`` its
  frame in to command applied and ``jit_us`` its observation to command applied
  (what the stop data leave to the cell's reaction jitter);
- ``"d"`` a decision: ``f`` frame counter, ``t`` wall time, ``cmd``, ``dmin``
  closest observed pair (m, null when nobody is visible), ``vis`` keypoints
  visible, ``lat_us`` datagram in to command handed over, ``pol_us`` the
  policy's own time;
- ``"e"`` a watchdog or session event: ``t`` wall time, ``what``, ``since_s``
  seconds since the session started; the last is ``ended: WHY``;
- ``"r"`` the keypoint receiver's counts at the end: ``datagrams``, ``accepted``,
  ``malformed``, ``duplicates``, ``reordered``, ``stale``, ``restarts`` and the
  first ``errors``;
- ``"x"`` the dry run's emulator at the end: ``sent``, ``late_sends`` (its own),
  ``missed_replies`` (the client's), ``replies``, ``reply_p99_us``.
"""

from __future__ import annotations

import json
import math
import os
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
    """An append-only JSON-lines log, each record one ``write`` to the OS.

    The decision process and the FRI process write to the same file: it is opened for
    appending, and a record goes out in one system call, so records never interleave.

    Args:
        folder: The log folder (created).
        append: Append to the folder's log (the second process); else start it anew.
    """

    def __init__(self, folder: str | Path, *, append: bool = False) -> None:
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        flags = os.O_WRONLY | os.O_CREAT | os.O_APPEND | (0 if append else os.O_TRUNC)
        self._fd: int | None = os.open(self.folder / CYCLES_FILE, flags, 0o644)

    def write(self, record: dict[str, Any]) -> None:
        """Append one record (ignored once closed)."""
        if self._fd is None:
            return
        clean = {key: _finite(value) for key, value in record.items()}
        os.write(self._fd, (json.dumps(clean, separators=(",", ":")) + "\n").encode())

    def close(self) -> None:
        """Close the file."""
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None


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
