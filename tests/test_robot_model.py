"""RobotModel: kinematics, Jacobians, effective mass, IK and capsules against hand values."""

from __future__ import annotations

import math

import numpy as np
import pybullet
import pytest
from pybullet_utils.bullet_client import BulletClient

from hri_env.geometry import CapsuleSet
from hri_env.keypoints import ROBOT_KEYPOINTS
from hri_env.resources import DEFAULT_URDF_PATH
from hri_env.robot.model import (
    FLANGE_DOWN_ROTATION,
    READY_CONFIGURATION_RAD,
    InverseKinematicsError,
    RobotModel,
)

KEYPOINT_Z_M = [0.0, 0.1475, 0.34, 0.5475, 0.74, 0.9475, 1.14, 1.231, 1.266]
OBJECT_CENTRES_M = [np.array([0.55, 0.30, 0.025]), np.array([0.55, -0.30, 0.025])]
GRASP_CLEARANCE_M = 0.10  # flange above the object centre at the grasp (no gripper)
APPROACH_HEIGHT_M = 0.15  # approach pose above the grasp pose


@pytest.fixture(scope="module")
def model(robot_model: RobotModel) -> RobotModel:
    return robot_model


@pytest.fixture(scope="module")
def configurations(model: RobotModel) -> np.ndarray:
    rng = np.random.default_rng(42)
    return rng.uniform(model.lower_limits_rad, model.upper_limits_rad, size=(10, 7))


def test_attributes_match_facts(model: RobotModel) -> None:
    assert model.nq == 7
    assert model.joint_names == tuple(f"iiwa_joint_{i}" for i in range(1, 8))
    assert model.keypoint_names == ROBOT_KEYPOINTS
    np.testing.assert_allclose(
        model.upper_limits_rad, np.radians([170, 120, 170, 120, 170, 120, 175])
    )
    np.testing.assert_allclose(model.lower_limits_rad, -model.upper_limits_rad)
    np.testing.assert_allclose(
        model.velocity_limits_radps, np.radians([98, 98, 100, 130, 140, 180, 180])
    )
    np.testing.assert_allclose(model.effort_limits_nm, [176, 176, 110, 110, 110, 40, 40])
    assert model.total_mass_kg == pytest.approx(23.9)
    assert model.moving_mass_kg == pytest.approx(23.9 - 4.856)
    with pytest.raises(ValueError):
        model.upper_limits_rad[0] = 0.0  # read-only


def test_keypoints_at_zero(model: RobotModel) -> None:
    keypoints = model.keypoint_positions(np.zeros(7))
    assert keypoints.shape == (9, 3)
    np.testing.assert_allclose(keypoints[:, :2], 0.0, atol=1e-12)
    np.testing.assert_allclose(keypoints[:, 2], KEYPOINT_Z_M, atol=1e-12)
    np.testing.assert_allclose(model.ee_position(np.zeros(7)), [0.0, 0.0, 1.266], atol=1e-12)


def test_keypoints_by_hand_with_elbow_bent(model: RobotModel) -> None:
    # q4 = -90 deg about -y is +90 deg about +y: the forearm points along +x.
    q = np.zeros(7)
    q[3] = -math.pi / 2
    keypoints = model.keypoint_positions(q)
    np.testing.assert_allclose(keypoints[4], [0.0, 0.0, 0.74], atol=1e-12)
    np.testing.assert_allclose(keypoints[5], [0.2075, 0.0, 0.74], atol=1e-12)
    np.testing.assert_allclose(keypoints[8], [0.526, 0.0, 0.74], atol=1e-12)


def test_results_follow_q_and_are_not_aliased(model: RobotModel) -> None:
    q = np.zeros(7)
    first = model.keypoint_positions(q)
    q[1] = 0.5  # the caller mutates its array in place: no stale cache
    second = model.keypoint_positions(q)
    assert not np.allclose(first, second)
    np.testing.assert_allclose(model.keypoint_positions(np.zeros(7)), first)
    np.testing.assert_allclose(second[8, 0], 0.926 * math.sin(0.5), atol=1e-12)


def test_cached_kinematics_follow_q_and_qdot_and_stay_read_only(model: RobotModel) -> None:
    q, qdot = np.full(7, 0.3), np.full(7, 0.5)
    capsules = model.collision_capsules(q)
    with pytest.raises(ValueError, match="read-only"):
        capsules.start_m[0, 0] = 1.0  # shared with every caller at this q
    index, points = np.arange(len(capsules)), capsules.end_m.copy()
    first = model.capsule_point_velocities(q, qdot, index, points)
    qdot[0] = -0.5  # mutated in place: no stale velocities
    second = model.capsule_point_velocities(q, qdot, index, points)
    assert not np.allclose(first, second)
    for i, link in enumerate(model.link_names):
        expected = model.point_velocity(q, qdot, link, points[i])
        np.testing.assert_allclose(second[i], expected, atol=1e-12)


