import dataclasses
import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from hri_env.cell import load_cell
from hri_env.geometry import CapsuleSet
from hri_env.resources import DEFAULT_URDF_PATH
from hri_env.sim.world import BulletWorld, urdf_with_capsules

Q_READY = np.array([0.0, 0.4, 0.0, -1.6, 0.0, math.pi - 2.0, 0.0])


@pytest.fixture(scope="module")
def cell():
    return load_cell()


@pytest.fixture
def world(cell):
    with BulletWorld.from_cell(cell, shape_tolerance_m=0.0) as w:
        yield w


def ball(x, y, z, radius=0.05, name="ball"):
    point = np.array([[x, y, z]], dtype=float)
    return CapsuleSet((name,), point, point.copy(), np.array([radius]))


def test_loads_the_cell_with_named_bodies(world, cell, robot_model):
    expected = {"robot", "table", "floor", "camera_mount", "object_0", "object_1"}
    assert expected == set(world.body_names)
    assert world.joint_names == robot_model.joint_names
    assert world.link_names("robot")[0] == "iiwa_link_0"
    assert world.link_index("robot", "iiwa_link_0") == -1
    position, _ = world.client.getBasePositionAndOrientation(world.body_id("object_1"))
    np.testing.assert_allclose(position, cell.layout.objects.positions_m[1], atol=1e-12)


def test_unknown_names_list_the_known_ones(world):
    with pytest.raises(KeyError, match="bodies: robot, table"):
        world.body_id("chair")
    with pytest.raises(KeyError, match="iiwa_link_7"):
        world.link_index("robot", "gripper")


def test_objects_rest_on_the_table(world):
    for name in ("object_0", "object_1"):
        (hit,) = world.closest_points(name, "table", max_distance_m=0.01)
        assert abs(hit.distance_m) < 1e-9


def test_camera_mount_aims_at_the_look_at_point(world, cell):
    client = world.client
    mount = world.body_id("camera_mount")
    state = client.getLinkState(mount, world.link_index("camera_mount", "camera_link"))
    rotation = np.array(client.getMatrixFromQuaternion(state[5])).reshape(3, 3)
    camera = cell.layout.camera
    direction = np.subtract(camera.look_at_m, camera.position_m)
    np.testing.assert_allclose(rotation[:, 0], direction / np.linalg.norm(direction), atol=1e-9)
    np.testing.assert_allclose(state[4], camera.position_m, atol=1e-9)


def test_robot_pose_matches_the_pinocchio_model(world, robot_model):
    model = robot_model
    world.set_robot_joint_positions(Q_READY)
    client = world.client
    robot = world.body_id("robot")
    for name, expected in zip(model.keypoint_names, model.keypoint_positions(Q_READY), strict=True):
        index = world.link_index("robot", name)
        position = client.getLinkState(robot, index, computeForwardKinematics=True)[4]
        np.testing.assert_allclose(position, expected, atol=1e-9)
    np.testing.assert_array_equal(world.robot_joint_positions, Q_READY)


def test_robot_distance_to_a_ball_over_the_flange(world):
    world.set_robot_joint_positions(np.zeros(7))
    # Flange at z = 1.266 m; the last capsule (radius 0.045 m) ends there.
    world.set_human(ball(0.0, 0.0, 1.266 + 0.045 + 0.2 + 0.05))
    hits = world.closest_points("robot", "human/ball", max_distance_m=0.3)
    closest = min(hits, key=lambda h: h.distance_m)
    assert closest.link_a == "iiwa_link_7"
    assert closest.distance_m == pytest.approx(0.2, abs=1e-9)
    np.testing.assert_allclose(closest.normal, [0.0, 0.0, 1.0], atol=1e-9)
    np.testing.assert_allclose(closest.point_a_m, [0.0, 0.0, 1.311], atol=1e-9)


def test_two_worlds_do_not_interfere(cell):
    with BulletWorld.from_cell(cell) as first, BulletWorld.from_cell(cell) as second:
        assert first.client._client != second.client._client
        first.set_robot_joint_positions(np.zeros(7))
        second.set_robot_joint_positions(Q_READY)
        first.set_human(ball(0.0, 0.0, 1.6))
        second.set_human(ball(0.0, 0.0, 1.6))
        far = first.closest_points("robot", "human/ball", 1.0)
        near = second.closest_points("robot", "human/ball", 1.0)
        assert min(h.distance_m for h in far) == pytest.approx(1.6 - 1.266 - 0.095, abs=1e-9)
        assert min(h.distance_m for h in near) > 0.3
        first.close()
        assert second.closest_points("robot", "table", 0.0)


