"""The per-frame geometry of :mod:`hri_env.perception.lost_keypoints`, compiled (numba).

The worst points of the lost keypoints' sets run every frame a keypoint is lost: balls
around last estimates, the skeleton's bound around the fresh keypoints, the unseen floor
cells nearest each robot keypoint. As numpy calls on these (12, 9) arrays they cost
60-270 us a call, almost all of it numpy's per-call cost; as loops compiled once they
cost a few microseconds, with the same operations in the same order (the same digits).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from hri_env.type_aliases import BoolArray, FloatArray

_jit = numba.njit(cache=True, nogil=True)


@_jit
def _ball(
    centre: FloatArray, radius: float, robot: FloatArray, distance: FloatArray, offset: FloatArray
) -> None:
    """One ball's worst point from each robot point: distance (R,) and offset (R, 3)."""
    for r in range(len(robot)):
        x = centre[0] - robot[r, 0]
        y = centre[1] - robot[r, 1]
        z = centre[2] - robot[r, 2]
        centre_m = math.sqrt(x * x + y * y + z * z)
        worst = max(centre_m - radius, 0.0)
        scale = worst / centre_m if worst > 0.0 else 0.0
        distance[r] = worst
        offset[r, 0], offset[r, 1], offset[r, 2] = x * scale, y * scale, z * scale


@_jit
def balls(
    rows: BoolArray,
    centres_m: FloatArray,
    radius_m: FloatArray,
    robot_m: FloatArray,
    distance: FloatArray,
    offset: FloatArray,
) -> None:
    """Write the worst points of balls around ``centres_m`` into the ``rows``.

    Args:
        rows: (K,) which keypoints' balls to write.
        centres_m: (K, 3) the balls' centres.
        radius_m: (K,) their radii.
        robot_m: (R, 3) the robot keypoints.
        distance: (K, R) out: distance from each robot keypoint to the ball (0 inside).
        offset: (K, R, 3) out: from the robot keypoint to the ball's closest point.
    """
    for k in range(len(rows)):
        if rows[k]:
            _ball(centres_m[k], radius_m[k], robot_m, distance[k], offset[k])


@_jit
def bound_by_body(
    lost: BoolArray,
    anchors_m: FloatArray,
    reach_m: FloatArray,
    robot_m: FloatArray,
    distance: FloatArray,
    offset: FloatArray,
) -> None:
    """Raise each lost row's worst points to the farthest of the fresh anchors' balls.

    A lost keypoint k lies within ``reach_m[k, a]`` of every fresh anchor a (and in its
    own ball, when it was measured: the row's present value, NaN when none), so the
    farthest of those worst points bounds it.

    Args:
        lost: (K,) the lost rows.
        anchors_m: (A, 3) the fresh keypoints' estimates.
        reach_m: (K, A) the skeleton's reach from each anchor to each keypoint.
        robot_m: (R, 3) the robot keypoints.
        distance: (K, R) in and out: the worst distances.
        offset: (K, R, 3) in and out: their offsets.
    """
    count, robots = len(anchors_m), len(robot_m)
    ball_d = np.empty((count, robots))
    ball_o = np.empty((count, robots, 3))
    for k in range(len(lost)):
        if not lost[k]:
            continue
        for a in range(count):
            _ball(anchors_m[a], reach_m[k, a], robot_m, ball_d[a], ball_o[a])
        for r in range(robots):
            farthest = 0
            for a in range(1, count):
                if ball_d[a, r] > ball_d[farthest, r]:
                    farthest = a  # the first of equals, as argmax
            own = distance[k, r]
            if math.isnan(own) or ball_d[farthest, r] > own:
                distance[k, r] = ball_d[farthest, r]
                offset[k, r] = ball_o[farthest, r]


@_jit
def nearest_cells(
    centres_m: FloatArray,
    robot_m: FloatArray,
    z_low_m: float,
    z_high_m: float,
    half_diagonal_m: float,
    worst: FloatArray,
    step: FloatArray,
    dz: FloatArray,
) -> None:
    """From each robot keypoint, the nearest of some floor cells, at a person's heights.

    Args:
        centres_m: (M, 2) the cells' centres.
        robot_m: (R, 3) the robot keypoints.
        z_low_m: Lowest height of a person's keypoint.
        z_high_m: Highest.
        half_diagonal_m: Half a cell's diagonal (a person anywhere on the cell).
        worst: (R,) out: distance to the nearest cell's worst point.
        step: (R, 2) out: horizontal offset to that cell's centre.
        dz: (R,) out: vertical offset to the nearest height.
    """
    for r in range(len(robot_m)):
        height = robot_m[r, 2]
        dz[r] = min(max(height, z_low_m), z_high_m) - height
        best, best_sq = 0, math.inf
        for m in range(len(centres_m)):
            hx, hy = centres_m[m, 0] - robot_m[r, 0], centres_m[m, 1] - robot_m[r, 1]
            squared = (hx * hx + hy * hy) + dz[r] * dz[r]
            if squared < best_sq:
                best, best_sq = m, squared  # the first of equals, as argmin
        worst[r] = max(math.sqrt(best_sq) - half_diagonal_m, 0.0)  # inf with no cell
        if len(centres_m):
            step[r, 0] = centres_m[best, 0] - robot_m[r, 0]
            step[r, 1] = centres_m[best, 1] - robot_m[r, 1]
        else:
            step[r, 0] = step[r, 1] = math.nan