def test_jacobians_match_finite_differences(model: RobotModel, configurations) -> None:
    step = 1e-6
    for q in configurations[:5]:
        jacobian = model.ee_linear_jacobian(q)
        numeric = np.empty((3, 7))
        for j in range(7):
            dq = np.zeros(7)
            dq[j] = step
            numeric[:, j] = (model.ee_position(q + dq) - model.ee_position(q - dq)) / (2 * step)
        np.testing.assert_allclose(jacobian, numeric, atol=1e-7)
        full = model.frame_jacobian(q, "iiwa_flange")
        np.testing.assert_allclose(full[:3], jacobian)


def test_velocities_match_finite_differences(model: RobotModel, configurations) -> None:
    rng = np.random.default_rng(1)
    dt = 1e-6
    for q in configurations[:5]:
        qdot = rng.uniform(-1.0, 1.0, 7)
        numeric = (
            model.keypoint_positions(q + qdot * dt) - model.keypoint_positions(q - qdot * dt)
        ) / (2 * dt)
        np.testing.assert_allclose(model.keypoint_velocities(q, qdot), numeric, atol=1e-7)
        np.testing.assert_allclose(model.ee_velocity(q, qdot), numeric[8], atol=1e-7)


def test_point_velocity_of_a_point_on_a_link(model: RobotModel, configurations) -> None:
    rng = np.random.default_rng(2)
    dt = 1e-6
    offset = np.array([0.07, 0.0, 0.1])  # a point on link 4's surface, in the link frame

    def point_at(q: np.ndarray) -> np.ndarray:
        position, rotation = model.frame_placement(q, "iiwa_link_4")
        return position + rotation @ offset

    for q in configurations[:5]:
        qdot = rng.uniform(-1.0, 1.0, 7)
        numeric = (point_at(q + qdot * dt) - point_at(q - qdot * dt)) / (2 * dt)
        velocity = model.point_velocity(q, qdot, "iiwa_link_4", point_at(q))
        np.testing.assert_allclose(velocity, numeric, atol=1e-7)
    base_point = [0.1, 0.0, 0.05]
    velocity = model.point_velocity(configurations[0], np.ones(7), "iiwa_link_0", base_point)
    np.testing.assert_allclose(velocity, 0.0)


def test_effective_mass_properties(model: RobotModel, configurations) -> None:
    rng = np.random.default_rng(3)
    for q in configurations:
        point = model.ee_position(q)
        well_conditioned = np.linalg.svd(model.ee_linear_jacobian(q), compute_uv=False)[-1] > 0.1
        for _ in range(5):
            direction = rng.normal(size=3)
            mass = model.effective_mass_kg(q, "iiwa_flange", point, direction)
            assert mass > 0.0
            if well_conditioned:  # near a singularity the effective mass grows without bound
                assert mass < model.total_mass_kg
            # Scale invariant in the direction, symmetric in its sign.
            assert model.effective_mass_kg(q, "iiwa_flange", point, -3.0 * direction) == (
                pytest.approx(mass)
            )
    # Stretched arm: no joint moves the flange along the arm; the fixed base never moves.
    assert model.effective_mass_kg(np.zeros(7), "iiwa_flange", [0, 0, 1.266], [0, 0, 1]) == math.inf
    assert model.effective_mass_kg(np.zeros(7), "iiwa_link_0", [0, 0, 0.05], [1, 0, 0]) == math.inf


def test_effective_mass_hand_value_single_joint(model: RobotModel) -> None:
    # At q = 0 the z joints (1, 3, 5, 7) are coaxial and the y joints do not couple with
    # them (every COM on the axis, diagonal inertias). A sideways push on link 1 at radius
    # r drives joint 1 only; the free distal z joints let links 3-7 keep still, so the
    # felt inertia is that of links 1 and 2 about z: m = (Izz1 + Izz2) / r^2, with the
    # solid-cylinder Izz = m r_capsule^2 / 2 of the URDF.
    izz = (3.394 + 4.032) * 0.07**2 / 2
    r = 0.05
    mass = model.effective_mass_kg(np.zeros(7), "iiwa_link_1", [r, 0.0, 0.2], [0.0, 1.0, 0.0])
    assert mass == pytest.approx(izz / r**2, rel=1e-9)


