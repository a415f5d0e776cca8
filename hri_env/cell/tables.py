"""Schema helpers on top of :class:`hri_env.config.Table` shared by cell and policy files.

They reject unknown keys up front with a message that lists the allowed ones, so a
typo reads ``key 'robot.ful_speed_mps': unknown key; allowed: full_speed_mps, ...``.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from hri_env.config import ConfigError, Table


def check_keys(
    data: Mapping[str, Any], path: str | Path, prefix: str, allowed: Iterable[str]
) -> None:
    """Raise :class:`ConfigError` on the first key of ``data`` not in ``allowed``.

    Args:
        data: The parsed table.
        path: Source file, for the message.
        prefix: Dotted key of the table ("" for the root).
        allowed: The keys the schema knows.
    """
    known = tuple(allowed)
    for key in data:
        if key not in known:
            dotted = f"{prefix}.{key}" if prefix else key
            raise ConfigError(path, dotted, f"unknown key; allowed: {', '.join(known)}")


def root_table(data: Mapping[str, Any], path: str | Path, allowed: Iterable[str]) -> Table:
    """The file's root table after checking its keys."""
    check_keys(data, path, "", allowed)
    return Table(data, path)


def sub_table(parent: Table, name: str, allowed: Iterable[str], *, required: bool = True) -> Table:
    """A checked sub-table of ``parent``; an empty one when optional and absent."""
    table = parent.table(name, required=required)
    check_keys(parent.raw(name, {}), parent.path, table.prefix, allowed)
    return table


def name_table(parent: Table, name: str, *, required: bool = True) -> dict[str, Any]:
    """A table whose keys are user-chosen names (e.g. group -> members), as a dict."""
    parent.table(name, required=required)
    return dict(parent.raw(name, None if required else {}))
