"""Compiled loops of the stop bound (:mod:`hri_env.robot.stop_bound`), over N states at once.

:class:`BoundArrays` holds a :class:`~hri_env.robot.stop_bound.StopBound`'s tables as
flat arrays; the functions here are its arithmetic, step for step (the module of the
class states the bound and its proof). :func:`stop_data` answers every override level
for N states in one call: the observation's stop data of a batch of cells, or of one.

Squares are products (correctly rounded); Python's ``x ** 2`` (libm's ``pow``), which the
class used before, is one unit in the last place off for about 0.1 % of values.

Sparse tables (the O(1) range max and min) are (K, G) arrays: row k holds the extremum
of ``values[i : i + 2**k]`` for every i where the window fits.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

from hri_env.robot.executor_kernel import bisect_right
from hri_env.type_aliases import BoolArray, FloatArray, IntArray

_jit = numba.njit(cache=True, nogil=True)

PROFILE_SLACK = 1e-6
"""Relative tolerance the executor allows itself on a profile (its kernel's _ON_PROFILE_REL)."""


class BoundArrays(NamedTuple):
    """A stop bound's tables (all over the two-lap path grid unless said otherwise).

    Attributes:
        grid: (G,) the path grid (rad).
        tau: (G,) cumulative time riding the full-speed profile (s).
        speed: (G,) the full-speed profile's path speed (rad/s).
        full_max: (K, G) sparse max table of the full profile's sdot^2.
        reduced_max: (K, G) sparse max table of the reduced profile's sdot^2.
        decel_min: (K, G - 1) sparse min table of each cell's stop deceleration.
        travel_grid: (M,) the coarse grid of the link-travel table (rad).
        travel: (M, L) cumulative link-travel bound at each coarse grid point (m).
        scalars: control period (s), smallest deceleration (rad/s^2).
    """

    grid: FloatArray
    tau: FloatArray
    speed: FloatArray
    full_max: FloatArray
    reduced_max: FloatArray
    decel_min: FloatArray
    travel_grid: FloatArray
    travel: FloatArray
    scalars: FloatArray


_PERIOD, _MIN_DECEL = 0, 1


def sparse_table(values: FloatArray, pick: np.ufunc) -> FloatArray:
    """The (K, n) sparse table of ``values`` under ``np.maximum`` or ``np.minimum``."""
    level = np.asarray(values, dtype=np.float64)
    rows = [level]
    width = 1
    while 2 * width <= len(values):
        level = pick(level[:-width], level[width:])
        rows.append(level)
        width *= 2
    table = np.full((len(rows), len(values)), np.nan)
    for k, row in enumerate(rows):
        table[k, : len(row)] = row
    return table


@_jit
def _windows(table: FloatArray, start: int, stop: int) -> tuple[int, int]:
    """The row and the second window's start of two windows covering ``values[start:stop]``."""
    stop = min(stop, table.shape[1])
    k = 0
    while (2 << k) <= stop - start:
        k += 1
    return k, stop - (1 << k)


@_jit
def range_max(table: FloatArray, start: int, stop: int) -> float:
    """Max of ``values[start:stop]`` (``stop`` clipped to the length; non-empty)."""
    k, second = _windows(table, start, stop)
    return max(table[k, start], table[k, second])


@_jit
def range_min(table: FloatArray, start: int, stop: int) -> float:
    """Min of ``values[start:stop]`` (``stop`` clipped to the length; non-empty)."""
    k, second = _windows(table, start, stop)
    return min(table[k, start], table[k, second])


@_jit
def bisect_left(values: FloatArray, x: float) -> int:
    """The first index whose value is >= x (Python's ``bisect.bisect_left``)."""
    low, high = 0, len(values)
    while low < high:
        middle = (low + high) // 2
        if values[middle] < x:
            low = middle + 1
        else:
            high = middle
    return low


@_jit
def grid_index(bound: BoundArrays, s: float) -> int:
    """Cell of the two-lap grid holding ``s``."""
    return min(max(bisect_right(bound.grid, s) - 1, 0), len(bound.grid) - 2)


@_jit
def full_profile_time(bound: BoundArrays, s: float) -> float:
    """Cumulative full-profile time at ``s``: exact, sdot^2 being linear in each cell."""
    i = grid_index(bound, s)
    grid, tau, speed = bound.grid, bound.tau, bound.speed
    ds = s - grid[i]
    if ds <= 0.0:
        return tau[i]
    v0_sq, v1_sq = speed[i] * speed[i], speed[i + 1] * speed[i + 1]
    v_sq = v0_sq + (v1_sq - v0_sq) * ds / (grid[i + 1] - grid[i])
    pair = speed[i] + math.sqrt(max(v_sq, 0.0))
    return tau[i] + (2.0 * ds / pair if pair > 0.0 else 0.0)


@_jit
def s_at_time(bound: BoundArrays, t: float) -> float:
    """Inverse of :func:`full_profile_time`: s_i + v_i dt + a dt^2 / 2 in the cell."""
    tau, grid, speed = bound.tau, bound.grid, bound.speed
    i = min(max(bisect_right(tau, t) - 1, 0), len(grid) - 2)
    dt = min(max(t - tau[i], 0.0), tau[i + 1] - tau[i])
    width = grid[i + 1] - grid[i]
    accel = (speed[i + 1] * speed[i + 1] - speed[i] * speed[i]) / (2.0 * width)
    return min(grid[i] + speed[i] * dt + 0.5 * accel * dt * dt, grid[i + 1])


@_jit
def follow_phase(bound: BoundArrays, s0: float, follow_time_s: float) -> tuple[float, float]:
    """The follow time with the control period, and the farthest point riding the profile."""
    follow = follow_time_s + bound.scalars[_PERIOD]
    tau_end = min(full_profile_time(bound, s0) + follow, bound.tau[-1])
    return follow, s_at_time(bound, tau_end)


@_jit
def capped_stop(
    bound: BoundArrays, s0: float, i0: int, follow: float, s1_profile: float, cap_sq: float
) -> tuple[float, float, float]:
    """Both phases from ``s0`` under a squared speed cap: (time_s, stop_time_s, end_s_rad)."""
    cap_sq *= 1.0 + PROFILE_SLACK
    s1 = min(s1_profile, s0 + math.sqrt(cap_sq) * follow)
    i1 = grid_index(bound, s1)
    # The robot is somewhere in [s0, s1] then, never above the full profile there.
    full_max_sq = range_max(bound.full_max, i0, i1 + 2) * (1.0 + PROFILE_SLACK)
    v1 = math.sqrt(min(cap_sq, full_max_sq))
    # Phase 2: decelerate at least at the smallest rate over the reachable stretch.
    reach = s1 + v1 * v1 / (2.0 * bound.scalars[_MIN_DECEL])
    decel = range_min(bound.decel_min, i1, grid_index(bound, reach) + 2)
    stop_s = v1 / decel
    end = min(s1 + v1 * v1 / (2.0 * decel), bound.grid[-1])
    return follow + stop_s, stop_s, end


@_jit
def travel_rows(bound: BoundArrays, s_from: float, s_to: float) -> tuple[int, int]:
    """Rows of the link-travel table for the interval from ``s_from`` to ``s_to``."""
    grid = bound.travel_grid
    last = len(grid) - 1
    low = min(max(bisect_right(grid, s_from) - 1, 0), last)
    return low, min(max(bisect_left(grid, s_to), low), last)


STOP, REDUCED, FULL, OVERRIDE = 0, 1, 2, 3
"""Command codes: the ``Regime`` values, and an override (its value beside it)."""


@_jit
def travel(
    bound: BoundArrays,
    s0: float,
    sdot: float,
    follow_time_s: float,
    codes: IntArray,
    values: FloatArray,
    cap_floor_sq: float,
) -> tuple[float, float, float, int, int, float]:
    """The bound of a stop triggered at (s0, sdot) under the commands ``codes``/``values``.

    The follow phase's squared speed cap is the largest of ``sdot^2``, ``cap_floor_sq``
    and each command's profile over the stretch the robot can reach.

    Returns:
        (time_s, stop_time_s, end_s_rad, the link-travel rows low and high, cap_sq).
    """
    follow, s1_profile = follow_phase(bound, s0, follow_time_s)
    i0 = grid_index(bound, s0)
    i_end = grid_index(bound, s1_profile) + 2
    cap_sq = max(sdot * sdot, cap_floor_sq)
    for c in range(len(codes)):
        code = codes[c]
        if code == STOP:
            profile_sq = 0.0
        elif code == REDUCED:
            profile_sq = range_max(bound.reduced_max, i0, i_end)
        elif code == FULL:
            profile_sq = range_max(bound.full_max, i0, i_end)
        else:
            profile_sq = values[c] * values[c] * range_max(bound.full_max, i0, i_end)
        cap_sq = max(cap_sq, profile_sq)
    time_s, stop_s, end = capped_stop(bound, s0, i0, follow, s1_profile, cap_sq)
    low, high = travel_rows(bound, s0, end)
    return time_s, stop_s, end, low, high, cap_sq


@_jit
def travel_many(
    bound: BoundArrays,
    s0: FloatArray,
    sdot: FloatArray,
    follow_time_s: float,
    codes: IntArray,
    values: FloatArray,
    counts: IntArray,
    cap_floor_sq: FloatArray,
    floats: FloatArray,
    rows: IntArray,
) -> None:
    """:func:`travel` of S states at once.

    Args:
        bound: The bound's arrays.
        s0: (S,) path points.
        sdot: (S,) path speeds.
        follow_time_s: The follow time of every state.
        codes: (S, C) each state's command codes (its first ``counts`` are used).
        values: (S, C) their values.
        counts: (S,) how many commands each state has.
        cap_floor_sq: (S,) each state's floor under the follow phase's squared cap.
        floats: (S, 4) out: time_s, stop_time_s, end_s_rad and cap_sq of each state.
        rows: (S, 2) out: its link-travel rows low and high.
    """
    for k in range(len(s0)):
        n = counts[k]
        time_s, stop_s, end, low, high, cap_sq = travel(
            bound, s0[k], sdot[k], follow_time_s, codes[k, :n], values[k, :n], cap_floor_sq[k]
        )
        floats[k, 0], floats[k, 1], floats[k, 2], floats[k, 3] = time_s, stop_s, end, cap_sq
        rows[k, 0], rows[k, 1] = low, high


@_jit
def stop_data(
    bound: BoundArrays,
    s0: FloatArray,
    sdot: FloatArray,
    follow_time_s: float,
    levels: FloatArray,
    keypoint_links: BoolArray,
    times_s: FloatArray,
    travel_m: FloatArray,
) -> None:
    """The stop data of N states into ``times_s`` (N, K) and ``travel_m`` (N, K, P).

    Level k is the override the robot follows until its stop (besides its own speed,
    which it cannot shed at once); P robot keypoints each take the largest travel of the
    capsules ``keypoint_links`` (P, L) gives them.
    """
    links = keypoint_links.shape[1]
    for n in range(len(s0)):
        follow, s1_profile = follow_phase(bound, s0[n], follow_time_s)
        i0 = grid_index(bound, s0[n])
        full_sq = range_max(bound.full_max, i0, grid_index(bound, s1_profile) + 2)
        v0_sq = sdot[n] * sdot[n]
        previous_cap = -1.0
        time_s = end = 0.0
        for k in range(len(levels)):
            cap_sq = max(v0_sq, levels[k] * levels[k] * full_sq)
            if k == 0 or cap_sq != previous_cap:
                time_s, _, end = capped_stop(bound, s0[n], i0, follow, s1_profile, cap_sq)
                previous_cap = cap_sq
            times_s[n, k] = time_s
            low, high = travel_rows(bound, s0[n], end)
            for p in range(keypoint_links.shape[0]):
                largest = -math.inf
                for link in range(links):
                    value = bound.travel[high, link] - bound.travel[low, link]
                    largest = max(largest, value if keypoint_links[p, link] else 0.0)
                travel_m[n, k, p] = largest