def test_effective_mass_at_the_task_poses_is_below_half_the_robot_mass(model: RobotModel) -> None:
    # The method's PFL uses M/2 = 11.95 kg; at the grasp poses the flange's horizontal
    # effective mass is a few kg, so M/2 is conservative there.
    for centre in OBJECT_CENTRES_M:
        grasp = centre + np.array([0.0, 0.0, GRASP_CLEARANCE_M])
        q = model.inverse_kinematics(grasp, FLANGE_DOWN_ROTATION)
        point = model.ee_position(q)
        horizontal = [model.effective_mass_kg(q, "iiwa_flange", point, d) for d in np.eye(3)[:2]]
        assert max(horizontal) < 23.9 / 2


@pytest.mark.parametrize("centre", OBJECT_CENTRES_M, ids=["left", "right"])
@pytest.mark.parametrize("height_m", [GRASP_CLEARANCE_M, GRASP_CLEARANCE_M + APPROACH_HEIGHT_M])
def test_inverse_kinematics_round_trip(model: RobotModel, centre, height_m: float) -> None:
    target = centre + np.array([0.0, 0.0, height_m])
    q = model.inverse_kinematics(target, FLANGE_DOWN_ROTATION)
    assert np.all(q >= model.lower_limits_rad) and np.all(q <= model.upper_limits_rad)
    position, rotation = model.frame_placement(q, "iiwa_flange")
    np.testing.assert_allclose(position, target, atol=1e-4)
    np.testing.assert_allclose(rotation[:, 2], [0.0, 0.0, -1.0], atol=1e-3)
    np.testing.assert_allclose(rotation, FLANGE_DOWN_ROTATION, atol=1e-3)
    # The robot stays above the table (capsule bottoms at z > 0, except the base's cap).
    capsules = model.collision_capsules(q)
    lowest = np.minimum(capsules.start_m[1:, 2], capsules.end_m[1:, 2]) - capsules.radius_m[1:]
    assert lowest.min() > 0.0


def test_inverse_kinematics_position_only_and_seeded(model: RobotModel, configurations) -> None:
    for q_true in configurations[:3]:
        target = model.ee_position(q_true)
        q = model.inverse_kinematics(target, q_init=q_true * 0.9)
        np.testing.assert_allclose(model.ee_position(q), target, atol=1e-4)
    np.testing.assert_allclose(
        model.inverse_kinematics(model.ee_position(READY_CONFIGURATION_RAD)),
        READY_CONFIGURATION_RAD,
    )


def test_inverse_kinematics_errors(model: RobotModel) -> None:
    with pytest.raises(InverseKinematicsError, match=r"did not converge.*out of reach"):
        model.inverse_kinematics([1.5, 0.0, 0.2])
    with pytest.raises(ValueError, match="rotation matrix"):
        model.inverse_kinematics([0.5, 0.0, 0.2], np.ones((3, 3)))
    with pytest.raises(ValueError, match="within the joint limits"):
        model.inverse_kinematics([0.5, 0.0, 0.2], q_init=np.full(7, 3.0))
    with pytest.raises(ValueError, match="3 finite numbers"):
        model.inverse_kinematics([0.5, np.nan, 0.2])


def test_collision_capsules_follow_the_chain(model: RobotModel, configurations) -> None:
    for q in configurations:
        capsules = model.collision_capsules(q)
        assert isinstance(capsules, CapsuleSet)
        assert capsules.names == model.link_names == tuple(f"iiwa_link_{i}" for i in range(8))
        keypoints = model.keypoint_positions(q)
        # Links 1..7 run from their joint to the next joint (link 7 to the flange).
        np.testing.assert_allclose(capsules.start_m[1:], keypoints[1:8], atol=1e-12)
        np.testing.assert_allclose(capsules.end_m[1:], keypoints[2:9], atol=1e-12)
    np.testing.assert_allclose(capsules.radius_m, [0.1, 0.07, 0.07, 0.07, 0.07, 0.07, 0.06, 0.045])


def _segment_distance(point: np.ndarray, start: np.ndarray, end: np.ndarray) -> float:
    axis = end - start
    t = np.clip(np.dot(point - start, axis) / max(np.dot(axis, axis), 1e-300), 0.0, 1.0)
    return float(np.linalg.norm(point - (start + t * axis)))


