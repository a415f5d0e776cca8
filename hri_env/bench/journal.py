"""The append-only record of a sweep's finished runs (``runs.jsonl``), so a sweep resumes.

One JSON object a line, each line flushed and fsynced as its run finishes: ``key`` (what
identifies the run: policy, operator, seed, cell, sensor, cycles), ``record`` (the
:class:`~hri_env.bench.records.RunRecord`, its metrics nested) and ``timeline``
(the run's :class:`~hri_env.bench.records.Timeline`, lossless, or null). Numbers
are written as Python's ``json`` does, non-finite ones as ``Infinity``/``NaN``, so a
record read back equals the one written. A torn last line (the process was killed while
writing it) is ignored on read and cut off before the next append; a torn line elsewhere
is an error.

Example:
    >>> import tempfile, pathlib
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "runs.jsonl"
    >>> journal = RunJournal(path, {"operator": "none", "cycles": 1})
    >>> journal.append(RunRecord("full", 3, {"task_time_s": 12.5}))
    >>> RunJournal(path, {"operator": "none", "cycles": 1}).load()[("full", 3)][0].metrics
    {'task_time_s': 12.5}
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from hri_env.bench.records import RunRecord, Timeline

FILE_NAME = "runs.jsonl"
"""The journal's name in a sweep's ``--out`` folder."""


def digest(*paths: str | Path) -> str:
    """A short SHA-256 of the files' bytes (a folder: of every file under it, by name).

    Example:
        >>> import tempfile, pathlib
        >>> file = pathlib.Path(tempfile.mkdtemp()) / "cell.toml"
        >>> _ = file.write_text("a = 1")
        >>> digest(file) == digest(file), len(digest(file))
        (True, 16)
    """
    sha = hashlib.sha256()
    for path in map(Path, paths):
        files = sorted(p for p in path.rglob("*") if p.is_file()) if path.is_dir() else [path]
        for file in files:
            sha.update(file.name.encode() + b"\0" + file.read_bytes() + b"\0")
    return sha.hexdigest()[:16]


class JournalError(ValueError):
    """A journal line that is neither a run nor a torn last line."""


class RunJournal:
    """Finished runs of one sweep configuration, appended one line each.

    Args:
        path: The ``runs.jsonl`` file (created on the first append).
        identity: What besides policy and seed identifies a run (operator, cell, sensor,
            cycles); lines with another identity are kept in the file but not loaded.
        sources: Per policy (as recorded), a digest of what it is made of (:func:`digest`
            of its files), so that a run of an edited policy file is not taken for one of
            the file as it is now.
    """

    def __init__(
        self,
        path: str | Path,
        identity: Mapping[str, Any],
        sources: Mapping[str, str | None] | None = None,
    ) -> None:
        self.path = Path(path)
        self.identity = dict(identity)
        self.sources = dict(sources or {})

    def key(self, policy: str, seed: int) -> dict[str, Any]:
        """The key of a run: policy (as recorded), its ``sources`` digest, seed, identity."""
        source = {"source": self.sources[policy]} if policy in self.sources else {}
        return {"policy": policy, **source, "seed": seed, **self.identity}

    def load(self) -> dict[tuple[str, int], tuple[RunRecord, Timeline | None]]:
        """The runs recorded under this identity, by (policy, seed); a later line wins.

        Raises:
            JournalError: For an unreadable line that is not the last one.
        """
        if not self.path.is_file():
            return {}
        runs: dict[tuple[str, int], tuple[RunRecord, Timeline | None]] = {}
        lines = self.path.read_text(encoding="utf-8").split("\n")
        for number, line in enumerate(lines, 1):
            if not line.strip():
                continue
            try:
                entry = json.loads(line)
                key, record = entry["key"], entry["record"]
            except (ValueError, KeyError, TypeError) as exc:
                if number == len(lines):  # no newline after it: torn while written
                    break
                raise JournalError(f"{self.path}:{number}: not a run record ({exc})") from None
            if key != self.key(key.get("policy"), key.get("seed")):
                continue
            runs[(key["policy"], key["seed"])] = (
                _record(record),
                _timeline(entry.get("timeline")),
            )
        return runs

    def append(self, record: RunRecord, timeline: Timeline | None = None) -> None:
        """Add one finished run, flushed and fsynced before returning."""
        entry = {
            "key": self.key(record.policy, record.seed),
            "record": {
                "policy": record.policy,
                "seed": record.seed,
                "metrics": dict(record.metrics),
                "completed": record.completed,
                "steps": record.steps,
                "wall_time_s": record.wall_time_s,
            },
            "timeline": None if timeline is None else _timeline_data(timeline),
        }
        line = json.dumps(entry, default=_plain, separators=(",", ":")) + "\n"
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._cut_torn_tail()
        with self.path.open("a", encoding="utf-8") as f:
            f.write(line)
            f.flush()
            os.fsync(f.fileno())

    def _cut_torn_tail(self) -> None:
        """Drop a last line without its newline (a torn write), so appends stay whole."""
        if not self.path.is_file() or self.path.stat().st_size == 0:
            return
        with self.path.open("rb+") as f:
            f.seek(-1, os.SEEK_END)
            if f.read(1) == b"\n":
                return
            f.seek(0)
            data = f.read()
            f.truncate(data.rfind(b"\n") + 1)
            f.flush()
            os.fsync(f.fileno())


def _plain(value: Any) -> Any:
    """Python numbers for numpy scalars (``json.dumps`` default)."""
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"cannot write {type(value).__name__} to the run journal")


def _record(data: Mapping[str, Any]) -> RunRecord:
    return RunRecord(
        policy=data["policy"],
        seed=int(data["seed"]),
        metrics=dict(data["metrics"]),
        completed=bool(data["completed"]),
        steps=int(data["steps"]),
        wall_time_s=float(data["wall_time_s"]),
    )


def _timeline_data(timeline: Timeline) -> dict[str, Any]:
    data: dict[str, Any] = {}
    for item in dataclasses.fields(timeline):
        value = getattr(timeline, item.name)
        if isinstance(value, np.ndarray):
            data[item.name] = {"dtype": value.dtype.str, "values": value.tolist()}
        else:
            data[item.name] = value
    return data


def _timeline(data: Mapping[str, Any] | None) -> Timeline | None:
    if data is None:
        return None
    values: dict[str, Any] = {
        name: np.array(value["values"], dtype=value["dtype"]) if isinstance(value, dict) else value
        for name, value in data.items()
    }
    steps = len(values["time_s"])
    untraced = {  # a journal written before the binding pair and contact kinds were traced
        "binding_pair": [None] * steps,
        "binding_separation_m": np.full(steps, np.nan),
        "binding_required_m": np.full(steps, np.nan),
        **{
            key: np.zeros(steps, dtype=np.int16)
            for key in ("head_contacts", "clamp_contacts", "robot_caused_contacts")
        },
    }
    return Timeline(**{**untraced, **values})
