"""The arithmetic of :meth:`KeypointSensor.capture`, compiled (numba), over views.

A capture projects the 18 true keypoints into the camera, keeps those in its field of
view, drops some, scores the rest and adds pixel and depth noise. As numpy calls on
(18,) arrays these cost about 100 us a capture, nearly all of it numpy's per-call cost;
compiled, the same operations in the same order give the same digits in a few
microseconds. The two matrix products (into the camera frame and back) stay numpy's, so
their rounding is the one the sensor always had.

Each function takes a leading *view* axis V: a view is one camera on one cell (the
single sensor passes V = 1; a batch of cells, or of cameras, passes more). The per-view
constants are the rows of a :data:`PARAMS` table.
"""

from __future__ import annotations

import numba
import numpy as np

from hri_env.type_aliases import BoolArray, FloatArray

_jit = numba.njit(cache=True, nogil=True)

PARAMS: tuple[str, ...] = (
    "fx_px",
    "fy_px",
    "cx_px",
    "cy_px",
    "width_px",
    "height_px",
    "min_depth_m",
    "max_depth_m",
    "field_of_view",
    "dropout_probability",
    "confidence_model",
    "border_margin_px",
    "border_slope",
    "border_confidence_factor",
    "far_slope",
    "far_start_m",
    "far_offset",
    "confidence_noise_sd",
    "confidence_threshold",
    "noise_u",
    "noise_v",
    "noise_z",
    "axial_sq_third",
    "lateral_sq_third",
)
"""The columns of a view's parameter row (flags as 0.0 or 1.0)."""

(
    _FX,
    _FY,
    _CX,
    _CY,
    _WIDTH,
    _HEIGHT,
    _MIN_DEPTH,
    _MAX_DEPTH,
    _FOV,
    _DROPOUT,
    _CONFIDENCE,
    _MARGIN,
    _BORDER_SLOPE,
    _BORDER_FACTOR,
    _FAR_SLOPE,
    _FAR_START,
    _FAR_OFFSET,
    _CONF_SD,
    _THRESHOLD,
    _NOISE_U,
    _NOISE_V,
    _NOISE_Z,
    _AXIAL,
    _LATERAL,
) = range(len(PARAMS))


@_jit
def project(
    pc: FloatArray, params: FloatArray, z_safe: FloatArray, uv: FloatArray, seen: BoolArray
) -> None:
    """Pixels and the field of view of camera-frame keypoints.

    Args:
        pc: (V, K, 3) keypoints in each view's camera frame (NaN: absent).
        params: (V, len(PARAMS)) each view's constants.
        z_safe: (V, K) out: the depth, 1.0 where it is 0 and the view has such a
            keypoint (the divisor of the pixel and the noise).
        uv: (V, K, 2) out: the pixel coordinates.
        seen: (V, K) out: in the field of view and depth range (with the field of view
            off: a finite depth).
    """
    for v in range(pc.shape[0]):
        p = params[v]
        any_zero = False
        for k in range(pc.shape[1]):
            if pc[v, k, 2] == 0.0:
                any_zero = True
        for k in range(pc.shape[1]):
            z = pc[v, k, 2]
            zs = 1.0 if any_zero and z == 0.0 else z
            z_safe[v, k] = zs
            u = pc[v, k, 0] / zs * p[_FX] + p[_CX]
            w = pc[v, k, 1] / zs * p[_FY] + p[_CY]
            uv[v, k, 0] = u
            uv[v, k, 1] = w
            if p[_FOV] != 0.0:
                seen[v, k] = (
                    z >= p[_MIN_DEPTH]
                    and z <= p[_MAX_DEPTH]
                    and u >= 0.0
                    and u < p[_WIDTH]
                    and w >= 0.0
                    and w < p[_HEIGHT]
                )
            else:
                seen[v, k] = np.isfinite(z)


