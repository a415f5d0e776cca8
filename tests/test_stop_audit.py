"""robot.stop_audit and `hri-env audit-judge`: the judge's stop bound against real stops in a
closed loop (random command schedules, the issued / any / held modes, the reaction jitter,
points on the capsule surfaces)."""

import argparse
import json
import math
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

from hri_env.commands import audit_judge
from hri_env.robot.command import Regime
from hri_env.robot.stop_audit import (
    JUDGE_MODES,
    MODES,
    PHASES,
    SCHEDULE_CYCLES,
    CommandSchedule,
    SurfacePaths,
    audit_modes,
    mode_margin,
    roll_out_stop,
    summarize,
    summarize_mode,
)
from hri_env.robot.stop_bound import StopBound
from hri_env.robot.task import PickPlaceTask

# The paper cell's stop data are knowingly stated (below the executor's): a warning.
pytestmark = pytest.mark.filterwarnings("ignore:.*the stop data are stated")

REACTION_S = 0.067 + 1 / 30  # nominal sensor: latency + one frame
PLANNING_S = 0.02


@pytest.fixture(scope="module")
def task(paper_cell, robot_model):
    return PickPlaceTask.from_cell(paper_cell, robot_model, cycles=SCHEDULE_CYCLES + 1)


@pytest.fixture(scope="module")
def bound(task):
    return StopBound(task.timing, task.model, control_period_s=0.005)


@pytest.fixture(scope="module")
def surfaces(task):
    return SurfacePaths(task.path, task.model)


def audit(task, bound, surfaces, **kwargs):
    settings = {"reaction_time_s": REACTION_S, "planning_time_s": PLANNING_S, "jitter_s": 0.01}
    return audit_modes(task, bound, points=3, surfaces=surfaces, **(settings | kwargs))


def test_issued_and_any_bound_the_closed_loop_stops(task, bound, surfaces):
    points = audit(task, bound, surfaces)
    summary = summarize(points, task.model.link_names, surfaces.moving)
    # Every phase occurs: mid-acceleration, mid-deceleration, pending, dwell exits, rest.
    assert all(summary["per_phase"][phase] > 0 for phase in PHASES)
    assert any(point.issued for point in points)  # the schedule commands in the window
    for mode in JUDGE_MODES:
        row = summary["modes"][mode]
        assert mode_margin(row) >= 0.0, (mode, row)
        assert row["violations"]["triggers"] == 0 and row["min_ratio"] >= 1.0
        assert row["sets_exit_status"]
    # The worst case covers more than the issued commands: its bound is never smaller.
    for point in points:
        assert point.bounds["any"][0] >= point.bounds["issued"][0]
        assert (point.bounds["any"][1] >= point.bounds["issued"][1]).all()


def test_the_former_judge_misses_full_speed_given_at_the_trigger(task, bound, surfaces):
    """Issue 25, finding 1: with the stop on time (no jitter), full speed given at the
    trigger beats the bound of the command in force and the pending ones."""
    points = audit(task, bound, surfaces, jitter_s=0.0)
    held = summarize_mode(points, "held", task.model.link_names, surfaces.moving, ("full",))
    assert held["violations"]["full"] > 0
    assert held["min_travel_margin_m"] < -0.01 and held["min_time_margin_s"] < -0.1
    assert not held["sets_exit_status"]
    # The issued mode, on the same triggers (with no jitter), holds.
    issued = summarize_mode(points, "issued", task.model.link_names, surfaces.moving)
    assert mode_margin(issued) >= 0


def cruising_at_reduced(task):
    """The executor cruising at reduced speed mid-way along the longest straight piece."""
    path = task.path
    starts = np.append(path.piece_starts_s, path.length)
    lengths = np.diff(starts) * (path.piece_curvatures == 0.0)
    piece = int(np.argmax(lengths))
    s = 0.5 * (starts[piece] + starts[piece + 1])
    executor = task.make_executor(planning_time_s=PLANNING_S)
    speed = float(task.timing.reduced.sdot_max(s))
    executor.reset(command=Regime.REDUCED, s_rad=s, sdot_radps=speed)
    return executor


def test_a_stop_10_ms_late_beats_a_bound_without_jitter(task, bound):
    """Issue 25, finding 2: no margin. Cruising at reduced speed on a straight (where the
    stop phase is exact), a stop given 10 ms late outlasts the bound without jitter; the
    bound with the jitter covers it."""
    executor = cruising_at_reduced(task)
    state = executor.state
    late_s, _ = roll_out_stop(executor, REACTION_S + 0.010)
    on_time_s, _ = roll_out_stop(executor, REACTION_S)
    without = bound.travel(state, (Regime.REDUCED,), REACTION_S + PLANNING_S)
    with_jitter = bound.travel(state, (Regime.REDUCED,), REACTION_S + PLANNING_S + 0.010)
    assert on_time_s <= without.time_s < late_s <= with_jitter.time_s
    assert late_s - without.time_s > 0.005


