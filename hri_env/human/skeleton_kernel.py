"""The skeleton of N poses, compiled (numba): :func:`hri_env.human.skeleton.synthesize_skeleton`.

A scripted operator's planning evaluates thousands of single poses per visit; as Python
arithmetic each cost some 50 us. The expressions here are those of the Python version
it replaced, term for term and in the same order (only ``+``, ``-``, ``*`` and one
square root, which IEEE arithmetic rounds the same way compiled), so every keypoint has
the same digits. The cosines and sines of the pose's angles come in from the caller
(Python's ``math`` for one pose, numpy for a batch, as before).
"""

from __future__ import annotations

import math

import numba

from hri_env.type_aliases import FloatArray

_jit = numba.njit(cache=True, nogil=True)

HALF_HIP, HALF_SHOULDER, ANKLE, KNEE, LEG_SQ, TRUNK, PIVOT, UPPER_ARM, FOREARM = range(9)
"""Indices of the body's lengths in ``dims`` (``skeleton._Dimensions``' fields)."""

_PELVIS_X, _PELVIS_Y, _FOOT_SPREAD, _STRIDE = 0, 1, 15, 16


@_jit
def trunk_axes(
    cy: float, sy: float, cp: float, sp: float, cr: float, sr: float
) -> tuple[tuple[float, float, float], ...]:
    """Forward, left and up axes of the trunk frame, from yaw's, pitch's and roll's."""
    forward = (cy * cp, sy * cp, -sp)
    left = (cy * sp * sr - sy * cr, sy * sp * sr + cy * cr, cp * sr)
    up = (cy * sp * cr + sy * sr, sy * sp * cr - cy * sr, cp * cr)
    return forward, left, up


@_jit
def _arm(
    out: FloatArray,
    elbow: int,
    shoulder: tuple[float, float, float],
    c: FloatArray,
    s: FloatArray,
    first: int,
    outward: float,
    axes: tuple[tuple[float, float, float], ...],
    upper_arm: float,
    forearm: float,
) -> None:
    """Write the elbow (keypoint ``elbow``) and the wrist after it."""
    ce, ca, cb, cw = c[first], c[first + 1], c[first + 2], c[first + 3]
    se, sa, sb, sw = s[first], s[first + 1], s[first + 2], s[first + 3]
    (fx, fy, fz), (lx, ly, lz), (ux, uy, uz) = axes
    ua, ub, uc = se * ca, outward * se * sa, -ce
    fa = cb * ua + sb * (cw * ce * ca - sw * sa)
    fb = cb * ub + sb * (cw * outward * ce * sa + sw * outward * ca)
    fc = cb * uc + sb * cw * se
    k = upper_arm
    ex = shoulder[0] + k * (ua * fx + ub * lx + uc * ux)
    ey = shoulder[1] + k * (ua * fy + ub * ly + uc * uy)
    ez = shoulder[2] + k * (ua * fz + ub * lz + uc * uz)
    k = forearm
    out[elbow, 0], out[elbow, 1], out[elbow, 2] = ex, ey, ez
    out[elbow + 1, 0] = ex + k * (fa * fx + fb * lx + fc * ux)
    out[elbow + 1, 1] = ey + k * (fa * fy + fb * ly + fc * uy)
    out[elbow + 1, 2] = ez + k * (fa * fz + fb * lz + fc * uz)


