"""The cell URDFs load in PyBullet and pinocchio and match FACTS.md section 3."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pybullet
import pytest
from pybullet_utils.bullet_client import BulletClient

from hri_env.keypoints import ROBOT_KEYPOINTS
from hri_env.resources import DEFAULT_URDF_PATH, URDF_DIR

JOINT_NAMES = [f"iiwa_joint_{i}" for i in range(1, 8)]
LIMITS_DEG = [170, 120, 170, 120, 170, 120, 175]
VELOCITY_DEG_S = [98, 98, 100, 130, 140, 180, 180]
EFFORT_NM = [176, 176, 110, 110, 110, 40, 40]
LINK_MASS_KG = [4.856, 3.394, 4.032, 3.394, 4.032, 1.529, 2.404, 0.259]
AXES = [(0, 0, 1), (0, 1, 0), (0, 0, 1), (0, -1, 0), (0, 0, 1), (0, 1, 0), (0, 0, 1)]
KEYPOINT_Z_M = [0.0, 0.1475, 0.34, 0.5475, 0.74, 0.9475, 1.14, 1.231, 1.266]


@pytest.fixture(scope="module")
def bullet() -> BulletClient:
    client = BulletClient(connection_mode=pybullet.DIRECT)
    yield client
    client.disconnect()


@pytest.fixture(scope="module")
def robot_id(bullet: BulletClient) -> int:
    return bullet.loadURDF(str(DEFAULT_URDF_PATH), useFixedBase=True)


def _links(bullet: BulletClient, body: int) -> dict[str, int]:
    links = {bullet.getBodyInfo(body)[0].decode(): -1}
    for j in range(bullet.getNumJoints(body)):
        links[bullet.getJointInfo(body, j)[12].decode()] = j
    return links


def _revolute(bullet: BulletClient, body: int) -> list[int]:
    joints = range(bullet.getNumJoints(body))
    return [j for j in joints if bullet.getJointInfo(body, j)[2] == pybullet.JOINT_REVOLUTE]


def _bullet_keypoints(bullet: BulletClient, body: int, q: np.ndarray) -> np.ndarray:
    for j, value in zip(_revolute(bullet, body), q, strict=True):
        bullet.resetJointState(body, j, float(value))
    links = _links(bullet, body)
    out = []
    for name in ROBOT_KEYPOINTS:
        state = bullet.getLinkState(body, links[name], computeForwardKinematics=True)
        out.append(state[4])
    return np.array(out)


def test_pybullet_joints_limits_and_axes(bullet: BulletClient, robot_id: int) -> None:
    joints = _revolute(bullet, robot_id)
    assert joints == list(range(7))  # the revolute joints come first, in order
    for j, lim, vel, eff, axis in zip(
        joints, LIMITS_DEG, VELOCITY_DEG_S, EFFORT_NM, AXES, strict=True
    ):
        info = bullet.getJointInfo(robot_id, j)
        assert info[1].decode() == JOINT_NAMES[j]
        assert info[8] == pytest.approx(-math.radians(lim))
        assert info[9] == pytest.approx(math.radians(lim))
        assert info[11] == pytest.approx(math.radians(vel))
        assert info[10] == pytest.approx(eff)
        assert info[13] == pytest.approx(axis)


def test_pybullet_link_masses_match_facts(bullet: BulletClient) -> None:
    # Loaded with a floating base so that PyBullet reports the base mass too.
    body = bullet.loadURDF(str(DEFAULT_URDF_PATH), useFixedBase=False)
    links = _links(bullet, body)
    masses = [bullet.getDynamicsInfo(body, links[f"iiwa_link_{i}"])[0] for i in range(8)]
    assert masses == pytest.approx(LINK_MASS_KG)
    total = sum(bullet.getDynamicsInfo(body, j)[0] for j in links.values())
    assert total == pytest.approx(23.9)  # frames (flange, keypoints) are massless
    bullet.removeBody(body)


def test_pybullet_keypoints_at_zero(bullet: BulletClient, robot_id: int) -> None:
    keypoints = _bullet_keypoints(bullet, robot_id, np.zeros(7))
    np.testing.assert_allclose(keypoints[:, :2], 0.0, atol=1e-6)
    np.testing.assert_allclose(keypoints[:, 2], KEYPOINT_Z_M, atol=1e-6)
    flange = bullet.getLinkState(robot_id, _links(bullet, robot_id)["iiwa_flange"])[4]
    assert flange[2] == pytest.approx(1.266, abs=1e-6)


def test_pinocchio_model_matches_facts() -> None:
    model = pin.buildModelFromUrdf(str(DEFAULT_URDF_PATH))
    assert model.nq == 7
    assert list(model.names[1:]) == JOINT_NAMES
    np.testing.assert_allclose(model.upperPositionLimit, np.radians(LIMITS_DEG))
    np.testing.assert_allclose(model.lowerPositionLimit, -np.radians(LIMITS_DEG))
    np.testing.assert_allclose(model.velocityLimit, np.radians(VELOCITY_DEG_S))
    np.testing.assert_allclose(model.effortLimit, EFFORT_NM)
    np.testing.assert_allclose([i.mass for i in model.inertias], LINK_MASS_KG)
    data = model.createData()
    pin.framesForwardKinematics(model, data, np.zeros(7))
    flange = data.oMf[model.getFrameId("iiwa_flange")]
    np.testing.assert_allclose(flange.translation, [0.0, 0.0, 1.266], atol=1e-12)
    for name, z in zip(ROBOT_KEYPOINTS, KEYPOINT_Z_M, strict=True):
        np.testing.assert_allclose(data.oMf[model.getFrameId(name)].translation, [0, 0, z])


def _inside(point: np.ndarray, obj: pin.GeometryObject) -> bool:
    local = obj.placement.rotation.T @ (point - obj.placement.translation)
    shape = obj.geometry
    if type(shape).__name__ == "Sphere":
        return bool(np.linalg.norm(local) <= shape.radius)
    return bool(abs(local[2]) <= shape.halfLength and np.hypot(*local[:2]) <= shape.radius)


def test_inertias_are_physical() -> None:
    model = pin.buildModelFromUrdf(str(DEFAULT_URDF_PATH))
    geometry = pin.buildGeomFromUrdf(model, str(DEFAULT_URDF_PATH), pin.COLLISION)
    for joint, inertia in enumerate(model.inertias):
        a, b, c = np.linalg.eigvalsh(inertia.inertia)
        assert a > 0.0
        assert a + b >= c  # triangle inequality (the eigenvalues are sorted)
        shapes = [g for g in geometry.geometryObjects if g.parentJoint == joint]
        assert any(_inside(inertia.lever, g) for g in shapes), f"COM outside link {joint}"


def test_pinocchio_and_pybullet_forward_kinematics_agree(
    bullet: BulletClient, robot_id: int
) -> None:
    model = pin.buildModelFromUrdf(str(DEFAULT_URDF_PATH))
    data = model.createData()
    rng = np.random.default_rng(7)
    for _ in range(20):
        q = rng.uniform(model.lowerPositionLimit, model.upperPositionLimit)
        pin.framesForwardKinematics(model, data, q)
        expected = np.array([data.oMf[model.getFrameId(n)].translation for n in ROBOT_KEYPOINTS])
        np.testing.assert_allclose(_bullet_keypoints(bullet, robot_id, q), expected, atol=1e-6)


@pytest.mark.parametrize("name", ["iiwa7.urdf", "table.urdf", "object.urdf", "camera_mount.urdf"])
def test_cell_urdfs_load_in_pybullet(bullet: BulletClient, name: str) -> None:
    body = bullet.loadURDF(str(URDF_DIR / name), useFixedBase=True)
    assert body >= 0
    bullet.removeBody(body)
