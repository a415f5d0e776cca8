"""The dynamic SSM policy: hand-calculated overrides, PFL per region, fail-safe input."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

from hri_env.cell import load_cell
from hri_env.config import ConfigError
from hri_env.keypoints import HUMAN_KEYPOINTS, ROBOT_KEYPOINTS
from hri_env.observation import OVERRIDE_LEVELS, StopData, make_observation
from hri_env.policies import DynamicSSMPolicy, load, load_policy_spec
from hri_env.policies.ssm_dynamic import WindowMinimum, load_dynamic_spec
from hri_env.robot.command import ActionKind, Regime, encode_action

CELL = load_cell()
ROBOT_M = np.zeros((9, 3))
ROBOT_M[:, 2] = np.linspace(0.0, 1.2, 9)  # a straight robot along z
EE = ROBOT_KEYPOINTS.index("ee")
TIME_S = np.linspace(0.1, 0.6, 11)  # stop time per level
TRAVEL_M = np.outer(np.linspace(0.0, 0.2, 11), np.ones(9))  # travel per level
STOP = StopData(TIME_S, TRAVEL_M)


def policy(tmp_path, **values) -> DynamicSSMPolicy:
    """ssm_dynamic with some values replaced (no hold unless given)."""
    settings = {"hold_time_s": 0.0, "margin_m": 0.0, "lookahead_s": 0.0, "pfl": True, **values}
    lines = ['kind = "ssm_dynamic"', 'name = "test"']
    lines += [
        f"{k} = {str(v).lower() if isinstance(v, bool) else repr(v)}" for k, v in settings.items()
    ]
    path = tmp_path / "dyn.toml"
    path.write_text("\n".join(lines) + "\n")
    return DynamicSSMPolicy(load_dynamic_spec(path), CELL)


def one_keypoint(name: str, offset_m: float, velocity_mps=(0.0, 0.0, 0.0), robot_v=None):
    """Only ``name`` visible, ``offset_m`` along +x from the flange; every other row hidden."""
    human = np.full((12, 3), np.nan)
    row = HUMAN_KEYPOINTS.index(name)
    human[row] = ROBOT_M[EE] + [offset_m, 0.0, 0.0]
    velocity = np.zeros((12, 3))
    velocity[row] = velocity_mps
    robot_velocity = np.zeros((9, 3)) if robot_v is None else robot_v
    return human, velocity, robot_velocity


def expected_override(pol: DynamicSSMPolicy, name: str, human_points: np.ndarray) -> float:
    """The largest level whose ISO 13855 separation fits every robot keypoint (SSM only)."""
    row = HUMAN_KEYPOINTS.index(name)
    best = 0.0
    for level, t, travel in zip(OVERRIDE_LEVELS, TIME_S, TRAVEL_M, strict=True):
        fits = True
        for j in range(9):
            d = np.linalg.norm(human_points[row] - ROBOT_M[j])
            surface = d - CELL.human.radii_m[row] - CELL.robot.radii_m[j]
            rest = travel[j] + pol._constant_m
            s = 2.0 * t + rest if 2.0 * t + rest <= 0.5 else max(1.6 * t + rest, 0.5)
            fits &= surface >= s
        if fits:
            best = level
    return best


@pytest.mark.parametrize("offset_m", [0.55, 0.7, 0.9, 1.3])
def test_head_override_is_the_iso13855_fit_by_hand(tmp_path, offset_m):
    pol = policy(tmp_path)
    human, velocity, robot_v = one_keypoint("nose", offset_m)
    obs = make_observation(human, velocity, ROBOT_M, robot_v, 1.0, 0.0, STOP)
    assert pol.act(obs) == pytest.approx(expected_override(pol, "nose", human))


def test_the_head_gets_no_pfl_allowance_but_a_still_hand_does(tmp_path):
    pol = policy(tmp_path)
    for t, (name, allowed) in enumerate((("nose", 0.0), ("r_wrist", 1.0))):
        human, velocity, robot_v = one_keypoint(name, 0.3)
        obs = make_observation(human, velocity, ROBOT_M, robot_v, 1.0, float(t), STOP)
        assert pol.act(obs) == allowed, name
    # the wrist's limit (lower arm 1.22 m/s at the cell's mass) minus the hand's approach
    limit = pol.pfl_limit_mps[HUMAN_KEYPOINTS.index("r_wrist")]
    assert 1.0 < limit < 1.4
    human, velocity, robot_v = one_keypoint("r_wrist", 0.3, velocity_mps=(-0.7, 0.0, 0.0))
    obs = make_observation(human, velocity, ROBOT_M, robot_v, 0.2, 2.0, STOP)
    by_hand = max(lv for lv in OVERRIDE_LEVELS if max(lv, 0.2) * 1.0 + 0.7 <= limit)
    assert pol.act(obs) == pytest.approx(by_hand)
    assert policy(tmp_path, pfl=False).act(obs) == 0.0


def test_the_humans_share_of_the_closing_speed_counts_not_the_robots(tmp_path):
    pol = policy(tmp_path)
    # the flange moving toward the nose at 0.5 m/s: closing 0.5, but the human is still
    robot_v = np.zeros((9, 3))
    robot_v[EE] = [0.5, 0.0, 0.0]
    human, velocity, _ = one_keypoint("nose", 1.3)
    obs = make_observation(human, velocity, ROBOT_M, robot_v, 1.0, 0.0, STOP)
    row = HUMAN_KEYPOINTS.index("nose")
    closing = obs["closing_speed_mps"].reshape(12, 9)[row, EE]
    robot_share = obs["robot_closing_speed_mps"].reshape(12, 9)[row, EE]
    assert closing == pytest.approx(0.5) and robot_share == pytest.approx(0.5)
    assert pol.act(obs) == pytest.approx(expected_override(pol, "nose", human))
    # the human approaching at 3 m/s: S = 3 T + R exceeds ISO 13855's K T
    human, velocity, _ = one_keypoint("nose", 1.3, velocity_mps=(-3.0, 0.0, 0.0))
    fast = make_observation(human, velocity, ROBOT_M, np.zeros((9, 3)), 1.0, 0.0, STOP)
    assert policy(tmp_path).act(fast) < policy(tmp_path).act(obs)


def test_margin_and_lookahead_only_ever_slow_down(tmp_path):
    human, velocity, robot_v = one_keypoint("nose", 0.9, velocity_mps=(-0.5, 0.0, 0.0))
    obs = make_observation(human, velocity, ROBOT_M, robot_v, 1.0, 0.0, STOP)
    bare = policy(tmp_path).act(obs)
    assert policy(tmp_path, margin_m=0.1).act(obs) <= bare
    assert policy(tmp_path, lookahead_s=0.5).act(obs) < bare


def test_fail_safe_input(tmp_path):
    pol = policy(tmp_path)
    human, velocity, robot_v = one_keypoint("nose", 2.5)
    assert pol.act(make_observation(human, velocity, ROBOT_M, robot_v, 1.0, 0.0, STOP)) == 1.0
    # unknown stop data (the worst case of the boxes): a stop whenever anyone is seen
    assert pol.act(make_observation(human, velocity, ROBOT_M, robot_v, 1.0, 0.1)) == 0.0
    nobody = np.full((12, 3), np.nan)
    assert pol.act(make_observation(nobody, velocity, ROBOT_M, robot_v, 1.0, 0.2)) == 1.0
    obs = make_observation(human, velocity, ROBOT_M, robot_v, 1.0, 0.3, STOP)
    obs["distances_m"][HUMAN_KEYPOINTS.index("nose") * 9] = np.nan  # NaN on a visible row
    assert pol.act(obs) == 0.0
    obs = make_observation(human, velocity, ROBOT_M, robot_v, 1.0, 0.4, STOP)
    obs["stop_travel_m"][3] = np.inf
    assert pol.act(obs) == 0.0
    del obs["stop_time_s"]
    with pytest.raises(ValueError, match="lacks key 'stop_time_s'"):
        pol.act(obs)


def nose_at(offset_m: float, time_s: float) -> dict:
    human, velocity, robot_v = one_keypoint("nose", offset_m)
    return make_observation(human, velocity, ROBOT_M, robot_v, 1.0, time_s, STOP)


def test_hold_and_the_discrete_variant(tmp_path):
    near = nose_at(0.3, 0.0)
    far = [nose_at(2.5, t) for t in (0.1, 0.6)]
    held = policy(tmp_path, hold_time_s=0.5)
    assert [held.act(o) for o in (near, *far)] == [0.0, 0.0, 1.0]
    discrete = policy(tmp_path, action="discrete")
    assert discrete.action_kind is ActionKind.DISCRETE
    mid = nose_at(0.9, 0.0)
    override = policy(tmp_path).act(mid)
    assert 0.42 <= override < 1.0
    assert discrete.act(mid) is Regime.REDUCED


def test_window_minimum():
    hold = WindowMinimum(1.0)
    assert [hold.update(v, t) for v, t in ((0.5, 0.0), (0.9, 0.5), (0.7, 1.2), (0.9, 1.6))] == [
        0.5,
        0.5,
        0.7,
        0.7,
    ]
    assert hold.update(0.9, 2.21) == 0.9
    with pytest.raises(ValueError, match="not go back"):
        hold.update(1.0, 0.0)


def test_the_file_and_its_errors(tmp_path):
    shipped = load("ssm_dynamic")
    assert isinstance(shipped, DynamicSSMPolicy) and shipped.action_kind is ActionKind.CONTINUOUS
    with pytest.raises(ConfigError, match="no threshold rules"):
        load_policy_spec("ssm_dynamic")
    path = tmp_path / "bad.toml"
    path.write_text('kind = "ssm_dynamic"\nmargin_m = -0.1\n')
    with pytest.raises(ConfigError, match="margin_m"):
        load(path)
    path.write_text('kind = "ssm_dynamic"\nspeed = 2\n')
    with pytest.raises(ConfigError, match="speed"):
        load(path)


def test_no_violation_of_a_tracked_part_with_a_perfect_sensor(paper_cell):
    """The judge's own criterion, kept: only parts no keypoint covers are ever violated."""
    env = gym.make("hri_env/IiwaCellContinuous-v3", cell=paper_cell, cycles=1, operator="lean_in",
                   sensor="perfect")  # fmt: skip
    pol = load("ssm_dynamic", paper_cell)
    obs, _ = env.reset(seed=1)
    pol.reset()
    slowed = False
    while True:
        command = pol.act(obs)
        slowed |= command < 1.0
        obs, _, terminated, truncated, info = env.step(encode_action(pol.action_kind, command))
        if terminated or truncated:
            break
    metrics = info["episode_metrics"]
    assert terminated and slowed
    tracked = metrics["violation_time_s"] - metrics["violation_time_untracked_s"]
    assert math.isclose(tracked, 0.0, abs_tol=1e-9), metrics
