"""``hri-env benchmark``: argument errors (exit 2), failed runs (exit 1), a tiny real run."""

from __future__ import annotations

import argparse
import csv
import json
import re

import pytest

import hri_env
from hri_env.bench.runner import BenchmarkConfig, run_benchmark
from hri_env.commands import benchmark

needs_env = pytest.mark.skipif(
    not hasattr(hri_env, "ENV_IDS"), reason="the Gymnasium environments are not registered yet"
)


def parse(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="hri-env benchmark")
    benchmark.add_arguments(parser)
    return parser.parse_args(list(argv))


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--seeds", "0"], "--seeds: must be an integer >= 1, got 0"),
        (["--jobs", "0"], "--jobs: must be an integer >= 1, got 0"),
        (["--jobs", "two"], "--jobs: must be an integer >= 1, got 'two'"),
        (["--cycles", "-3"], "--cycles: must be an integer >= 1, got -3"),
        (["--sensor", "lidar"], "--sensor: 'lidar' is neither a sensor preset"),
    ],
)
def test_bad_numbers_and_choices_exit_2(argv, message, capsys):
    with pytest.raises(SystemExit) as exc:
        parse(*argv)
    assert exc.value.code == 2
    assert message in capsys.readouterr().err


def test_defaults():
    args = parse()
    assert args.policies == "full,reduced,scenario1,scenario2,scenario3,scenario4,scenario5"
    assert (args.seeds, args.cycles, args.operator, args.sensor) == (
        3,
        20,
        "replace_object",
        "nominal",
    )
    assert args.jobs is None and args.cell is None and args.backend == "process"


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--policies", "full,nope"], "unknown policy 'nope'; available: full, reduced"),
        (["--policies", "full,,reduced"], "comma-separated list"),
        (["--policies", "full,full"], "policy 'full' is given twice"),
        (["--operator", "dancer"], "unknown operator 'dancer'; choose one of replace_object"),
        (["--cell", "missing.toml"], "missing.toml: key '<file>': file not found"),
    ],
)
def test_bad_policies_operator_or_cell_exit_2_before_running(argv, message, tmp_path, capsys):
    out = tmp_path / "out"
    assert benchmark.run(parse(*argv, "--out", str(out))) == 2
    err = capsys.readouterr().err
    assert err.startswith("hri-env benchmark: error: ") and message in err
    assert not out.exists()


def test_failing_runs_in_the_pool_are_reported_not_hung():
    config = BenchmarkConfig(policies=("nope", "also_nope"), seeds=(0, 1), jobs=2)
    seen = []
    outcome = run_benchmark(config, progress=False, on_result=seen.append)
    assert not outcome.records and len(seen) == 4
    assert [(f.policy, f.seed) for f in outcome.failures] == [
        ("nope", 0),
        ("nope", 1),
        ("also_nope", 0),
        ("also_nope", 1),
    ]
    assert "unknown policy 'nope'" in outcome.failures[0].error


def test_a_broken_operator_recording_fails_before_any_run(tmp_path, capsys):
    recording = tmp_path / "broken.json"
    recording.write_text("not a recording")
    out = tmp_path / "out"
    argv = [
        "--policies",
        "full",
        "--seeds",
        "1",
        "--cycles",
        "1",
        "--jobs",
        "1",
        "--operator",
        str(recording),
        "--out",
        str(out),
    ]
    assert benchmark.run(parse(*argv)) == 2
    err = capsys.readouterr().err
    assert err.startswith("hri-env benchmark: error:") and "broken.json" in err
    assert not (out / "results.json").exists()


@needs_env
def test_tiny_real_benchmark(tmp_path, capsys):
    out = tmp_path / "out"
    argv = [
        "--policies",
        "full,scenario4",
        "--seeds",
        "2",
        "--cycles",
        "1",
        "--jobs",
        "1",
        "--out",
        str(out),
        "--videos",
        "--video-size",
        "64x48",
        "--video-stride",
        "40",
        "--html",
    ]
    assert benchmark.run(parse(*argv)) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("policy") and len(lines) == 4
    assert max(len(line) for line in lines) <= 120  # a 120-column terminal, head and clamps in
    header = re.split(r"\s{2,}", lines[0])
    for line in lines[2:]:
        cells = dict(zip(header, re.split(r"\s{2,}", line), strict=True))
        for count in ("viol events", "unsafe"):  # an integer, or mean ± std of integers
            assert re.fullmatch(r"\d+|\d+\.\d ± \d+\.\d", cells[count]), cells[count]
    names = sorted(p.name for p in out.iterdir())
    assert names == [
        "pareto.png",
        "report.html",
        "results.csv",
        "results.json",
        "results.md",
        "task_time.png",
        "timeline_full_seed0.png",
        "timeline_full_seed1.png",
        "timeline_scenario4_seed0.png",
        "timeline_scenario4_seed1.png",
        "timelines.json",
        "worst_full.gif",
        "worst_scenario4.gif",
    ]
    page = (out / "report.html").read_text()
    assert page.count('<img src="data:image/gif;base64,') == 2  # the worst runs' videos
    assert "No video in this folder" not in page
    data = json.loads((out / "results.json").read_text())
    assert data["config"]["cycles"] == 1 and data["config"]["seeds"] == [0, 1]
    assert data["config"]["machine"]["cpu_count"] >= 1
    runs = {r["policy"]: r for r in data["results"] if r["seed"] == 0}
    assert set(runs) == {"full", "scenario4"}
    for run in runs.values():
        assert run["cycles"] == 1 and run["completed"] and run["task_time_s"] > 0
        assert run["time_stopped_s"] + run["time_reduced_s"] + run["time_full_s"] == (
            pytest.approx(run["task_time_s"])
        )
    # the full-speed baseline never slows down, so no rule policy is faster
    assert runs["scenario4"]["task_time_s"] >= runs["full"]["task_time_s"] - 1e-9
    assert data["summary"]["scenario4"]["task_time_ratio"]["mean"] >= 1.0 - 1e-9
    assert len(list(csv.DictReader((out / "results.csv").open()))) == 4
    timelines = json.loads((out / "timelines.json").read_text())
    assert [(t["policy"], t["seed"]) for t in timelines] == [
        ("full", 0),
        ("full", 1),
        ("scenario4", 0),
        ("scenario4", 1),
    ]
    assert set(timelines[0]["regime"]) == {"full"}
    assert len(timelines[0]["violation"]) == len(timelines[0]["time_s"])


