"""Capsule geometry: distances, sight-line tests and containment, batched with numpy.

The robot's collision model, the human body model, the sensor's occlusion test and
the ground-truth distance queries share these functions. A sphere is a capsule whose
two end points coincide. Everything is batched over capsules with numpy so that
per-frame queries stay in the tens of microseconds.
All functions broadcast over leading axes the way numpy does; the last axis of
every point array holds x, y, z.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from itertools import chain

import numpy as np

from hri_env.tolerances import DEGENERATE_LENGTH_SQ_M2, PARALLEL_SIN_SQ, TINY
from hri_env.type_aliases import BoolArray, FloatArray

_SURFACE_TOLERANCE_M = 1e-9
"""Sampled points this far inside a capsule still count as on the surface."""
_GOLDEN_ANGLE_RAD = np.pi * (3.0 - np.sqrt(5.0))


@dataclass(frozen=True)
class CapsuleSet:
    """N capsules in one frame (the robot base frame unless stated otherwise).

    Attributes:
        names: One name per capsule (a robot link or a human body part).
        start_m: (N, 3) first end point of each capsule's axis segment.
        end_m: (N, 3) second end point (equal to ``start_m`` for a sphere).
        radius_m: (N,) capsule radii.
    """

    names: tuple[str, ...]
    start_m: FloatArray
    end_m: FloatArray
    radius_m: FloatArray

    def __len__(self) -> int:
        return len(self.names)


def concatenate_capsules(sets: Sequence[CapsuleSet]) -> CapsuleSet:
    """Join capsule sets into one, in order (indices of later sets are offset).

    Args:
        sets: The capsule sets; may be empty.

    Returns:
        One set holding every capsule.
    """
    if not sets:
        empty = np.empty((0, 3))
        return CapsuleSet((), empty, empty.copy(), np.empty(0))
    if len(sets) == 1:
        return sets[0]
    return CapsuleSet(
        names=tuple(chain.from_iterable(s.names for s in sets)),
        start_m=np.concatenate([np.asarray(s.start_m, dtype=float).reshape(-1, 3) for s in sets]),
        end_m=np.concatenate([np.asarray(s.end_m, dtype=float).reshape(-1, 3) for s in sets]),
        radius_m=np.concatenate([np.asarray(s.radius_m, dtype=float).reshape(-1) for s in sets]),
    )


def _dot(x: FloatArray, y: FloatArray) -> FloatArray:
    return np.einsum("...i,...i->...", x, y)


def _closest_params(
    a: FloatArray, e: FloatArray, b: FloatArray, c: FloatArray, f: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Closest-point parameters from the dot products of Ericson's segment-segment test.

    With d1 = p1 - p0, d2 = q1 - q0, r = p0 - q0: a = d1.d1, e = d2.d2, b = d1.d2,
    c = d1.r, f = d2.r. The closest points of the infinite lines (for parallel lines: any
    s) are clamped to the segments, t is recomputed for s, then s for the clamped t:
    Ericson's case analysis without branches. A segment shorter than 1 nm acts as a point
    (its dot products vanish and the safe divisors keep the parameters finite).
    """
    # In-place arithmetic (the same operations in the same order): on these small arrays
    # numpy's per-call cost dominates and every temporary saved counts.
    ae = a * e
    # For crossing lines the bound is below denom; for parallel lines (and points) any s
    # is a valid start, and the clamped alternation below returns a closest pair.
    denom = b * b
    np.subtract(ae, denom, out=denom)
    ae *= PARALLEL_SIN_SQ
    ae += TINY
    np.maximum(denom, ae, out=denom)
    s = b * f
    s -= c * e
    s /= denom
    _clamp_unit(s)
    t = b * s
    t += f
    t /= np.maximum(e, DEGENERATE_LENGTH_SQ_M2)
    _clamp_unit(t)
    s = b * t
    s -= c
    s /= np.maximum(a, DEGENERATE_LENGTH_SQ_M2)
    return _clamp_unit(s), t


def _clamp_unit(x: FloatArray) -> FloatArray:
    """Clamp ``x`` to [0, 1] in place (NaN stays NaN)."""
    np.maximum(x, 0.0, out=x)
    return np.minimum(x, 1.0, out=x)


