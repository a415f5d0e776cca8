"""Rule policies, ssm_dynamic and the shield fail safe on lost, unknown and stale input."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hri_env.cell import load_cell
from hri_env.observation import (
    DISTANCE_SENTINEL_M,
    MAX_STOP_TIME_S,
    PAIR_SHAPE,
    make_observation,
    observation_space,
)
from hri_env.policies import load
from hri_env.policies.constant import ConstantPolicy
from hri_env.policies.shield import ShieldedPolicy, reduced_fraction_of
from hri_env.robot.command import ActionKind, Regime, command_fraction

N_PAIRS = PAIR_SHAPE[0] * PAIR_SHAPE[1]
HEAD = 0  # nose


@pytest.fixture(scope="module")
def cell():
    return load_cell()


def quiet_observation(time_s: float = 1.0) -> dict[str, np.ndarray]:
    """Nobody there, the robot at full speed with known stop data."""
    nobody = np.full((12, 3), np.nan)
    robot = np.zeros((9, 3))
    robot[:, 2] = np.linspace(0.0, 1.2, 9)
    obs = make_observation(nobody, nobody, robot, np.zeros((9, 3)), 1.0, time_s)
    obs["stop_time_s"] = np.linspace(0.1, 0.5, 11).astype(np.float32)
    obs["stop_travel_m"] = np.full(99, 0.05, np.float32)
    return obs


def with_lost_row(obs: dict, row: int, distance_m: float, closing_mps: float = 1.6) -> dict:
    """``obs`` with a lost keypoint (not visible) whose set comes to ``distance_m``."""
    out = {k: v.copy() for k, v in obs.items()}
    for key, value in (("distances_m", distance_m), ("closing_speed_mps", closing_mps)):
        matrix = out[key].reshape(PAIR_SHAPE)
        matrix[row] = value
    return out


@pytest.mark.parametrize("name", ["scenario1", "scenario5"])
def test_a_rule_policy_stops_for_a_lost_head_near_the_robot_by_default(cell, name):
    near = with_lost_row(quiet_observation(), HEAD, 0.2)
    assert load(name, cell).act(near) is Regime.STOP
    assert load(name, cell, on_missing="ignore").act(near) is Regime.FULL  # the method
    assert load(name, cell).act(quiet_observation()) is Regime.FULL


def test_a_rule_policy_counts_a_nan_distance_as_zero(cell):
    obs = quiet_observation()
    obs["distances_m"][3] = np.nan  # row 0 (the nose), not visible
    assert load("scenario5", cell).act(obs) is Regime.STOP


def test_ssm_dynamic_treats_a_lost_keypoint_that_may_be_near_as_near(cell):
    policy = load("ssm_dynamic", cell)
    assert policy.act(quiet_observation()) == 1.0
    policy.reset()
    assert policy.act(with_lost_row(quiet_observation(), HEAD, 0.3)) == 0.0
    policy.reset()  # nobody: the sentinel row stays out
    assert policy.act(with_lost_row(quiet_observation(), HEAD, DISTANCE_SENTINEL_M)) == 1.0
    policy.reset()
    obs = quiet_observation()
    obs["distances_m"][5] = np.nan  # unknown is near
    assert policy.act(obs) == 0.0


def test_ssm_dynamic_stops_on_unknown_stop_data(cell):
    obs = with_lost_row(quiet_observation(), HEAD, 3.0)
    obs["stop_time_s"][:] = MAX_STOP_TIME_S
    assert load("ssm_dynamic", cell).act(obs) == 0.0


FRACTION = st.floats(0.0, 12.0, allow_nan=False)


@st.composite
def coasting_observations(draw) -> list[dict[str, np.ndarray]]:
    """A few frames: random visible, lost (coasting), nobody, NaN and stale rows."""
    frames = []
    time_s = 0.0
    for _ in range(draw(st.integers(1, 4))):
        obs = quiet_observation(time_s)
        distances = obs["distances_m"].reshape(PAIR_SHAPE)
        closing = obs["closing_speed_mps"].reshape(PAIR_SHAPE)
        for row in range(PAIR_SHAPE[0]):
            kind = draw(st.sampled_from(["nobody", "visible", "coasting", "nan"]))
            if kind == "nobody":
                continue
            distances[row] = draw(FRACTION)
            closing[row] = draw(st.floats(-2.0, 4.0))
            obs["visible"][row] = kind == "visible"
            if kind == "nan":
                distances[row, draw(st.integers(0, PAIR_SHAPE[1] - 1))] = np.nan
        if draw(st.booleans()):  # stale: the stop data unknown
            obs["stop_time_s"][:] = MAX_STOP_TIME_S
        np.clip(distances, None, DISTANCE_SENTINEL_M, out=distances)
        frames.append(obs)
        time_s += draw(st.sampled_from([0.0, 1 / 30]))  # a repeated frame is stale too
    return frames


@settings(max_examples=150, deadline=None)
@given(frames=coasting_observations(), mode=st.sampled_from(["min", "scale"]))
def test_no_shielded_command_is_faster_than_the_shields(frames, mode):
    cell = load_cell()
    reduced = reduced_fraction_of(cell)
    shield = load("ssm_dynamic", cell)
    alone = load("ssm_dynamic", cell)
    inner = ConstantPolicy(Regime.FULL)  # the fastest inner there is
    shielded = ShieldedPolicy(inner, shield, reduced, action_kind=ActionKind.CONTINUOUS, mode=mode)
    for obs in frames:
        assert obs.keys() <= observation_space().spaces.keys()
        command = command_fraction(shielded.act(obs), reduced)
        try:
            own = command_fraction(alone.act(obs), reduced)
        except ValueError:
            own = 0.0  # a shield that fails is a stop
        assert command <= own + 1e-6


@settings(max_examples=150, deadline=None)
@given(frames=coasting_observations(), row=st.integers(0, PAIR_SHAPE[0] - 1))
def test_a_lost_keypoint_can_only_slow_the_shield(frames, row):
    """Forgetting a lost row (nobody there) never gives a slower command than keeping it."""
    cell = load_cell()
    kept, forgot = load("ssm_dynamic", cell), load("ssm_dynamic", cell)
    for obs in frames:
        nobody = {k: v.copy() for k, v in obs.items()}
        if nobody["visible"][row]:
            continue
        nobody["distances_m"].reshape(PAIR_SHAPE)[row] = DISTANCE_SENTINEL_M
        try:
            with_row = kept.act(obs)
        except ValueError:
            with_row = 0.0
        try:
            without = forgot.act(nobody)
        except ValueError:
            without = 0.0
        assert with_row <= without + 1e-9
