"""Compiled pair matrices of the observation (:func:`hri_env.observation.make_observation`).

:func:`closest` finds the closest counted pair of each observation
(:func:`hri_env.observation.closest_pair`).

:func:`pairs` turns the human and robot keypoints of N observations into their
distances, closing speeds and the robot's share of them, already as the observation's
float32 rows: the arithmetic of the numpy version it replaced, operation for operation
(its dot products start from +0.0, as ``np.einsum``'s do, so a sum of -0.0 terms is +0.0).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from hri_env.type_aliases import BoolArray, FloatArray

_jit = numba.njit(cache=True, nogil=True)


@_jit
def pairs(
    human_p: FloatArray,
    human_v: FloatArray,
    robot_p: FloatArray,
    robot_v: FloatArray,
    sentinel_m: float,
    max_speed_mps: float,
    tiny_m: float,
    visible: BoolArray,
    distance_out: np.ndarray,
    closing_out: np.ndarray,
    robot_out: np.ndarray,
) -> None:
    """Pair rows of N observations.

    Args:
        human_p: (N, H, 3) tracked keypoints (a row with a NaN: not visible).
        human_v: (N, H, 3) their velocities (a NaN of a visible keypoint counts as 0).
        robot_p: (N, R, 3) robot keypoints (finite).
        robot_v: (N, R, 3) their velocities (finite).
        sentinel_m: The distance of a pair that is not seen (and the largest).
        max_speed_mps: The closing speeds' bound.
        tiny_m: The floor under a distance that divides.
        visible: (N, H) out: whether each keypoint is visible.
        distance_out: (N, H * R) float32 out: distances, row-major (human, robot).
        closing_out: (N, H * R) float32 out: closing speeds.
        robot_out: (N, H * R) float32 out: the robot's share of them.
    """
    n_h, n_r = human_p.shape[1], robot_p.shape[1]
    for n in range(human_p.shape[0]):
        anyone = False
        for h in range(n_h):
            seen = True
            for k in range(3):
                if not math.isfinite(human_p[n, h, k]):
                    seen = False
            visible[n, h] = seen
            anyone = anyone or seen
        for h in range(n_h):
            hvx, hvy, hvz = human_v[n, h, 0], human_v[n, h, 1], human_v[n, h, 2]
            hvx = hvx if math.isfinite(hvx) else 0.0
            hvy = hvy if math.isfinite(hvy) else 0.0
            hvz = hvz if math.isfinite(hvz) else 0.0
            for r in range(n_r):
                pair = h * n_r + r
                if not anyone or not visible[n, h]:
                    distance_out[n, pair] = sentinel_m
                    closing_out[n, pair] = 0.0
                    robot_out[n, pair] = 0.0
                    continue
                ox = human_p[n, h, 0] - robot_p[n, r, 0]
                oy = human_p[n, h, 1] - robot_p[n, r, 1]
                oz = human_p[n, h, 2] - robot_p[n, r, 2]
                distance = math.sqrt(ox * ox + oy * oy + oz * oz)
                closing = robot = 0.0
                if distance > 0.0:
                    inverse = 1.0 / max(distance, tiny_m)
                    human_share = -(0.0 + ox * hvx + oy * hvy + oz * hvz) * inverse
                    v = robot_v[n, r]
                    robot = (0.0 + ox * v[0] + oy * v[1] + oz * v[2]) * inverse
                    closing = human_share + robot
                distance_out[n, pair] = min(distance, sentinel_m)
                closing_out[n, pair] = min(max(closing, -max_speed_mps), max_speed_mps)
                robot_out[n, pair] = min(max(robot, -max_speed_mps), max_speed_mps)


@_jit
def lost_rows(
    lost: BoolArray,
    offset_m: FloatArray,
    distance_m: FloatArray,
    growth_mps: FloatArray,
    robot_v: FloatArray,
    sentinel_m: float,
    max_speed_mps: float,
    distance_out: np.ndarray,
    closing_out: np.ndarray,
    robot_out: np.ndarray,
) -> None:
    """Overwrite the pair rows of lost keypoints with their sets' worst points.

    Args:
        lost: (N, H) the rows that hold a set.
        offset_m: (N, H, R, 3) robot keypoint -> the set's worst point.
        distance_m: (N, H, R) the distance to it.
        growth_mps: (N, H) the speed at which each set grows.
        robot_v: (N, R, 3) robot keypoint velocities.
        sentinel_m: The largest distance.
        max_speed_mps: The closing speeds' bound.
        distance_out: (N, H * R) float32, as :func:`pairs` wrote it.
        closing_out: (N, H * R) float32 closing speeds: the set's growth plus the
            robot's share.
        robot_out: (N, H * R) float32: the robot's speed toward the worst point.
    """
    n_h, n_r = lost.shape[1], robot_v.shape[1]
    for n in range(lost.shape[0]):
        for h in range(n_h):
            if not lost[n, h]:
                continue
            for r in range(n_r):
                ox, oy, oz = offset_m[n, h, r, 0], offset_m[n, h, r, 1], offset_m[n, h, r, 2]
                norm = math.sqrt(ox * ox + oy * oy + oz * oz)
                v = robot_v[n, r]
                toward = 0.0 + ox * v[0] + oy * v[1] + oz * v[2]
                robot = toward / norm if norm > 0.0 else 0.0
                closing = growth_mps[n, h] + robot
                pair = h * n_r + r
                distance_out[n, pair] = min(distance_m[n, h, r], sentinel_m)
                closing_out[n, pair] = min(max(closing, -max_speed_mps), max_speed_mps)
                robot_out[n, pair] = min(max(robot, -max_speed_mps), max_speed_mps)


@_jit
def closest(
    distance_m: FloatArray,
    counts: BoolArray,
    best_m: FloatArray,
    human: np.ndarray,
    robot: np.ndarray,
) -> None:
    """The closest counted pair of each row: ``np.argmin`` over the counted pairs.

    As ``argmin`` of the distances with the pairs that do not count at +inf: the first
    of equal minima, and a NaN among the counted pairs is the result (then no pair).

    Args:
        distance_m: (N, H, R) pair distances.
        counts: (N, H, R) the pairs that count.
        best_m: (N,) out: the closest counted distance (+inf: none; NaN: a NaN counted).
        human: (N,) out: its human keypoint index, -1 where no finite pair counts.
        robot: (N,) out: its robot keypoint index, -1 there.
    """
    n_h, n_r = distance_m.shape[1], distance_m.shape[2]
    for n in range(distance_m.shape[0]):
        best, at_h, at_r = np.inf, -1, -1
        for h in range(n_h):
            for r in range(n_r):
                if not counts[n, h, r]:
                    continue
                d = distance_m[n, h, r]
                if d != d:  # NaN: argmin stops at the first one
                    best, at_h, at_r = d, -1, -1
                    break
                if d < best:
                    best, at_h, at_r = d, h, r
            if best != best:
                break
        if not math.isfinite(best):
            at_h = at_r = -1
        best_m[n], human[n], robot[n] = best, at_h, at_r
