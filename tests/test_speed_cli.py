"""``hri-env speed``: tiny settings give sane JSON; the profile; argument errors."""

from __future__ import annotations

import argparse
import json
import os
import pstats

import pytest

from hri_env.bench.vector_speed import STAGES
from hri_env.commands import speed


def parse(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="hri-env speed")
    speed.add_arguments(parser)
    return parser.parse_args(list(argv))


def test_tiny_run_gives_sane_json(tmp_path, capsys):
    before = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else None
    profile = tmp_path / "run.prof"
    args = parse("--cycles", "1", "--repeats", "1", "--json", "--profile", str(profile))
    assert speed.run(args) == 0
    captured = capsys.readouterr()
    data = json.loads(captured.out)
    assert (data["cycles"], data["repeats"], data["profile"]) == (1, 1, str(profile))
    assert data["pinned_cpu"] is None
    for part in ("simulation", "baseline", "env"):
        measured = data[part]
        assert measured["real_time_factor"] > 0.0 and measured["steps_per_s"] > 0.0
        assert measured["simulated_s"] > 0.0 and measured["steps"] > 0
        assert len(measured["wall_s"]) == 1 and measured["wall_s"][0] > 0.0
    sim, base = data["simulation"], data["baseline"]
    assert (sim["operator"], sim["sensor"]) == ("replace_object", "nominal")
    assert (base["operator"], base["sensor"]) == ("none", "perfect")
    assert sim["relative_to_baseline"] == pytest.approx(
        sim["real_time_factor"] / base["real_time_factor"]
    )
    assert sim["wall_ms_per_frame"] == pytest.approx(1e3 / sim["steps_per_s"])
    # one cycle at full speed takes the same time whoever is there; scenario4 can only slow it
    assert sim["simulated_s"] == pytest.approx(base["simulated_s"])
    assert data["env"]["policy"] == "scenario4"
    assert data["env"]["simulated_s"] >= sim["simulated_s"] - 1e-9
    # the profile went to stderr (stdout stays one JSON object) and into the file
    assert "top 15 by cumulative time" in captured.err and "top 15 by tottime" in captured.err
    assert pstats.Stats(str(profile)).total_calls > 0
    if before is not None:
        assert os.sched_getaffinity(0) == before  # nothing pinned without --pin


def test_one_cpu_pins_and_restores():
    if not hasattr(os, "sched_getaffinity"):
        pytest.skip("no CPU affinity control on this OS")
    before = os.sched_getaffinity(0)
    with speed.one_cpu() as cpu:
        assert os.sched_getaffinity(0) == {cpu} and cpu in before
    assert os.sched_getaffinity(0) == before


def test_defaults():
    args = parse()
    assert (args.cycles, args.repeats, args.operator, args.sensor) == (
        20,
        3,
        "replace_object",
        "nominal",
    )
    assert args.profile is None and args.json is False


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--repeats", "0"], "--repeats: must be an integer >= 1, got 0"),
        (["--cycles", "x"], "--cycles: must be an integer >= 1, got 'x'"),
        (["--sensor", "lidar"], "--sensor: 'lidar' is neither a sensor preset"),
    ],
)
def test_bad_numbers_exit_2(argv, message, capsys):
    with pytest.raises(SystemExit) as exc:
        parse(*argv)
    assert exc.value.code == 2
    assert message in capsys.readouterr().err


def test_unknown_operator_exits_2_before_timing(capsys):
    assert speed.run(parse("--cycles", "1", "--operator", "bob")) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.startswith("hri-env speed: error: unknown operator 'bob'")


def test_vector_env_rows_per_number_of_cells(capsys):
    args = parse(
        "--cycles", "1", "--repeats", "1", "--num-envs", "1,3", "--vector-steps", "5", "--json"
    )
    assert speed.run(args) == 0
    data = json.loads(capsys.readouterr().out)
    vector = data["vector_env"]
    assert (vector["env_id"], vector["policy"]) == ("hri_env/IiwaCell-v3", "scenario4")
    assert [row["num_envs"] for row in vector["runs"]] == [1, 3]
    for row in vector["runs"]:
        (wall_s,) = row["wall_s"]
        assert row["steps"] == 5
        assert row["steps_per_s"] == pytest.approx(row["num_envs"] * 5 / wall_s)
        assert row["relative_to_env"] == pytest.approx(
            row["steps_per_s"] / data["env"]["steps_per_s"]
        )
        assert row["real_time_factor"] == pytest.approx(row["steps_per_s"] / 30.0)
        assert 0.05 < row["mb_per_cell"] < 5.0 and row["construction_s"] > 0.0


def test_both_cores_and_the_stages_of_a_cell_step(capsys):
    args = parse(
        "--cycles", "1", "--repeats", "1", "--num-envs", "2", "--vector-steps", "6",
        "--processes", "2", "--stages", "--json",
    )  # fmt: skip
    assert speed.run(args) == 0
    (row,) = json.loads(capsys.readouterr().out)["vector_env"]["runs"]
    assert row["processes"] == 2 and row["steps_per_s_all_processes"] > 0.0
    stages = row["stages_us_per_cell_step"]
    assert set(stages) == {*STAGES, "other"}
    assert all(stages[name] > 0.0 for name in STAGES)  # each names a function that runs
    # the stages and the rest add up to a cell step's measured time, most of it named
    total_us = 1e6 / row["steps_per_s"]
    assert sum(stages.values()) == pytest.approx(total_us)
    assert abs(stages["other"]) < 0.5 * total_us


@pytest.mark.parametrize("text", ["0", "1,,4", "a", "-3"])
def test_num_envs_must_be_counts(text, capsys):
    with pytest.raises(SystemExit):
        parse("--num-envs", text)
    assert "integers >= 1 such as 1,16,64" in capsys.readouterr().err