def test_absent_parts_are_hidden_and_come_back(world):
    parts = CapsuleSet(
        ("a", "b"),
        np.array([[0.3, 0.0, 0.5], [np.nan, np.nan, np.nan]]),
        np.array([[0.3, 0.0, 0.7], [np.nan, np.nan, np.nan]]),
        np.array([0.05, 0.05]),
    )
    world.set_robot_joint_positions(np.zeros(7))
    world.set_human(parts)
    np.testing.assert_array_equal(world.human_present(), [True, False])
    assert world.closest_points("robot", "human/b", 10.0) == []
    assert world.closest_points("robot", "human/a", 10.0)
    world.set_human(
        dataclasses.replace(parts, start_m=parts.start_m[::-1], end_m=parts.end_m[::-1])
    )
    np.testing.assert_array_equal(world.human_present(), [False, True])
    assert world.closest_points("robot", "human/a", 10.0) == []
    (hit,) = [
        h for h in world.closest_points("robot", "human/b", 10.0) if h.link_a == "iiwa_link_2"
    ]
    # Link 2 (radius 0.07 m) runs along z from 0.34 m to 0.5475 m at q = 0.
    assert hit.distance_m == pytest.approx(0.3 - 0.07 - 0.05, abs=1e-9)


def test_a_part_that_changes_size_is_rebuilt(world):
    world.set_robot_joint_positions(np.zeros(7))
    world.set_human(ball(0.3, 0.0, 0.45, radius=0.05))
    world.set_human(ball(0.3, 0.0, 0.45, radius=0.10))
    hits = world.closest_points("robot", "human/ball", 1.0, link_a="iiwa_link_2")
    assert hits[0].distance_m == pytest.approx(0.3 - 0.07 - 0.10, abs=1e-9)


def test_small_size_changes_within_the_tolerance_only_move_the_part(cell):
    with BulletWorld.from_cell(cell, shape_tolerance_m=0.01) as world:
        world.set_human(ball(0.3, 0.0, 0.45, radius=0.05))
        world.human_present()
        body = world.body_id("human/ball")
        world.set_human(ball(0.31, 0.0, 0.45, radius=0.055))
        world.human_present()
        assert world.body_id("human/ball") == body
        position, _ = world.client.getBasePositionAndOrientation(body)
        np.testing.assert_allclose(position, [0.31, 0.0, 0.45])


def table_distance(world):
    return min(h.distance_m for h in world.closest_points("table", "human/arm", 1.0))


def test_capsule_orientation_follows_its_axis(world):
    radius = np.array([0.04])
    lying = np.array([[0.5, 0.5, 0.2]]), np.array([[0.5, 0.8, 0.2]])
    upright = np.array([[0.5, 0.5, 0.5]]), np.array([[0.5, 0.5, 0.2]])
    lifted = np.array([[0.5, 0.5, 0.5]]), np.array([[0.5, 0.5, 0.8]])
    # Lying 0.2 m above the table top, standing on its lower end there, lifted by 0.3 m.
    for (start, end), gap_m in ((lying, 0.2), (upright, 0.2), (lifted, 0.5)):
        world.set_human(CapsuleSet(("arm",), start, end, radius))
        assert table_distance(world) == pytest.approx(gap_m - 0.04, abs=1e-9)


def test_bad_input_raises_clear_errors(world, cell):
    with pytest.raises(ValueError, match="7 finite joint positions"):
        world.set_robot_joint_positions(np.zeros(6))
    with pytest.raises(ValueError, match="7 finite joint positions"):
        world.set_robot_joint_positions([np.nan] * 7)
    world.set_human(ball(1.0, 1.0, 1.0))
    with pytest.raises(ValueError, match="human parts must be"):
        world.set_human(ball(1.0, 1.0, 1.0, name="other"))
    with pytest.raises(ValueError, match="radii must be >= 0"):
        world.set_human(ball(1.0, 1.0, 1.0, radius=-0.1))
    with pytest.raises(ValueError, match="shape_tolerance_m"):
        BulletWorld.from_cell(cell, shape_tolerance_m=-1.0)
    with pytest.raises(ValueError, match="max_distance_m must be finite"):
        world.closest_points("robot", "table", math.inf)


def test_a_table_the_urdf_cannot_model_is_refused(cell):
    table = dataclasses.replace(cell.layout.table, size_xy_m=(2.0, 1.2))
    layout = dataclasses.replace(cell.layout, table=table)
    with pytest.raises(ValueError, match=r"table.urdf models a table of size"):
        BulletWorld(layout)


def test_missing_urdf_is_reported(cell, tmp_path):
    with pytest.raises(FileNotFoundError, match=r"table\.urdf"):
        BulletWorld(cell.layout, urdf_dir=tmp_path)


def test_close_is_idempotent_and_later_use_fails(cell):
    world = BulletWorld.from_cell(cell)
    world.close()
    world.close()
    with pytest.raises(RuntimeError, match="closed"):
        world.closest_points("robot", "table", 0.0)
    with pytest.raises(RuntimeError, match="closed"):
        _ = world.client


def test_urdf_capsules_replace_cylinder_and_end_spheres(robot_model):
    root = ET.fromstring(urdf_with_capsules(DEFAULT_URDF_PATH))
    collisions = root.findall("link/collision")
    capsules = root.findall("link/collision/geometry/capsule")
    assert len(capsules) == len(collisions) == len(robot_model.link_names)
    assert not root.findall("link/collision/geometry/cylinder")
    assert not root.findall("link/collision/geometry/sphere")
    assert root.findall("link/visual/geometry/cylinder")
    first = capsules[0]
    assert float(first.get("radius")) == pytest.approx(0.1)
    assert float(first.get("length")) == pytest.approx(0.0475)
