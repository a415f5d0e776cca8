import numpy as np
import pytest

from hri_env.cell import load_cell
from hri_env.human.body import BodyModel
from hri_env.human.skeleton import Pose, synthesize_skeleton
from hri_env.sim.render import CAMERAS, render_rgb
from hri_env.sim.world import BulletWorld

Q_READY = np.array([0.0, 0.4, 0.0, -1.6, 0.0, np.pi - 2.0, 0.0])
Q_ASIDE = np.array([1.2, -0.6, 0.0, -1.0, 0.0, 1.0, 0.0])


@pytest.fixture(scope="module")
def world():
    cell = load_cell()
    with BulletWorld.from_cell(cell) as w:
        body = BodyModel(1.75)
        pose = Pose(pelvis_xy_m=(1.55, 0.1), yaw_rad=np.pi)
        w.set_human(
            body.capsules(synthesize_skeleton(pose, body.anthropometry, cell.layout.floor_z_m))
        )
        yield w


@pytest.mark.parametrize("camera", CAMERAS)
def test_image_shape_dtype_and_content(world, camera):
    world.set_robot_joint_positions(Q_READY)
    image = render_rgb(world, camera, width=96, height=72)
    assert image.shape == (72, 96, 3) and image.dtype == np.uint8
    assert len(np.unique(image.reshape(-1, 3), axis=0)) > 10


@pytest.mark.parametrize("camera", CAMERAS)
def test_robot_is_visible(world, camera):
    world.set_robot_joint_positions(Q_READY)
    ready = render_rgb(world, camera, width=96, height=72)
    world.set_robot_joint_positions(Q_ASIDE)
    aside = render_rgb(world, camera, width=96, height=72)
    changed = np.any(ready != aside, axis=2).mean()
    assert changed > 0.01
    world.set_robot_joint_positions(Q_READY)
    np.testing.assert_array_equal(render_rgb(world, camera, width=96, height=72), ready)


def test_bad_arguments_are_refused(world):
    with pytest.raises(ValueError, match="camera must be one of sensor, overview"):
        render_rgb(world, "top")
    with pytest.raises(ValueError, match=r"width must be an integer in \[1, 4096\]"):
        render_rgb(world, width=0)
    with pytest.raises(ValueError, match="height must be an integer"):
        render_rgb(world, height=2.5)
