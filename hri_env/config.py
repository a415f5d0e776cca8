"""Typed access to TOML configuration tables with errors that name file, key and range.

Cell files and policy files are read through :class:`Table`, so every bad value
fails at load time with the same kind of message::

    assets/cells/paper.toml: key 'robot.reduced_speed_mps':
        must be <= robot.full_speed_mps (1.0), got 1.5
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any


class ConfigError(ValueError):
    """A configuration value is missing or invalid.

    Attributes:
        path: The file the value came from (or ``"<memory>"``).
        key: Dotted key of the offending value.
    """

    def __init__(self, path: str | Path, key: str, message: str) -> None:
        self.path = str(path)
        self.key = key
        super().__init__(f"{self.path}: key '{key}': {message}")


def read_toml(path: str | Path) -> dict[str, Any]:
    """Read a TOML file, turning I/O and syntax problems into :class:`ConfigError`."""
    path = Path(path)
    try:
        with path.open("rb") as f:
            return tomllib.load(f)
    except FileNotFoundError:
        raise ConfigError(path, "<file>", "file not found") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(path, "<file>", f"invalid TOML: {exc}") from None


class Table:
    """A view of one TOML table that validates values as they are read.

    Args:
        data: The parsed table.
        path: Source file, for error messages.
        prefix: Dotted key of this table inside the file ("" for the root).
    """

    def __init__(self, data: Mapping[str, Any], path: str | Path, prefix: str = "") -> None:
        self._data = data
        self.path = str(path)
        self.prefix = prefix
        self._read: set[str] = set()

    def key(self, name: str) -> str:
        """Dotted key of ``name`` inside this table."""
        return f"{self.prefix}.{name}" if self.prefix else name

    def error(self, name: str, message: str) -> ConfigError:
        """Build a :class:`ConfigError` for ``name`` in this table."""
        return ConfigError(self.path, self.key(name), message)

    def has(self, name: str) -> bool:
        """Whether the table holds ``name``."""
        return name in self._data

    def _get(self, name: str, default: Any) -> Any:
        self._read.add(name)
        if name in self._data:
            return self._data[name]
        if default is _REQUIRED:
            raise self.error(name, "missing (required)")
        return default

    def table(self, name: str, *, required: bool = True) -> Table:
        """A sub-table; an empty one when optional and absent."""
        value = self._get(name, _REQUIRED if required else {})
        if not isinstance(value, Mapping):
            raise self.error(name, f"must be a table, got {type(value).__name__}")
        return Table(value, self.path, self.key(name))

    def tables(self, name: str) -> list[Table]:
        """An array of tables (``[[name]]``); empty when absent."""
        value = self._get(name, [])
        if not isinstance(value, list) or not all(isinstance(v, Mapping) for v in value):
            raise self.error(name, "must be an array of tables")
        return [Table(v, self.path, f"{self.key(name)}[{i}]") for i, v in enumerate(value)]

    def number(
        self,
        name: str,
        default: Any = None,
        *,
        min_value: float | None = None,
        max_value: float | None = None,
        min_exclusive: bool = False,
    ) -> float:
        """A finite real number within optional bounds.

        Args:
            name: Key inside this table.
            default: Value when absent; omit (None) to make the key required.
            min_value: Lower bound, inclusive unless ``min_exclusive``.
            max_value: Upper bound, inclusive.
            min_exclusive: Make ``min_value`` a strict bound.
        """
        value = self._get(name, _REQUIRED if default is None else default)
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.error(name, f"must be a number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise self.error(name, f"must be finite, got {value}")
        if min_value is not None:
            if min_exclusive and value <= min_value:
                raise self.error(name, f"must be > {min_value:g}, got {value:g}")
            if not min_exclusive and value < min_value:
                raise self.error(name, f"must be >= {min_value:g}, got {value:g}")
        if max_value is not None and value > max_value:
            raise self.error(name, f"must be <= {max_value:g}, got {value:g}")
        return value

    def optional_number(self, name: str, **bounds: Any) -> float | None:
        """Like :meth:`number` but returns None when the key is absent."""
        if not self.has(name):
            self._read.add(name)
            return None
        return self.number(name, **bounds)

    def string(self, name: str, default: str | None = None, *, choices: Iterable[str] = ()) -> str:
        """A string, optionally restricted to ``choices``."""
        value = self._get(name, _REQUIRED if default is None else default)
        if not isinstance(value, str):
            raise self.error(name, f"must be a string, got {value!r}")
        allowed = tuple(choices)
        if allowed and value not in allowed:
            raise self.error(name, f"must be one of {', '.join(allowed)}; got '{value}'")
        return value

    def boolean(self, name: str, default: bool | None = None) -> bool:
        """A boolean."""
        value = self._get(name, _REQUIRED if default is None else default)
        if not isinstance(value, bool):
            raise self.error(name, f"must be true or false, got {value!r}")
        return value

    def strings(self, name: str, default: list[str] | None = None) -> list[str]:
        """A list of strings."""
        value = self._get(name, _REQUIRED if default is None else default)
        if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
            raise self.error(name, f"must be a list of strings, got {value!r}")
        return list(value)

    def vector(
        self, name: str, length: int, default: list[float] | None = None
    ) -> tuple[float, ...]:
        """A list of ``length`` finite numbers."""
        value = self._get(name, _REQUIRED if default is None else default)
        ok = isinstance(value, list) and len(value) == length
        ok = ok and all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)
        if not ok or not all(math.isfinite(v) for v in value):
            raise self.error(name, f"must be a list of {length} finite numbers, got {value!r}")
        return tuple(float(v) for v in value)

    def raw(self, name: str, default: Any = None) -> Any:
        """The value as parsed, unvalidated (for tables of names -> values)."""
        return self._get(name, _REQUIRED if default is None else default)

    def reject_unknown(self) -> None:
        """Fail on keys that were never read: they are typos or unsupported options."""
        unknown = sorted(set(self._data) - self._read)
        if unknown:
            raise self.error(
                unknown[0], "unknown key (check the spelling; see docs for the schema)"
            )


_REQUIRED = object()
