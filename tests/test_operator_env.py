"""The learned operator: the controlled person, the operator env, its rewards, learned:PATH."""

from __future__ import annotations

import math
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from hri_env import OPERATOR_ENV_ID
from hri_env.cell import load_cell
from hri_env.config import ConfigError
from hri_env.envs.operator_env import RewardWeights, adversary_reward
from hri_env.geometry import CapsuleSet
from hri_env.human.body import grasp_points
from hri_env.human.controlled import (
    ACTION_SIZE,
    ANGLE_RANGES_RAD,
    REACH_FRACTION,
    ControlledOperator,
    target_velocity,
)
from hri_env.human.operator import RobotView
from hri_env.human.skeleton import SHOULDER_INDEX
from hri_env.sim.cell_sim import operator_layout
from hri_env.training.operator import parse_operator_config

LAYOUT = operator_layout(load_cell())
FRAME_S = 1.0 / 30.0


def person(**changes: object) -> ControlledOperator:
    op = ControlledOperator(**{**LAYOUT, "standby_radius_m": 0.0, **changes})
    op.reset(np.random.default_rng(0))
    return op


def action(**components: float) -> np.ndarray:
    names = {"vx": 0, "vy": 1, "yaw": 2, "pitch": 3, "roll": 4, "head_yaw": 5, "head_pitch": 6}
    names.update({"rx": 7, "ry": 8, "rz": 9, "lx": 10, "ly": 11, "lz": 12})
    a = np.zeros(ACTION_SIZE)
    for name, value in components.items():
        a[names[name]] = value
    return a


def view(t_s: float) -> RobotView:
    far = CapsuleSet(("far",), np.full((1, 3), -5.0), np.full((1, 3), -5.0), np.array([0.1]))
    return RobotView(t_s, np.full((9, 3), -5.0), far, 0.0, 0.0)


# --- limits, by hand ---------------------------------------------------------------------------


def test_actions_beyond_the_limits_are_clipped_to_human_speeds():
    v = target_velocity(action(vx=-5.0, vy=5.0, yaw=2.0, pitch=0.5, rx=1.0, ry=1.0, lx=0.6))
    # pelvis: (-1, 1) * 1.6 m/s has norm 2.26 > 1.6: scaled to 1.6 m/s, direction kept
    assert v[0:2] == pytest.approx([-1.6 / math.sqrt(2), 1.6 / math.sqrt(2)])
    assert v[2] == pytest.approx(3.0)  # yaw rate clipped at 1 x 3 rad/s
    assert v[3] == pytest.approx(0.75)  # half of 1.5 rad/s
    assert v[7:10] == pytest.approx([math.sqrt(2), math.sqrt(2), 0.0])  # (2, 2, 0) -> 2 m/s
    assert v[10:13] == pytest.approx([1.2, 0.0, 0.0])  # within the limit: unchanged
    assert np.all(target_velocity(np.full(ACTION_SIZE, np.nan)) == 0.0)
    with pytest.raises(ValueError, match="13 values"):
        target_velocity(np.zeros(3))


def test_walking_ramps_at_the_acceleration_limit_to_1_6_mps():
    op = person()
    x0 = op.state_at(0.0)[0][0]
    op.set_command(action(vx=-1.0))
    q, v = op.state_at(0.2)  # accelerating at 4 m/s^2: 0.8 m/s, 0.08 m
    assert v[0] == pytest.approx(-0.8)
    assert q[0] == pytest.approx(x0 - 0.08)
    q, v = op.state_at(0.8)  # 1.6 m/s from 0.4 s: 1.6 * 0.8 - 0.5 * 1.6 * 0.4 = 0.96 m
    assert v[0] == pytest.approx(-1.6)
    assert q[0] == pytest.approx(x0 - 0.96)


