"""Machine-readable output stays pure: no import prints, PyBullet's banner is silenced."""

import json
import os
import subprocess
import sys
from pathlib import Path

CLI = Path(sys.executable).with_name("hri-env")


def _run(args: list[str], timeout_s: float = 120) -> subprocess.CompletedProcess:
    out = subprocess.run(args, capture_output=True, text=True, timeout=timeout_s, check=False)
    assert out.returncode == 0, out.stderr
    return out


def test_simulate_json_stdout_is_one_json_object():
    document = json.loads(_run([str(CLI), "simulate", "--cycles", "1", "--json"]).stdout)
    assert document["cycles"] == 1 and document["finished"] is True


def test_thresholds_json_stdout_is_one_json_object():
    document = json.loads(_run([str(CLI), "thresholds", "--format", "json"]).stdout)
    assert document["stopping_model"] == "average_speed"


def test_pybullet_prints_a_banner_that_our_import_silences():
    bare = _run([sys.executable, "-c", "import pybullet"])
    assert "pybullet build time" in bare.stdout + bare.stderr  # why hri_env.sim.bullet exists
    ours = _run([sys.executable, "-c", "import hri_env.sim.world, hri_env.sim.render"])
    assert (ours.stdout, ours.stderr) == ("", "")


def test_silenced_output_drops_buffered_c_output_and_raw_writes():
    script = (
        "import ctypes, os, sys\n"
        "from hri_env.sim.bullet import silenced_output\n"
        "print('before', flush=True)\n"
        "with silenced_output():\n"
        "    ctypes.CDLL(None).printf(b'from C stdio\\n')\n"
        "    os.write(1, b'raw stdout\\n')\n"
        "    os.write(2, b'raw stderr\\n')\n"
        "    print('python stdout')\n"
        "print('after')\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "PYTHONUNBUFFERED"}  # block-buffered
    out = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, env=env, timeout=60
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout == "before\nafter\n"
    assert out.stderr == ""


def test_importing_every_module_prints_nothing():
    script = (
        "import importlib, pkgutil, hri_env\n"
        "names = [m.name for m in pkgutil.walk_packages(hri_env.__path__, 'hri_env.')]\n"
        "for name in names:\n"
        "    importlib.import_module(name)\n"
        "assert 'hri_env.sim.world' in names and 'hri_env.commands.speed' in names, names\n"
    )
    out = _run([sys.executable, "-c", script])
    assert (out.stdout, out.stderr) == ("", "")
