"""The batched forward kinematics against pinocchio, and cell i of N against N = 1."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from hri_env.resources import DEFAULT_URDF_PATH
from hri_env.robot.kinematics import ChainKinematics
from hri_env.robot.model import RobotModel

TOLERANCE = 1e-12


@pytest.fixture(scope="module")
def pin_model() -> pin.Model:
    return pin.buildModelFromUrdf(str(DEFAULT_URDF_PATH))


@pytest.fixture(scope="module")
def states(pin_model: pin.Model) -> tuple[np.ndarray, np.ndarray]:
    """200 configurations over twice the joint ranges and joint speeds up to 3 rad/s."""
    rng = np.random.default_rng(7)
    q = rng.uniform(2 * pin_model.lowerPositionLimit, 2 * pin_model.upperPositionLimit, (200, 7))
    return q, rng.uniform(-3.0, 3.0, (200, 7))


def test_joint_placements_match_pinocchio(pin_model: pin.Model, states) -> None:
    q, _ = states
    chain = ChainKinematics.from_model(pin_model)
    placements = chain.placements(q)
    data = pin_model.createData()
    assert placements.shape == (200, 8, 4, 4)
    for cell, q_cell in enumerate(q):
        pin.forwardKinematics(pin_model, data, q_cell)
        for joint in range(pin_model.njoints):
            expected = data.oMi[joint].homogeneous
            np.testing.assert_allclose(placements[cell, joint], expected, rtol=0, atol=TOLERANCE)


def test_keypoint_positions_and_velocities_match_pinocchio_frames(
    robot_model: RobotModel, pin_model: pin.Model, states
) -> None:
    q, qdot = states
    positions = robot_model.keypoint_positions(q)
    velocities = robot_model.keypoint_velocities(q, qdot)
    assert positions.shape == velocities.shape == (200, 9, 3)
    data = pin_model.createData()
    frames = [pin_model.getFrameId(name) for name in robot_model.keypoint_names]
    for cell in range(len(q)):
        pin.forwardKinematics(pin_model, data, q[cell], qdot[cell])
        pin.updateFramePlacements(pin_model, data)
        for k, frame in enumerate(frames):
            expected_x = data.oMf[frame].translation
            frame_velocity = pin.getFrameVelocity(pin_model, data, frame, pin.LOCAL_WORLD_ALIGNED)
            np.testing.assert_allclose(positions[cell, k], expected_x, rtol=0, atol=TOLERANCE)
            np.testing.assert_allclose(
                velocities[cell, k], frame_velocity.linear, rtol=0, atol=TOLERANCE
            )


def test_capsule_point_velocities_match_pinocchio_jacobians(
    robot_model: RobotModel, states
) -> None:
    q, qdot = states
    for cell in range(0, 200, 20):
        capsules = robot_model.collision_capsules(q[cell])
        index = np.arange(len(capsules))
        points = 0.5 * (capsules.start_m + capsules.end_m)
        velocities = robot_model.capsule_point_velocities(q[cell], qdot[cell], index, points)
        for i, link in enumerate(robot_model.link_names):
            jacobian = robot_model.point_jacobian(q[cell], link, points[i])  # pinocchio's
            np.testing.assert_allclose(velocities[i], jacobian @ qdot[cell], atol=TOLERANCE)


@pytest.mark.parametrize("count", [1, 7, 64])
def test_cell_i_of_a_batch_is_the_batch_of_one_to_the_last_digit(
    robot_model: RobotModel, states, count: int
) -> None:
    q, qdot = states[0][:count], states[1][:count]
    positions = robot_model.keypoint_positions(q)
    velocities = robot_model.keypoint_velocities(q, qdot)
    capsules = robot_model.collision_capsules(q)
    assert capsules.start_m.shape == (count, len(robot_model.link_names), 3)
    for cell in range(count):
        single = robot_model.collision_capsules(q[cell])
        np.testing.assert_array_equal(positions[cell], robot_model.keypoint_positions(q[cell]))
        np.testing.assert_array_equal(
            velocities[cell], robot_model.keypoint_velocities(q[cell], qdot[cell])
        )
        np.testing.assert_array_equal(capsules.start_m[cell], single.start_m)
        np.testing.assert_array_equal(capsules.end_m[cell], single.end_m)


def test_batched_inputs_are_checked(robot_model: RobotModel) -> None:
    with pytest.raises(ValueError, match=r"q must have shape \(7,\) or \(N, 7\), got \(3, 6\)"):
        robot_model.keypoint_positions(np.zeros((3, 6)))
    with pytest.raises(ValueError, match="q must be finite"):
        robot_model.collision_capsules(np.array([np.zeros(7), np.full(7, np.nan)]))
    with pytest.raises(ValueError, match=r"qdot must have the shape of q \(2, 7\)"):
        robot_model.keypoint_velocities(np.zeros((2, 7)), np.zeros((3, 7)))
    with pytest.raises(ValueError, match=r"must have shape \(7,\), got \(2, 7\)"):
        robot_model.point_velocity(np.zeros((2, 7)), np.zeros(7), "iiwa_link_7", np.zeros(3))


def test_a_chain_that_is_not_revolute_is_refused() -> None:
    model = pin.Model()
    model.addJoint(0, pin.JointModelPX(), pin.SE3.Identity(), "slide")
    with pytest.raises(ValueError, match="'slide': JointModelPX is not revolute"):
        ChainKinematics.from_model(model)
    branched = pin.Model()
    branched.addJoint(0, pin.JointModelRZ(), pin.SE3.Identity(), "a")
    branched.addJoint(0, pin.JointModelRZ(), pin.SE3.Identity(), "b")
    with pytest.raises(ValueError, match="'b': not a serial chain"):
        ChainKinematics.from_model(branched)
