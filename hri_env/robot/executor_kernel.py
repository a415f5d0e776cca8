"""The speed executor's control step for N cells at once, compiled (numba).

:mod:`hri_env.robot.motion` describes what the executor does; this module is the one
implementation of it. Each cell's state is a row of a few arrays, and every function
here loops over the cells in compiled code: the same step serves one robot (the FRI
client, a single env: N = 1) and the batched core (N in the thousands), and cell i of a
batch gives, to the last digit, what it gives alone (each cell's arithmetic is the same
sequence of IEEE operations, whatever the other cells do).

Layout (cell axis first):

- ``fstate`` (N, F) floats, columns ``S`` .. ``FRACTION`` below; ``istate`` (N, I)
  integers, columns ``STEP`` .. ``FINISHED``;
- ``vectors`` (N, 4, nq): ``Q``, ``TANGENT``, ``CURVATURE`` (zero on a straight piece),
  ``QDOT``, the state's joint vectors after the latest step;
- ``pending`` (N, K, 3): commands given and not yet in force, oldest first, as
  (time in force, command code, override value); ``istate[:, PENDING]`` of them are set.

A command is a code: ``Regime`` values 0 (stop), 1 (reduced), 2 (full), or ``OVERRIDE``
with its value in ``fstate[:, VALUE]``. The path's constants come in a :class:`PathArrays`.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

from hri_env.robot.path import TANGENT_TINY
from hri_env.type_aliases import BoolArray, FloatArray, IntArray

OVERRIDE = 3
"""Command code of a speed override (the regimes' codes are their values)."""

# fstate columns
S, SDOT, STOPPED_SINCE, SCALE_SQ, ENVELOPE_SQ, VALUE, EE_SPEED, FRACTION = range(8)
FLOAT_COLUMNS = 8
# istate columns (TRACKING and ARC hold 0 or 1)
STEP, PASS, DWELL_LEFT, PIECE, CODE, TRACKING, ARC, PENDING, FINISHED = range(9)
INT_COLUMNS = 9
# vectors rows
Q, TANGENT, CURVATURE, QDOT = range(4)

_SNAP_RAD = 1e-12
_TIME_TOL_S = 1e-9
_ON_PROFILE_REL = 1e-6
"""Relative tolerance on sdot^2 within which the executor counts as on a profile."""
_ON_PROFILE_ABS = 1e-18

# PathArrays.piece columns
_PIECE_S0, _PIECE_KAPPA, _PIECE_END, _STRAIGHT_BOUND, _STRAIGHT_STOP_RATE = range(5)
# PathArrays.curves rows
_GRID, _FULL_SQ, _FULL_SLOPE, _GAIN, _GAIN_SLOPE = range(5)
# PathArrays.scalars
_DT, _REDUCED_SQ, _LENGTH, _PASSES, _DWELL_STEPS, _PLANNING_S = range(6)


class PathArrays(NamedTuple):
    """The path, its full-speed profile and the joint limits as flat arrays.

    Attributes:
        scalars: (6,) control period, reduced fraction squared, path length, passes,
            dwell steps, planning time.
        piece: (P, 5) per piece: start s, curvature, where the path runs on into the
            next piece (inf at rest points), straight acceleration bound, straight stop
            rate.
        piece_vectors: (3, P, nq) per piece: origin, unit tangent, unit normal.
        rest: (R,) arc length of the rest points, increasing.
        curves: (5, G) the profile grid, the full-speed sdot^2, its slope per grid cell,
            the end-effector gain and its slope (slopes padded with a last 0).
        limits: (2, nq) motion and stop acceleration limits.
    """

    scalars: FloatArray
    piece: FloatArray
    piece_vectors: FloatArray
    rest: FloatArray
    curves: FloatArray
    limits: FloatArray


_jit = numba.njit(cache=True, nogil=True)


@_jit
def bisect_right(values: FloatArray, x: float) -> int:
    """The first index whose value is > x (Python's ``bisect.bisect_right``)."""
    low, high = 0, len(values)
    while low < high:
        middle = (low + high) // 2
        if x < values[middle]:
            high = middle
        else:
            low = middle + 1
    return low


@_jit
def _grid_cell(curves: FloatArray, s: float) -> int:
    grid = curves[_GRID]
    return min(max(bisect_right(grid, s) - 1, 0), len(grid) - 2)


@_jit
def _full_at(curves: FloatArray, s: float) -> float:
    i = _grid_cell(curves, s)
    return curves[_FULL_SQ, i] + curves[_FULL_SLOPE, i] * (s - curves[_GRID, i])


@_jit
def full_sq_at(path: PathArrays, s: float) -> float:
    """The full-speed profile's sdot^2 at ``s`` (linear between grid points)."""
    return _full_at(path.curves, s)


@_jit
def _straight_high(tangent: FloatArray, limits: FloatArray) -> float:
    high = math.inf
    for j in range(len(tangent)):
        t = tangent[j]
        if abs(t) > TANGENT_TINY:
            high = min(high, limits[j] / abs(t))
    return high


@_jit
def _curved_bounds(
    tangent: FloatArray, curvature: FloatArray, sdot_sq: float, limits: FloatArray
) -> tuple[float, float]:
    low, high = -math.inf, math.inf
    for j in range(len(tangent)):
        t = tangent[j]
        if abs(t) > TANGENT_TINY:
            centripetal = curvature[j] * sdot_sq
            first, second = (-limits[j] - centripetal) / t, (limits[j] - centripetal) / t
            if t < 0.0:
                first, second = second, first
            low = max(low, first)
            high = min(high, second)
    return low, high


@_jit
def _point(path: PathArrays, s: float, piece: int, out: FloatArray) -> bool:
    """q, dq/ds, d2q/ds2 at ``s`` on ``piece`` into out[Q:CURVATURE + 1]; True on an arc."""
    t = s - path.piece[piece, _PIECE_S0]
    kappa = path.piece[piece, _PIECE_KAPPA]
    vectors = path.piece_vectors
    origin, u, n = vectors[0, piece], vectors[1, piece], vectors[2, piece]
    if kappa == 0.0:
        for j in range(len(u)):
            out[Q, j] = origin[j] + t * u[j]
            out[TANGENT, j] = u[j]
            out[CURVATURE, j] = 0.0
        return False
    phi = kappa * t
    c, sn = math.cos(phi), math.sin(phi)
    along, across = sn / kappa, (1.0 - c) / kappa
    for j in range(len(u)):
        out[Q, j] = origin[j] + along * u[j] + across * n[j]
        out[TANGENT, j] = c * u[j] + sn * n[j]
        out[CURVATURE, j] = (kappa * c) * n[j] - (kappa * sn) * u[j]
    return True


@_jit
def _evaluate(path: PathArrays, fstate: FloatArray, istate: IntArray, vectors: FloatArray) -> None:
    """The derived state of one cell (its rows) after a change of s or sdot."""
    s, v = fstate[S], fstate[SDOT]
    piece = min(max(bisect_right(path.piece[:, _PIECE_S0], s) - 1, 0), len(path.piece) - 1)
    istate[PIECE] = piece
    istate[ARC] = 1 if _point(path, s, piece, vectors) else 0
    for j in range(vectors.shape[1]):
        vectors[QDOT, j] = vectors[TANGENT, j] * v
    curves = path.curves
    i = _grid_cell(curves, s)
    offset = s - curves[_GRID, i]
    full_sq = curves[_FULL_SQ, i] + curves[_FULL_SLOPE, i] * offset
    fstate[EE_SPEED] = (curves[_GAIN, i] + curves[_GAIN_SLOPE, i] * offset) * v
    fstate[FRACTION] = min(v / math.sqrt(full_sq), 1.0) if full_sq > 0.0 else 0.0
    at_end = istate[PASS] == path.scalars[_PASSES] - 1 and s >= path.scalars[_LENGTH]
    istate[FINISHED] = 1 if at_end and v == 0.0 and istate[DWELL_LEFT] == 0 else 0


@_jit
def _apply(path: PathArrays, fstate: FloatArray, istate: IntArray, code: int, value: float) -> None:
    """Make a command the one in force; a change of speed starts unless already on it."""
    istate[CODE] = code
    fstate[VALUE] = value
    if code == 0:
        scale_sq = 0.0
    elif code == 1:
        scale_sq = path.scalars[_REDUCED_SQ]
    elif code == 2:
        scale_sq = 1.0
    else:
        scale_sq = value * value
    fstate[SCALE_SQ] = scale_sq
    target = scale_sq * _full_at(path.curves, fstate[S])
    v_sq = fstate[SDOT] * fstate[SDOT]
    istate[TRACKING] = 1 if abs(v_sq - target) <= _ON_PROFILE_REL * target + _ON_PROFILE_ABS else 0
    if v_sq <= target + _ON_PROFILE_REL * target + _ON_PROFILE_ABS:
        fstate[ENVELOPE_SQ] = scale_sq


@_jit
def _choose_acceleration(
    curves: FloatArray,
    scale_sq: float,
    s: float,
    v: float,
    gap: float,
    low: float,
    high: float,
    dt: float,
) -> float:
    """Constant path acceleration in [low, high] over the period that lands on a profile.

    The profile is ``scale_sq`` times the full one (sdot^2), taken as linear between
    ``s`` and a look-ahead point; the look-ahead is moved to the predicted landing point
    twice so that a kink of the profile inside the period is landed on exactly.
    """
    x0 = scale_sq * _full_at(curves, s)
    reach = min(v * dt + 0.5 * high * dt * dt, gap)
    w = v + high * dt
    for _ in range(3):
        if reach <= _SNAP_RAD:
            break
        slope = (scale_sq * _full_at(curves, s + reach) - x0) / reach
        half = 0.25 * slope * dt
        disc = half * half + x0 + 0.5 * slope * v * dt
        w = half + math.sqrt(disc) if disc > 0.0 else -1.0
        if w <= 0.0:
            if x0 <= 0.0 or slope >= 0.0:
                return low
            return min(max(v * v * slope / (2.0 * x0), low), 0.0)
        new_reach = min(0.5 * (v + w) * dt, gap)
        if abs(new_reach - reach) <= _SNAP_RAD:
            break
        reach = new_reach
    return min(max((w - v) / dt, low), high)


@_jit
def _change_speed(
    path: PathArrays,
    fstate: FloatArray,
    istate: IntArray,
    vectors: FloatArray,
    gap: float,
    low: float,
    high: float,
) -> float:
    """Path acceleration of a commanded speed change, at the stop limits.

    Below the target the speed rises at the stop rate until it lands on the target.
    Above it the speed falls at the stop rate, but lands on the target rather than pass
    below it, and follows the envelope (within the motion bounds ``low``, ``high``)
    rather than rise above it.
    """
    s, v, dt = fstate[S], fstate[SDOT], path.scalars[_DT]
    if istate[ARC] == 0:
        rate = path.piece[istate[PIECE], _STRAIGHT_STOP_RATE]
    else:
        rate = _straight_high(vectors[TANGENT], path.limits[1])
    curves, scale_sq = path.curves, fstate[SCALE_SQ]
    target = scale_sq * _full_at(curves, s)
    if v * v <= target + _ON_PROFILE_REL * target + _ON_PROFILE_ABS:
        fstate[ENVELOPE_SQ] = scale_sq
        return _choose_acceleration(curves, scale_sq, s, v, gap, low, min(high, rate), dt)
    accel = max(-rate, low)
    v_end = v + accel * dt
    if v_end > 0.0:
        s_end = s + 0.5 * (v + v_end) * dt
    else:
        v_end = 0.0
        s_end = s + 0.5 * v * v / -accel
    s_end = min(s_end, s + gap)
    if v_end * v_end < scale_sq * _full_at(curves, s_end):
        return _choose_acceleration(curves, scale_sq, s, v, gap, accel, high, dt)
    envelope_sq = fstate[ENVELOPE_SQ]
    if v_end * v_end > envelope_sq * _full_at(curves, s_end):
        return _choose_acceleration(curves, envelope_sq, s, v, gap, low, accel, dt)
    return accel


@_jit
def _at_end(path: PathArrays, fstate: FloatArray, istate: IntArray) -> None:
    if istate[PASS] < path.scalars[_PASSES] - 1:
        istate[PASS] += 1
        fstate[S] = 0.0


@_jit
def _step_cell(
    path: PathArrays,
    fstate: FloatArray,
    istate: IntArray,
    vectors: FloatArray,
    pending: FloatArray,
    scratch: FloatArray,
) -> None:
    """One control period of one cell (its rows of the state arrays)."""
    dt = path.scalars[_DT]
    t_now = istate[STEP] * dt
    due = 0
    while due < istate[PENDING] and pending[due, 0] <= t_now + _TIME_TOL_S:
        _apply(path, fstate, istate, int(pending[due, 1]), pending[due, 2])
        due += 1
    if due:
        count = istate[PENDING] - due
        pending[:count] = pending[due : due + count].copy()
        istate[PENDING] = count
    istate[STEP] += 1
    length = path.scalars[_LENGTH]
    if istate[DWELL_LEFT]:
        istate[DWELL_LEFT] -= 1
        if not istate[DWELL_LEFT] and fstate[S] >= length:
            _at_end(path, fstate, istate)
        _evaluate(path, fstate, istate, vectors)
        return
    s, v = fstate[S], fstate[SDOT]
    rest = path.rest
    rest_index = bisect_right(rest, s)
    if rest_index == len(rest):
        _at_end(path, fstate, istate)
        _evaluate(path, fstate, istate, vectors)
        return
    s_rest = rest[rest_index]
    piece = istate[PIECE]
    arc = istate[ARC] != 0
    accel_limits = path.limits[0]
    if not arc:
        high = path.piece[piece, _STRAIGHT_BOUND]
        low = -high
    else:
        low, high = _curved_bounds(vectors[TANGENT], vectors[CURVATURE], v * v, accel_limits)
    boundary = path.piece[piece, _PIECE_END]
    if s + v * dt + 0.5 * high * dt * dt > boundary:
        # The step crosses into the next piece: its bounds at its start apply too.
        next_arc = _point(path, path.piece[piece + 1, _PIECE_S0], piece + 1, scratch)
        if next_arc:
            low_next, high_next = _curved_bounds(
                scratch[TANGENT], scratch[CURVATURE], v * v, accel_limits
            )
        else:
            high_next = _straight_high(scratch[TANGENT], accel_limits)
            low_next = -high_next
        low, high = max(low, low_next), min(high, high_next)
    if istate[TRACKING]:
        accel = _choose_acceleration(path.curves, fstate[SCALE_SQ], s, v, s_rest - s, low, high, dt)
    else:
        accel = _change_speed(path, fstate, istate, vectors, s_rest - s, low, high)
    if arc:
        v_end = max(v + accel * dt, 0.0)
        low_end, high_end = _curved_bounds(
            vectors[TANGENT], vectors[CURVATURE], v_end * v_end, accel_limits
        )
        accel = min(max(accel, low_end), high_end)
    v_next = v + accel * dt
    if v_next <= 0.0 < v or (v == 0.0 and accel <= 0.0):
        duration = v / -accel if accel < 0.0 else 0.0
        ds = 0.5 * v * duration
        v_next = 0.0
        if v > 0.0:
            fstate[STOPPED_SINCE] = t_now + duration
    else:
        ds = 0.5 * (v + v_next) * dt
        fstate[STOPPED_SINCE] = math.nan
    s += ds
    if s >= s_rest - _SNAP_RAD:
        s = s_rest
        if v_next > 0.0:
            fstate[STOPPED_SINCE] = t_now + dt
        v_next = 0.0
        istate[DWELL_LEFT] = int(path.scalars[_DWELL_STEPS])
    fstate[S], fstate[SDOT] = s, v_next
    if not istate[TRACKING]:
        target = fstate[SCALE_SQ] * _full_at(path.curves, s)
        landed = abs(v_next * v_next - target) <= _ON_PROFILE_REL * target + _ON_PROFILE_ABS
        istate[TRACKING] = 1 if landed else 0
    if s >= length and not istate[DWELL_LEFT]:
        _at_end(path, fstate, istate)
    _evaluate(path, fstate, istate, vectors)


@_jit
def run(
    path: PathArrays,
    fstate: FloatArray,
    istate: IntArray,
    vectors: FloatArray,
    pending: FloatArray,
    active: BoolArray,
    record_f: FloatArray,
    record_i: IntArray,
    record_v: FloatArray,
) -> None:
    """Advance every active cell K control periods, recording the state after each.

    Args:
        path: The path's constants.
        fstate: (N, F) the cells' float state (the module's layout).
        istate: (N, I) their integer state.
        vectors: (N, 4, nq) their joint vectors.
        pending: (N, K, 3) their pending commands.
        active: (N,) which cells move.
        record_f: (N, K, F) the fstate row after each period.
        record_i: (N, K, I) the istate row.
        record_v: (N, K, 2, nq) the joint positions and velocities.
    """
    scratch = np.empty((4, vectors.shape[2]))
    for cell in range(len(fstate)):
        if not active[cell]:
            continue
        f, i, v, p = fstate[cell], istate[cell], vectors[cell], pending[cell]
        for k in range(record_f.shape[1]):
            _step_cell(path, f, i, v, p, scratch)
            record_f[cell, k] = f
            record_i[cell, k] = i
            record_v[cell, k, 0] = v[Q]
            record_v[cell, k, 1] = v[QDOT]


@_jit
def reset(
    path: PathArrays,
    fstate: FloatArray,
    istate: IntArray,
    vectors: FloatArray,
    cells: IntArray,
    codes: IntArray,
    values: FloatArray,
    s_rad: FloatArray,
    sdot_radps: FloatArray,
) -> None:
    """Restart ``cells`` at time 0 on the first pass, each with its command in force."""
    for k in range(len(cells)):
        cell = cells[k]
        f, i = fstate[cell], istate[cell]
        i[STEP], i[PASS], i[DWELL_LEFT], i[PENDING] = 0, 0, 0, 0
        f[S], f[SDOT] = s_rad[k], sdot_radps[k]
        f[ENVELOPE_SQ] = 1.0
        _apply(path, f, i, codes[k], values[k])
        f[STOPPED_SINCE] = 0.0 if sdot_radps[k] == 0.0 else math.nan
        _evaluate(path, f, i, vectors[cell])


@_jit
def give(
    path: PathArrays,
    fstate: FloatArray,
    istate: IntArray,
    pending: FloatArray,
    codes: IntArray,
    values: FloatArray,
) -> None:
    """Request each cell's command; it takes effect the planning time from the cell's now.

    A command equal to the latest one requested (or, with none pending, the one in force)
    is not queued again. The caller keeps room: fewer than K pending per cell.
    """
    for cell in range(len(codes)):
        i, count = istate[cell], istate[cell, PENDING]
        code, value = codes[cell], values[cell]
        if count:
            last_code, last_value = int(pending[cell, count - 1, 1]), pending[cell, count - 1, 2]
        else:
            last_code, last_value = i[CODE], fstate[cell, VALUE]
        if code == last_code and (code != OVERRIDE or value == last_value):
            continue
        row = pending[cell, count]
        row[0] = i[STEP] * path.scalars[_DT] + path.scalars[_PLANNING_S]
        row[1], row[2] = code, value
        i[PENDING] = count + 1
