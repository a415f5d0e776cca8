import fnmatch
import tomllib
from pathlib import Path

import pytest

from hri_env import resources
from hri_env.cell import load_cell
from hri_env.policies.spec import available_policies, load_policy_spec

REPO = Path(__file__).resolve().parents[1]
PACKAGE_DATA = tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))["tool"][
    "setuptools"
]["package-data"]["hri_env"]


def test_checkout_resolves_to_the_top_level_folders():
    assert resources.CELL_DIR == REPO / "assets" / "cells"
    assert resources.URDF_DIR == REPO / "assets" / "urdf"
    assert resources.POLICY_DIR == REPO / "policies"
    assert resources.DEFAULT_CELL_PATH.is_file()
    assert resources.DEFAULT_URDF_PATH.is_file()


@pytest.mark.parametrize("top", ["assets", "policies"])
def test_every_file_of_the_shipped_folders_is_in_the_wheel_globs(top):
    files = [p for p in (REPO / top).rglob("*") if p.is_file()]
    assert files
    for path in files:
        name = f"_data/{path.relative_to(REPO).as_posix()}"
        assert any(fnmatch.fnmatch(name, glob) for glob in PACKAGE_DATA), (
            f"{name} would not ship: add it to [tool.setuptools.package-data]"
        )


@pytest.mark.parametrize("cell_path", sorted(resources.CELL_DIR.glob("*.toml")))
def test_shipped_cells_name_a_shipped_urdf(cell_path):
    cell = load_cell(cell_path)
    assert cell.robot.urdf_path == resources.DEFAULT_URDF_PATH


def test_policy_names_are_the_shipped_files():
    names = available_policies()
    assert names == tuple(sorted(p.stem for p in (REPO / "policies").glob("*.toml")))
    assert {"full", "reduced", "scenario4"} <= set(names)
    assert load_policy_spec("scenario4").path == REPO / "policies" / "scenario4.toml"
