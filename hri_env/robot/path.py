"""Geometric joint path q(s) and its time-parameterization (maximum path speed profiles).

The path is a chain of straight joint-space segments joined by circular blends
(arcs in the plane of the two segment directions). ``s`` is the joint-space arc
length in rad, so ``|dq/ds| = 1`` everywhere and the path is C1 inside each
stretch between rest points. Straight segments keep a category-2 stop on the
planned path even for a controller that only ramps joint velocities linearly,
and circular blends keep ``s`` an exact arc length (a cubic spline would bend
every segment). At a rest point (the ends, and waypoints where the motion
reverses, e.g. grasp and place) there is no blend: the profiles bring the path
speed to zero there.

:class:`PathTiming` samples the path on an ``s`` grid and computes, per
end-effector speed limit, the largest path speed ``sdot_max(s)`` that respects
the EE speed limit ``|J_v(q) dq/ds| sdot <= v_ee``, the joint velocity limits and
the joint (motion) acceleration limits ``|d2q/ds2 sdot^2 + dq/ds sddot| <= a`` (a
forward-backward pass over the grid, TOPP-lite). Profiles store ``sdot^2``,
which is exactly linear in ``s`` under constant path acceleration, so linear
interpolation is exact on the straight segments. It also carries the stop
limits, lower than or equal to the motion limits, that bound every commanded
speed change of the executor (category-2 stops, slow-downs, speed-ups).
"""

from __future__ import annotations

import math
from bisect import bisect_right
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from itertools import pairwise
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hri_env.type_aliases import FloatArray

EeJacobian = Callable[[FloatArray], FloatArray]
"""q (nq,) -> (3, nq) linear Jacobian of the end effector in the base frame."""

_MIN_SEGMENT_RAD = 1e-9
_PARALLEL_TOL = 1e-9
TANGENT_TINY = 1e-12
"""|dq/ds| below which a joint does not bound the path acceleration."""
_REVERSAL_COS = math.cos(0.75 * math.pi)
"""A turn sharper than 135 degrees is a reversal: the robot rests there instead of blending."""

EE_SPEED_MARGIN = 1e-4
"""Relative margin kept below an end-effector speed limit by every profile.

The limit is enforced at the grid points; between them the interpolated profile
and the true |J_v dq/ds| can differ by about 1e-7 (relative), which the margin absorbs.
"""