def test_timeline_seeds_option():
    assert parse().timeline_seeds is None  # all
    assert parse("--timeline-seeds", "2,0,2").timeline_seeds == (2, 0)
    assert benchmark._timeline_seeds(None, (0, 1, 2)) == {0, 1, 2}
    assert benchmark._timeline_seeds((1,), (0, 1, 2)) == {1}


@pytest.mark.parametrize("text", ["", "one", "1,,2", "-1", "1.5"])
def test_bad_timeline_seeds_exit_2(text, capsys):
    with pytest.raises(SystemExit) as exc:
        parse("--timeline-seeds", text)
    assert exc.value.code == 2
    assert "--timeline-seeds: must be 'all' or a comma-separated list" in capsys.readouterr().err


def test_timeline_seeds_that_do_not_run_exit_2_before_running(tmp_path, capsys):
    out = tmp_path / "out"
    argv = ["--seeds", "2", "--timeline-seeds", "1,5", "--out", str(out)]
    assert benchmark.run(parse(*argv)) == 2
    assert "--timeline-seeds 5: not among the seeds run (0..1)" in capsys.readouterr().err
    assert not out.exists()


def test_results_record_the_judges_reaction_time_of_the_sensor(tmp_path):
    from hri_env.commands import benchmark

    out = tmp_path / "out"
    args = ["--policies", "full", "--seeds", "1", "--cycles", "1", "--sensor", "perfect"]
    assert benchmark.run(parse(*args, "--out", str(out))) == 0
    config = json.loads((out / "results.json").read_text())["config"]
    assert config["judge_reaction_time_s"] == pytest.approx(1 / 30)  # no latency, one frame


def test_seed_list_and_seeds_exclude_each_other(capsys):
    with pytest.raises(SystemExit) as exc:
        parse("--seeds", "2", "--seed-list", "3-4")
    assert exc.value.code == 2
    assert "not allowed with argument --seeds" in capsys.readouterr().err
    assert parse("--seed-list", "10-11,20").seed_list == (10, 11, 20)


def test_timeline_seeds_outside_a_seed_list_name_the_list(tmp_path, capsys):
    argv = ["--seed-list", "3,7", "--timeline-seeds", "5", "--out", str(tmp_path / "out")]
    assert benchmark.run(parse(*argv)) == 2
    assert "--timeline-seeds 5: not among the seeds run (3,7)" in capsys.readouterr().err


@needs_env
def test_a_seed_list_runs_the_same_episodes_as_those_seeds_of_a_count(tmp_path):
    """Held-out seeds for choosing a model: seed 1 alone is seed 1 of ``--seeds 2``."""
    common = ["--policies", "scenario5", "--cycles", "1", "--jobs", "1"]
    listed, counted = tmp_path / "listed", tmp_path / "counted"
    assert benchmark.run(parse(*common, "--seed-list", "1", "--out", str(listed))) == 0
    assert benchmark.run(parse(*common, "--seeds", "2", "--out", str(counted))) == 0
    one = json.loads((listed / "results.json").read_text())
    two = json.loads((counted / "results.json").read_text())
    assert one["config"]["seeds"] == [1]
    (run,) = one["results"]
    same = next(r for r in two["results"] if r["seed"] == 1)
    assert {**run, "wall_time_s": None} == {**same, "wall_time_s": None}
    assert sorted(p.name for p in listed.glob("timeline_*.png")) == ["timeline_scenario5_seed1.png"]


def test_a_sweep_runs_each_policy_with_the_key_at_every_value(tmp_path):
    from hri_env.commands.benchmark import swept

    names = swept(("full", "scenario5", "ssm_dynamic", "oracle"), ("stage_factor", (0.5, 1.0)))
    assert names == (
        "full",
        "scenario5[stage_factor=0.5]",
        "scenario5[stage_factor=1]",
        "ssm_dynamic",
        "oracle",
    )
    with pytest.raises(ValueError, match="none of the policies has it"):
        swept(("full", "oracle"), ("stage_factor", (0.5, 1.0)))
    out = tmp_path / "out"
    argv = ["--policies", "full,scenario5", "--sweep", "stage_factor=0.5:1.5:2", "--seeds", "1"]
    argv += ["--cycles", "1", "--jobs", "1", "--out", str(out)]
    assert benchmark.run(parse(*argv)) == 0
    data = json.loads((out / "results.json").read_text())
    assert data["config"]["policies"] == [
        "full",
        "scenario5[stage_factor=0.5]",
        "scenario5[stage_factor=1.5]",
    ]
    assert (out / "pareto.png").is_file()
    with pytest.raises(SystemExit):
        parse("--sweep", "stage_factor=1:2")  # no N
