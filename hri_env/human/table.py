"""The table top as the operator must respect it: no hand below its surface over it.

The footprint seen from the operator's side is x <= the edge the operator works at
and y within the table's range (the far edge lies behind the robot, out of reach).
A hand is its body-model capsule (``body.py``: from the wrist along the forearm,
hand length minus radius, radius of the hand); it is clear of the table when every
point of its axis over the footprint is at least one radius above the surface.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final

import numpy as np

from hri_env.geometry import FloatArray
from hri_env.human.anthropometry import Anthropometry
from hri_env.keypoints import COCO18_INDEX

_WRISTS: Final = np.array([COCO18_INDEX["r_wrist"], COCO18_INDEX["l_wrist"]])
_ELBOWS: Final = np.array([COCO18_INDEX["r_elbow"], COCO18_INDEX["l_elbow"]])
_AXIS_SAMPLES: Final = np.linspace(0.0, 1.0, 9)


@dataclass(frozen=True)
class TableTop:
    """The table's surface over its footprint.

    Attributes:
        edge_x_m: x of the edge the operator works at; the footprint lies at x <= it.
        y_range_m: (min, max) y of the table.
        top_z_m: Height of the surface.
    """

    edge_x_m: float
    y_range_m: tuple[float, float]
    top_z_m: float

    def inside(self, xy_m: FloatArray) -> np.ndarray:
        """Mask of the points (..., >= 2) whose x, y lie over the footprint."""
        p = np.asarray(xy_m, dtype=float)
        return (
            (p[..., 0] <= self.edge_x_m)
            & (p[..., 1] >= self.y_range_m[0])
            & (p[..., 1] <= self.y_range_m[1])
        )

    def hand_clearance_m(self, keypoints_m: FloatArray, body: Anthropometry) -> FloatArray:
        """How far each hand stays above the surface where it is over the table.

        Args:
            keypoints_m: (..., 18, 3) keypoints.
            body: Dimensions of the person (hand length and radius).

        Returns:
            (..., 2) for the right and left hand: the least height of the hand's surface
            above the table top over the footprint (negative: inside the table top);
            +inf where the hand is not over the table.
        """
        kp = np.asarray(keypoints_m, dtype=float)
        wrists = kp[..., _WRISTS, :]
        forearm = wrists - kp[..., _ELBOWS, :]
        length = np.linalg.norm(forearm, axis=-1, keepdims=True)
        radius = body.radius_m("hand")
        tips = wrists + forearm * ((body.hand_m - radius) / length)
        points = wrists[..., None, :] + (tips - wrists)[..., None, :] * _AXIS_SAMPLES[:, None]
        height = points[..., 2] - radius - self.top_z_m
        return np.where(self.inside(points), height, np.inf).min(axis=-1)

    def distance_to_footprint_m(self, xy_m: FloatArray) -> float:
        """Horizontal distance from a point to the footprint (0 over it)."""
        x, y = float(xy_m[0]), float(xy_m[1])
        dx = max(x - self.edge_x_m, 0.0)
        dy = max(self.y_range_m[0] - y, y - self.y_range_m[1], 0.0)
        return float(np.hypot(dx, dy))

    def outward(self, xy_m: FloatArray) -> FloatArray:
        """Unit horizontal direction away from the footprint at a point beside it."""
        x, y = float(xy_m[0]), float(xy_m[1])
        d = np.array(
            [
                max(x - self.edge_x_m, 0.0),
                min(y - self.y_range_m[0], 0.0) + max(y - self.y_range_m[1], 0.0),
            ]
        )
        n = float(np.hypot(*d))
        return d / n if n > 1e-9 else np.array([1.0, 0.0])