class JointPath:
    """A C1 joint path through waypoints: straight segments with circular blends.

    Args:
        waypoints_rad: (K, nq) joint-space waypoints, K >= 2.
        rest_indices: Waypoints where the robot comes to rest (no blend). The
            first and last waypoints always are; so is every waypoint where the
            direction turns by more than 135 degrees (a reversal such as grasp/place).
        blend_radius_rad: Largest distance (joint-space rad) from a blended
            waypoint to where its arc starts; capped at half of each adjacent segment.

    Raises:
        ValueError: on a bad shape, non-finite values, coinciding consecutive
            waypoints, a rest index out of range or a non-positive blend radius.
    """

    def __init__(
        self,
        waypoints_rad: ArrayLike,
        *,
        rest_indices: Iterable[int] = (),
        blend_radius_rad: float = 0.2,
    ) -> None:
        waypoints = np.array(waypoints_rad, dtype=np.float64)
        if waypoints.ndim != 2 or waypoints.shape[0] < 2:
            raise ValueError(f"waypoints_rad must have shape (K >= 2, nq), got {waypoints.shape}")
        if not np.isfinite(waypoints).all():
            raise ValueError("waypoints_rad must be finite")
        if not (math.isfinite(blend_radius_rad) and blend_radius_rad > 0.0):
            raise ValueError(f"blend_radius_rad must be > 0, got {blend_radius_rad}")
        count = waypoints.shape[0]
        rest = {0, count - 1}
        for index in rest_indices:
            if not 0 <= int(index) < count:
                raise ValueError(f"rest index {index} out of range 0..{count - 1}")
            rest.add(int(index))

        delta = np.diff(waypoints, axis=0)
        seg_len = np.linalg.norm(delta, axis=1)
        short = np.flatnonzero(seg_len < _MIN_SEGMENT_RAD)
        if short.size:
            k = int(short[0])
            raise ValueError(f"waypoints {k} and {k + 1} coincide; remove the duplicate")
        direction = delta / seg_len[:, None]

        blend = np.zeros(count)
        turn = np.zeros(count)
        for k in range(1, count - 1):
            cos_turn = float(np.clip(direction[k - 1] @ direction[k], -1.0, 1.0))
            if cos_turn < _REVERSAL_COS:
                rest.add(k)
            if k in rest or cos_turn > 1.0 - _PARALLEL_TOL:
                continue
            turn[k] = math.acos(cos_turn)
            blend[k] = min(blend_radius_rad, 0.5 * seg_len[k - 1], 0.5 * seg_len[k])

        origins, tangents, normals, curvatures, lengths = [], [], [], [], []
        rest_pieces = [0]
        waypoint_at = [(0, 0.0)]
        for k in range(count - 1):
            start = waypoints[k] + blend[k] * direction[k]
            straight = seg_len[k] - blend[k] - blend[k + 1]
            if straight > _MIN_SEGMENT_RAD:
                origins.append(start)
                tangents.append(direction[k])
                normals.append(np.zeros_like(start))
                curvatures.append(0.0)
                lengths.append(straight)
            if blend[k + 1] > 0.0:
                u_in, u_out, theta = direction[k], direction[k + 1], turn[k + 1]
                radius = blend[k + 1] / math.tan(0.5 * theta)
                origins.append(waypoints[k + 1] - blend[k + 1] * u_in)
                tangents.append(u_in)
                normals.append((u_out - math.cos(theta) * u_in) / math.sin(theta))
                curvatures.append(1.0 / radius)
                lengths.append(radius * theta)
                waypoint_at.append((len(lengths) - 1, 0.5 * radius * theta))
            else:
                waypoint_at.append((len(lengths), 0.0))
            if k + 1 in rest:
                rest_pieces.append(len(lengths))
        bounds = np.concatenate(([0.0], np.cumsum(lengths)))

        self.waypoints_rad: FloatArray = waypoints
        self.rest_indices: tuple[int, ...] = tuple(sorted(rest))
        self.rest_s: FloatArray = bounds[rest_pieces]
        """Arc length of every rest point, increasing, from 0 to ``length``."""
        self.waypoint_s: FloatArray = np.array([bounds[i] + offset for i, offset in waypoint_at])
        """Arc length at each waypoint, or at the middle of its blend."""
        self.nq: int = waypoints.shape[1]
        self.length: float = float(bounds[-1])
        self._origin = np.array(origins)
        self._tangent = np.array(tangents)
        self._normal = np.array(normals)
        self._curvature = np.array(curvatures)
        self._length = np.array(lengths)
        self._s0 = bounds[:-1]
        self._s0_list: list[float] = self._s0.tolist()
        self._curvature_list: list[float] = self._curvature.tolist()

    @property
    def piece_starts_s(self) -> FloatArray:
        """Arc length at the start of every straight piece and blend."""
        return self._s0.copy()

    @property
    def piece_curvatures(self) -> FloatArray:
        """Curvature |d2q/ds2| of each piece (0 for straight pieces)."""
        return self._curvature.copy()

    def piece_frames(self) -> FloatArray:
        """(3, P, nq) each piece's origin, unit tangent and unit normal (zero when straight).

        A piece starting at s0 with curvature kappa is q(s) = origin + sin(kappa t) / kappa
        tangent + (1 - cos(kappa t)) / kappa normal, t = s - s0 (a line when kappa = 0).
        """
        return np.stack([self._origin, self._tangent, self._normal])

    def _pieces(
        self, s: ArrayLike, side: Literal["left", "right"] = "right"
    ) -> tuple[FloatArray, NDArray[np.intp], FloatArray]:
        s_arr = np.asarray(s, dtype=np.float64)
        if not np.isfinite(s_arr).all():
            raise ValueError("path parameter s must be finite")
        if s_arr.size and (s_arr.min() < -1e-12 or s_arr.max() > self.length + 1e-12):
            raise ValueError(f"path parameter s must lie in [0, {self.length:.6g}]")
        index = np.clip(np.searchsorted(self._s0, s_arr, side=side) - 1, 0, len(self._s0) - 1)
        return s_arr, index, s_arr - self._s0[index]

    def positions(self, s: ArrayLike) -> FloatArray:
        """q(s): (..., nq) joint positions for s of any shape."""
        _, index, t = self._pieces(s)
        kappa = self._curvature[index]
        curved = kappa > 0.0
        safe = np.where(curved, kappa, 1.0)
        along = np.where(curved, np.sin(kappa * t) / safe, t)
        across = np.where(curved, (1.0 - np.cos(kappa * t)) / safe, 0.0)
        return (
            self._origin[index]
            + along[..., None] * self._tangent[index]
            + across[..., None] * self._normal[index]
        )

    def tangents(self, s: ArrayLike, side: Literal["left", "right"] = "right") -> FloatArray:
        """dq/ds(s): (..., nq), unit length.

        Args:
            s: Path parameters.
            side: At a piece boundary, the later piece ("right") or the earlier
                one ("left"); they differ only at rest points.
        """
        _, index, t = self._pieces(s, side)
        phi = self._curvature[index] * t
        return (
            np.cos(phi)[..., None] * self._tangent[index]
            + np.sin(phi)[..., None] * self._normal[index]
        )

    def curvatures(self, s: ArrayLike) -> FloatArray:
        """d2q/ds2(s): (..., nq); zero on straight pieces."""
        _, index, t = self._pieces(s)
        kappa = self._curvature[index]
        phi = kappa * t
        return kappa[..., None] * (
            np.cos(phi)[..., None] * self._normal[index]
            - np.sin(phi)[..., None] * self._tangent[index]
        )

    def piece_index(self, s: float) -> int:
        """Index of the piece holding scalar ``s`` (the later one at a boundary)."""
        return min(max(bisect_right(self._s0_list, s) - 1, 0), len(self._s0_list) - 1)

    def point(self, s: float, piece: int) -> tuple[FloatArray, FloatArray, FloatArray | None]:
        """Fast scalar evaluation for the executor's hot path.

        Args:
            s: Path parameter in [0, length].
            piece: ``piece_index(s)``.

        Returns:
            (q, dq/ds, d2q/ds2), the last None on a straight piece.
        """
        t = s - self._s0_list[piece]
        kappa = self._curvature_list[piece]
        if kappa == 0.0:
            tangent = self._tangent[piece]
            return self._origin[piece] + t * tangent, tangent, None
        phi = kappa * t
        c, sn = math.cos(phi), math.sin(phi)
        u, n = self._tangent[piece], self._normal[piece]
        q = self._origin[piece] + (sn / kappa) * u + ((1.0 - c) / kappa) * n
        return q, c * u + sn * n, (kappa * c) * n - (kappa * sn) * u