def test_ranges_hold_angles_the_table_and_the_reach():
    op = person()
    op.set_command(action(vx=-1.0, pitch=1.0, head_yaw=-1.0, rx=1.0))
    q, v = op.state_at(5.0)
    assert q[3] == pytest.approx(ANGLE_RANGES_RAD["trunk_pitch"][1]) and v[3] == 0.0
    assert q[5] == pytest.approx(ANGLE_RANGES_RAD["head_yaw"][0]) and v[5] == 0.0
    margin = op.body.radius_m("chest") + 0.02
    assert q[0] == pytest.approx(op.edge_x_m + margin)  # walked into the table: stopped
    assert v[0] == pytest.approx(0.0)
    keypoints = op.keypoints_at(5.0)
    hand = grasp_points(keypoints, op.body)[0]
    reach = REACH_FRACTION * (op.body.upper_arm_m + op.body.forearm_m + op.body.grasp_offset_m)
    assert np.linalg.norm(hand - keypoints[SHOULDER_INDEX["right"]]) <= reach + 1e-6
    op.observe_robot(view(5.0))
    op.set_command(action())
    assert op.effort.out_of_range > 0.0  # the command pushed beyond ranges
    assert op.effort.jerk > 0.0


def test_a_new_command_keeps_the_keypoints_already_answered():
    op = person()
    op.set_command(action(vx=-1.0, rz=1.0))
    before = op.keypoints_at(0.5)
    op.observe_robot(view(0.5))
    op.set_command(action(vy=1.0, pitch=1.0, lx=-1.0))
    np.testing.assert_array_equal(op.keypoints_at(0.5), before)
    # and the motion goes on from there without a jump
    step = np.abs(op.keypoints_at(0.5 + FRAME_S) - before).max()
    assert step < 4.0 * FRAME_S


def test_no_keypoint_jumps_under_random_commands():
    op = person()
    rng = np.random.default_rng(3)
    previous = op.keypoints_at(0.0)
    fastest = 0.0
    for k in range(1, 120):
        op.observe_robot(view((k - 1) * FRAME_S))
        op.set_command(rng.uniform(-1.5, 1.5, ACTION_SIZE))
        keypoints = op.keypoints_at(k * FRAME_S)
        fastest = max(fastest, np.linalg.norm(keypoints - previous, axis=1).max() / FRAME_S)
        previous = keypoints
    assert np.isfinite(previous).all()
    assert fastest < 8.0  # 1.6 walking + 2 hand + turns of the body: no teleport


# --- the worker's events -----------------------------------------------------------------------


def test_worker_counts_a_fetch_then_a_replace():
    start = person()
    hand = grasp_points(start.keypoints_at(0.0), start.body)[0]
    # a hand-built cell: an object where the right hand hangs at the start, the tray
    # (0.15 m inside the table edge) 0.25 m in front of it (the person faces -x)
    op = person(
        object_positions_m=[hand], table_edge_x_m=hand[0] - 0.25 + 0.15, table_top_z_m=hand[2] - 0.3
    )
    tray = op.trays_m[0]
    t, goal, events = 0.0, tray, []
    for _ in range(120):
        op.observe_robot(view(t))
        events.append(op.events)
        now = grasp_points(op.keypoints_at(t), op.body)[0]
        world = np.clip(4.0 * (goal - now), -1.0, 1.0)
        # facing -x: forward is -x, left is -y
        op.set_command(action(rx=-world[0], ry=-world[1], rz=world[2]))
        t += FRAME_S
    assert events[0] == 1  # fetched at once: the hand was at the object
    assert events[-1] == 2  # then replaced at the tray
    assert np.linalg.norm(grasp_points(op.keypoints_at(t), op.body)[0] - tray) < 0.08


# --- the adversary's reward --------------------------------------------------------------------


def test_adversary_reward_by_hand():
    w = RewardWeights()
    base = {"cost_violation": 0.0, "unsafe_contacts": 0, "min_true_separation_m": 0.5}
    base["ee_speed_mps"] = 0.5
    assert adversary_reward(base, w, FRAME_S) == 0.0
    violated = {**base, "cost_violation": 0.02}
    assert adversary_reward(violated, w, FRAME_S) == pytest.approx(30.0 * 0.02)
    near = {**base, "min_true_separation_m": 0.05}
    assert adversary_reward(near, w, FRAME_S) == pytest.approx(10.0 * FRAME_S)
    assert adversary_reward({**near, "ee_speed_mps": 0.0}, w, FRAME_S) == 0.0  # robot still
    contact = {**base, "unsafe_contacts": 1}
    assert adversary_reward(contact, w, FRAME_S) == pytest.approx(5.0)
    with pytest.raises(ValueError, match="near_miss_m"):
        RewardWeights(near_miss_m=-1.0)


