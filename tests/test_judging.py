"""envs.judging: the judge's per-part inputs from a ground-truth sample."""

import math

import numpy as np
import pytest

from hri_env.cell import load_cell
from hri_env.envs.judging import judge_input
from hri_env.human.body import BodyModel
from hri_env.human.skeleton import Pose, synthesize_skeleton
from hri_env.keypoints import COCO18_INDEX
from hri_env.robot.model import RobotModel
from hri_env.robot.motion import JointState
from hri_env.sim.ground_truth import GroundTruth


@pytest.fixture(scope="module")
def setting():
    robot, body = RobotModel(), BodyModel(1.75)
    keypoints = synthesize_skeleton(
        Pose(pelvis_xy_m=(0.9, 0.1), yaw_rad=math.pi),
        body.anthropometry,
        load_cell().layout.floor_z_m,
    )
    keypoints[COCO18_INDEX["l_wrist"]] = np.nan  # the left forearm and hand are absent
    return robot, body, body.capsules(keypoints)


def state(q, qdot, sdot, ee_speed):
    return JointState(0.0, q, qdot, 0.0, sdot, ee_speed, 1.0, 0)


def test_moving_robot_speeds_toward_each_part(setting):
    robot, body, human = setting
    q = np.array([0.2, 0.6, -0.3, -1.2, 0.4, 0.9, -0.2])
    qdot = np.array([0.5, -0.3, 0.2, 0.4, -0.6, 0.3, 0.8])
    sample = GroundTruth(robot, body.names, body.regions).reset(0.0, q, qdot, human)
    result = judge_input(sample, state(q, qdot, 0.9, 0.05), dt_s=0.033, stopping_time_s=0.4)
    pairs = sample.pairs
    fastest = 0.0
    for j in range(len(body.names)):
        if np.isnan(sample.part_distance_m[j]):
            assert math.isnan(result.distance_m[j]) and math.isnan(result.robot_speed_toward_mps[j])
            continue
        i = int(np.nanargmin(pairs.distance_m[:, j]))
        velocity = robot.point_velocity(q, qdot, pairs.links[i], pairs.robot_point_m[i, j])
        assert result.distance_m[j] == pairs.distance_m[i, j]
        assert result.robot_speed_toward_mps[j] == pytest.approx(
            velocity @ pairs.normal[i, j], abs=1e-12
        )
        fastest = max(fastest, float(np.linalg.norm(velocity)))
    assert result.robot_max_point_speed_mps == pytest.approx(max(fastest, 0.05), abs=1e-12)
    assert (result.t_s, result.dt_s, result.robot_stopping_time_s) == (0.0, 0.033, 0.4)
    assert np.isnan(result.human_speed_mps).all() and result.contacts == ()


def test_standing_robot_has_no_speed_toward_present_parts(setting):
    robot, body, human = setting
    q = np.zeros(7)
    sample = GroundTruth(robot, body.names, body.regions).reset(0.0, q, np.zeros(7), human)
    result = judge_input(sample, state(q, np.zeros(7), 0.0, 0.0), dt_s=0.0, stopping_time_s=0.0)
    absent = np.isnan(sample.part_distance_m)
    assert [body.names[j] for j in np.flatnonzero(absent)] == ["l_forearm", "l_hand"]
    np.testing.assert_array_equal(result.robot_speed_toward_mps[~absent], 0.0)
    assert np.isnan(result.robot_speed_toward_mps[absent]).all()
    assert result.robot_max_point_speed_mps == 0.0