@_jit
def skeleton(
    poses: FloatArray,
    c: FloatArray,
    s: FloatArray,
    dims: FloatArray,
    head: FloatArray,
    floor_z_m: float,
    out: FloatArray,
) -> None:
    """COCO-18 keypoints of N poses.

    Args:
        poses: (N, 17) pose vectors.
        c: (N, 13) cosines of their angles (yaw, pitch, roll, head yaw and pitch, the
            right arm's four, the left arm's four).
        s: (N, 13) their sines.
        dims: The body's lengths (the ``HALF_HIP``... indices).
        head: (5, 3) the head keypoints (nose, eyes, ears) in the head frame.
        floor_z_m: Height of the floor.
        out: (N, 18, 3) out: the keypoints.
    """
    for n in range(len(poses)):
        p, cn, sn, o = poses[n], c[n], s[n], out[n]
        cy, sy = cn[0], sn[0]
        px, py = p[_PELVIS_X], p[_PELVIS_Y]
        lateral, forward = 0.5 * p[_FOOT_SPREAD], 0.5 * p[_STRIDE]
        reach = dims[LEG_SQ] - lateral * lateral - forward * forward
        drop = math.sqrt(0.0 if reach < 0.0 else reach)  # Python's max(reach, 0.0)
        pz = floor_z_m + dims[ANKLE] + drop
        hh, kf = dims[HALF_HIP], dims[KNEE]
        rhx, rhy, lhx, lhy = px + hh * sy, py - hh * cy, px - hh * sy, py + hh * cy
        ankle_z = pz - drop
        knee_z = pz - kf * drop
        rax, ray = rhx + forward * cy + lateral * sy, rhy + forward * sy - lateral * cy
        lax, lay = lhx - forward * cy - lateral * sy, lhy - forward * sy + lateral * cy

        trunk = trunk_axes(cn[0], sn[0], cn[1], sn[1], cn[2], sn[2])
        (fx, fy, fz), (lx, ly, lz), (ux, uy, uz) = trunk
        t = dims[TRUNK]
        nx, ny, nz = px + t * ux, py + t * uy, pz + t * uz
        hs = dims[HALF_SHOULDER]
        r_shoulder = (nx - hs * lx, ny - hs * ly, nz - hs * lz)
        l_shoulder = (nx + hs * lx, ny + hs * ly, nz + hs * lz)
        o[1, 0], o[1, 1], o[1, 2] = nx, ny, nz
        o[2, 0], o[2, 1], o[2, 2] = r_shoulder
        o[5, 0], o[5, 1], o[5, 2] = l_shoulder
        _arm(o, 3, r_shoulder, cn, sn, 5, -1.0, trunk, dims[UPPER_ARM], dims[FOREARM])
        _arm(o, 6, l_shoulder, cn, sn, 9, 1.0, trunk, dims[UPPER_ARM], dims[FOREARM])

        # Head axes: the trunk frame turned by Rz(head yaw) Ry(head pitch).
        chy, shy, chp, shp = cn[3], sn[3], cn[4], sn[4]
        a, b, e = chy * chp, shy * chp, -shp
        hfx, hfy, hfz = a * fx + b * lx + e * ux, a * fy + b * ly + e * uy, a * fz + b * lz + e * uz
        hlx, hly, hlz = chy * lx - shy * fx, chy * ly - shy * fy, chy * lz - shy * fz
        a, b = chy * shp, shy * shp
        hux, huy, huz = (
            a * fx + b * lx + chp * ux,
            a * fy + b * ly + chp * uy,
            a * fz + b * lz + chp * uz,
        )
        k = dims[PIVOT]
        qx, qy, qz = nx + k * ux, ny + k * uy, nz + k * uz
        for j, keypoint in enumerate((0, 14, 15, 16, 17)):  # nose, eyes, ears
            a, b, e = head[j, 0], head[j, 1], head[j, 2]
            o[keypoint, 0] = qx + a * hfx + b * hlx + e * hux
            o[keypoint, 1] = qy + a * hfy + b * hly + e * huy
            o[keypoint, 2] = qz + a * hfz + b * hlz + e * huz
        o[8, 0], o[8, 1], o[8, 2] = rhx, rhy, pz
        o[9, 0], o[9, 1], o[9, 2] = rhx + kf * (rax - rhx), rhy + kf * (ray - rhy), knee_z
        o[10, 0], o[10, 1], o[10, 2] = rax, ray, ankle_z
        o[11, 0], o[11, 1], o[11, 2] = lhx, lhy, pz
        o[12, 0], o[12, 1], o[12, 2] = lhx + kf * (lax - lhx), lhy + kf * (lay - lhy), knee_z
        o[13, 0], o[13, 1], o[13, 2] = lax, lay, ankle_z


__all__ = ["skeleton", "trunk_axes"]
