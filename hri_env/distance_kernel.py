"""The capsule-pair distance kernel of :func:`hri_env.geometry.capsule_distances`, compiled.

Every pair of every cell in one compiled loop (numba): one cell's 8 x 17 robot-body
pairs cost a few microseconds, where the same formulation as numpy array calls costs
about a hundred (numpy's per-call cost on tiny arrays), and a batch of cells costs the
same per cell. Each pair's arithmetic is a fixed sequence of IEEE operations, so a cell
gives the same digits alone and in any batch.

The method is Ericson's segment-segment closest points (Real-Time Collision Detection,
5.1.9) without branches on the case: the closest points of the infinite lines, clamped to
the segments, t recomputed for s, s for the clamped t.
"""

from __future__ import annotations

import math

import numba

from hri_env.tolerances import DEGENERATE_LENGTH_SQ_M2, PARALLEL_SIN_SQ, TINY, TOUCHING_M
from hri_env.type_aliases import FloatArray


def _nan_max(a: float, b: float) -> float:
    """The larger; NaN when either is (as ``np.maximum``)."""
    return a if a > b or a != a else b


def _clip(x: float, low: float, high: float) -> float:
    """``x`` within [low, high]; NaN stays NaN (an absent body part stays absent)."""
    if x < low:
        return low
    if x > high:
        return high
    return x


_nan_max_jit = numba.njit(cache=True, inline="always")(_nan_max)
_clip_jit = numba.njit(cache=True, inline="always")(_clip)


@numba.njit(cache=True, nogil=True)
def pair_distances(
    a0: FloatArray,
    a1: FloatArray,
    ra: FloatArray,
    b0: FloatArray,
    b1: FloatArray,
    rb: FloatArray,
    distance: FloatArray,
    on_a: FloatArray,
    on_b: FloatArray,
    normal: FloatArray,
) -> None:
    """Surface distances of every capsule pair of every cell, into the output arrays.

    Args:
        a0: (Ca, Na, 3) axis starts of the first sets; Ca is N or 1 (shared by every cell).
        a1: (Ca, Na, 3) axis ends.
        ra: (Ra, Na) radii; Ra is N or 1.
        b0: (Cb, Nb, 3) axis starts of the second sets; Cb is N or 1.
        b1: (Cb, Nb, 3) axis ends.
        rb: (Rb, Nb) radii; Rb is N or 1.
        distance: (N, Na, Nb) out: surface distance (negative: penetration depth).
        on_a: (N, Na, Nb, 3) out: closest (deepest) point on the first surface.
        on_b: (N, Na, Nb, 3) out: closest point on the second surface.
        normal: (N, Na, Nb, 3) out: unit normal from the first capsule to the second.
    """
    cells, count_a, count_b = distance.shape
    for cell in range(cells):
        ca = 0 if len(a0) == 1 else cell
        cb = 0 if len(b0) == 1 else cell
        radius_a = ra[0] if len(ra) == 1 else ra[cell]
        radius_b = rb[0] if len(rb) == 1 else rb[cell]
        for i in range(count_a):
            p = a0[ca, i]
            d1x, d1y, d1z = a1[ca, i, 0] - p[0], a1[ca, i, 1] - p[1], a1[ca, i, 2] - p[2]
            a = d1x * d1x + d1y * d1y + d1z * d1z
            for j in range(count_b):
                q = b0[cb, j]
                d2x, d2y, d2z = b1[cb, j, 0] - q[0], b1[cb, j, 1] - q[1], b1[cb, j, 2] - q[2]
                rx, ry, rz = p[0] - q[0], p[1] - q[1], p[2] - q[2]
                e = d2x * d2x + d2y * d2y + d2z * d2z
                b = d1x * d2x + d1y * d2y + d1z * d2z
                c = d1x * rx + d1y * ry + d1z * rz
                f = d2x * rx + d2y * ry + d2z * rz
                ae = a * e
                # For crossing lines the bound is below denom; for parallel lines (and
                # points) any s is a valid start, and the clamped alternation finds a pair.
                denom = _nan_max_jit(ae - b * b, ae * PARALLEL_SIN_SQ + TINY)
                s = _clip_jit((b * f - c * e) / denom, 0.0, 1.0)
                t = _clip_jit((b * s + f) / _nan_max_jit(e, DEGENERATE_LENGTH_SQ_M2), 0.0, 1.0)
                s = _clip_jit((b * t - c) / _nan_max_jit(a, DEGENERATE_LENGTH_SQ_M2), 0.0, 1.0)
                ax, ay, az = p[0] + s * d1x, p[1] + s * d1y, p[2] + s * d1z
                bx, by, bz = q[0] + t * d2x, q[1] + t * d2y, q[2] + t * d2z
                nx, ny, nz = bx - ax, by - ay, bz - az
                axis_m = math.sqrt(nx * nx + ny * ny + nz * nz)
                if axis_m <= TOUCHING_M:
                    # The axes touch: from centre to centre, else straight up.
                    nx = 0.5 * (q[0] + b1[cb, j, 0]) - 0.5 * (p[0] + a1[ca, i, 0])
                    ny = 0.5 * (q[1] + b1[cb, j, 1]) - 0.5 * (p[1] + a1[ca, i, 1])
                    nz = 0.5 * (q[2] + b1[cb, j, 2]) - 0.5 * (p[2] + a1[ca, i, 2])
                    centre_m = math.sqrt(nx * nx + ny * ny + nz * nz)
                    if centre_m > TOUCHING_M:
                        nx, ny, nz = nx / centre_m, ny / centre_m, nz / centre_m
                    else:
                        nx, ny, nz = 0.0, 0.0, 1.0
                else:
                    nx, ny, nz = nx / axis_m, ny / axis_m, nz / axis_m
                r_a, r_b = radius_a[i], radius_b[j]
                distance[cell, i, j] = axis_m - r_a - r_b
                on_a[cell, i, j, 0] = ax + r_a * nx
                on_a[cell, i, j, 1] = ay + r_a * ny
                on_a[cell, i, j, 2] = az + r_a * nz
                on_b[cell, i, j, 0] = bx - r_b * nx
                on_b[cell, i, j, 1] = by - r_b * ny
                on_b[cell, i, j, 2] = bz - r_b * nz
                normal[cell, i, j, 0] = nx
                normal[cell, i, j, 1] = ny
                normal[cell, i, j, 2] = nz