@_jit
def measure(
    pc: FloatArray,
    z_safe: FloatArray,
    uv: FloatArray,
    depth_read: FloatArray,
    edge: BoolArray,
    seen: BoolArray,
    normals: FloatArray,
    uniforms: FloatArray,
    base_confidence: FloatArray,
    params: FloatArray,
    detected: BoolArray,
    confidence: FloatArray,
    offset: FloatArray,
    std: FloatArray,
) -> None:
    """Dropout, confidence, noise: the detections of the seen keypoints.

    Args:
        pc: (V, K, 3) the keypoints in the camera frame (:func:`project`'s).
        z_safe: (V, K) :func:`project`'s safe depths.
        uv: (V, K, 2) :func:`project`'s pixels.
        depth_read: (V, K) the depth each keypoint reads (its own, or an occluder's).
        edge: (V,) whether a view's ``depth_read`` holds occluders' depths (then the
            difference to the keypoint's depth enters the depth noise of every row).
        seen: (V, K) in view and not hidden; the dropout is applied here, in place.
        normals: (V, 4, K) standard normal draws (u, v, depth, confidence noise).
        uniforms: (V, K) uniform draws (dropout).
        base_confidence: (V, K) the estimator's confidence of a keypoint seen well.
        params: (V, len(PARAMS)) each view's constants.
        detected: (V, K) out: seen and confident enough.
        confidence: (V, K) out: the estimator's confidence (0 where not seen).
        offset: (V, K, 3) out: the measurement minus the true point, camera frame.
        std: (V, K) out: each measurement's per-axis standard deviation (NaN: missed).
    """
    for v in range(pc.shape[0]):
        p = params[v]
        for k in range(pc.shape[1]):
            s = seen[v, k] and uniforms[v, k] >= p[_DROPOUT]
            seen[v, k] = s
            z = pc[v, k, 2]
            if p[_CONFIDENCE] != 0.0:
                c = base_confidence[v, k]
                if p[_MARGIN] > 0:
                    u, w = uv[v, k, 0], uv[v, k, 1]
                    ramp = min(np.minimum(u, p[_WIDTH] - u), np.minimum(w, p[_HEIGHT] - w))
                    ramp = np.minimum(np.maximum(ramp, 0.0), p[_MARGIN])
                    ramp = ramp * p[_BORDER_SLOPE] + p[_BORDER_FACTOR]
                    c = ramp * c
                if p[_FAR_SLOPE]:
                    far = np.minimum(np.maximum(z, p[_FAR_START]), p[_MAX_DEPTH])
                    far = p[_FAR_OFFSET] - far * p[_FAR_SLOPE]
                    c = far * c
                c = normals[v, 3, k] * p[_CONF_SD] + c
                c = np.minimum(np.maximum(c, 0.0), 1.0)
                if not s:
                    c = 0.0
                confidence[v, k] = c
                detected[v, k] = s and c >= p[_THRESHOLD]
            else:
                confidence[v, k] = 1.0 if s else 0.0
                detected[v, k] = s and p[_THRESHOLD] <= 1.0
            # The noisy pixel and depth, deprojected, as an offset from the true point.
            d = depth_read[v, k]
            dz = d * d * (normals[v, 2, k] * p[_NOISE_Z])
            if edge[v]:
                dz += d - z
            z_read = z + dz
            dz /= z_safe[v, k]
            offset[v, k, 0] = pc[v, k, 0] * dz + normals[v, 0, k] * p[_NOISE_U] * z_read
            offset[v, k, 1] = pc[v, k, 1] * dz + normals[v, 1, k] * p[_NOISE_V] * z_read
            offset[v, k, 2] = pc[v, k, 2] * dz
            if detected[v, k]:
                sd = z_read * z_read * p[_AXIAL] + p[_LATERAL]
                std[v, k] = np.sqrt(sd) * z_read
            else:
                std[v, k] = np.nan


@_jit
def occluded(
    clearance: FloatArray,
    along: FloatArray,
    radius: FloatArray,
    pc: FloatArray,
    edge_band_m: float,
    hidden: BoolArray,
    edge_depth_m: FloatArray,
) -> int:
    """Which keypoints the capsules hide, and those an occluder's edge shows at its depth.

    Args:
        clearance: (K, N) how far each sight line passes outside each capsule (+inf for
            a capsule that may not hide the keypoint; NaN: an absent capsule or keypoint).
        along: (K, N) distance from the camera to the line's point closest to each axis.
        radius: (N,) the capsules' radii.
        pc: (K, 3) the keypoints in the camera frame.
        edge_band_m: Keypoints hidden by less than this take the occluder's depth
            instead (NaN: never).
        hidden: (K,) out: hidden keypoints.
        edge_depth_m: (K,) out: the camera depth of the occluder along the sight line of
            a keypoint at an edge (NaN elsewhere).

    Returns:
        The number of keypoints at an edge.
    """
    edges = 0
    for k in range(clearance.shape[0]):
        worst = np.nan
        for n in range(clearance.shape[1]):
            worst = np.fmin(worst, clearance[k, n])
        hidden[k] = worst < 0.0
        edge_depth_m[k] = np.nan
        if not (hidden[k] and worst > -edge_band_m):
            continue
        # Entry of the sight line into the capsule, as for a sphere of the capsule's radius
        # around the closest axis point (exact for spheres, slightly deep for slanted
        # cylinders): along - sqrt(r^2 - axis^2), with axis = clearance + r.
        entry = np.inf
        for n in range(clearance.shape[1]):
            c = clearance[k, n]
            if c < 0.0:
                chord_sq = -c * (c + radius[n] + radius[n])
                entry = min(entry, along[k, n] - np.sqrt(np.maximum(chord_sq, 0.0)))
        x, y, z = pc[k, 0], pc[k, 1], pc[k, 2]
        edge_depth_m[k] = z * entry / np.maximum(np.sqrt(x * x + y * y + z * z), 1e-12)
        hidden[k] = False
        edges += 1
    return edges


__all__ = ["PARAMS", "measure", "occluded", "project"]
