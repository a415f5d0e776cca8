"""Where a keypoint the tracker has lost may be: a reachable set that outlives detections.

A keypoint that is not measured any more is not "nobody there": it is somewhere its
last measurement, the time since and a speed bound allow. Every observed keypoint k last
estimated fresh at ``p_k`` ``a_k`` seconds ago lies within ``v_k a_k`` of ``p_k``, where
``v_k`` is the approach speed of ISO 13855 (:data:`APPROACH_SPEEDS_MPS`): a ball that
grows until the keypoint is measured again (a reachable set, as SaRA bounds occluded
humans). An estimate is *fresh* while its measurement is at most the sensor's latency
and one frame old (:attr:`LostConfig.fresh_age_s`: the reaction time covers that much).
A keypoint the tracker still coasts on beyond that (its constant-velocity prediction, up
to the tracker's lost timeout) is lost here all the same: a prediction is not a bound.
Two facts bound the sets further:

- **While the person is seen** (some observed keypoint is tracked), every other keypoint,
  measured before or not, is also within the skeleton's reach of each fresh one
  (:func:`body_bounds_m`): the farthest of those worst points bounds it.
- **Once the person is lost** (no observed keypoint tracked) for longer than the sensor's
  detection time (a person in seen space is detected within it, :class:`LostConfig`),
  they are not in seen space: they are on an unseen floor cell
  (:class:`~hri_env.perception.floor_view.FloorView`) they could have walked to from
  where they stepped off seen space, within ``v_k a_k`` of ``p_k``, no closer to the
  robot's base than where they stepped off (people enter and approach the cell only
  through seen space: its guarding), at any height a person's keypoint can have. When no such cell
  is left they are gone; a keypoint never measured is nobody.

:meth:`LostKeypoints.worst` gives, per observed keypoint and robot keypoint, the
distance to the worst (closest) point of the keypoint's set and the direction to it
(for the robot's share of the closing speed); fresh keypoints are not its business.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Final

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from hri_env.cell import CellSpec
from hri_env.human.anthropometry import (
    FOREARM_FRACTION,
    SHOULDER_WIDTH_FRACTION,
    UPPER_ARM_FRACTION,
)
from hri_env.keypoints import HUMAN_KEYPOINTS
from hri_env.observation import WorstPoints
from hri_env.perception import lost_kernel
from hri_env.perception.camera import PinholeCamera
from hri_env.perception.floor_view import IN_VIEW_KEYPOINTS, FloorView
from hri_env.perception.sensor import SensorConfig
from hri_env.type_aliases import BoolArray, FloatArray

_ARM_POINTS: Final = frozenset({"r_elbow", "r_wrist", "l_elbow", "l_wrist"})
APPROACH_SPEEDS_MPS: Final = np.array(
    [2.0 if name in _ARM_POINTS else 1.6 for name in HUMAN_KEYPOINTS]
)
"""Per observed keypoint, ISO 13855's approach speed K: 2.0 m/s for the hands and arms,
1.6 m/s for the body (walking)."""
TALLEST_M: Final = 2.0
"""Stature the body bounds are taken at (the cells' operators are at most 1.95 m)."""
_LINKS: Final = (
    ("neck", "nose", 0.15),  # shoulder level 0.818 H to the nose, 0.06 H in front
    ("nose", "r_eye", 0.04),
    ("nose", "l_eye", 0.04),
    ("nose", "r_ear", 0.09),
    ("nose", "l_ear", 0.09),
    ("neck", "r_shoulder", SHOULDER_WIDTH_FRACTION / 2),
    ("neck", "l_shoulder", SHOULDER_WIDTH_FRACTION / 2),
    ("r_shoulder", "r_elbow", UPPER_ARM_FRACTION),
    ("l_shoulder", "l_elbow", UPPER_ARM_FRACTION),
    ("r_elbow", "r_wrist", FOREARM_FRACTION),
    ("l_elbow", "l_wrist", FOREARM_FRACTION),
)
"""The observed keypoints' skeleton: links and their lengths as fractions of stature
(anthropometry's segment fractions; the head's from its keypoint offsets, rounded up)."""
_SLACK: Final = 1.1


def body_bounds_m(stature_m: float = TALLEST_M) -> FloatArray:
    """(12, 12) bound on the distance between two observed keypoints of one person.

    The shortest path between them along the skeleton's links (no segment stretches),
    with 10 % slack.

    Example:
        >>> d = body_bounds_m()
        >>> i, j = HUMAN_KEYPOINTS.index("r_wrist"), HUMAN_KEYPOINTS.index("l_wrist")
        >>> round(float(d[i, j]), 2)  # arm span of a 2 m person, with the slack
        2.03
    """
    n = len(HUMAN_KEYPOINTS)
    bound = np.full((n, n), np.inf)
    np.fill_diagonal(bound, 0.0)
    for a, b, fraction in _LINKS:
        i, j = HUMAN_KEYPOINTS.index(a), HUMAN_KEYPOINTS.index(b)
        bound[i, j] = bound[j, i] = fraction * stature_m * _SLACK
    for k in range(n):  # Floyd-Warshall
        bound = np.minimum(bound, bound[:, k : k + 1] + bound[k : k + 1, :])
    return bound


KEYPOINT_HEIGHT_RANGE_M: Final = (0.0, 2.5)
"""Heights above the floor a person's keypoint can have (a raised wrist of a tall person)."""
MISS_PROBABILITY: Final = 1e-6
"""A person in seen space goes undetected for the detection time with at most this chance."""


@dataclass(frozen=True)
class LostConfig:
    """Bounds of a lost keypoint's whereabouts.

    Attributes:
        detection_time_s: A person standing in seen space is detected within this time
            (the sensor's latency plus enough frames that a detection is all but certain:
            :meth:`for_sensor`). Until then a lost person may still be in seen space.
        fresh_age_s: A tracked keypoint whose measurement is older than this is coasting:
            its set grows from its last fresh estimate (the sensor's latency and one
            frame period, which the reaction time covers; :meth:`for_sensor`).
        approach_speeds_mps: (12,) per observed keypoint, the speed its set grows at.
    """

    detection_time_s: float
    fresh_age_s: float = 0.1
    approach_speeds_mps: tuple[float, ...] = tuple(APPROACH_SPEEDS_MPS.tolist())

    def __post_init__(self) -> None:
        for name in ("detection_time_s", "fresh_age_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"LostConfig.{name} must be a finite number >= 0, got {value!r}")
        speeds = self.approach_speeds_mps
        if len(speeds) != len(HUMAN_KEYPOINTS) or not all(
            math.isfinite(v) and v > 0.0 for v in speeds
        ):
            raise ValueError(
                f"LostConfig.approach_speeds_mps must be {len(HUMAN_KEYPOINTS)} speeds > 0, "
                f"got {speeds!r}"
            )

    @classmethod
    def for_sensor(
        cls, latency_s: float, frame_rate_hz: float, dropout_probability: float
    ) -> LostConfig:
        """The detection time of a sensor: latency plus the frames it may miss a person for.

        A person in view shows at least :data:`IN_VIEW_KEYPOINTS` keypoints, each missed
        with ``dropout_probability``; the frames until all of them were missed in a row
        with at most :data:`MISS_PROBABILITY` chance, and one more for the capture. A
        measurement is fresh for the latency and one frame period (and half a frame of
        clock jitter).

        Example:
            >>> round(LostConfig.for_sensor(0.067, 30.0, 0.02).detection_time_s, 3)
            0.134
            >>> round(LostConfig.for_sensor(0.067, 30.0, 0.9).detection_time_s, 2)
            0.83
            >>> round(LostConfig.for_sensor(0.067, 30.0, 0.02).fresh_age_s, 3)
            0.117
        """
        frames: float
        if dropout_probability <= 0.0:
            frames = 1
        elif dropout_probability >= 1.0:
            frames = math.inf
        else:
            per_frame = IN_VIEW_KEYPOINTS * math.log(dropout_probability)
            frames = 1 + max(math.ceil(math.log(MISS_PROBABILITY) / per_frame), 1)
        detection = latency_s + frames / frame_rate_hz
        return cls(
            detection_time_s=min(detection, 1.0e6), fresh_age_s=latency_s + 1.5 / frame_rate_hz
        )


class LostKeypoints:
    """The reachable sets of the observed keypoints the tracker has lost.

    Args:
        config: Speeds, body span and the sensor's detection time.
        view: The layout's seen and unseen floor; None when the cell has no such model
            (a lost person is then kept as the growing balls, never dropped).
        floor_z_m: Height of the floor (for the unseen cells' height range).
    """

    def __init__(self, config: LostConfig, view: FloorView | None, floor_z_m: float) -> None:
        self.config = config
        self.view = view
        self._speeds = np.asarray(config.approach_speeds_mps, dtype=float)
        self._body = body_bounds_m()
        z0, z1 = KEYPOINT_HEIGHT_RANGE_M
        self._z_range = (floor_z_m + z0, floor_z_m + z1)
        self.reset()

    def reset(self) -> None:
        """Forget every measurement (a new episode)."""
        n = len(HUMAN_KEYPOINTS)
        self._last_m = np.full((n, 3), np.nan)
        self._last_s = np.full(n, -np.inf)
        self._measured_s = np.full(n, -np.inf)
        self._person_seen_s = -np.inf
        self._exit: _ExitCells | None = None

    def update(
        self, t_s: float, positions_m: FloatArray, tracked: BoolArray, measured_s: FloatArray
    ) -> None:
        """Note the keypoints tracked at ``t_s``.

        Args:
            t_s: Now.
            positions_m: (12, 3) the tracker's estimates (rows of tracked keypoints count).
            tracked: (12,) the keypoints the tracker tracks now.
            measured_s: (12,) when each keypoint was last measured (-inf: never). A
                keypoint's set grows from its last fresh estimate, around it.
        """
        self._measured_s = np.array(measured_s, dtype=float)
        fresh = self._fresh(t_s, tracked)
        if fresh.any():
            self._last_m[fresh] = positions_m[fresh]
            self._last_s[fresh] = t_s
            self._person_seen_s = t_s

    def _fresh(self, t_s: float, tracked: BoolArray) -> BoolArray:
        """(12,) tracked keypoints measured at most :attr:`LostConfig.fresh_age_s` ago."""
        age = t_s - self._measured_s
        fresh: BoolArray = tracked & (age <= self.config.fresh_age_s + 1e-9)
        return fresh

    def age_s(self, t_s: float) -> FloatArray:
        """(12,) seconds since each keypoint was last measured (inf: never)."""
        return t_s - self._measured_s

    def worst(self, t_s: float, tracked: BoolArray, robot_m: FloatArray) -> WorstPoints:
        """The worst point of each lost keypoint's set, seen from each robot keypoint.

        Args:
            t_s: Now (not before the last :meth:`update`).
            tracked: (12,) the keypoints tracked now (the rows of fresh ones are not lost;
                coasting ones are).
            robot_m: (R, 3) robot keypoints.
        """
        n, r = len(HUMAN_KEYPOINTS), len(robot_m)
        distance = np.full((n, r), np.nan)
        offset = np.full((n, r, 3), np.nan)
        measured = np.isfinite(self._last_s)
        if tracked.any():  # the person is seen: every other keypoint is within the body span
            fresh = self._fresh(t_s, tracked)
            lost = ~fresh
            radius = self._speeds * (t_s - self._last_s)
            own = lost & measured
            if own.any():
                lost_kernel.balls(own, self._last_m, radius, robot_m, distance, offset)
            if fresh.any():
                self._bounded_by_body(lost, fresh, robot_m, distance, offset)
            else:
                lost = own  # only coasting tracks: their own balls
            return WorstPoints(distance, offset, lost, self._speeds)
        lost = measured.copy()
        if not lost.any():
            return WorstPoints(distance, offset, lost, self._speeds)
        radius = self._speeds * (t_s - self._last_s)
        if t_s - self._person_seen_s <= self.config.detection_time_s or self.view is None:
            lost_kernel.balls(lost, self._last_m, radius, robot_m, distance, offset)
        elif not self._unseen_cells(lost, radius, robot_m, distance, offset):
            lost[:] = False  # no unseen cell they could be on: gone (or never there)
        return WorstPoints(distance, offset, lost, self._speeds)

    def _bounded_by_body(
        self,
        lost: BoolArray,
        fresh: BoolArray,
        robot_m: FloatArray,
        distance: FloatArray,
        offset: FloatArray,
    ) -> None:
        """Raise the lost rows' worst distances to the body bounds around fresh keypoints.

        A lost keypoint k lies within :func:`body_bounds_m` ``[k, j]`` of every fresh
        keypoint j (and in its own ball, when it was measured), so the farthest of those
        worst points bounds it.
        """
        anchors = np.ascontiguousarray(self._last_m[fresh])
        reach = np.ascontiguousarray(self._body[:, fresh])
        lost_kernel.bound_by_body(lost, anchors, reach, robot_m, distance, offset)

    def _unseen_cells(
        self,
        lost: BoolArray,
        radius_m: FloatArray,
        robot_m: FloatArray,
        distance: FloatArray,
        offset: FloatArray,
    ) -> bool:
        """Write the lost rows' worst points over the unseen cells the person can be on.

        One set for the person: the unseen cells they can be on (:meth:`_exit_cells`)
        within the largest keypoint ball of where they were last seen; every lost row gets
        its worst point (the keypoints' heights over a cell are unknown). False when there
        is no such cell. ``robot_m[0]`` is the robot's base.
        """
        view = self.view
        assert view is not None
        # Where the person was last seen: the keypoints fresh at the last sighting (older
        # estimates are superseded by it: the person was within these keypoints' reach).
        last = np.flatnonzero(lost & (self._last_s == self._person_seen_s))
        cells = self._exit_cells(last, robot_m[0, :2])
        radius = float(radius_m[last].max())
        count = int(np.searchsorted(cells.reach_m, radius, side="right"))
        if count == 0:
            return False
        # The closest point of the set to a point outside it is on the set's border: the
        # region's own, or the rim the growing ball cuts.
        rim = cells.reach_m[:count] > radius - 1.5 * view.cell_m
        near = np.ascontiguousarray(cells.centres_m[:count][cells.border[:count] | rim])
        z_low, z_high = self._z_range
        worst, step, dz = (
            np.empty(len(robot_m)),
            np.empty((len(robot_m), 2)),
            np.empty(len(robot_m)),
        )
        # A person anywhere on the cell: its centre's distance less half its diagonal.
        half_diagonal = view.cell_m * math.sqrt(0.5)
        lost_kernel.nearest_cells(near, robot_m, z_low, z_high, half_diagonal, worst, step, dz)
        i, j, on = view.cells_of(robot_m)
        over = on & (cells.reach_grid_m[i, j] <= radius)  # a robot point above the set
        worst[over], step[over] = 0.0, 0.0
        rows = np.flatnonzero(lost)
        distance[rows] = worst
        offset[rows, :, :2] = step
        offset[rows, :, 2] = np.where(over, 0.0, dz)
        return True

    def _exit_cells(self, rows: NDArray[np.intp], origin_xy_m: FloatArray) -> _ExitCells:
        """The unseen cells the person can be on, once per loss, by reach from their exit.

        They stepped off seen space within the distance a keypoint covers from its last
        measurement until the detection time ran out, and are no closer to the robot's
        base than the closest cell they can have stepped onto (they do not approach
        unseen: the cell's guarding, ``floor_view``); seen strips they cross within the
        detection time do not stop them.
        """
        view = self.view
        assert view is not None
        key = float(self._person_seen_s)
        if self._exit is None or self._exit.key != key:
            radii = self._speeds[rows] * (
                self._person_seen_s - self._last_s[rows] + self.config.detection_time_s
            )
            exits = self._last_m[rows, :2]
            # A person crosses seen space at walking speed (the body's, the slowest).
            crossing = float(self._speeds.min()) * self.config.detection_time_s
            mask = view.reachable_unseen(exits, radii, origin_xy_m, crossing)
            step = view.centres_m[:, :, None, :] - exits[None, None, :, :]
            reach = np.sqrt(np.einsum("ijkc,ijkc->ijk", step, step)).min(axis=2)
            reach_grid = np.where(mask, reach, np.inf)
            border = mask & ~ndimage.binary_erosion(mask, np.ones((3, 3), dtype=bool))
            order = np.argsort(reach[mask], kind="stable")
            self._exit = _ExitCells(
                key,
                view.centres_m[mask][order],
                reach[mask][order],
                border[mask][order],
                reach_grid,
            )
        return self._exit


@dataclass(frozen=True, eq=False)
class _ExitCells:
    """The unseen cells a lost person can be on, sorted by reach from where they left.

    Attributes:
        key: The loss they belong to (when the person was last seen).
        centres_m: (N, 2) the cells' centres, nearest to the exit first.
        reach_m: (N,) each cell's distance from the nearest exit point (sorted).
        border: (N,) cells with a neighbour outside the set.
        reach_grid_m: (nx, ny) the same reach per grid cell, inf off the set.
    """

    key: float
    centres_m: FloatArray
    reach_m: FloatArray
    border: BoolArray
    reach_grid_m: FloatArray


def lost_keypoints_for(
    cell: CellSpec, camera: PinholeCamera, sensor: SensorConfig
) -> LostKeypoints:
    """The lost-keypoint sets of a cell seen by ``camera`` through ``sensor``."""
    layout = cell.layout
    view = FloorView(
        camera,
        layout.floor_z_m,
        layout.table.x_range_m,
        layout.table.y_range_m,
        field_of_view=sensor.field_of_view,
        border_px=sensor.border_margin_px if sensor.confidence_model else 0.0,
    )
    limits = LostConfig.for_sensor(
        sensor.latency_s, sensor.frame_rate_hz, sensor.dropout_probability
    )
    return LostKeypoints(limits, view, layout.floor_z_m)
