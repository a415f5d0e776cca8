"""What the cameras see of the cell's floor: a grid computed once per layout.

A floor cell is *seen* when the sensor would detect a person standing on it: for the
shortest and the tallest operator, standing there facing the robot, at least
:data:`~hri_env.perception.lost_keypoints.IN_VIEW_KEYPOINTS` of the observed keypoints
project into the image, inside the border where the sensor's confidence falls off, within
the depth range; and so does every neighbouring cell (the grid's resolution, on the safe
side). Occlusion is not modelled here: a person hidden behind the robot is a keypoint
lost in view. Cells under the table are neither seen nor walkable. The rest is *unseen*.

A person who leaves the view is somewhere on the unseen cells they can walk to from where
they stepped off seen space without entering it again for longer than the sensor takes
to detect them, and without coming closer to the robot than where they stepped off
(:meth:`FloorView.reachable_unseen`).

This is the floor grid that :mod:`~hri_env.perception.lost_keypoints` bounds a lost
person's whereabouts with. It assumes that people enter the cell only through seen space
(the cell's guarding; ISO 13855 asks that the detection zone cover the approach), so an
unseen person does not come closer unseen: a person who enters, or approaches, where no
camera sees is out of its reach (several cameras or a scanner must cover that approach).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Final, cast

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from hri_env.human.anthropometry import Anthropometry
from hri_env.human.skeleton import PELVIS_X, PELVIS_Y, YAW, Pose, synthesize_skeleton
from hri_env.keypoints import HUMAN_KEYPOINT_COCO_INDEX
from hri_env.perception.camera import PinholeCamera
from hri_env.type_aliases import BoolArray, FloatArray

STATURES_M: Final = (1.55, 1.95)
"""Statures a standing person is checked at (the cells' operators' range)."""
IN_VIEW_KEYPOINTS: Final = 6
"""Observed keypoints of a person that must be in view for them to be seen (half)."""
_NEIGHBOURS: Final = np.ones((3, 3), dtype=bool)
CELL_M: Final = 0.1
"""Edge of a floor grid cell."""
DEFAULT_EXTENT_M: Final = ((-3.0, 4.5), (-3.5, 3.5))
"""x and y ranges of the grid around the robot base: every place a person can stand near
the cell (farther away they are beyond any protective separation)."""


@dataclass(frozen=True, eq=False)
class FloorView:
    """The seen and unseen floor of one camera layout.

    Attributes:
        camera: The camera (base frame pose and intrinsics).
        floor_z_m: Height of the floor.
        table_x_m: (min, max) x of the table's footprint (not walkable).
        table_y_m: (min, max) y of the table's footprint.
        extent_m: ((x min, x max), (y min, y max)) of the grid.
        cell_m: Edge of a grid cell.
        field_of_view: False for a sensor that sees everywhere (every cell is seen).
        border_px: Width of the image border that does not count as seen.
        seen: (nx, ny) True where a person standing there is in view.
        walkable: (nx, ny) False under the table.
        centres_m: (nx, ny, 2) xy of each cell's centre.
    """

    camera: PinholeCamera
    floor_z_m: float
    table_x_m: tuple[float, float]
    table_y_m: tuple[float, float]
    extent_m: tuple[tuple[float, float], tuple[float, float]] = DEFAULT_EXTENT_M
    cell_m: float = CELL_M
    field_of_view: bool = True
    border_px: float = 0.0
    seen: BoolArray = field(init=False)
    walkable: BoolArray = field(init=False)
    centres_m: FloatArray = field(init=False)

    def __post_init__(self) -> None:
        (x0, x1), (y0, y1) = self.extent_m
        if not (self.cell_m > 0.0 and x1 > x0 and y1 > y0):
            raise ValueError(f"FloorView needs cell_m > 0 and a non-empty extent, got {self}")
        xs = x0 + self.cell_m * (np.arange(math.ceil((x1 - x0) / self.cell_m)) + 0.5)
        ys = y0 + self.cell_m * (np.arange(math.ceil((y1 - y0) / self.cell_m)) + 0.5)
        centres = np.stack(np.meshgrid(xs, ys, indexing="ij"), axis=-1)
        in_view = np.ones(centres.shape[:2], dtype=bool)
        for stature in STATURES_M if self.field_of_view else ():
            in_view &= self._person_in_view(centres, stature)
        if self.field_of_view:
            in_view = ndimage.binary_erosion(in_view, _NEIGHBOURS, border_value=False)
        (tx0, tx1), (ty0, ty1) = self.table_x_m, self.table_y_m
        under_table = (
            (centres[..., 0] > tx0)
            & (centres[..., 0] < tx1)
            & (centres[..., 1] > ty0)
            & (centres[..., 1] < ty1)
        )
        walkable = ~under_table
        object.__setattr__(self, "centres_m", centres)
        object.__setattr__(self, "seen", in_view & walkable)
        object.__setattr__(self, "walkable", walkable)

    def _person_in_view(self, centres_m: FloatArray, stature_m: float) -> BoolArray:
        """Per cell, whether enough keypoints of a person standing there are in view."""
        poses = np.repeat(Pose().as_vector()[None, None], centres_m.shape[0], axis=0)
        poses = np.repeat(poses, centres_m.shape[1], axis=1)
        poses[..., PELVIS_X], poses[..., PELVIS_Y] = centres_m[..., 0], centres_m[..., 1]
        poses[..., YAW] = np.arctan2(-centres_m[..., 1], -centres_m[..., 0])  # facing the base
        keypoints = synthesize_skeleton(poses, Anthropometry(stature_m), self.floor_z_m)
        uv, depth = self.camera.project(keypoints[..., list(HUMAN_KEYPOINT_COCO_INDEX), :])
        k, margin = self.camera.intrinsics, self.border_px
        visible = self.camera.in_image(uv, depth)
        visible &= (uv[..., 0] >= margin) & (uv[..., 0] < k.width_px - margin)
        visible &= (uv[..., 1] >= margin) & (uv[..., 1] < k.height_px - margin)
        return cast(BoolArray, visible.sum(axis=-1) >= IN_VIEW_KEYPOINTS)

    def cell_of(self, xy_m: FloatArray) -> tuple[int, int] | None:
        """Grid index of the cell holding ``xy_m``, or None outside the grid."""
        (x0, _), (y0, _) = self.extent_m
        i = math.floor((float(xy_m[0]) - x0) / self.cell_m)
        j = math.floor((float(xy_m[1]) - y0) / self.cell_m)
        if 0 <= i < self.seen.shape[0] and 0 <= j < self.seen.shape[1]:
            return i, j
        return None

    def is_seen(self, xy_m: FloatArray) -> bool:
        """Whether a person standing at ``xy_m`` is in view (False outside the grid)."""
        cell = self.cell_of(xy_m)
        return cell is not None and bool(self.seen[cell])

    def reachable_unseen(
        self,
        exits_xy_m: FloatArray,
        exit_radii_m: FloatArray,
        origin_xy_m: FloatArray,
        crossing_m: float = 0.0,
    ) -> BoolArray:
        """The unseen cells a person who left the view can be on.

        They stepped off seen space onto an unseen cell within an exit radius of a point
        where they were last measured (an *exit cell*), and come no closer to the base
        than the closest point of such a cell (they do not approach unseen). From there
        they walk through unseen cells, and across seen strips no wider than
        ``crossing_m`` (what they cover before the sensor detects them).

        Args:
            exits_xy_m: (K, 2) where the person was last measured.
            exit_radii_m: (K,) how far from each they may have stepped off seen space.
            origin_xy_m: (2,) the robot's base.
            crossing_m: Widest seen strip they can cross undetected.

        Returns:
            (nx, ny) mask of the walkable unseen cells no closer to the base than the
            closest exit cell that are connected (8-neighbour, through such cells and
            strips) to an exit cell; all False when there is no exit cell.
        """
        unseen = self.walkable & ~self.seen
        half_diagonal = self.cell_m * math.sqrt(0.5)
        near = np.zeros(unseen.shape, dtype=bool)
        for xy, radius in zip(np.asarray(exits_xy_m), np.asarray(exit_radii_m), strict=True):
            step = self.centres_m - xy[:2]
            reach = radius + half_diagonal  # a point of the cell within the radius
            near |= np.einsum("ijk,ijk->ij", step, step) <= reach * reach
        exits = near & unseen
        if not exits.any():
            return np.zeros(unseen.shape, dtype=bool)
        offset = self.centres_m - np.asarray(origin_xy_m, dtype=float)[:2]
        from_base = np.sqrt(np.einsum("ijk,ijk->ij", offset, offset))
        closest = float(from_base[exits].min()) - half_diagonal
        candidates = unseen & (from_base >= closest)
        # Strips no wider than crossing_m join the regions either side: dilate each by
        # half of it (and half a cell for the grid's rounding) before labelling.
        half = (max(crossing_m, 0.0) + self.cell_m) / 2.0
        cells = math.ceil(half / self.cell_m)
        ii, jj = np.mgrid[-cells : cells + 1, -cells : cells + 1]
        disk = (ii * ii + jj * jj) * self.cell_m**2 <= half * half + 1e-9
        joined = ndimage.binary_dilation(candidates, disk) & self.walkable
        labels, _ = ndimage.label(joined, structure=_NEIGHBOURS)
        kept = np.unique(labels[exits & candidates])
        return cast(BoolArray, candidates & np.isin(labels, kept[kept > 0]))

    def cells_of(self, xy_m: FloatArray) -> tuple[NDArray[np.intp], NDArray[np.intp], BoolArray]:
        """Grid indices of points (..., 2+) and whether each lies on the grid."""
        (x0, _), (y0, _) = self.extent_m
        points = np.asarray(xy_m, dtype=float)
        i = np.floor((points[..., 0] - x0) / self.cell_m).astype(np.intp)
        j = np.floor((points[..., 1] - y0) / self.cell_m).astype(np.intp)
        on = (i >= 0) & (i < self.seen.shape[0]) & (j >= 0) & (j < self.seen.shape[1])
        return np.where(on, i, 0), np.where(on, j, 0), on
