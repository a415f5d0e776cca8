"""The benchmark on Ray: the same rows as the process pool, failures, loopback only."""

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hri_env.bench.ray_backend import RayBackend, is_local
from hri_env.bench.runner import BenchmarkConfig, run_benchmark

pytestmark = pytest.mark.extras  # a local Ray cluster per module: make test-extras

if importlib.util.find_spec("ray") is None:  # not importorskip: Ray must be imported by hri_env
    pytest.skip("needs the [ray] extra", allow_module_level=True)

TINY = {"policies": ("scenario4", "full"), "seeds": (0, 1), "cycles": 1, "sensor": "perfect"}


def rows(outcome):
    return [{k: v for k, v in r.as_dict().items() if k != "wall_time_s"} for r in outcome.records]


def test_ray_gives_the_rows_and_timelines_of_the_process_pool(local_ray):
    inline = run_benchmark(BenchmarkConfig(**TINY, jobs=1), progress=False)
    on_ray = run_benchmark(BenchmarkConfig(**TINY, jobs=2), progress=False, backend=RayBackend())
    assert not inline.failures and not on_ray.failures
    assert [(r.policy, r.seed) for r in on_ray.records] == [
        ("scenario4", 0),
        ("scenario4", 1),
        ("full", 0),
        ("full", 1),
    ]
    assert rows(on_ray) == rows(inline)
    for a, b in zip(inline.timelines, on_ray.timelines, strict=True):
        np.testing.assert_array_equal(a.time_s, b.time_s)
        np.testing.assert_array_equal(a.distance_m, b.distance_m)
        np.testing.assert_array_equal(a.regime, b.regime)


def test_failing_runs_on_ray_are_reported_not_hung(local_ray):
    config = BenchmarkConfig(policies=("nope",), seeds=(0, 1, 2), jobs=2)
    outcome = run_benchmark(config, progress=False, backend=RayBackend())
    assert not outcome.records
    assert [(f.policy, f.seed) for f in outcome.failures] == [("nope", 0), ("nope", 1), ("nope", 2)]
    assert "unknown policy 'nope'" in outcome.failures[0].error


def _descendants(root: int) -> set[int]:
    parents = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        parents[int(stat.parent.name)] = int(fields[1])
    found, frontier = set(), {root}
    while frontier:
        frontier = {pid for pid, ppid in parents.items() if ppid in frontier} - found
        found |= frontier
    return found


def _listening(pids: set[int]) -> list[str]:
    """Local addresses of the TCP and UDP sockets the processes listen or bind on."""
    inodes = set()
    for pid in pids:
        for fd in Path(f"/proc/{pid}/fd").glob("*"):
            try:
                target = os.readlink(fd)
            except OSError:
                continue
            if target.startswith("socket:["):
                inodes.add(target[8:-1])
    addresses = []
    for table in ("tcp", "tcp6", "udp", "udp6"):
        for line in Path(f"/proc/net/{table}").read_text().splitlines()[1:]:
            fields = line.split()
            listening = fields[3] == "0A" or table.startswith("udp")
            if listening and fields[9] in inodes:
                addresses.append(fields[1].split(":")[0])
    return addresses


def test_the_local_ray_listens_on_loopback_only(local_ray):
    assert local_ray.util.get_node_ip_address() == "127.0.0.1"
    assert local_ray.get_runtime_context().gcs_address.startswith("127.0.0.1:")
    addresses = _listening(_descendants(os.getpid()))
    assert addresses, "found no socket of Ray's processes"
    # 127.0.0.1 as /proc writes it: 0100007F (IPv4) or ::ffff:127.0.0.1 (IPv6)
    loopback = {"0100007F", "0000000000000000FFFF00000100007F"}
    assert set(addresses) <= loopback, addresses


def test_is_local():
    assert is_local(None) and is_local("127.0.0.1:6379") and is_local("localhost:6379")
    assert is_local("ray://127.0.0.2:10001") and not is_local("10.1.2.3:6379")


def test_the_command_runs_a_sweep_on_a_cluster_given_by_address(local_ray, tmp_path):
    address = local_ray.get_runtime_context().gcs_address
    out = tmp_path / "out"
    argv = ["--policies", "scenario5", "--episodes", "2", "--cycles", "1", "--sensor", "perfect",
            "--backend", "ray", "--address", address, "--out", str(out)]  # fmt: skip
    done = subprocess.run(
        [sys.executable, "-m", "hri_env.cli", "benchmark", *argv],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    results = json.loads((out / "results.json").read_text())
    assert results["config"]["backend"] == "ray" and results["config"]["address"] == address
    assert results["config"]["jobs"] == 2  # the cluster's CPUs
    assert [(r["policy"], r["seed"]) for r in results["results"]] == [
        ("scenario5", 0),
        ("scenario5", 1),
    ]
    assert (out / "runs.jsonl").read_text().count("\n") == 2
