"""Operators that react to the robot: the interface, the three variants, an end-to-end outcome."""

import gymnasium as gym
import numpy as np
import pytest
from test_scripted_operator import LAYOUT, run_beside_robot

import hri_env  # noqa: F401 (registers the env ids)
from hri_env.human import BodyModel, ScriptedOperator, grasp_points
from hri_env.human.anthropometry import Anthropometry
from hri_env.human.operator import ReactiveOperator, RobotView, reacts_to_robot
from hri_env.human.scripted import REACTING_VARIANTS
from hri_env.policies import load
from hri_env.robot.model import READY_CONFIGURATION_RAD, RobotModel

EDGE_X = LAYOUT["table_edge_x_m"]


@pytest.fixture(scope="module")
def robot():
    return RobotModel()


def _view(robot, t_s: float, ee_speed_mps: float) -> RobotView:
    q = np.array(READY_CONFIGURATION_RAD)
    return RobotView(
        t_s, robot.keypoint_positions(q), robot.collision_capsules(q), ee_speed_mps, 0.5
    )


def test_reacting_variants_say_so_and_open_loop_ones_do_not():
    for variant in ("replace_object", "lean_in", "reach_across", "walk_past"):
        assert not reacts_to_robot(ScriptedOperator(variant, **LAYOUT))
    for variant in REACTING_VARIANTS:
        op = ScriptedOperator(variant, **LAYOUT)
        assert reacts_to_robot(op) and isinstance(op, ReactiveOperator)


def test_lean_over_waits_for_the_robot_to_move_and_never_rewrites_the_past(robot):
    def episode(moving_from_s: float | None):
        op = ScriptedOperator("lean_over", **LAYOUT)
        op.reset(np.random.default_rng(4))
        times = np.arange(0.0, 45.0, 1 / 30)
        out = []
        for i, t in enumerate(times):
            moving = moving_from_s is not None and t >= moving_from_s
            op.observe_robot(_view(robot, t, 0.8 if moving else 0.0))
            out.append(op.keypoints_at(t))
            if i >= 15:  # earlier times are answered the same after the observation
                assert np.array_equal(op.keypoints_at(times[i - 15]), out[i - 15])
        return op, times, np.array(out)

    still, times, kp_still = episode(None)
    moving, _, kp_moving = episode(18.0)
    # A robot at rest: the operator waits the full 10 s at the table, then leans anyway.
    assert still.visits[0].reacted_s is None
    # A robot that starts moving at 18 s (after the operator arrived): it leans then.
    reacted = moving.visits[0].reacted_s
    assert reacted is not None and 18.0 <= reacted < 18.0 + 1.5 + 1 / 30
    # Up to the reaction both episodes are the same, bit for bit; after it they differ.
    before = times <= reacted
    assert np.array_equal(kp_still[before], kp_moving[before])
    assert not np.array_equal(kp_still[~before], kp_moving[~before])
    # The same seed and the same robot states give the same keypoints.
    _, _, again = episode(18.0)
    assert np.array_equal(again, kp_moving)


def test_lean_over_puts_head_and_chest_over_the_table_into_the_moving_robot():
    op, _, _, frames = run_beside_robot("lean_over", seed=0, run_s=30.0, dt_s=1 / 30)
    visit = op.visits[0]
    assert visit.reacted_s is not None
    body = BodyModel(op.height_m)
    frame_t = np.array([f.t_s for f in frames])
    reach_m = 0.8
    hits = 0
    for f in frames:
        if not visit.dwell_start_s <= f.t_s <= visit.dwell_end_s:
            continue
        parts = body.capsules(f.true_keypoints_m)
        for name in ("skull", "chest"):
            i = body.names.index(name)
            centre = 0.5 * (parts.start_m[i] + parts.end_m[i])
            over_table = abs(centre[1]) < 0.6 and centre[0] < EDGE_X and centre[2] > 0.0
            assert over_table
            assert np.linalg.norm(centre) < reach_m + 0.2
        skull = parts.start_m[body.names.index("skull")]
        near = np.linalg.norm(f.robot_keypoints_m[-3:] - skull, axis=1).min()
        if near < 0.25 and f.robot.ee_speed_mps > 0.1:
            hits += 1
    # The head comes within 25 cm of the moving robot's wrist and hand.
    assert hits > 0
    assert frame_t[-1] >= visit.dwell_end_s


def test_reach_into_path_puts_the_hand_into_the_transfer_path_while_the_robot_moves():
    op, t, kp, frames = run_beside_robot("reach_into_path", seed=1, run_s=40.0, dt_s=1 / 30)
    visit = op.visits[0]
    assert visit.reacted_s is not None and visit.target_m is not None
    moving = {round(f.t_s, 6): f.robot.ee_speed_mps for f in frames}
    assert max(v for k, v in moving.items() if abs(k - visit.reacted_s) < 0.02) > 0.1
    hand = grasp_points(kp, Anthropometry(op.height_m))[:, 0 if visit.arm == "right" else 1]
    during = (t >= visit.dwell_start_s) & (t <= visit.dwell_end_s)
    assert during.any()
    # Between the objects' x +- 10 cm, between their y, above the table.
    assert (np.abs(hand[during, 0] - 0.55) < 0.15).all()
    assert (np.abs(hand[during, 1]) < 0.3).all()
    assert (hand[during, 2] > 0.05).all()


def test_handover_early_reaches_for_the_object_the_robot_is_at():
    op, t, kp, frames = run_beside_robot("handover_early", seed=2, run_s=40.0, dt_s=1 / 30)
    visit = op.visits[0]
    assert visit.reacted_s is not None and visit.object_index is not None
    obj = LAYOUT["object_positions_m"][visit.object_index]
    at_reaction = min(frames, key=lambda f: abs(f.t_s - visit.reacted_s))
    ee = at_reaction.robot_keypoints_m[-1]
    assert np.hypot(*(ee[:2] - obj[:2])) <= 0.25 and ee[2] <= obj[2] + 0.35
    hand = grasp_points(kp, Anthropometry(op.height_m))[:, 0 if visit.arm == "right" else 1]
    during = (t >= visit.dwell_start_s) & (t <= visit.dwell_end_s)
    assert np.linalg.norm(hand[during] - visit.target_m, axis=1).max() < 0.03
    # The hand arrives within 1.5 s of the robot coming down to the object.
    assert visit.dwell_start_s - visit.reacted_s < 1.5


def _episode(policy_name: str, seed: int):
    env = gym.make(
        "hri_env/IiwaCell-v3",
        operator="lean_over",
        sensor="perfect",
        cycles=10,
        max_episode_time_s=26.0,
    )
    policy = None if policy_name == "full" else load(policy_name)
    obs, _ = env.reset(seed=seed)
    if policy is not None:
        policy.reset(seed)
    while True:
        action = 2 if policy is None else int(policy.act(obs))
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            operator = env.unwrapped.operator
            env.close()
            return info["episode_metrics"], operator


def test_lean_over_gives_unsafe_contacts_at_full_speed_and_none_under_scenario4():
    """End to end: the benchmark can catch an unsafe policy, and a rule policy passes."""
    full, operator = _episode("full", seed=0)
    assert operator.visits[0].reacted_s is not None  # the lean happened in the run
    assert full["unsafe_contacts"] > 0
    assert full["head_contacts"] > 0
    rule, operator = _episode("scenario4", seed=0)
    assert operator.visits and operator.visits[0].dwell_end_s < 26.0
    assert rule["unsafe_contacts"] == 0
    assert rule["min_separation_m"] < 0.2  # it did lean into the robot's space
