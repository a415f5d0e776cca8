"""Stopping characterization against hand calculations, and the characterize-stop command."""

import argparse
import json

import numpy as np
import pytest

from hri_env.cell import TRANSITIONS, load_cell
from hri_env.commands import characterize_stop
from hri_env.robot.path import JointPath, PathTiming
from hri_env.robot.stopping import characterize_stops

T_CALC = 0.02
A_S = 1.5  # path deceleration: joint 1 alone moves, at its 1.5 rad/s^2 limit
V_FULL = 1.0  # joint 1 velocity limit
GAIN = 0.5  # EE metres per rad of s
V_REDUCED = 0.42 * V_FULL  # the full trajectory time-scaled by 0.42 / 1.0


@pytest.fixture(scope="module")
def plateau():
    """A straight 4 rad path with a long constant-speed plateau at 1 rad/s."""
    path = JointPath([[0.0, 0.0], [4.0, 0.0]])
    timing = PathTiming(
        path,
        lambda q: np.array([[GAIN, 0.0], [0.0, 0.0], [0.0, 0.0]]),
        velocity_limits_radps=[V_FULL, 1.0],
        acceleration_limits_radps2=[A_S, 1.5],
        full_speed_mps=1.0,
        reduced_speed_mps=0.42,
    )
    return characterize_stops(timing, planning_time_s=T_CALC, points=20)


def on_plateau(samples):
    # the plateau spans s in [1/3, 4 - 1/3]; a stop from it ends before the final ramp
    return (samples.trigger_s_rad > 0.45) & (samples.trigger_s_rad < 3.55)


@pytest.mark.parametrize(
    ("name", "v_start", "v_end"),
    [
        ("stop_from_full", V_FULL, 0.0),
        ("full_to_reduced", V_FULL, V_REDUCED),
        ("reduced_to_stop", V_REDUCED, 0.0),
    ],
)
def test_transitions_from_the_plateau_match_hand_calculation(plateau, name, v_start, v_end):
    samples = plateau.transitions[name]
    time_s = T_CALC + (v_start - v_end) / A_S
    joint = v_start * T_CALC + (v_start**2 - v_end**2) / (2 * A_S)
    # triggers whose transition is over before the final ramp (at 4 - 1/3) begins
    mask = on_plateau(samples) & (samples.trigger_s_rad + joint < 4.0 - 1.0 / 3.0)
    assert mask.sum() >= 14
    # a stop ends exactly (mid-period); a slow-down lands on the reduced profile at the
    # end of a control period, so it may last up to one period longer
    slack = 0.0 if v_end == 0.0 else plateau.control_period_s
    assert np.all(samples.time_s[mask] >= time_s - 1e-9)
    assert np.all(samples.time_s[mask] <= time_s + slack + 1e-9)
    assert np.all(samples.joint_distance_rad[mask] >= joint - 1e-9)
    assert np.all(samples.joint_distance_rad[mask] <= joint + slack * v_start + 1e-9)
    np.testing.assert_allclose(samples.ee_distance_m, GAIN * samples.joint_distance_rad)
    np.testing.assert_allclose(samples.initial_ee_speed_mps[mask], GAIN * v_start, rtol=1e-9)
    if v_end == 0.0:
        np.testing.assert_allclose(samples.time_s[mask], time_s, atol=1e-9)
        np.testing.assert_allclose(samples.joint_distance_rad[mask], joint, rtol=1e-9)
    summary = samples.summary()
    assert summary["max_time_s"] == samples.time_s.max()
    assert summary["max_ee_distance_m"] == samples.ee_distance_m.max()
    assert summary["median_time_s"] <= summary["max_time_s"]


