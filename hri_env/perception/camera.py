"""Pinhole model of the cell's RGB-D camera (Intel RealSense D435 depth stream).

Camera frame: the optical convention, x to the right of the image, y down, z along the
optical axis (depth). Pixels: u along image rows (x), v down the columns (y), with the
origin at the corner of the first pixel. The pose is given in the robot base frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hri_env.type_aliases import BoolArray, FloatArray


def _require(condition: bool, owner: str, field: str, message: str, value: object) -> None:
    if not condition:
        raise ValueError(f"{owner}.{field} {message}, got {value!r}")


@dataclass(frozen=True)
class CameraIntrinsics:
    """Image size, focal lengths, principal point and the useful depth range.

    Attributes:
        width_px: Image width.
        height_px: Image height.
        fx_px: Focal length along u.
        fy_px: Focal length along v.
        cx_px: Principal point, u.
        cy_px: Principal point, v.
        min_depth_m: Closest useful depth.
        max_depth_m: Farthest useful depth.
    """

    width_px: int
    height_px: int
    fx_px: float
    fy_px: float
    cx_px: float
    cy_px: float
    min_depth_m: float
    max_depth_m: float

    def __post_init__(self) -> None:
        name = type(self).__name__
        for field in ("width_px", "height_px"):
            value = getattr(self, field)
            ok = isinstance(value, int) and not isinstance(value, bool) and value > 0
            _require(ok, name, field, "must be a positive integer", value)
        for field in ("fx_px", "fy_px", "min_depth_m"):
            value = getattr(self, field)
            _require(math.isfinite(value) and value > 0, name, field, "must be > 0", value)
        for field, limit in (("cx_px", self.width_px), ("cy_px", self.height_px)):
            value = getattr(self, field)
            ok = math.isfinite(value) and 0 <= value <= limit
            _require(ok, name, field, f"must be within [0, {limit}]", value)
        ok = math.isfinite(self.max_depth_m) and self.max_depth_m > self.min_depth_m
        _require(
            ok, name, "max_depth_m", f"must be > min_depth_m ({self.min_depth_m})", self.max_depth_m
        )

    @classmethod
    def from_fov(
        cls,
        width_px: int,
        height_px: int,
        hfov_deg: float,
        vfov_deg: float,
        min_depth_m: float,
        max_depth_m: float,
    ) -> CameraIntrinsics:
        """Intrinsics with the principal point at the image centre and the given field of view.

        Raises:
            ValueError: A field of view outside (0, 180) degrees or an invalid field.
        """
        for field, fov in (("hfov_deg", hfov_deg), ("vfov_deg", vfov_deg)):
            ok = math.isfinite(fov) and 0 < fov < 180
            _require(ok, cls.__name__, field, "must be within (0, 180)", fov)
        return cls(
            width_px=width_px,
            height_px=height_px,
            fx_px=0.5 * width_px / math.tan(math.radians(hfov_deg) / 2),
            fy_px=0.5 * height_px / math.tan(math.radians(vfov_deg) / 2),
            cx_px=0.5 * width_px,
            cy_px=0.5 * height_px,
            min_depth_m=min_depth_m,
            max_depth_m=max_depth_m,
        )

    @classmethod
    def d435(cls) -> CameraIntrinsics:
        """The RealSense D435 depth stream: 848 x 480 px, 87 x 58 deg, 0.3-3 m (FACTS 5)."""
        return cls.from_fov(848, 480, 87.0, 58.0, 0.3, 3.0)

    @property
    def hfov_deg(self) -> float:
        """Horizontal field of view."""
        return math.degrees(2 * math.atan(0.5 * self.width_px / self.fx_px))

    @property
    def vfov_deg(self) -> float:
        """Vertical field of view."""
        return math.degrees(2 * math.atan(0.5 * self.height_px / self.fy_px))


class PinholeCamera:
    """A pinhole camera posed in the robot base frame by its position and a point it looks at.

    Args:
        intrinsics: Image model.
        position_m: Optical centre in the base frame.
        look_at_m: A point on the optical axis, in front of the camera.
        up: Base-frame direction that appears up in the image (default +z); non-zero and
            not parallel to the optical axis.

    Raises:
        ValueError: Non-finite pose, ``look_at_m`` equal to ``position_m``, or ``up``
            parallel to the viewing direction.
    """

    def __init__(
        self,
        intrinsics: CameraIntrinsics,
        position_m: FloatArray | tuple[float, float, float],
        look_at_m: FloatArray | tuple[float, float, float],
        up: FloatArray | tuple[float, float, float] = (0.0, 0.0, 1.0),
    ) -> None:
        position = np.asarray(position_m, dtype=float)
        target = np.asarray(look_at_m, dtype=float)
        up_dir = np.asarray(up, dtype=float)
        for field, value in (("position_m", position), ("look_at_m", target), ("up", up_dir)):
            ok = value.shape == (3,) and bool(np.isfinite(value).all())
            _require(ok, "PinholeCamera", field, "must be 3 finite numbers", value.tolist())
        forward = target - position
        distance = float(np.linalg.norm(forward))
        _require(
            distance > 1e-9,
            "PinholeCamera",
            "look_at_m",
            "must differ from position_m",
            target.tolist(),
        )
        z_axis = forward / distance
        right = np.cross(z_axis, up_dir)
        right_norm = float(np.linalg.norm(right))
        ok = right_norm > 1e-9 * float(np.linalg.norm(up_dir))
        _require(
            ok,
            "PinholeCamera",
            "up",
            "must be non-zero and not parallel to the viewing direction",
            up_dir.tolist(),
        )
        x_axis = right / right_norm
        y_axis = np.cross(z_axis, x_axis)
        self.intrinsics = intrinsics
        self.position_m = position
        self.position_m.flags.writeable = False
        self.rotation = np.column_stack((x_axis, y_axis, z_axis))
        """Base-from-camera rotation: its columns are the camera axes in the base frame."""
        self.rotation.flags.writeable = False

    def to_camera(self, points_m: FloatArray) -> FloatArray:
        """Base-frame points (..., 3) in the camera frame."""
        return (np.asarray(points_m, dtype=float) - self.position_m) @ self.rotation

    def to_base(self, points_camera_m: FloatArray) -> FloatArray:
        """Camera-frame points (..., 3) in the base frame."""
        return np.asarray(points_camera_m, dtype=float) @ self.rotation.T + self.position_m

    def pixels(self, points_camera_m: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Pixel coordinates of camera-frame points.

        Args:
            points_camera_m: (..., 3) points in the camera frame.

        Returns:
            ``(uv_px (..., 2), depth_m (...))``; uv is NaN for points not in front of the
            camera (depth <= 0).
        """
        pc = np.asarray(points_camera_m, dtype=float)
        depth = pc[..., 2]
        k = self.intrinsics
        inv = np.divide(1.0, depth, out=np.full_like(depth, np.nan), where=depth > 0.0)
        uv = np.stack(
            (k.fx_px * pc[..., 0] * inv + k.cx_px, k.fy_px * pc[..., 1] * inv + k.cy_px), axis=-1
        )
        return uv, depth

    def project(self, points_m: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Pixel coordinates and depth of base-frame points.

        Args:
            points_m: (..., 3) points in the base frame.

        Returns:
            ``(uv_px (..., 2), depth_m (...))``: depth is the z coordinate in the camera frame
            (what a depth image holds); uv is NaN for points with depth <= 0.
        """
        return self.pixels(self.to_camera(points_m))

    def deproject(self, uv_px: FloatArray, depth_m: FloatArray) -> FloatArray:
        """Base-frame points from pixel coordinates and depth (the inverse of :meth:`project`).

        Args:
            uv_px: (..., 2) pixel coordinates.
            depth_m: (...) depth along the optical axis.

        Returns:
            (..., 3) points in the base frame.
        """
        uv = np.asarray(uv_px, dtype=float)
        depth = np.asarray(depth_m, dtype=float)
        k = self.intrinsics
        pc = np.stack(
            (
                (uv[..., 0] - k.cx_px) / k.fx_px * depth,
                (uv[..., 1] - k.cy_px) / k.fy_px * depth,
                depth,
            ),
            axis=-1,
        )
        return self.to_base(pc)

    def in_image(self, uv_px: FloatArray, depth_m: FloatArray) -> BoolArray:
        """Whether pixels fall inside the image and depths inside the useful range."""
        uv = np.asarray(uv_px, dtype=float)
        depth = np.asarray(depth_m, dtype=float)
        k = self.intrinsics
        return (
            (uv[..., 0] >= 0.0)
            & (uv[..., 0] < k.width_px)
            & (uv[..., 1] >= 0.0)
            & (uv[..., 1] < k.height_px)
            & (depth >= k.min_depth_m)
            & (depth <= k.max_depth_m)
        )

    def in_view(self, points_m: FloatArray) -> BoolArray:
        """Whether base-frame points (..., 3) are inside the image and the depth range."""
        return self.in_image(*self.project(points_m))
