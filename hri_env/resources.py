"""Where the files shipped with the package are: cells, URDFs, sensors and policy files.

The repository keeps them at its top (``assets/``, ``policies/``);
``hri_env/_data/`` holds a symlink to each, and the wheel carries copies in
their place (``[tool.setuptools.package-data]``). Both are found through
:func:`importlib.resources.files`, so an editable checkout and an installed
wheel resolve the same names. Paths are resolved (symlinks followed), so in a
checkout they name the files under ``assets/`` and ``policies/`` themselves.
Cell files name their URDF relative to themselves (``../urdf/iiwa7.urdf``),
which holds in both layouts.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path


def _data_root() -> Path:
    root = files("hri_env") / "_data"
    if not isinstance(root, Path):
        raise RuntimeError(
            f"hri_env must be installed as files on disk (found {root!r}): "
            "pinocchio and PyBullet read the URDFs by path"
        )
    return root


def _shipped(*parts: str) -> Path:
    """The resolved path of a shipped folder; FileNotFoundError names it when missing."""
    return _data_root().joinpath(*parts).resolve(strict=True)


CELL_DIR: Path = _shipped("assets", "cells")
"""Shipped cell files (``*.toml``)."""

URDF_DIR: Path = _shipped("assets", "urdf")
"""Shipped URDFs: robot, table, object, camera mount."""

SENSOR_DIR: Path = _shipped("assets", "sensors")
"""Shipped sensor files (``*.toml``): the degraded sensor presets."""

POLICY_DIR: Path = _shipped("policies")
"""Shipped policy files (``*.toml``); bare policy names are looked up here."""

DEFAULT_CELL_PATH: Path = CELL_DIR / "paper.toml"
"""The method's cell, the default everywhere."""

DEFAULT_URDF_PATH: Path = URDF_DIR / "iiwa7.urdf"
"""The robot (iiwa 7 R800) URDF."""