@numba.njit(cache=True, nogil=True)
def ray_clearances(
    origins: FloatArray,
    targets: FloatArray,
    q0: FloatArray,
    q1: FloatArray,
    radius: FloatArray,
    margin_m: float,
    clearance: FloatArray,
    along: FloatArray,
) -> None:
    """How far each sight line passes outside each capsule, into the output arrays.

    The closest points of a ray segment (unit direction, parameter s in metres, shortened
    by ``margin_m`` next to its target) and a capsule axis: the clamped alternation of
    :func:`pair_distances` with a = 1.

    Args:
        origins: (1 or K, 3) the sight lines' starts (one shared, or one per line).
        targets: (K, 3) their ends.
        q0: (N, 3) capsule axis starts.
        q1: (N, 3) capsule axis ends.
        radius: (N,) capsule radii.
        margin_m: Length of sight line left out next to the target.
        clearance: (K, N) out: line-to-axis distance minus the radius (< 0: through it).
        along: (K, N) out: distance from the origin to the line's point closest to the axis.
    """
    shared = len(origins) == 1
    for k in range(len(targets)):
        o = origins[0] if shared else origins[k]
        wx, wy, wz = targets[k, 0] - o[0], targets[k, 1] - o[1], targets[k, 2] - o[2]
        length_m = math.sqrt(wx * wx + wy * wy + wz * wz)
        kept_m = _nan_max_jit(length_m - margin_m, 0.0)
        unit = _nan_max_jit(length_m, DEGENERATE_LENGTH_SQ_M2)
        wx, wy, wz = wx / unit, wy / unit, wz / unit
        for n in range(len(q0)):
            dx, dy, dz = q1[n, 0] - q0[n, 0], q1[n, 1] - q0[n, 1], q1[n, 2] - q0[n, 2]
            rx, ry, rz = o[0] - q0[n, 0], o[1] - q0[n, 1], o[2] - q0[n, 2]
            e = dx * dx + dy * dy + dz * dz
            b = wx * dx + wy * dy + wz * dz
            c = wx * rx + wy * ry + wz * rz
            f = dx * rx + dy * ry + dz * rz
            rr = rx * rx + ry * ry + rz * rz
            denom = _nan_max_jit(e - b * b, PARALLEL_SIN_SQ * e + TINY)
            s = _clip_jit((b * f - c * e) / denom, 0.0, kept_m)
            t = _clip_jit((b * s + f) / _nan_max_jit(e, DEGENERATE_LENGTH_SQ_M2), 0.0, 1.0)
            h = c - t * b
            s = _clip_jit(-h, 0.0, kept_m)
            axis_sq = (rr + (t * e - (f + f)) * t) + (h + h + s) * s
            clearance[k, n] = math.sqrt(_nan_max_jit(axis_sq, 0.0)) - radius[n]
            along[k, n] = s
