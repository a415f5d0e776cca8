"""Compiled stepping (:mod:`hri_env.human.gait`): a gait put into many skeletons at once.

:func:`apply` is :meth:`~hri_env.human.gait.Gait.apply`'s arithmetic, operation for
operation, over K rows (skeletons at progress values and headings of one move): the
planner evaluates a move's 33 samples, the simulation the frame ends ahead, in one call.
"""

from __future__ import annotations

import math

import numba

from hri_env.type_aliases import FloatArray, IntArray

_jit = numba.njit(cache=True, nogil=True)


@_jit
def _min_jerk(u: float) -> float:
    return u * u * u * (10.0 + u * (-15.0 + 6.0 * u))


@_jit
def _smoothstep(u: float) -> float:
    return u * u * (3.0 - 2.0 * u)


@_jit
def _knee(
    out: FloatArray,
    hip: int,
    knee: int,
    ankle: FloatArray,
    cos_yaw: float,
    sin_yaw: float,
    thigh_m: float,
    shank_m: float,
) -> None:
    """``out[knee]`` of a leg from ``out[hip]`` to ``ankle``, bending toward the heading.

    Straight (on the hip-ankle line) when the ankle is out of the leg's reach.
    """
    a, b = thigh_m, shank_m
    hx, hy, hz = out[hip, 0], out[hip, 1], out[hip, 2]
    ax, ay, az = ankle[0] - hx, ankle[1] - hy, ankle[2] - hz
    c_sq = ax * ax + ay * ay + az * az
    c = math.sqrt(c_sq)
    if c >= a + b:
        k = a / (a + b)
        out[knee, 0], out[knee, 1], out[knee, 2] = hx + k * ax, hy + k * ay, hz + k * az
        return
    ux, uy, uz = ax / c, ay / c, az / c
    cos_hip = (a * a + c_sq - b * b) / (2.0 * a * c)
    along = cos_yaw * ux + sin_yaw * uy
    nx, ny, nz = cos_yaw - along * ux, sin_yaw - along * uy, -along * uz
    length = math.sqrt(nx * nx + ny * ny + nz * nz)
    if length < 1e-9:
        k = a * cos_hip
        out[knee, 0], out[knee, 1], out[knee, 2] = hx + k * ux, hy + k * uy, hz + k * uz
        return
    k = a * math.sqrt(max(1.0 - cos_hip * cos_hip, 0.0)) / length
    h = a * cos_hip
    out[knee, 0] = hx + h * ux + k * nx
    out[knee, 1] = hy + h * uy + k * ny
    out[knee, 2] = hz + h * uz + k * nz


@_jit
def apply(
    starts: FloatArray,
    landings: FloatArray,
    sizes: FloatArray,
    legs: IntArray,
    upper_rows: IntArray,
    keypoints: FloatArray,
    s: FloatArray,
    yaw: FloatArray,
    out: FloatArray,
) -> None:
    """Put the steps of one gait into K skeletons: ``out`` (K, 18, 3) from ``keypoints``.

    Args:
        starts: (N, 2, 3) each foot's position at the start of each phase.
        landings: (N, 3) where the swinging foot of each phase lands.
        sizes: drop, lift, thigh and shank lengths (m).
        legs: (3, 2) the ankle, knee and hip keypoint rows of the right and left leg.
        upper_rows: The keypoint rows that sink with the pelvis.
        keypoints: (K, 18, 3) the glided skeletons.
        s: (K,) progress of the move of each.
        yaw: (K,) heading of each (rad).
        out: (K, 18, 3) the result.
    """
    n = starts.shape[0]
    drop, lift_m, thigh, shank = sizes[0], sizes[1], sizes[2], sizes[3]
    ankle = starts[0, 0].copy()
    for row in range(keypoints.shape[0]):
        out[row] = keypoints[row]
        j = min(int(s[row] * n), n - 1)
        u = min(max(s[row] * n - j, 0.0), 1.0)
        if j == 0:
            sink = drop * _smoothstep(u)
        elif j == n - 1:
            sink = drop * _smoothstep(1.0 - u)
        else:
            sink = drop
        for upper in upper_rows:
            out[row, upper, 2] -= sink
        swing = j % 2
        along = _min_jerk(u)
        lift = lift_m * 16.0 * u * u * (1.0 - u) * (1.0 - u)
        cos_yaw, sin_yaw = math.cos(yaw[row]), math.sin(yaw[row])
        for foot in range(2):
            x, y, z = starts[j, foot, 0], starts[j, foot, 1], starts[j, foot, 2]
            if foot == swing:
                x += (landings[j, 0] - x) * along
                y += (landings[j, 1] - y) * along
                z += (landings[j, 2] - z) * along + lift
            ankle[0], ankle[1], ankle[2] = x, y, z
            out[row, legs[0, foot]] = ankle
            _knee(out[row], legs[2, foot], legs[1, foot], ankle, cos_yaw, sin_yaw, thigh, shank)