def acceleration_bounds(
    tangent: Sequence[float],
    curvature: Sequence[float] | None,
    sdot_sq: float,
    accel_limits: Sequence[float],
) -> tuple[float, float]:
    """Bounds on the path acceleration sddot so that every joint stays within its limit.

    Joint acceleration is ``d2q/ds2 sdot^2 + dq/ds sddot``; each joint gives an
    interval for sddot, and the result is their intersection. Plain float loop:
    on 7 joints it is several times faster than numpy (it runs every control period).

    Args:
        tangent: dq/ds at the current point.
        curvature: d2q/ds2 there, or None on a straight piece.
        sdot_sq: Current path speed squared.
        accel_limits: Per-joint acceleration limits (rad/s^2).

    Returns:
        (lowest, highest) admissible sddot in rad/s^2.
    """
    low, high = -math.inf, math.inf
    if curvature is None:
        for t, a in zip(tangent, accel_limits, strict=True):
            if abs(t) > TANGENT_TINY:
                high = min(high, a / abs(t))
        return -high, high
    for t, c, a in zip(tangent, curvature, accel_limits, strict=True):
        if abs(t) > TANGENT_TINY:
            centripetal = c * sdot_sq
            first, second = (-a - centripetal) / t, (a - centripetal) / t
            if t < 0.0:
                first, second = second, first
            low = max(low, first)
            high = min(high, second)
    return low, high


