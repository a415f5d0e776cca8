"""Sensor files (TOML): a :class:`~hri_env.perception.sensor.SensorConfig` by its fields.

A sensor is named by a *sensor spec*: a preset (:data:`~hri_env.presets.SENSOR_PRESETS`:
``perfect`` and ``nominal`` are :meth:`SensorConfig.perfect` and
:meth:`SensorConfig.nominal`, the degraded ones are files shipped in
``assets/sensors/``) or the path of a sensor file. A sensor file's top-level keys are
``SensorConfig`` fields; a key not given keeps the nominal value, so an empty file is
the nominal sensor::

    # a slower, less reliable pose estimator; the rest nominal
    dropout_probability = 0.2
    latency_s = 0.1

    [base_confidence]           # by COCO-18 keypoint name; names not given: nominal
    r_wrist = 0.7

``frame_rate_hz`` is not a key: the simulation's frame rate (one env step per frame)
sets it. Every bad value raises :class:`~hri_env.config.ConfigError` naming the file and
the key; an unknown key's message lists the allowed ones.

Example:
    >>> config = parse_sensor_data({"dropout_probability": 0.9}, "x.toml")
    >>> config == replace(SensorConfig.nominal(), dropout_probability=0.9)
    True
    >>> parse_sensor_data(sensor_fields(config), "x.toml") == config
    True
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import fields, replace
from pathlib import Path
from typing import Any, Final

from hri_env.cell.tables import check_keys
from hri_env.config import ConfigError, Table, read_toml
from hri_env.keypoints import COCO18
from hri_env.perception.sensor import SensorConfig
from hri_env.presets import SENSOR_PRESETS
from hri_env.resources import SENSOR_DIR

BUILT_IN: Final[dict[str, SensorConfig]] = {
    "perfect": SensorConfig.perfect(),
    "nominal": SensorConfig.nominal(),
}
"""The presets defined in code; the other presets are ``SENSOR_DIR/<name>.toml``."""

SET_BY_SIMULATION: Final[tuple[str, ...]] = ("frame_rate_hz",)
"""``SensorConfig`` fields a sensor file may not set (the simulation's frame rate)."""

SENSOR_FILE_KEYS: Final[tuple[str, ...]] = tuple(
    f.name for f in fields(SensorConfig) if f.name not in SET_BY_SIMULATION
)
"""The keys of a sensor file, in ``SensorConfig``'s order."""

_BOOL_KEYS: Final = frozenset(
    f.name for f in fields(SensorConfig) if isinstance(getattr(SensorConfig(), f.name), bool)
)


def parse_sensor_data(data: Mapping[str, Any], path: str | Path = "<memory>") -> SensorConfig:
    """The sensor of a parsed sensor file: its keys over the nominal sensor.

    Args:
        data: The parsed TOML.
        path: Its name, for messages.

    Raises:
        ConfigError: For an unknown key (the message lists the allowed ones), a value of
            the wrong type or out of range, naming ``path`` and the key.
    """
    for name in SET_BY_SIMULATION:
        if name in data:
            raise ConfigError(
                path,
                name,
                "is set by the simulation (one env step per frame: the env's frame_rate_hz), "
                "not by a sensor file",
            )
    check_keys(data, path, "", SENSOR_FILE_KEYS)
    root = Table(data, path)
    nominal = SensorConfig.nominal()
    changes: dict[str, Any] = {}
    for name in SENSOR_FILE_KEYS:
        if not root.has(name):
            continue
        if name == "base_confidence":
            changes[name] = _base_confidence(root, nominal.base_confidence)
            continue
        value = root.raw(name)
        if name not in _BOOL_KEYS and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)  # TOML's 0 is a float field's 0.0
        try:
            replace(nominal, **{name: value})  # SensorConfig's own check, one field at a time
        except ValueError as exc:
            message = str(exc).removeprefix(f"SensorConfig.{name} ")
            raise root.error(name, message) from None
        changes[name] = value
    return replace(nominal, **changes)


def _base_confidence(root: Table, nominal: tuple[float, ...]) -> tuple[float, ...]:
    """``[base_confidence]``: a table by COCO-18 keypoint name, over the nominal values."""
    if not isinstance(root.raw("base_confidence"), Mapping):
        raise root.error(
            "base_confidence",
            "must be a table by COCO-18 keypoint name ([base_confidence] with r_wrist = 0.7, "
            f"...), got {root.raw('base_confidence')!r}",
        )
    table = root.table("base_confidence")
    check_keys(root.raw("base_confidence"), root.path, table.prefix, COCO18)
    return tuple(
        table.number(name, nominal[i], min_value=0.0, max_value=1.0)
        for i, name in enumerate(COCO18)
    )


def load_sensor_file(path: str | Path) -> SensorConfig:
    """Read and validate a sensor file.

    Raises:
        ConfigError: For a missing or unreadable file or an invalid key, naming both.
    """
    return parse_sensor_data(read_toml(path), path)


def sensor_fields(config: SensorConfig) -> dict[str, Any]:
    """``config`` as the keys of a sensor file (``base_confidence`` as a table by name).

    Written as TOML it is a sensor file of the same sensor (at any frame rate); the
    benchmark records it as ``sensor_model``.
    """
    data: dict[str, Any] = {
        name: getattr(config, name)
        for name in SENSOR_FILE_KEYS
        if getattr(config, name) is not None  # TOML has no null: left out is never
    }
    data["base_confidence"] = dict(zip(COCO18, config.base_confidence, strict=True))
    return data


def is_preset(spec: str) -> bool:
    """Whether ``spec`` names a preset (else it is the path of a sensor file)."""
    return spec in SENSOR_PRESETS


def preset_path(name: str) -> Path | None:
    """The shipped file of a preset; None for the presets defined in code."""
    return None if name in BUILT_IN else SENSOR_DIR / f"{name}.toml"


def sensor_model(spec: str | SensorConfig) -> SensorConfig:
    """The sensor a spec names: a preset, the path of a sensor file, or a ``SensorConfig``.

    Raises:
        ValueError: For a string that is neither a preset nor an existing file.
        ConfigError: For an invalid sensor file (a ``ValueError`` too).
    """
    if isinstance(spec, SensorConfig):
        return spec
    if not isinstance(spec, str):
        raise ValueError(f"a sensor must be a preset name or a file path, got {spec!r}")
    if spec in BUILT_IN:
        return BUILT_IN[spec]
    path = preset_path(spec) if is_preset(spec) else Path(spec)
    if path is None or not path.is_file():
        raise ValueError(
            f"unknown sensor {spec!r}: expected a preset ({', '.join(SENSOR_PRESETS)}) "
            "or the path of a sensor file (TOML)"
        )
    return load_sensor_file(path)


__all__ = [
    "BUILT_IN",
    "SENSOR_FILE_KEYS",
    "is_preset",
    "load_sensor_file",
    "parse_sensor_data",
    "preset_path",
    "sensor_fields",
    "sensor_model",
]
