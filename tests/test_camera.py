import math

import numpy as np
import pytest

from hri_env.perception.camera import CameraIntrinsics, PinholeCamera


def d435_camera(position=(2.0, 0.0, 1.0), look_at=(0.0, 0.0, 1.0)) -> PinholeCamera:
    return PinholeCamera(CameraIntrinsics.d435(), position, look_at)


def test_d435_intrinsics_match_the_field_of_view():
    k = CameraIntrinsics.d435()
    assert (k.width_px, k.height_px) == (848, 480)
    assert k.fx_px == pytest.approx(424 / math.tan(math.radians(43.5)))
    assert k.fy_px == pytest.approx(240 / math.tan(math.radians(29.0)))
    assert (k.cx_px, k.cy_px) == (424.0, 240.0)
    assert k.hfov_deg == pytest.approx(87.0)
    assert k.vfov_deg == pytest.approx(58.0)
    assert (k.min_depth_m, k.max_depth_m) == (0.3, 3.0)


def test_pose_axes_from_look_at():
    # Looking along -x with z up: image right is +y, image down is -z.
    cam = d435_camera()
    np.testing.assert_allclose(cam.rotation[:, 0], [0, 1, 0], atol=1e-15)
    np.testing.assert_allclose(cam.rotation[:, 1], [0, 0, -1], atol=1e-15)
    np.testing.assert_allclose(cam.rotation[:, 2], [-1, 0, 0], atol=1e-15)
    np.testing.assert_allclose(cam.rotation.T @ cam.rotation, np.eye(3), atol=1e-15)
    assert np.linalg.det(cam.rotation) == pytest.approx(1.0)


def test_project_hand_cases():
    cam = d435_camera()
    k = cam.intrinsics
    points = np.array([[0.0, 0.0, 1.0], [0.0, 0.5, 1.0], [1.0, 0.0, 1.5], [3.0, 0.0, 1.0]])
    uv, depth = cam.project(points)
    np.testing.assert_allclose(depth[:3], [2.0, 2.0, 1.0])
    np.testing.assert_allclose(uv[0], [k.cx_px, k.cy_px])
    np.testing.assert_allclose(uv[1], [k.cx_px + k.fx_px * 0.5 / 2.0, k.cy_px])  # right
    np.testing.assert_allclose(uv[2], [k.cx_px, k.cy_px - k.fy_px * 0.5 / 1.0])  # up
    assert depth[3] == pytest.approx(-1.0)
    assert np.isnan(uv[3]).all()


def test_deproject_inverts_project():
    rng = np.random.default_rng(0)
    cam = PinholeCamera(CameraIntrinsics.d435(), (1.8, -1.2, 1.6), (0.0, 0.2, 0.3))
    points = cam.to_base(
        np.column_stack(
            (rng.uniform(-1, 1, 50), rng.uniform(-0.6, 0.6, 50), rng.uniform(0.3, 3, 50))
        )
    )
    uv, depth = cam.project(points)
    np.testing.assert_allclose(cam.deproject(uv, depth), points, atol=1e-12)
    np.testing.assert_allclose(cam.to_camera(cam.to_base(points)), points, atol=1e-12)


def test_in_view_edges_and_depth_range():
    cam = d435_camera()
    k = cam.intrinsics
    half_width_m = 2.0 * math.tan(math.radians(43.5))  # at depth 2 m
    points = np.array(
        [
            [0.0, 0.0, 1.0],  # centre, 2 m
            [0.0, 0.99 * half_width_m, 1.0],  # just inside the right edge
            [0.0, 1.01 * half_width_m, 1.0],  # just outside
            [1.75, 0.0, 1.0],  # 0.25 m: too close
            [-0.9, 0.0, 1.0],  # 2.9 m
            [-1.1, 0.0, 1.0],  # 3.1 m: too far
            [3.0, 0.0, 1.0],  # behind
        ]
    )
    np.testing.assert_array_equal(
        cam.in_view(points), [True, True, False, False, True, False, False]
    )
    uv = np.array(
        [[0.0, 0.0], [k.width_px - 1e-9, k.height_px - 1e-9], [k.width_px, 10.0], [-1e-9, 10]]
    )
    np.testing.assert_array_equal(cam.in_image(uv, np.full(4, 1.0)), [True, True, False, False])


def test_vectorized_shapes():
    cam = d435_camera()
    uv, depth = cam.project(np.zeros((4, 5, 3)))
    assert uv.shape == (4, 5, 2) and depth.shape == (4, 5)
    assert cam.in_view(np.zeros((4, 5, 3))).shape == (4, 5)
    assert cam.deproject(uv, depth).shape == (4, 5, 3)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"position_m": (0, 0, 1), "look_at_m": (0, 0, 1)}, "look_at_m"),
        ({"position_m": (0, 0, 2), "look_at_m": (0, 0, 0)}, "up"),
        ({"position_m": (0, 0, float("nan")), "look_at_m": (1, 0, 0)}, "position_m"),
        ({"position_m": (0, 0), "look_at_m": (1, 0, 0)}, "position_m"),
        ({"position_m": (0, 0, 1), "look_at_m": (1, 0, 0), "up": (0, 0, 0)}, "up"),
    ],
)
def test_bad_pose_is_rejected(kwargs, field):
    with pytest.raises(ValueError, match=f"PinholeCamera.{field}"):
        PinholeCamera(CameraIntrinsics.d435(), **kwargs)


@pytest.mark.parametrize(
    ("changes", "field"),
    [
        ({"width_px": 0}, "width_px"),
        ({"height_px": 480.0}, "height_px"),
        ({"fx_px": -1.0}, "fx_px"),
        ({"cx_px": 900.0}, "cx_px"),
        ({"min_depth_m": 0.0}, "min_depth_m"),
        ({"max_depth_m": 0.2}, "max_depth_m"),
    ],
)
def test_bad_intrinsics_are_rejected(changes, field):
    base = dict(
        width_px=848,
        height_px=480,
        fx_px=420.0,
        fy_px=420.0,
        cx_px=424.0,
        cy_px=240.0,
        min_depth_m=0.3,
        max_depth_m=3.0,
    )
    with pytest.raises(ValueError, match=f"CameraIntrinsics.{field}"):
        CameraIntrinsics(**{**base, **changes})
    with pytest.raises(ValueError, match="hfov_deg"):
        CameraIntrinsics.from_fov(848, 480, 180.0, 58.0, 0.3, 3.0)