def test_the_schedule_replays_its_commands(task):
    settings = {"duration_s": 20.0, "frame_rate_hz": 30.0, "control_period_s": 0.005}
    schedule, again = (CommandSchedule.random(3, **settings) for _ in range(2))
    assert schedule == again and len(set(map(str, schedule.commands.values()))) > 3
    # Frame k's command falls on the first control instant of k / 30 s (as the sim steps).
    assert set(schedule.commands) <= {math.ceil((k / 30 - 0.0025) / 0.005) for k in range(601)}
    first = min(schedule.commands)
    assert schedule.issued(first, first) == () and schedule.issued(first, first + 1) == (
        schedule.commands[first],
    )


def test_surface_points_see_a_link_spin_about_its_own_axis(task, surfaces, robot_model):
    # Link 1's capsule lies on joint 1's axis: its axis ends never move, its surface does.
    link_1 = robot_model.link_names.index("iiwa_link_1")
    q = task.path.positions(np.array([0.4, 1.2]))
    assert abs(q[1, 0] - q[0, 0]) > 0.1  # joint 1 turns over the stretch
    capsules = [robot_model.collision_capsules(qi) for qi in q]
    assert np.allclose(capsules[0].start_m[link_1], capsules[1].start_m[link_1])
    paths = surfaces.capsule_paths(0.4, 1.2)
    radius = capsules[0].radius_m[link_1]
    assert paths[link_1] == pytest.approx(radius * abs(q[1, 0] - q[0, 0]), rel=0.02)
    assert paths[0] == 0.0 and not surfaces.moving[0]  # the fixed base


def test_surface_paths_are_the_points_paths_step_by_step(task, surfaces):
    executor = task.make_executor(planning_time_s=PLANNING_S)
    executor.reset(command=Regime.FULL)
    states = [executor.step() for _ in range(300)]
    stepwise = np.zeros(surfaces.point_count)
    last = surfaces.positions(states[0].q_rad)
    for state in states[1:]:
        now = surfaces.positions(state.q_rad)
        stepwise += np.linalg.norm(now - last, axis=1)
        last = now
    tabulated = surfaces.point_paths(states[0].s_rad, states[-1].s_rad)
    # Both are chords of the same arcs; the 1 mrad grid is the finer (never much shorter).
    assert (tabulated >= stepwise - 1e-6).all()
    np.testing.assert_allclose(tabulated, stepwise, rtol=2e-3, atol=1e-6)


def test_a_stop_into_the_next_pass_is_measured_across_the_seam(surfaces):
    length = surfaces.length_rad
    whole = surfaces.point_paths(length - 0.2, length + 0.3)
    parts = surfaces.point_paths(length - 0.2, length) + surfaces.point_paths(0.0, 0.3)
    np.testing.assert_allclose(whole, parts, atol=1e-9)


def test_audit_judge_json_names_the_modes():
    out = subprocess.run(
        [sys.executable, "-m", "hri_env.cli", "audit-judge", "--points", "2", "--json"],
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    assert list(data["modes"]) == list(MODES) and data["exit_modes"] == ["issued", "any"]
    assert data["reaction_time_s"] == pytest.approx(REACTION_S)
    assert data["jitter_s"] == 0.010  # the cell's default
    assert data["follow_time_s"] == pytest.approx(REACTION_S + PLANNING_S + 0.010)
    assert data["holds"] and all(mode_margin(data["modes"][m]) >= 0 for m in JUDGE_MODES)
    # The former judge's margin is negative, and does not fail the audit.
    held = data["modes"]["held"]
    assert mode_margin(held) < 0 and not held["sets_exit_status"]
    assert math.isfinite(data["modes"]["issued"]["links"]["iiwa_link_7"]["median_ratio"])


def arguments(**kwargs):
    parser = argparse.ArgumentParser()
    audit_judge.add_arguments(parser)
    return parser.parse_args(["--points", "1", *kwargs.get("extra", [])])


def test_a_negative_margin_of_a_judge_mode_exits_1(monkeypatch, capsys):
    """A bound that under-reports (here: the stop's time shortened by 10 %) fails the audit."""
    travel = StopBound.travel

    def short(self, state, commands, follow_time_s):
        result = travel(self, state, commands, follow_time_s)
        return replace(result, time_s=0.9 * result.time_s)

    monkeypatch.setattr(StopBound, "travel", short)
    assert audit_judge.run(arguments()) == 1
    assert "BOUND VIOLATED in issued or any" in capsys.readouterr().out


def test_audit_judge_rejects_bad_input(capsys):
    out = subprocess.run(
        [sys.executable, "-m", "hri_env.cli", "audit-judge", "--cell", "nope.toml"],
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert out.returncode == 2 and "hri-env audit-judge:" in out.stderr
    assert audit_judge.run(arguments(extra=["--jitter-s", "-0.1"])) == 2
    assert "--jitter-s must be finite and >= 0" in capsys.readouterr().err
