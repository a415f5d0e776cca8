"""robot.stop_bound: the judge's bound on the remaining motion, against hand calculations and
real stops rolled out with the executor (the closed-loop audit is in test_stop_audit.py)."""

import math

import numpy as np
import pytest

from hri_env.cell import load_cell
from hri_env.robot.command import Regime
from hri_env.robot.path import acceleration_bounds
from hri_env.robot.stop_bound import StopBound
from hri_env.robot.task import PickPlaceTask

FOLLOW_S = 0.067 + 1 / 30 + 0.02


@pytest.fixture(scope="module")
def task(paper_cell, robot_model):
    return PickPlaceTask.from_cell(paper_cell, robot_model, cycles=2)


@pytest.fixture(scope="module")
def bound(task):
    return StopBound(task.timing, task.model, control_period_s=0.005)


def cruising(task, command=Regime.FULL, s_rad=None):
    """The executor on its profile in the middle of the longest straight piece."""
    path = task.path
    starts = np.append(path.piece_starts_s, path.length)
    lengths = np.diff(starts) * (path.piece_curvatures == 0.0)
    piece = int(np.argmax(lengths))
    s = 0.5 * (starts[piece] + starts[piece + 1]) if s_rad is None else s_rad
    profile = task.timing.full if command is Regime.FULL else task.timing.reduced
    executor = task.make_executor()
    return executor.reset(command=command, s_rad=s, sdot_radps=float(profile.sdot_max(s))), piece


def test_cruising_stop_time_by_hand(task, bound):
    state, _ = cruising(task)
    travel = bound.travel(state, (Regime.FULL,), FOLLOW_S)
    # The follow phase lasts follow + one control period; the stop then runs at no less
    # than the straight piece's own rate min_j a_j / |u_j| (>= the path's smallest).
    stop = task.timing.stop_acceleration_limits_radps2
    rate = acceleration_bounds(task.path.tangents(state.s_rad), None, 0.0, stop)[1]
    assert bound.min_deceleration_radps2 <= rate
    assert travel.time_s == pytest.approx(FOLLOW_S + 0.005 + travel.stop_time_s)
    # At cruise the speed cannot rise: the stop starts from at most the cruise speed.
    assert travel.stop_time_s <= state.sdot_radps * (1 + 1e-6) / bound.min_deceleration_radps2
    assert travel.stop_time_s >= state.sdot_radps / rate * (1 - 1e-9)
    assert travel.end_s_rad > state.s_rad + state.sdot_radps * (FOLLOW_S + 0.005) * 0.99


def test_a_robot_at_rest_under_stop_has_nothing_left(task, bound):
    executor = task.make_executor()
    state = executor.reset(command=Regime.STOP, s_rad=0.3)
    travel = bound.travel(state, (Regime.STOP,), FOLLOW_S)
    assert travel.stop_time_s == 0.0 and travel.end_s_rad == pytest.approx(0.3)
    # At most the one table cell (0.01 rad of path) the point lies in is counted.
    assert travel.link_travel_m.max() < 0.02


def test_a_pending_faster_command_counts(task, bound):
    state, _ = cruising(task, Regime.REDUCED)
    reduced = bound.travel(state, (Regime.REDUCED,), FOLLOW_S)
    pending_full = bound.travel(state, (Regime.REDUCED, Regime.FULL), FOLLOW_S)
    assert (pending_full.link_travel_m >= reduced.link_travel_m).all()
    assert pending_full.time_s > reduced.time_s


def test_the_bound_grows_with_the_follow_time(task, bound):
    state, _ = cruising(task)
    short, long = (bound.travel(state, (Regime.FULL,), t) for t in (0.0, 0.3))
    assert (long.link_travel_m >= short.link_travel_m).all() and long.time_s > short.time_s
    with pytest.raises(ValueError, match="follow_time_s must be finite and >= 0"):
        bound.travel(state, (Regime.FULL,), -0.1)


def test_link_travel_is_additive_and_zero_for_the_base(bound):
    whole = bound.link_travel_m(0.0, 2.0)
    parts = bound.link_travel_m(0.0, 1.0) + bound.link_travel_m(1.0, 2.0)
    # 1.0 is not on the table's grid: the cell holding it counts in both parts.
    assert (parts >= whole).all() and (parts - whole).max() < 0.02
    assert whole[0] == 0.0 and (whole[1:] > 0).all()  # the fixed base never moves


def test_full_profile_time_is_exact_inside_a_cell(task, bound):
    # Leaving the rest point at s = 0 at constant path acceleration a: t = sqrt(2 s / a).
    grid, full_sq = task.timing.s_grid, task.timing.full.sdot_sq
    accel = full_sq[1] / (2 * grid[1])
    for s in (1e-5, 0.3 * grid[1], grid[1]):
        assert bound.full_profile_time_s(s) == pytest.approx(math.sqrt(2 * s / accel), rel=1e-9)


def test_the_first_moments_of_a_cycle_are_bounded(task, bound):
    # Regression: a linear interpolation of the profile's time in the first cell put the
    # robot behind where it really is, and the bound's stop ended 11 ms early.
    executor = task.make_executor()
    executor.reset(command=Regime.FULL)
    for _ in range(3):
        state = executor.step()
        travel = bound.travel(state, (Regime.FULL,), FOLLOW_S)
        probe = executor.clone()
        for _ in range(round((FOLLOW_S - 0.02) / 0.005)):
            probe.step()
        probe.set_command(Regime.STOP)
        while not (probe.command is Regime.STOP and probe.state.sdot_radps == 0.0):
            probe.step()
        assert travel.time_s >= probe.stopped_since_s - state.t_s