@dataclass(frozen=True)
class SpeedProfile:
    """Maximum path speed along the path for one end-effector speed limit.

    Attributes:
        ee_speed_limit_mps: The end-effector speed limit the profile respects.
        s_grid: (N,) increasing grid of path parameters, from 0 to the path length.
        sdot_sq: (N,) maximum path speed squared at each grid point (rad^2/s^2).
    """

    ee_speed_limit_mps: float
    s_grid: FloatArray
    sdot_sq: FloatArray

    def sdot_max(self, s: ArrayLike) -> FloatArray:
        """Maximum path speed (rad/s) at ``s`` (linear interpolation of sdot^2)."""
        return np.sqrt(np.interp(np.asarray(s, dtype=np.float64), self.s_grid, self.sdot_sq))

    def duration_s(self) -> float:
        """Time to run the whole path on the profile (constant acceleration per cell)."""
        speed = np.sqrt(self.sdot_sq)
        pair = speed[:-1] + speed[1:]
        ds = np.diff(self.s_grid)
        moving = pair > 0.0
        if not moving.all():
            raise ValueError("profile is zero over a grid cell: the path cannot be completed")
        return float(np.sum(2.0 * ds / pair))


class PathTiming:
    """The path's speed limits on an s grid: full and reduced profiles and joint limits.

    Args:
        path: The geometric path.
        ee_jacobian: q -> (3, nq) end-effector linear Jacobian (e.g.
            ``RobotModel.ee_linear_jacobian``).
        velocity_limits_radps: (nq,) joint velocity limits.
        acceleration_limits_radps2: (nq,) joint motion acceleration limits: the
            profiles are planned with them, and the executor tracks a profile
            (into rest points too) with the same ones.
        full_speed_mps: End-effector speed limit of the full profile.
        reduced_speed_mps: Peak end-effector speed of the reduced regime: the full
            trajectory time-scaled by ``reduced_speed_mps / full_speed_mps`` (so
            accelerations scale by its square), as the method describes.
        stop_acceleration_limits_radps2: (nq,) joint limits of a commanded speed
            change (category-2 stop, slow-down, speed-up after a release), each at
            most the motion limit; None: the motion limits.
        grid_step_rad: Largest grid spacing in s.
        centripetal_share: Fraction of each joint's acceleration limit that the
            curvature term ``d2q/ds2 sdot^2`` may use on a blend; the rest stays
            free for path acceleration, so a stop can always decelerate.

    Raises:
        ValueError: on limits of the wrong length, non-positive limits or speeds,
            a stop limit above the motion limit, reduced above full, or
            parameters out of range.
    """

    def __init__(
        self,
        path: JointPath,
        ee_jacobian: EeJacobian,
        *,
        velocity_limits_radps: ArrayLike,
        acceleration_limits_radps2: ArrayLike,
        full_speed_mps: float,
        reduced_speed_mps: float,
        stop_acceleration_limits_radps2: ArrayLike | None = None,
        grid_step_rad: float = 0.002,
        centripetal_share: float = 0.5,
    ) -> None:
        self.path = path
        self.velocity_limits_radps = _positive_vector(
            velocity_limits_radps, path.nq, "velocity_limits_radps"
        )
        self.acceleration_limits_radps2 = _positive_vector(
            acceleration_limits_radps2, path.nq, "acceleration_limits_radps2"
        )
        """(nq,) motion limits: the profiles and the executor's tracking of them."""
        self.stop_acceleration_limits_radps2 = (
            self.acceleration_limits_radps2.copy()
            if stop_acceleration_limits_radps2 is None
            else _positive_vector(
                stop_acceleration_limits_radps2, path.nq, "stop_acceleration_limits_radps2"
            )
        )
        """(nq,) limits of commanded speed changes (stops, slow-downs, speed-ups)."""
        above = np.flatnonzero(
            self.stop_acceleration_limits_radps2 > self.acceleration_limits_radps2
        )
        if above.size:
            j = int(above[0])
            raise ValueError(
                "stop_acceleration_limits_radps2 must be <= acceleration_limits_radps2 at every "
                f"joint, got {self.stop_acceleration_limits_radps2[j]:g} > "
                f"{self.acceleration_limits_radps2[j]:g} at index {j}"
            )
        for name, value in (("full_speed_mps", full_speed_mps), ("grid_step_rad", grid_step_rad)):
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be > 0, got {value}")
        if not (math.isfinite(reduced_speed_mps) and 0.0 < reduced_speed_mps <= full_speed_mps):
            raise ValueError(
                f"reduced_speed_mps must be in (0, full_speed_mps={full_speed_mps}], "
                f"got {reduced_speed_mps}"
            )
        if not (math.isfinite(centripetal_share) and 0.0 < centripetal_share < 1.0):
            raise ValueError(f"centripetal_share must be in (0, 1), got {centripetal_share}")
        self.centripetal_share = centripetal_share

        self.s_grid = _grid(path, grid_step_rad)
        self.tangent = path.tangents(self.s_grid)
        self.curvature = path.curvatures(self.s_grid)
        jac = np.stack([ee_jacobian(q) for q in path.positions(self.s_grid)])
        self.ee_gain = np.linalg.norm(np.einsum("nij,nj->ni", jac, self.tangent), axis=1)
        """(N,) end-effector speed per unit path speed, |J_v dq/ds| (m/rad), leaving each point."""
        self._rest_mask = np.isin(self.s_grid, path.rest_s)
        rest = np.flatnonzero(self._rest_mask)
        arriving = path.tangents(self.s_grid[rest], side="left")
        self.ee_gain_arriving = self.ee_gain.copy()
        """(N,) as ``ee_gain`` but arriving at each point; differs only at rest points."""
        self.ee_gain_arriving[rest] = np.linalg.norm(
            np.einsum("nij,nj->ni", jac[rest], arriving), axis=1
        )
        self.full = self.profile(full_speed_mps)
        self.reduced_fraction = reduced_speed_mps / full_speed_mps
        """The reduced regime as an override: the full trajectory time-scaled by it."""
        self.reduced = SpeedProfile(
            reduced_speed_mps, self.s_grid, self.reduced_fraction**2 * self.full.sdot_sq
        )

    def profile(self, ee_speed_limit_mps: float) -> SpeedProfile:
        """The maximum path speed profile for an end-effector speed limit.

        Velocity-limit curve from the EE speed, the joint velocities and the
        centripetal share of the joint accelerations; then a forward pass
        (acceleration from rest) and a backward pass (deceleration to rest).
        """
        if not (math.isfinite(ee_speed_limit_mps) and ee_speed_limit_mps > 0.0):
            raise ValueError(f"ee_speed_limit_mps must be > 0, got {ee_speed_limit_mps}")
        with np.errstate(divide="ignore"):
            limits = np.column_stack(
                (
                    ((1.0 - EE_SPEED_MARGIN) * ee_speed_limit_mps / self.ee_gain) ** 2,
                    ((self.velocity_limits_radps / np.abs(self.tangent)) ** 2).min(axis=1),
                    (
                        self.centripetal_share
                        * self.acceleration_limits_radps2
                        / np.abs(self.curvature)
                    ).min(axis=1),
                )
            )
        ceiling = limits.min(axis=1)
        ceiling[self._rest_mask] = 0.0
        accel = self.acceleration_limits_radps2.tolist()
        tangent = self.tangent.tolist()
        curved = np.abs(self.curvature).max(axis=1) > 0.0
        curvature = [
            c if bent else None for c, bent in zip(self.curvature.tolist(), curved, strict=True)
        ]
        ds = np.diff(self.s_grid).tolist()
        x = ceiling.tolist()
        x[0] = 0.0
        for i in range(len(ds)):
            _, high = acceleration_bounds(tangent[i], curvature[i], x[i], accel)
            x[i + 1] = min(x[i + 1], x[i] + 2.0 * high * ds[i])
        for i in range(len(ds) - 1, -1, -1):
            low, _ = acceleration_bounds(tangent[i], curvature[i], x[i + 1], accel)
            x[i] = min(x[i], x[i + 1] - 2.0 * low * ds[i])
        return SpeedProfile(ee_speed_limit_mps, self.s_grid, np.array(x))


def _positive_vector(values: ArrayLike, length: int, name: str) -> FloatArray:
    array = np.array(values, dtype=np.float64).reshape(-1)
    if array.shape != (length,) or not (np.isfinite(array).all() and (array > 0.0).all()):
        raise ValueError(f"{name} must be {length} finite values > 0, got {values!r}")
    return array


def _grid(path: JointPath, step: float) -> FloatArray:
    """A grid with spacing <= ``step`` that holds every piece boundary and rest point."""
    knots = np.unique(np.concatenate((path.piece_starts_s, path.rest_s, [path.length])))
    cells = [
        np.linspace(a, b, max(1, math.ceil((b - a) / step)) + 1)[:-1] for a, b in pairwise(knots)
    ]
    return np.concatenate([*cells, [path.length]])