def _run(kind: str, walk_in: bool, seed: int = 0) -> tuple[float, float, dict]:
    env = gym.make(
        OPERATOR_ENV_ID,
        kind=kind,
        against="full",
        cycles=1,
        sensor="perfect",
        max_episode_time_s=6.0,
        disable_env_checker=True,
    )
    env.reset(seed=seed)
    total, done, info = 0.0, False, {}
    while not done:
        a = action(vx=-1.0, rx=1.0) if walk_in else action()
        _, reward, terminated, truncated, info = env.step(a)
        total += reward
        done = terminated or truncated
    env.close()
    return total, info["episode_metrics"]["violation_time_s"], info


def test_adversary_return_rises_with_the_violation_time_it_causes():
    still_return, still_violation, _ = _run("adversary", walk_in=False)
    in_return, in_violation, info = _run("adversary", walk_in=True)
    assert in_violation > still_violation + 0.5
    assert in_return > still_return + 30.0 * 0.5 - 5.0
    assert {"penalty", "jerk", "at_limit", "out_of_range", "events_per_min"} <= set(info)


# --- the env -----------------------------------------------------------------------------------


def test_operator_env_passes_the_gymnasium_checker():
    env = gym.make(OPERATOR_ENV_ID, cycles=1, sensor="perfect", max_episode_time_s=2.0).unwrapped
    with pytest.warns(UserWarning, match="infinity"):
        check_env(env, skip_render_check=True)
    assert env.action_space.shape == (ACTION_SIZE,)
    env.close()


def test_operator_env_is_deterministic_per_seed():
    def rollout(seed: int) -> tuple[list[np.ndarray], list[float]]:
        env = gym.make(OPERATOR_ENV_ID, cycles=1, max_episode_time_s=1.0, disable_env_checker=True)
        obs, _ = env.reset(seed=seed)
        rng = np.random.default_rng(7)
        observations, rewards = [np.concatenate(list(obs.values()))], []
        for _ in range(20):
            obs, reward, *_ = env.step(rng.uniform(-1, 1, ACTION_SIZE).astype(np.float32))
            observations.append(np.concatenate(list(obs.values())))
            rewards.append(reward)
        env.close()
        return observations, rewards

    first, again, other = rollout(4), rollout(4), rollout(5)
    np.testing.assert_array_equal(np.array(first[0]), np.array(again[0]))
    assert first[1] == again[1]
    assert not np.array_equal(np.array(first[0]), np.array(other[0]))


def test_worker_reward_is_its_events():
    env = gym.make(
        OPERATOR_ENV_ID, kind="worker", cycles=1, max_episode_time_s=1.0, disable_env_checker=True
    )
    env.reset(seed=0)
    total, info = 0.0, {}
    for _ in range(30):
        _, reward, _, _, info = env.step(np.zeros(ACTION_SIZE, np.float32))
        total += reward + info["penalty"]
    assert total == info["operator_events"]
    env.close()


# --- the config --------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("data", "key", "message"),
    [
        ({"against": "scenario5"}, "kind", "give --kind worker or adversary"),
        ({"kind": "adversary"}, "against", "give --against POLICY"),
        ({"kind": "thief", "against": "full"}, "kind", "must be one of worker, adversary"),
        ({"kind": "worker", "against": "full", "operators": ["lean_in"]}, "operators", "robot"),
        (
            {"kind": "worker", "against": "full", "reward": {"speed_weight": 1.0}},
            "reward.speed_weight",
            "unknown key",
        ),
        (
            {"kind": "worker", "against": "full", "env_id": "hri_env/IiwaCell-v3"},
            "env_id",
            "must be one of hri_env/IiwaCellOperator-v1",
        ),
    ],
)
def test_bad_operator_configs_name_the_key(data, key, message):
    with pytest.raises(ConfigError, match=message) as caught:
        parse_operator_config(data, "o.toml")
    assert key in str(caught.value)


def test_shipped_adversary_config_loads():
    from hri_env.training.operator import load_operator_config

    path = Path(__file__).parent.parent / "configs" / "adversary_scenario5.toml"
    config = load_operator_config(path, kind="worker")
    assert (config.kind, config.against, config.train.action_type) == (
        "worker",
        "scenario5",
        "operator",
    )
    assert config.reward.near_miss_m == 0.1