def test_collision_capsules_match_pybullet_distances(model: RobotModel, configurations) -> None:
    # PyBullet replaces cylinders by convex hulls unless URDF_USE_IMPLICIT_CYLINDER is set;
    # with it, its distances to the robot equal the capsules' within micrometres.
    client = BulletClient(connection_mode=pybullet.DIRECT)
    body = client.loadURDF(
        str(DEFAULT_URDF_PATH), useFixedBase=True, flags=pybullet.URDF_USE_IMPLICIT_CYLINDER
    )
    probe_radius = 0.01
    probe_shape = client.createCollisionShape(pybullet.GEOM_SPHERE, radius=probe_radius)
    probe = client.createMultiBody(0.0, probe_shape)
    rng = np.random.default_rng(5)
    for q in configurations[:3]:
        for j, value in enumerate(q):
            client.resetJointState(body, j, float(value))
        capsules = model.collision_capsules(q)
        for point in rng.uniform([-0.8, -0.8, 0.0], [0.8, 0.8, 1.4], size=(20, 3)):
            client.resetBasePositionAndOrientation(probe, point.tolist(), [0, 0, 0, 1])
            for link in range(8):
                expected = (
                    _segment_distance(point, capsules.start_m[link], capsules.end_m[link])
                    - capsules.radius_m[link]
                    - probe_radius
                )
                if expected <= 0.0:
                    continue  # PyBullet reports per-primitive penetration, not the union's
                closest = client.getClosestPoints(body, probe, 2.0, linkIndexA=link - 1)
                assert min(c[8] for c in closest) == pytest.approx(expected, abs=5e-5)
    client.disconnect()


def test_bad_inputs_raise_clear_errors(model: RobotModel) -> None:
    with pytest.raises(ValueError, match=r"q must have shape \(7,\)"):
        model.keypoint_positions(np.zeros(6))
    with pytest.raises(ValueError, match="q must be finite"):
        model.collision_capsules([0, 0, 0, np.inf, 0, 0, 0])
    with pytest.raises(ValueError, match="qdot must have shape"):
        model.keypoint_velocities(np.zeros(7), np.zeros(3))
    with pytest.raises(ValueError, match="unknown frame 'gripper'"):
        model.frame_jacobian(np.zeros(7), "gripper")
    with pytest.raises(ValueError, match="non-zero"):
        model.effective_mass_kg(np.zeros(7), "iiwa_flange", [0, 0, 1.266], [0, 0, 0])
    with pytest.raises(FileNotFoundError, match="robot URDF not found"):
        RobotModel("/nonexistent/robot.urdf")


def _replace_nth(text: str, old: str, new: str, n: int) -> str:
    index = -1
    for _ in range(n):
        index = text.index(old, index + 1)
    return text[:index] + new + text[index + len(old) :]


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ('<sphere radius="0.045"/>', '<sphere radius="0.044"/>', "lacks an end sphere"),
        ('<sphere radius="0.045"/>', '<box size="0.1 0.1 0.1"/>', "Box is not supported"),
        ('<sphere radius="0.045"/>', '<capsule radius="0.045" length="0.1"/>', "not parse"),
    ],
    ids=["mismatched-sphere", "box", "capsule-tag"],
)
def test_urdf_with_unsupported_collision_geometry_is_rejected(
    tmp_path, old: str, new: str, message: str
) -> None:
    # Link 7's fourth 0.045 m sphere is its second collision sphere.
    text = _replace_nth(DEFAULT_URDF_PATH.read_text(), old, new, 4)
    path = tmp_path / "broken.urdf"
    path.write_text(text)
    with pytest.raises(ValueError, match=rf"broken.urdf: link 'iiwa_link_7'.*{message}"):
        RobotModel(path)


def test_inverse_dynamics_is_the_potential_gradient_plus_mass_matrix_times_acceleration():
    import pinocchio as pin

    model = RobotModel()
    reference = pin.buildModelFromUrdf(str(model.urdf_path))
    data = reference.createData()
    q = np.array([0.3, 0.8, -0.4, -1.2, 0.5, 0.9, -0.2])
    zero = np.zeros(7)

    def potential(x):
        return pin.computePotentialEnergy(reference, data, x)

    gradient = np.array(
        [(potential(q + 1e-6 * e) - potential(q - 1e-6 * e)) / 2e-6 for e in np.eye(7)]
    )
    gravity = model.inverse_dynamics(q, zero, zero)
    assert np.allclose(gravity, gradient, atol=1e-5)
    qddot = np.array([1.0, -0.5, 0.2, 0.0, 0.3, -1.0, 2.0])
    mass = pin.crba(reference, data, q)
    mass = np.triu(mass) + np.triu(mass, 1).T
    assert np.allclose(model.inverse_dynamics(q, zero, qddot) - gravity, mass @ qddot)
    upright = model.inverse_dynamics(zero, zero, zero)  # every link above the base axis
    assert np.allclose(upright, 0.0, atol=1e-9)
    with pytest.raises(ValueError, match="qddot must have shape"):
        model.inverse_dynamics(q, zero, np.zeros(6))