def test_stop_data_is_travel_per_level_exactly(task, bound, robot_model):
    """The stop data (levels sharing a speed cap computed once) equal
    :meth:`StopBound.travel` per level, bit for bit, wherever the robot is and whatever it
    was told (full, reduced, stopping)."""
    from hri_env.observation import OVERRIDE_LEVELS
    from hri_env.robot.motion import SpeedExecutor
    from hri_env.robot.stop_bound import keypoint_links

    cell = load_cell()
    links = keypoint_links(robot_model, cell.robot.radii_m)
    executor = SpeedExecutor(task.timing, control_period_s=0.005, passes=2)
    commands = [Regime.FULL] * 300 + [Regime.REDUCED] * 200 + [Regime.STOP] * 150
    checked = 0
    for step, command in enumerate(commands * 2):
        executor.set_command(command)
        state = executor.step()
        if step % 7:
            continue
        for follow_s in (0.0, 0.12, 0.25):
            data = bound.stop_data(state, follow_s, links)
            for k, level in enumerate(OVERRIDE_LEVELS):
                expected = bound.travel(state, (level,), follow_s)
                assert data.time_s[k] == expected.time_s
                by_keypoint = np.where(links, expected.link_travel_m, 0.0).max(axis=1)
                np.testing.assert_array_equal(data.travel_m[k], by_keypoint)
            checked += 1
    assert checked > 500


def test_stop_data_of_many_states_is_each_state_alone(task, bound, robot_model):
    from hri_env.robot.motion import SpeedExecutor
    from hri_env.robot.stop_bound import keypoint_links

    links = keypoint_links(robot_model, load_cell().robot.radii_m)
    executor = SpeedExecutor(task.timing, control_period_s=0.005, passes=2)
    states = []
    for step in range(900):
        executor.set_command(Regime.STOP if step % 300 > 240 else Regime.FULL)
        states.append(executor.step())
    states = states[::9]
    times, travel = bound.stop_data_many(
        np.array([s.s_rad for s in states]), np.array([s.sdot_radps for s in states]), 0.06, links
    )
    assert times.shape == (len(states), 11) and travel.shape == (len(states), 11, 9)
    for n, state in enumerate(states):
        alone = bound.stop_data(state, 0.06, links)
        np.testing.assert_array_equal(times[n], alone.time_s)
        np.testing.assert_array_equal(travel[n], alone.travel_m)


def test_travel_of_many_states_is_each_state_alone(task, bound):
    """Each state with its own commands (none, one, several, overrides): the same digits."""
    from hri_env.robot.motion import SpeedExecutor

    executor = SpeedExecutor(task.timing, control_period_s=0.005, passes=2)
    rng = np.random.default_rng(4)
    choices = (Regime.STOP, Regime.REDUCED, Regime.FULL, 0.3, 0.85)
    states, commands = [], []
    for step in range(600):
        executor.set_command(Regime.STOP if step % 200 > 150 else Regime.FULL)
        state = executor.step()
        if step % 7 == 0:
            states.append(state)
            picks = rng.integers(0, len(choices), int(rng.integers(0, 4)))
            commands.append(tuple(choices[int(k)] for k in picks))
    together = bound.travel_and_cap_many(states, commands, 0.06)
    for state, own, (travel, cap_sq) in zip(states, commands, together, strict=True):
        alone, alone_cap_sq = bound.travel_and_cap(state, own, 0.06)
        assert (travel.time_s, travel.stop_time_s, travel.end_s_rad, cap_sq) == (
            alone.time_s, alone.stop_time_s, alone.end_s_rad, alone_cap_sq,
        )  # fmt: skip
        assert travel.link_travel_m.tobytes() == alone.link_travel_m.tobytes()
    assert any(not own for own in commands) and any(len(own) > 1 for own in commands)


@pytest.mark.parametrize(
    ("s_rad", "follow_s", "message"),
    [
        ([0.5, -0.1], 0.06, "state.s_rad must be in"),
        ([0.5, np.nan], 0.06, "state.s_rad must be in"),
        ([0.5], -1.0, "follow_time_s must be finite and >= 0"),
    ],
)
def test_stop_data_of_many_states_rejects_bad_input(bound, s_rad, follow_s, message):
    links = np.ones((9, 8), dtype=bool)
    with pytest.raises(ValueError, match=message):
        bound.stop_data_many(np.array(s_rad), np.zeros(len(s_rad)), follow_s, links)
    with pytest.raises(ValueError, match=r"must be \(N,\)"):
        bound.stop_data_many(np.zeros(2), np.zeros(3), 0.06, links)


def test_the_sparse_tables_answer_every_slice():
    from hri_env.robot.stop_bound_kernel import range_max, range_min, sparse_table

    values = np.random.default_rng(3).normal(size=37)
    high, low = sparse_table(values, np.maximum), sparse_table(values, np.minimum)
    for start in range(37):
        for stop in range(start + 1, 40):  # a stop past the end is clipped
            assert range_max(high, start, stop) == values[start:stop].max()
            assert range_min(low, start, stop) == values[start:stop].min()
