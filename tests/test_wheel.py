"""The wheel works on its own: built from the tracked files, installed into a new venv.

Runs after ``make test`` in CI (.ci/run). It costs about a minute on 2 cores, most of
it installing the dependencies (from pip's cache / local indexes) into the new venv.
"""

import csv
import io
import json
import os
import re
import shutil
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SETUPTOOLS_WARNING = re.compile(r"\b\w+Warning\b")
"""A Python warning class in the build log (pip's own ``WARNING:`` lines do not match)."""

pytestmark = pytest.mark.expensive


def _run(args: list[str | Path], cwd: Path, timeout_s: float) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env["MPLBACKEND"] = "Agg"
    out = subprocess.run(
        [str(a) for a in args],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout_s,
        check=False,
    )
    assert out.returncode == 0, f"{args} failed:\n{out.stdout[-4000:]}\n{out.stderr[-4000:]}"
    return out


def _tracked_copy(dst: Path) -> Path:
    """The files git tracks (plus new, not ignored ones), symlinks kept, without build debris."""
    listing = _run(
        ["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"], REPO, 60
    ).stdout
    for name in filter(None, listing.split("\0")):
        src = REPO / name
        if not src.exists() and not src.is_symlink():
            continue  # deleted in the working tree
        target = dst / name
        target.parent.mkdir(parents=True, exist_ok=True)
        if src.is_symlink():
            target.symlink_to(os.readlink(src))
        else:
            shutil.copy2(src, target)
    return dst


@pytest.fixture(scope="module")
def installed(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path | float]:
    """Build the wheel, install it with its dependencies into a new venv; phase times."""
    root = tmp_path_factory.mktemp("wheel")
    times: dict[str, float] = {}
    start = time.perf_counter()
    source = _tracked_copy(root / "src")
    dist = root / "dist"
    build = _run(
        [sys.executable, "-m", "pip", "wheel", "-v", "--no-deps", "-w", dist, source], root, 300
    )
    times["build_s"] = time.perf_counter() - start
    start = time.perf_counter()
    venv = root / "venv"
    _run([sys.executable, "-m", "venv", venv], root, 120)
    (wheel,) = dist.glob("hri_env-*.whl")
    _run([venv / "bin" / "pip", "install", "-c", REPO / "constraints.txt", wheel], root, 900)
    times["install_s"] = time.perf_counter() - start
    work = root / "work"
    work.mkdir()
    print(f"wheel test phases: {times}")
    return {"wheel": wheel, "venv": venv, "work": work, "build_log": build.stdout + build.stderr}


def test_the_build_prints_no_warning_of_ours(installed):
    assert not SETUPTOOLS_WARNING.findall(installed["build_log"]), [
        line for line in installed["build_log"].splitlines() if SETUPTOOLS_WARNING.search(line)
    ]


def test_the_wheel_carries_every_shipped_file(installed):
    with zipfile.ZipFile(installed["wheel"]) as wheel:
        names = set(wheel.namelist())
    for top in ("assets", "policies"):
        for path in (REPO / top).rglob("*"):
            if path.is_file():
                assert f"hri_env/_data/{path.relative_to(REPO).as_posix()}" in names


def test_the_installed_package_is_the_one_imported(installed):
    python = installed["venv"] / "bin" / "python"
    code = "import hri_env.resources as r; print(r.__file__); print(r.DEFAULT_CELL_PATH)"
    module, cell = _run([python, "-c", code], installed["work"], 60).stdout.split()
    assert Path(module).is_relative_to(installed["venv"])
    assert Path(cell).is_relative_to(installed["venv"]) and Path(cell).is_file()


def test_thresholds_runs_from_the_installed_wheel(installed):
    cli = installed["venv"] / "bin" / "hri-env"
    table = _run([cli, "thresholds"], installed["work"], 120).stdout
    assert "Threshold derivation for" in table and "scenario4" in table
    document = json.loads(
        _run([cli, "thresholds", "--format", "json"], installed["work"], 120).stdout
    )
    assert Path(document["cell"]).is_relative_to(installed["venv"])


def test_benchmark_runs_from_the_installed_wheel(installed):
    cli = installed["venv"] / "bin" / "hri-env"
    out = installed["work"] / "bench"
    args = ["benchmark", "--cycles", "1", "--seeds", "1", "--policies", "full,scenario4"]
    _run([cli, *args, "--out", out], installed["work"], 300)
    results = json.loads((out / "results.json").read_text(encoding="utf-8"))
    assert {r["policy"] for r in results["results"]} == {"full", "scenario4"}
    assert not results["failures"]
    rows = list(csv.DictReader(io.StringIO((out / "results.csv").read_text(encoding="utf-8"))))
    assert sorted(r["policy"] for r in rows) == ["full", "scenario4"]
    assert json.loads((out / "timelines.json").read_text(encoding="utf-8"))
    assert "scenario4" in (out / "results.md").read_text(encoding="utf-8")
    for png in ("task_time.png", "timeline_full_seed0.png", "timeline_scenario4_seed0.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
