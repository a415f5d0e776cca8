"""``hri-env benchmark --episodes``: a sweep killed midway resumes without redoing a run."""

import json
import signal
import subprocess
import sys
import time

from hri_env.bench.journal import FILE_NAME
from hri_env.commands import benchmark
from tests.test_benchmark_cli import parse

GRID = ["--policies", "scenario4,scenario5", "--cycles", "1", "--sensor", "perfect", "--jobs", "1"]


def without_wall_time(rows: list[dict]) -> list[dict]:
    return [{k: v for k, v in row.items() if k != "wall_time_s"} for row in rows]


def test_an_interrupted_sweep_resumes_and_equals_an_uninterrupted_run(tmp_path, capsys):
    out = tmp_path / "sweep"
    journal = out / FILE_NAME
    argv = [*GRID, "--episodes", "2", "--out", str(out)]
    # 40 runs, interrupted after the first: it cannot have finished however loaded the
    # machine is; the 2-episode sweep started next takes seeds 0 and 1 from its journal.
    process = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "hri_env.cli",
            "benchmark",
            *GRID,
            "--episodes",
            "20",
            "--out",
            str(out),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        # A test run started in the background of a shell inherits SIGINT ignored, and so
        # would the sweep: give it the default, as in a terminal.
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    try:
        end = time.monotonic() + 120.0
        while time.monotonic() < end and process.poll() is None:
            if journal.is_file() and journal.read_text().count("\n") >= 1:
                break
            time.sleep(0.05)
        process.send_signal(signal.SIGINT)
        _, err = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
    assert process.returncode == 130, err
    before = journal.read_text().splitlines()
    assert 1 <= len(before) < 40, "the sweep was not interrupted midway"
    partial = json.loads((out / "results.json").read_text())
    assert partial["config"]["interrupted"] is True
    assert len(partial["results"]) == len(before)

    def run_of(line: str) -> tuple[str, int]:
        key = json.loads(line)["key"]
        return key["policy"], key["seed"]

    grid = {(policy, seed) for policy in ("scenario4", "scenario5") for seed in (0, 1)}
    done = grid & {run_of(line) for line in before}
    assert benchmark.run(parse(*argv)) == 0
    assert f"resuming: {len(done)} finished runs" in capsys.readouterr().err
    after = journal.read_text().splitlines()
    assert after[: len(before)] == before  # appended, never rewritten
    new = [run_of(line) for line in after[len(before) :]]
    assert sorted(new) == sorted(grid - done)  # what was missing, and no finished run again
    resumed = json.loads((out / "results.json").read_text())
    assert resumed["config"]["resumed_runs"] == len(done)

    whole = tmp_path / "whole"
    assert benchmark.run(parse(*GRID, "--seeds", "2", "--out", str(whole))) == 0
    uninterrupted = json.loads((whole / "results.json").read_text())
    assert without_wall_time(resumed["results"]) == without_wall_time(uninterrupted["results"])
    assert resumed["summary"] == uninterrupted["summary"]
    assert not (whole / FILE_NAME).exists()  # --seeds runs are not a sweep
