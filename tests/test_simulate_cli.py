"""``hri-env simulate``: limits at fixed speed, determinism, plot, record/replay, errors."""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import math

import numpy as np
import pytest

from hri_env.cell import load_cell
from hri_env.commands import simulate
from hri_env.human.replay import load_recording
from hri_env.observation import closest_pair
from hri_env.robot.command import Regime
from hri_env.sim.cell_sim import SimulationConfig
from hri_env.sim.report import RunSummary


def parse(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="hri-env simulate")
    simulate.add_arguments(parser)
    return parser.parse_args(list(argv))


def run_json(capsys, *argv: str) -> dict:
    assert simulate.run(parse("--cycles", "1", "--json", *argv)) == 0
    return json.loads(capsys.readouterr().out)


@pytest.fixture(scope="module")
def full_run(tmp_path_factory):
    """One full-speed cycle with plot and recording (run once for the module)."""
    out = tmp_path_factory.mktemp("simulate")
    args = parse(
        "--cycles", "1", "--sensor", "perfect", "--seed", "3", "--json",
        "--plot", str(out / "run.png"), "--record", str(out / "run.npz"),
    )  # fmt: skip
    buffer = io.StringIO()  # capsys is function-scoped: capture by hand
    with contextlib.redirect_stdout(buffer):
        assert simulate.run(args) == 0
    return json.loads(buffer.getvalue()), out


def test_full_speed_summary(full_run):
    data, _ = full_run
    assert data["cycles"] == 1 and data["finished"] is True
    assert (data["speed"], data["seed"], data["sensor"]) == ("full", 3, "perfect")
    assert data["operator"] == "replace_object"
    assert 0.0 < data["max_ee_speed_mps"] <= 1.0 + 1e-6
    assert data["protective_separation_m"] == pytest.approx(1.17)
    assert 0.0 <= data["time_inside_protective_separation_s"] <= data["task_time_s"]
    assert data["min_separation_m"] is None or data["min_separation_m"] >= 0.0
    # frames end on the 5 ms control grid, about 1/30 s apart
    assert data["frames"] == pytest.approx(data["task_time_s"] * 30.0, abs=1.0)


def test_same_seed_gives_identical_json(full_run, capsys):
    first, out = full_run
    again = run_json(capsys, "--sensor", "perfect", "--seed", "3", "--plot", str(out / "again.png"))
    assert {**again, "plot": None, "record": None} == {**first, "plot": None, "record": None}


def test_plot_is_png(full_run):
    _, out = full_run
    assert (out / "run.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_record_and_replay_round_trip(full_run, capsys):
    first, out = full_run
    recorded = load_recording(out / "run.npz")
    assert len(recorded.t_s) == first["frames"] + 1
    assert recorded.t_s[-1] == pytest.approx(first["task_time_s"])
    assert np.isfinite(recorded.keypoints_m).all()
    replay = run_json(
        capsys,
        "--speed", "reduced", "--sensor", "perfect",
        "--operator", str(out / "run.npz"), "--record", str(out / "replay.npz"),
    )  # fmt: skip
    assert replay["max_ee_speed_mps"] <= 0.42 + 1e-6
    assert replay["task_time_s"] > first["task_time_s"]  # reduced speed takes longer
    replayed = load_recording(out / "replay.npz")
    n = len(recorded.t_s)
    np.testing.assert_array_equal(replayed.t_s[:n], recorded.t_s)
    np.testing.assert_array_equal(replayed.keypoints_m[:n], recorded.keypoints_m)
    assert np.isnan(replayed.keypoints_m[n:]).all()  # nobody after the recording ends


def test_nobody_there(capsys):
    data = run_json(capsys, "--operator", "none", "--sensor", "perfect", "--speed", "reduced")
    assert data["min_separation_m"] is None  # inf -> null
    assert data["time_inside_protective_separation_s"] == 0.0
    assert data["max_ee_speed_mps"] <= 0.42 + 1e-6


def test_text_output(capsys):
    assert simulate.run(parse("--cycles", "1", "--operator", "none", "--sensor", "perfect")) == 0
    out = capsys.readouterr().out
    assert "for 1 cycles" in out and "inf (nobody came near)" in out
    assert "time inside S_p = 1.17 m" in out


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--speed", "stop"], "invalid choice: 'stop'"),
        (["--cycles", "0"], "--cycles: must be an integer >= 1, got 0"),
        (["--seed", "-1"], "--seed: must be an integer >= 0, got -1"),
        (["--sensor", "lidar"], "--sensor: 'lidar' is neither a sensor preset"),
    ],
)
def test_bad_arguments_exit_2(argv, message, capsys):
    with pytest.raises(SystemExit) as exc:
        parse(*argv)
    assert exc.value.code == 2
    assert message in capsys.readouterr().err


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--cell", "no/such/cell.toml"], "no/such/cell.toml: key '<file>': file not found"),
        (["--operator", "bob"], "unknown operator 'bob': expected one of replace_object"),
    ],
)
def test_bad_inputs_exit_2_without_traceback(argv, message, capsys):
    assert simulate.run(parse("--cycles", "1", *argv)) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.startswith("hri-env simulate: error: ")
    assert message in captured.err and "Traceback" not in captured.err