def test_a_stop_near_the_end_follows_the_planned_braking(plateau):
    # planned at a motion limit of 3 rad/s^2 (final ramp 1/6 rad), stopped at 1.5: from
    # the plateau a stop needs 1/3 rad; triggered 0.3 rad before the end it meets the
    # planned ramp sdot^2 = 6 (4 - s) and follows it to the end of the path
    path = JointPath([[0.0, 0.0], [4.0, 0.0]])
    a_motion = 3.0
    timing = PathTiming(
        path,
        lambda q: np.array([[GAIN, 0.0], [0.0, 0.0], [0.0, 0.0]]),
        velocity_limits_radps=[V_FULL, 1.0],
        acceleration_limits_radps2=[a_motion, 3.0],
        stop_acceleration_limits_radps2=[A_S, 1.5],
        full_speed_mps=1.0,
        reduced_speed_mps=0.42,
    )
    samples = characterize_stops(timing, planning_time_s=T_CALC, points=20).transitions[
        "stop_from_full"
    ]
    s_ref = 3.7 + V_FULL * T_CALC
    meet = (2 * a_motion * 4.0 - V_FULL**2 - 2 * A_S * s_ref) / (2 * a_motion - 2 * A_S)
    v_meet = np.sqrt(2 * a_motion * (4.0 - meet))
    expected = T_CALC + (V_FULL - v_meet) / A_S + v_meet / a_motion  # 0.498 s
    late = int(np.argmin(np.abs(samples.trigger_s_rad - 3.7)))
    assert samples.time_s[late] == pytest.approx(expected, abs=plateau.control_period_s)
    assert samples.time_s[late] < T_CALC + V_FULL / A_S - 0.15
    assert samples.joint_distance_rad[late] == pytest.approx(0.3)  # ends at the end, not past
    # triggers from the plateau that end before the final ramp: the stop limit alone
    on = on_plateau(samples) & (samples.trigger_s_rad < 3.6)
    assert on.sum() == 16
    np.testing.assert_allclose(samples.time_s[on], T_CALC + V_FULL / A_S, atol=1e-9)


def test_triggers_off_the_plateau_are_shorter(plateau):
    samples = plateau.transitions["stop_from_full"]
    ramp = ~on_plateau(samples)
    assert np.all(samples.time_s[ramp] < samples.time_s[on_plateau(samples)].min())
    assert np.all(samples.ee_distance_m >= 0.0)


def test_measured_holds_the_maxima(plateau):
    measured = plateau.measured("unit test")
    assert measured.source == "unit test"
    for name in TRANSITIONS:
        stop = measured.transition(name)
        samples = plateau.transitions[name]
        assert stop.time_s == samples.time_s.max()
        assert stop.distance_m == samples.ee_distance_m.max()


def test_points_must_be_positive(straight_open_timing):
    timing = straight_open_timing
    with pytest.raises(ValueError, match="points must be an integer >= 1"):
        characterize_stops(timing, points=0)


def parse(argv):
    parser = argparse.ArgumentParser()
    characterize_stop.add_arguments(parser)
    return parser.parse_args(argv)


def test_command_prints_json_and_writes_the_cell(tmp_path, capsys):
    out = tmp_path / "measured.toml"
    assert (
        characterize_stop.run(parse(["--points", "8", "--format", "json", "--write", str(out)]))
        == 0
    )
    data = json.loads(capsys.readouterr().out)
    assert data["points"] == 8 and data["planning_time_s"] == 0.02
    assert set(data["transitions"]) == set(TRANSITIONS)
    measured = load_cell(out).stopping_measured
    for name in TRANSITIONS:
        summary = data["transitions"][name]
        assert measured.transition(name).time_s == summary["max_time_s"]
        assert measured.transition(name).distance_m == summary["max_ee_distance_m"]
        assert " -> " in summary["max_time_s_at"]
    # a stop from full speed takes at least t_calc + the fastest joint's ramp to zero
    assert data["transitions"]["stop_from_full"]["max_time_s"] > 0.02
    # the paper cell: the method's 7.7 s and 12.8 s per cycle (154 s and 256 s for 20)
    assert data["cycle_time_full_s"] == pytest.approx(7.7, rel=0.01)
    assert data["cycle_time_reduced_s"] == pytest.approx(12.8, rel=0.01)
    assert data["grasp_dwell_s"] == 2.0
    assert data["peak_ee_speed_full_mps"] == pytest.approx(1.0, rel=1e-3)
    assert data["peak_ee_speed_reduced_mps"] == pytest.approx(0.42, rel=1e-3)
    assert data["stop_acceleration_limit_radps2"] == [1.5] * 7
    assert data["motion_acceleration_limit_radps2"] == [4.25] * 7


def test_command_prints_a_table(capsys):
    assert characterize_stop.run(parse(["--points", "4"])) == 0
    text = capsys.readouterr().out
    for name in TRANSITIONS:
        assert name in text
    assert "EE distance (m)" in text and "t_calc 0.02 s" in text
    assert "(peak EE 1.000 / 0.420 m/s)" in text
    assert "stops and speed changes 1.5, planned motion 4.25" in text


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--points", "0"], "points must be an integer >= 1"),
        (["--control-period-s", "0"], "control_period_s must be > 0"),
        (["--cell", "no/such/cell.toml"], "file not found"),
    ],
)
def test_command_reports_bad_input(capsys, argv, message):
    assert characterize_stop.run(parse(argv)) == 2
    assert message in capsys.readouterr().err