def segment_segment_params(
    p0: FloatArray, p1: FloatArray, q0: FloatArray, q1: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Parameters of the closest points between segments p0-p1 and q0-q1.

    The closest points are ``p0 + s (p1 - p0)`` and ``q0 + t (q1 - q0)`` with
    s, t in [0, 1]. Degenerate segments (points: s or t is 0) and parallel segments are
    handled; for parallel segments one of the equally close pairs is returned.

    Args:
        p0: (..., 3) start of the first segments.
        p1: (..., 3) end of the first segments.
        q0: (..., 3) start of the second segments.
        q1: (..., 3) end of the second segments.

    Returns:
        ``(s, t)``, each of the broadcast shape of the inputs without the last axis.
    """
    p0, p1, q0, q1 = (np.asarray(x, dtype=float) for x in (p0, p1, q0, q1))
    d1 = p1 - p0
    d2 = q1 - q0
    r = p0 - q0
    dots = (_dot(d1, d1), _dot(d2, d2), _dot(d1, d2), _dot(d1, r), _dot(d2, r))
    shape = np.broadcast_shapes(*(x.shape for x in dots))
    s, t = _closest_params(*(np.atleast_1d(x) for x in dots))  # in place: arrays, not scalars
    return s.reshape(shape), t.reshape(shape)


def segment_segment_distance(
    p0: FloatArray, p1: FloatArray, q0: FloatArray, q1: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Distance between segments p0-p1 and q0-q1 and the closest points on each.

    Broadcasts like numpy: ``(N, 1, 3)`` against ``(1, M, 3)`` gives all N x M pairs.

    Args:
        p0: (..., 3) start of the first segments.
        p1: (..., 3) end of the first segments.
        q0: (..., 3) start of the second segments.
        q1: (..., 3) end of the second segments.

    Returns:
        ``(distance_m (...), closest_p (..., 3), closest_q (..., 3))``.
    """
    p0, p1, q0, q1 = (np.asarray(x, dtype=float) for x in (p0, p1, q0, q1))
    s, t = segment_segment_params(p0, p1, q0, q1)
    closest_p = p0 + s[..., None] * (p1 - p0)
    closest_q = q0 + t[..., None] * (q1 - q0)
    diff = closest_q - closest_p
    return np.sqrt(_dot(diff, diff)), closest_p, closest_q


def _as_capsule_arrays(capsules: CapsuleSet) -> tuple[FloatArray, FloatArray, FloatArray]:
    """End points (..., N, 3) and radii (..., N) as float arrays; one capsule's (3,) as (1, 3)."""
    start = np.asarray(capsules.start_m, dtype=float)
    end = np.asarray(capsules.end_m, dtype=float)
    radius = np.asarray(capsules.radius_m, dtype=float)
    if start.ndim < 2:
        start, end = start.reshape(-1, 3), end.reshape(-1, 3)
    if radius.shape[-1:] != start.shape[-2:-1]:  # one radius for all the capsules
        radius = np.broadcast_to(radius.reshape(-1), start.shape[-2:-1])
    return start, end, radius


def point_segment_distance(
    points: FloatArray, q0: FloatArray, q1: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Distance from points to segments q0-q1 and the closest points on the segments.

    Args:
        points: (..., 3) query points.
        q0: (..., 3) segment starts.
        q1: (..., 3) segment ends.

    Returns:
        ``(distance_m (...), closest (..., 3))`` over the broadcast shape.
    """
    points, q0, q1 = (np.asarray(x, dtype=float) for x in (points, q0, q1))
    d = q1 - q0
    e = _dot(d, d)
    e_ok = e > DEGENERATE_LENGTH_SQ_M2
    t = np.where(e_ok, np.clip(_dot(points - q0, d) / np.where(e_ok, e, 1.0), 0.0, 1.0), 0.0)
    closest = q0 + t[..., None] * d
    diff = points - closest
    return np.sqrt(_dot(diff, diff)), closest


def capsule_distances(
    a: CapsuleSet, b: CapsuleSet
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Surface-to-surface distances between every capsule of ``a`` and every one of ``b``.

    Leading axes broadcast (the batched core's cell axis): end points (..., Na, 3) and
    (..., Nb, 3), radii (..., Na) and (..., Nb); each batch entry gives, to the last
    digit, what it gives alone.

    Args:
        a: Na capsules.
        b: Nb capsules.

    Returns:
        ``(distance_m, closest_a, closest_b, normal)``: ``distance_m`` (..., Na, Nb) is
        negative when the capsules penetrate (minus the penetration depth); ``closest_a``
        and ``closest_b`` (..., Na, Nb, 3) are the points on the two surfaces along the
        normal (the deepest points when penetrating); ``normal`` (..., Na, Nb, 3) is the
        unit vector from a to b. Where the axes touch, the normal falls back to the
        direction between the capsule centres, and to +z when those coincide too.
    """
    from hri_env.distance_kernel import pair_distances  # compiled on first use

    a0, a1, ra = _as_capsule_arrays(a)
    b0, b1, rb = _as_capsule_arrays(b)
    leads = {a0.shape[:-2], a1.shape[:-2], b0.shape[:-2], b1.shape[:-2], ra.shape[:-1]}
    leads.add(rb.shape[:-1])
    leads.discard(())  # numpy's broadcast_shapes costs ~10 us: only where shapes differ
    lead = np.broadcast_shapes(*leads) if len(leads) > 1 else next(iter(leads), ())
    count_a, count_b = a0.shape[-2], b0.shape[-2]
    cells = math.prod(lead)
    distance = np.empty((cells, count_a, count_b))
    points = np.empty((3, cells, count_a, count_b, 3))
    if lead:
        a0, a1, b0, b1 = (_cells(x, lead, 2) for x in (a0, a1, b0, b1))
        ra, rb = _cells(ra, lead, 1), _cells(rb, lead, 1)
    else:  # one cell: views, no copies (the single env's path)
        a0, a1, ra, b0, b1, rb = a0[None], a1[None], ra[None], b0[None], b1[None], rb[None]
    pair_distances(a0, a1, ra, b0, b1, rb, distance, points[0], points[1], points[2])
    if not lead:
        return distance[0], points[0, 0], points[1, 0], points[2, 0]
    shape = (*lead, count_a, count_b)
    on_a, on_b, normal = (p.reshape(*shape, 3) for p in points)
    return distance.reshape(shape), on_a, on_b, normal


def _cells(values: FloatArray, lead: tuple[int, ...], tail: int) -> FloatArray:
    """``values`` (..., *own) as (1 or N, *own), C-contiguous; own: its last ``tail`` axes.

    No leading axes: 1 (shared by every cell); otherwise broadcast to ``lead``, flattened.
    """
    own = values.shape[values.ndim - tail :]
    if values.ndim == tail:
        return np.ascontiguousarray(values[None])
    full = np.broadcast_to(values, (*lead, *own))
    return np.ascontiguousarray(full.reshape(-1, *own))


def point_capsule_distances(points: FloatArray, capsules: CapsuleSet) -> FloatArray:
    """Signed distance from each point to each capsule surface (negative inside).

    Args:
        points: (K, 3) query points.
        capsules: N capsules.

    Returns:
        (K, N) distances in metres.
    """
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    q0, q1, radius = _as_capsule_arrays(capsules)
    d = q1 - q0
    e = np.maximum(np.einsum("ij,ij->i", d, d), DEGENERATE_LENGTH_SQ_M2)
    # |p - q0 - t d|^2 = |p - q0|^2 - 2 t (p - q0).d + t^2 e, from matrix products.
    pd = pts @ d.T - np.einsum("ij,ij->i", q0, d)[None, :]
    t = np.minimum(np.maximum(pd / e, 0.0), 1.0)
    pq = (
        np.einsum("ij,ij->i", pts, pts)[:, None]
        - 2.0 * (pts @ q0.T)
        + np.einsum("ij,ij->i", q0, q0)[None, :]
    )
    axis_sq = np.maximum(pq - 2.0 * t * pd + t * t * e, 0.0)
    return np.sqrt(axis_sq) - radius[None, :]


def ray_capsule_clearance(
    origins: FloatArray,
    targets: FloatArray,
    capsules: CapsuleSet,
    target_margin_m: float = 0.0,
) -> tuple[FloatArray, FloatArray]:
    """How far each sight line origin -> target passes outside each capsule.

    The last ``target_margin_m`` of every sight line (next to the target) is left out, so a
    capsule that merely touches the target does not count as in the way.

    Args:
        origins: (K, 3) start of each sight line, or (3,) one start shared by all (a
            camera's optical centre; the faster case).
        targets: (K, 3) end of the sight lines.
        capsules: N capsules.
        target_margin_m: Length of sight line left out next to the target (>= 0).

    Returns:
        ``(clearance_m, along_m)``, each (K, N): ``clearance_m`` is the distance between
        the (shortened) sight line and the capsule axis minus the radius, negative when the
        line passes through the capsule; ``along_m`` is the distance from the origin to the
        point of the line closest to the capsule axis.

    Raises:
        ValueError: If ``target_margin_m`` is negative or not finite.
    """
    q0, q1, radius = _as_capsule_arrays(capsules)
    return ray_segment_clearance(origins, targets, q0, q1, radius, target_margin_m)


def ray_segment_clearance(
    origins: FloatArray,
    targets: FloatArray,
    start_m: FloatArray,
    end_m: FloatArray,
    radius_m: FloatArray,
    target_margin_m: float = 0.0,
) -> tuple[FloatArray, FloatArray]:
    """:func:`ray_capsule_clearance` for capsules given as arrays (no ``CapsuleSet``).

    For callers that keep their capsules in arrays of their own (the sensor stacks its
    occluders into reused buffers).

    Args:
        origins: (K, 3) start of each sight line, or (3,) one start shared by all.
        targets: (K, 3) end of the sight lines.
        start_m: (N, 3) first end point of each capsule axis.
        end_m: (N, 3) second end point.
        radius_m: (N,) radii.
        target_margin_m: Length of sight line left out next to the target (>= 0).

    Returns:
        ``(clearance_m, along_m)``, each (K, N), as :func:`ray_capsule_clearance`.

    Raises:
        ValueError: If ``target_margin_m`` is negative or not finite.
    """
    if not (math.isfinite(target_margin_m) and target_margin_m >= 0.0):
        raise ValueError(f"target_margin_m must be finite and >= 0, got {target_margin_m}")
    from hri_env.distance_kernel import ray_clearances  # compiled on first use

    rays = np.ascontiguousarray(targets, dtype=float).reshape(-1, 3)
    q0 = np.ascontiguousarray(start_m, dtype=float).reshape(-1, 3)
    clearance = np.empty((len(rays), len(q0)))
    along = np.empty_like(clearance)
    ray_clearances(
        np.ascontiguousarray(origins, dtype=float).reshape(-1, 3),
        rays,
        q0,
        np.ascontiguousarray(end_m, dtype=float).reshape(-1, 3),
        _per_capsule(radius_m, len(q0)),
        float(target_margin_m),
        clearance,
        along,
    )
    return clearance, along


def _per_capsule(radius_m: FloatArray, count: int) -> FloatArray:
    """(count,) radii, C-contiguous; one radius for all is repeated."""
    radius = np.ascontiguousarray(radius_m, dtype=float).reshape(-1)
    return radius if len(radius) == count else np.full(count, radius[0])


def ray_capsule_hit(
    origins: FloatArray,
    targets: FloatArray,
    capsules: CapsuleSet,
    target_margin_m: float = 0.0,
) -> BoolArray:
    """Whether each sight line origin -> target passes through each capsule.

    Args:
        origins: (K, 3) start of each sight line, or (3,) one start shared by all.
        targets: (K, 3) end of the sight lines.
        capsules: N capsules.
        target_margin_m: Length of sight line left out next to the target, so that the
            body part a keypoint sits on does not hide it (>= 0).

    Returns:
        (K, N) booleans, True where capsule n blocks sight line k.
    """
    clearance_m, _ = ray_capsule_clearance(origins, targets, capsules, target_margin_m)
    return clearance_m < 0.0


def capsule_surface_points(capsules: CapsuleSet, samples_per_primitive: int) -> FloatArray:
    """Quasi-uniform points on the surface of the union of ``capsules``.

    Each capsule is three primitives (a cylinder and two end spheres), each sampled
    with ``samples_per_primitive`` points; points inside any capsule are dropped.

    Args:
        capsules: Capsules in one frame.
        samples_per_primitive: Points per primitive (at least 16).

    Returns:
        (K, 3) surface points.
    """
    if samples_per_primitive < 16:
        raise ValueError(f"samples_per_primitive must be >= 16, got {samples_per_primitive}")
    n = samples_per_primitive
    k = np.arange(n) + 0.5
    angle = k * _GOLDEN_ANGLE_RAD
    # Unit sphere (Fibonacci) and unit cylinder side (height fraction, angle), axis z.
    cos_polar = 1.0 - 2.0 * k / n
    sin_polar = np.sqrt(1.0 - cos_polar**2)
    sphere = np.stack([sin_polar * np.cos(angle), sin_polar * np.sin(angle), cos_polar], axis=1)
    ring = np.stack([np.cos(angle), np.sin(angle)], axis=1)
    height = k / n
    points = []
    for start, end, radius in zip(capsules.start_m, capsules.end_m, capsules.radius_m, strict=True):
        basis = _axis_frame(end - start)
        side = ring @ basis[:, :2].T * radius
        points += [
            start + sphere @ basis.T * radius,
            end + sphere @ basis.T * radius,
            start + height[:, None] * (end - start) + side,
        ]
    samples = np.concatenate(points)
    outside = point_capsule_distances(samples, capsules).min(axis=1) >= -_SURFACE_TOLERANCE_M
    return samples[outside]


def _axis_frame(axis: FloatArray) -> FloatArray:
    """Orthonormal columns (x, y, z) with z along ``axis`` (+z for a zero-length axis)."""
    length = float(np.linalg.norm(axis))
    z = axis / length if length > 1e-12 else np.array([0.0, 0.0, 1.0])
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(z, x), z], axis=1)