def test_stop_regime_is_refused():
    with pytest.raises(ValueError, match="never finishes"):
        simulate.simulate(load_cell(), SimulationConfig(cycles=1), Regime.STOP, 0)


def test_closest_pair_by_hand():
    distances = np.full((2, 12, 9), 5.0)
    distances[0, 3, 2], distances[0, 0, 0] = 1.5, 0.5  # keypoint 0 is not visible
    distances[1, 7, 8] = 0.25
    visible = np.ones((2, 12))
    visible[0, 0] = 0
    d, h, r = closest_pair(distances, visible)
    assert d.tolist() == [1.5, 0.25] and h.tolist() == [3, 7] and r.tolist() == [2, 8]
    watched = np.zeros((12, 9), dtype=bool)
    watched[3, 2] = True
    visible[1, 3] = 0  # the watched pair is not seen in the second observation
    d, h, r = closest_pair(distances, visible, watched)
    assert d[0] == 1.5 and math.isinf(d[1]) and (h[1], r[1]) == (-1, -1)
    flat = closest_pair(distances[0].reshape(-1), visible[0])  # one flat observation
    assert float(flat[0]) == 1.5 and int(flat[1]) == 3


def test_summary_maps_inf_to_none():
    summary = RunSummary(1.0, 1, True, 30, math.inf, 0.5, 0.0, 1.17)
    data = summary.as_dict()
    assert data["min_separation_m"] is None and data["max_ee_speed_mps"] == 0.5
    json.dumps(data, allow_nan=False)


def test_shield_slows_the_fixed_speed_and_counts_the_frames(capsys):
    """Under the constant reduced policy every frame is slowed: reduced speed at most;
    under scenario 4 (2 cycles, lean_in) the frames near the operator: slower, less
    violation time than full speed on the same seed."""
    reduced = run_json(capsys, "--shield", "reduced", "--sensor", "perfect")
    assert reduced["shield"] == "reduced" and reduced["finished"]
    assert reduced["shield_interventions"] == reduced["shield_decisions"] > 0
    assert reduced["max_ee_speed_mps"] <= 0.42 + 1e-6  # the cell's reduced speed limit
    near = run_json(capsys, "--shield", "scenario4", "--operator", "lean_in", "--cycles", "2")
    assert 0 < near["shield_interventions"] < near["shield_decisions"]
    plain = run_json(capsys, "--operator", "lean_in", "--cycles", "2")
    assert "shield" not in plain and near["task_time_s"] > plain["task_time_s"]
    assert near["violation_time_s"] < plain["violation_time_s"]
    assert f"shield reduced:           {reduced['shield_decisions']} of" in simulate.render(reduced)


def argmin_closest_pair(distances, visible, watched=None):
    """The closest pair as masked argmin (the numpy formulation before the kernel)."""
    lead = np.shape(visible)[:-1]
    counts = np.asarray(visible, dtype=bool)[..., :, None] & np.ones((12, 9), dtype=bool)
    if watched is not None:
        counts = counts & watched
    flat_counts = counts.reshape((*lead, 108))
    distance = np.asarray(distances, dtype=np.float64).reshape((*lead, 108))
    masked = np.where(flat_counts, distance, np.inf)
    flat = np.argmin(masked, axis=-1)
    best = np.take_along_axis(masked, flat[..., None], axis=-1)[..., 0]
    seen = np.isfinite(best)
    return best, np.where(seen, flat // 9, -1), np.where(seen, flat % 9, -1)


def test_closest_pair_is_argmin_over_the_counted_pairs_with_ties_nan_and_inf():
    rng = np.random.default_rng(0)
    values = [0.5, 1.0, 2.0, 10.0, np.inf, -0.0, 0.0, np.nan]
    for trial in range(600):
        shape = [(), (5,), (3, 4)][trial % 3]
        distances = rng.choice(values, size=(*shape, 108)).astype(np.float32)
        visible = rng.random((*shape, 12)) < 0.6
        watched = rng.random((12, 9)) < 0.5 if trial % 2 else None
        got = closest_pair(distances, visible, watched)
        expected = argmin_closest_pair(distances, visible, watched)
        for a, b in zip(got, expected, strict=True):
            assert a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()
