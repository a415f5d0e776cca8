"""The deployed stop data: the judge's stop bound with the age of the frame decided on."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hri_env.hardware.dry_run import DEPLOY_FRAME_RATE_HZ, task_stop_data
from hri_env.robot.command import Regime
from hri_env.robot.motion import SpeedExecutor
from hri_env.robot.stop_bound import StopBound, keypoint_links
from hri_env.robot.task import PickPlaceTask

MAX_AGE_S = 0.15
PERIOD_S = 0.005


@pytest.fixture(scope="module")
def setup(paper_cell, robot_model):
    task = PickPlaceTask.from_cell(paper_cell, robot_model, cycles=1)
    executor = SpeedExecutor(task.timing, control_period_s=PERIOD_S)
    executor.set_command(Regime.FULL)
    states = [executor.step() for _ in range(400)]
    deployed = task_stop_data(task, robot_model, paper_cell, MAX_AGE_S, PERIOD_S)
    bound = StopBound(task.timing, robot_model, control_period_s=PERIOD_S)
    links = keypoint_links(robot_model, paper_cell.robot.radii_m)
    timing = paper_cell.timing
    beyond_s = 1.0 / DEPLOY_FRAME_RATE_HZ + timing.planning_time_s + timing.reaction_jitter_s
    return states[::40], deployed, bound, links, beyond_s


@pytest.mark.parametrize(
    ("age_s", "used_s"),
    [(0.067, 0.067), (0.0, 0.0), (-0.01, 0.0), (0.4, MAX_AGE_S), (math.nan, MAX_AGE_S)],
)
def test_follow_time_is_the_frame_age_a_frame_t_calc_and_the_jitter(setup, age_s, used_s):
    states, deployed, bound, links, beyond_s = setup
    for state in states:
        got = deployed(state, age_s)
        expected = bound.stop_data(state, used_s + beyond_s, links)
        np.testing.assert_array_equal(got.time_s, expected.time_s)
        np.testing.assert_array_equal(got.travel_m, expected.travel_m)


def test_an_older_frame_never_gives_a_shorter_stop_travel(setup):
    """The stop's duration may not grow (the stop phase starts where braking is faster),
    but the path the robot's surface may cover does."""
    states, deployed, *_ = setup
    moving = [s for s in states if s.sdot_radps > 0]
    assert moving
    for state in moving:
        fresh, old = deployed(state, 0.02), deployed(state, 0.12)
        assert np.all(old.travel_m >= fresh.travel_m - 1e-12)
        assert np.any(old.travel_m > fresh.travel_m)
