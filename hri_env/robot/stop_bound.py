"""A bound on how far every robot link can still travel if a stop is triggered now.

The judge's protective separation needs, for the robot's state at a sample, the
distance each link's surface can cover until the robot is at rest when the
hazard is seen at that instant. :class:`StopBound` answers that with tables built
once per path, in two phases (``docs/judge.md`` has the proof):

1. Follow, for ``follow_time_s`` (the sensing reaction time plus the planning
   time t_calc plus one control period): the robot keeps its command. Its path
   speed never exceeds the full-speed profile, so it gets no farther than a robot
   riding that profile from the same point (cumulative profile time ``tau(s)``),
   and no farther than ``cap * follow_time_s``, where ``cap`` is the fastest of its
   current speed and the profiles of the command in force and the pending ones
   over that stretch. Its speed at the end is at most ``cap`` and the full
   profile's largest value over the stretch (where along it the robot is, is open).
2. Stop: the executor's category-2 stop decelerates the path at least at
   ``d(s) = min(stop rate, what the motion limits leave with the centripetal
   term)`` at every point (harder where the profile brakes into a rest point), so
   from speed ``v`` it stops within ``v / d`` seconds and ``v^2 / (2 d)`` rad of
   path, ``d`` the smallest over the stretch it can reach.

A point of link l moves at most ``sum_j r_lj(q) |qdot_j|``, with ``r_lj`` the
largest distance of the link's surface from joint j's axis. Its path over the
path interval ``[s0, s_end]`` is therefore at most ``P_l(s_end) - P_l(s0)`` with
``P_l`` the cumulative of ``sum_j r_lj |dq_j/ds|`` along the path, tabulated on a
coarse grid with the within-cell growth of ``r`` and of the tangent added. That
path bounds how much closer the link can get to anything.
"""

from __future__ import annotations

import math
from bisect import bisect_left, bisect_right
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from hri_env.geometry import point_segment_distance
from hri_env.observation import OVERRIDE_LEVELS, StopData
from hri_env.robot.command import Regime, SpeedCommand
from hri_env.robot.model import RobotModel
from hri_env.robot.motion import JointState
from hri_env.robot.path import PathTiming, acceleration_bounds
from hri_env.robot.sweep import axis_distances, link_sweep_radii
from hri_env.type_aliases import BoolArray, FloatArray

TRAVEL_GRID_STEP_RAD = 0.01
"""Spacing of the link-travel table along the path (rad of s)."""

_PROFILE_SLACK = 1e-6
"""Relative tolerance the executor allows itself on a profile (its kernel's _ON_PROFILE_REL)."""


@dataclass(frozen=True, slots=True)
class StopTravel:
    """What the robot can still do if a stop is triggered at a sample.

    Attributes:
        time_s: Bound on the time until the robot is at rest (follow phase plus stop).
        stop_time_s: The stop phase alone (from the end of the follow phase).
        end_s_rad: Bound on the path parameter where it comes to rest (unrolled: may
            exceed the path length when the stop runs into the next pass).
        link_travel_m: (L,) bound on the path length of any surface point of each
            collision capsule meanwhile, in ``RobotModel.collision_capsules`` order.
    """

    time_s: float
    stop_time_s: float
    end_s_rad: float
    link_travel_m: FloatArray


class StopBound:
    """Tables over a timed path that bound the robot's remaining motion after a stop trigger.

    Args:
        timing: The timed path the executor follows (a closed path may be run in passes).
        model: The robot model (collision capsules and their point velocities).
        control_period_s: The executor's control period: a command waits for the next
            control instant, so one period joins the follow phase.
        travel_grid_step_rad: Spacing of the link-travel table.

    Raises:
        ValueError: On a non-positive period or grid step.
    """

    def __init__(
        self,
        timing: PathTiming,
        model: RobotModel,
        *,
        control_period_s: float,
        travel_grid_step_rad: float = TRAVEL_GRID_STEP_RAD,
    ) -> None:
        for name, value in (
            ("control_period_s", control_period_s),
            ("travel_grid_step_rad", travel_grid_step_rad),
        ):
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"StopBound.{name} must be > 0, got {value!r}")
        self.timing = timing
        self.control_period_s = float(control_period_s)
        path = timing.path
        self.length_rad = path.length
        grid = timing.s_grid
        full_sq = timing.full.sdot_sq
        reduced_sq = timing.reduced.sdot_sq
        # Two laps, so that a stretch starting near the end of a pass needs no wrap logic.
        self._grid = np.concatenate((grid, grid[1:] + path.length))
        self._grid_list: list[float] = self._grid.tolist()
        self._last_cell = len(self._grid_list) - 2
        self._full_sq = np.concatenate((full_sq, full_sq[1:]))
        self._reduced_sq = np.concatenate((reduced_sq, reduced_sq[1:]))
        self._full_max = RangeExtremum(self._full_sq, np.maximum)
        self._reduced_max = RangeExtremum(self._reduced_sq, np.maximum)
        speed = np.sqrt(full_sq)
        pair = speed[:-1] + speed[1:]
        cell_time = np.where(pair > 0.0, 2.0 * np.diff(grid) / np.where(pair > 0, pair, 1.0), 0.0)
        tau = np.concatenate(([0.0], np.cumsum(cell_time)))
        self._lap_time_s = float(tau[-1])
        self._tau = np.concatenate((tau, tau[1:] + tau[-1]))
        """Cumulative time riding the full-speed profile (finite: it leaves rest points)."""
        self._tau_list: list[float] = self._tau.tolist()
        self._speed_list: list[float] = np.sqrt(self._full_sq).tolist()
        self._full_sq_list: list[float] = self._full_sq.tolist()
        decel = _stop_deceleration(timing)
        cell_decel = np.minimum(decel[:-1], decel[1:])
        self._cell_decel = np.concatenate((cell_decel, cell_decel))
        self._decel_min = RangeExtremum(self._cell_decel, np.minimum)
        self._min_decel = float(cell_decel.min())
        travel_grid, travel = _link_travel_table(timing, model, travel_grid_step_rad)
        self._travel_grid_list: list[float] = travel_grid.tolist()
        self._travel_columns = np.ascontiguousarray(travel.T)
        """(M, L) cumulative link travel bound at each coarse grid point."""

    @property
    def min_deceleration_radps2(self) -> float:
        """The smallest path deceleration of a stop anywhere on the path."""
        return self._min_decel

    def _index(self, s: float) -> int:
        """Cell of the two-lap grid holding ``s``."""
        return min(max(bisect_right(self._grid_list, s) - 1, 0), self._last_cell)

    def full_profile_time_s(self, s: float) -> float:
        """Cumulative full-profile time at ``s``: exact, sdot^2 being linear in each cell."""
        i = self._index(s)
        grid, tau, speed = self._grid_list, self._tau_list, self._speed_list
        ds = s - grid[i]
        if ds <= 0.0:
            return tau[i]
        v_sq = speed[i] ** 2 + (speed[i + 1] ** 2 - speed[i] ** 2) * ds / (grid[i + 1] - grid[i])
        pair = speed[i] + math.sqrt(max(v_sq, 0.0))
        return tau[i] + (2.0 * ds / pair if pair > 0.0 else 0.0)

    def _s_at_time(self, t: float) -> float:
        """Inverse of :meth:`full_profile_time_s`: s_i + v_i dt + a dt^2 / 2 in the cell."""
        tau, grid, speed = self._tau_list, self._grid_list, self._speed_list
        i = min(max(bisect_right(tau, t) - 1, 0), self._last_cell)
        dt = min(max(t - tau[i], 0.0), tau[i + 1] - tau[i])
        width = grid[i + 1] - grid[i]
        accel = (speed[i + 1] ** 2 - speed[i] ** 2) / (2.0 * width)
        return min(grid[i] + speed[i] * dt + 0.5 * accel * dt * dt, grid[i + 1])

    def _window_max(self, values: RangeExtremum, s_from: float, s_to: float) -> float:
        """Largest grid value over the cells covering [s_from, s_to] (linear in between)."""
        return values.over(self._index(s_from), self._index(s_to) + 2)

    def travel(
        self, state: JointState, commands: Iterable[SpeedCommand], follow_time_s: float
    ) -> StopTravel:
        """The bound for a stop triggered at ``state``.

        Args:
            state: The executor's state at the trigger.
            commands: The command in force and any still pending (the robot may follow
                any of them during the follow phase).
            follow_time_s: Time from the trigger until the stop command is given to the
                executor, planning time included (the control period is added here).

        Raises:
            ValueError: On a negative follow time or a state off the path.
        """
        return self.travel_and_cap(state, commands, follow_time_s)[0]

    def travel_and_cap(
        self, state: JointState, commands: Iterable[SpeedCommand], follow_time_s: float
    ) -> tuple[StopTravel, float]:
        """:meth:`travel` and the follow phase's speed cap it was taken at (one pass).

        The cap is :meth:`speed_cap_sq`'s: a caller that learns of more commands later
        compares their cap with it and re-bounds with :meth:`travel_under_cap` only when
        it is larger.
        """
        s0, follow, s1_profile = self._follow_phase(state, follow_time_s)
        cap_sq = self._speed_cap_sq(state, commands, s0, s1_profile)
        return self._capped_travel(s0, follow, s1_profile, cap_sq), cap_sq

    def speed_cap_sq(
        self, state: JointState, commands: Iterable[SpeedCommand], follow_time_s: float
    ) -> float:
        """The squared path-speed cap of the follow phase under ``commands`` (rad^2/s^2).

        The fastest of the robot's speed now and the commands' profiles over the stretch
        it can reach: :meth:`travel` is :meth:`travel_under_cap` of it, and a larger cap
        never gives a smaller bound (so a caller can tell whether more commands matter).
        """
        s0, _, s1_profile = self._follow_phase(state, follow_time_s)
        return self._speed_cap_sq(state, commands, s0, s1_profile)

    def travel_under_cap(
        self, state: JointState, cap_sq: float, follow_time_s: float
    ) -> StopTravel:
        """:meth:`travel` for a speed cap from :meth:`speed_cap_sq` (of any commands)."""
        s0, follow, s1_profile = self._follow_phase(state, follow_time_s)
        return self._capped_travel(s0, follow, s1_profile, max(cap_sq, state.sdot_radps**2))

    def _speed_cap_sq(
        self,
        state: JointState,
        commands: Iterable[SpeedCommand],
        s0: float,
        s1_profile: float,
    ) -> float:
        v0 = state.sdot_radps
        cap_sq = v0 * v0
        for command in commands:
            cap_sq = max(cap_sq, self._command_max_sq(command, s0, s1_profile))
        return cap_sq

    def _follow_phase(self, state: JointState, follow_time_s: float) -> tuple[float, float, float]:
        """The follow phase: ``(s0, follow, s1_profile)``.

        The start, the follow time with the control period, and the farthest point
        riding the full profile from ``s0`` for that long.
        """
        if not (math.isfinite(follow_time_s) and follow_time_s >= 0.0):
            raise ValueError(f"follow_time_s must be finite and >= 0, got {follow_time_s!r}")
        s0 = state.s_rad
        if not 0.0 <= s0 <= self.length_rad * (1.0 + 1e-12):
            raise ValueError(f"state.s_rad must be in [0, {self.length_rad:.6g}], got {s0!r}")
        follow = follow_time_s + self.control_period_s
        # Phase 1: no farther than riding the full profile from s0 for the follow time.
        tau_end = min(self.full_profile_time_s(s0) + follow, self._tau_list[-1])
        return s0, follow, self._s_at_time(tau_end)

    def _capped_travel(
        self, s0: float, follow: float, s1_profile: float, cap_sq: float
    ) -> StopTravel:
        """Both phases from ``s0`` for a speed cap (squared) over the follow phase."""
        time_s, stop_s, end = self._capped_stop(s0, self._index(s0), follow, s1_profile, cap_sq)
        return StopTravel(
            time_s=time_s,
            stop_time_s=stop_s,
            end_s_rad=end,
            link_travel_m=self.link_travel_m(s0, end),
        )

    def _capped_stop(
        self, s0: float, i0: int, follow: float, s1_profile: float, cap_sq: float
    ) -> tuple[float, float, float]:
        """:meth:`_capped_travel` without the link travel: ``(time_s, stop_time_s, end_s_rad)``.

        ``i0`` is ``s0``'s cell (:meth:`_index`), found once for every cap of a state.
        """
        cap_sq *= 1.0 + _PROFILE_SLACK
        s1 = min(s1_profile, s0 + math.sqrt(cap_sq) * follow)
        i1 = self._index(s1)
        # The robot is somewhere in [s0, s1] then, never above the full profile there.
        full_max_sq = self._full_max.over(i0, i1 + 2) * (1.0 + _PROFILE_SLACK)
        v1 = math.sqrt(min(cap_sq, full_max_sq))
        # Phase 2: decelerate at least at the smallest rate over the reachable stretch.
        reach = s1 + v1 * v1 / (2.0 * self._min_decel)
        decel = self._decel_min.over(i1, self._index(reach) + 2)
        stop_s = v1 / decel
        end = min(s1 + v1 * v1 / (2.0 * decel), self._grid_list[-1])
        return follow + stop_s, stop_s, end

    def stop_data(
        self, state: JointState, follow_time_s: float, keypoint_links: BoolArray
    ) -> StopData:
        """The observation's stop data: :meth:`travel` per override of ``OVERRIDE_LEVELS``.

        Each level is the command the robot follows until the stop begins (besides its own
        speed now, which it cannot shed at once), so a policy reads off what the judge will
        hold against it once that override is in force.

        Args:
            state: The executor's state now.
            follow_time_s: Hazard to the stop command (as for :meth:`travel`).
            keypoint_links: (9, L) which capsules' travel counts for each robot keypoint
                (:func:`keypoint_links`).
        """
        s0, follow, s1_profile = self._follow_phase(state, follow_time_s)
        i0 = self._index(s0)
        full_sq = self._full_max.over(i0, self._index(s1_profile) + 2)
        v0_sq = state.sdot_radps**2
        times: list[float] = []
        ends: list[float] = []
        previous: tuple[float, float, float] | None = None
        for level in OVERRIDE_LEVELS:
            cap_sq = max(v0_sq, level * level * full_sq)  # as travel(state, (level,), ...)
            if previous is None or previous[0] != cap_sq:
                time_s, _, end = self._capped_stop(s0, i0, follow, s1_profile, cap_sq)
                previous = (cap_sq, time_s, end)
            times.append(previous[1])
            ends.append(previous[2])
        low, highs = self._travel_cells(s0, ends)
        link_travel = self._travel_columns[highs] - self._travel_columns[low]
        travel = np.where(keypoint_links[None], link_travel[:, None, :], 0.0).max(axis=2)
        return StopData(np.array(times), travel)

    def _command_max_sq(self, command: SpeedCommand, s_from: float, s_to: float) -> float:
        """Largest sdot^2 of a command's target profile over [s_from, s_to]."""
        if isinstance(command, Regime):
            if command is Regime.STOP:
                return 0.0
            profile = self._full_max if command is Regime.FULL else self._reduced_max
            return self._window_max(profile, s_from, s_to)
        return command * command * self._window_max(self._full_max, s_from, s_to)

    def link_travel_m(self, s_from: float, s_to: float) -> FloatArray:
        """(L,) bound on each capsule surface's path while the path runs from s_from to s_to.

        Both may lie on the two-lap range [0, 2 * length]; the table's cells covering
        the interval are counted whole.
        """
        low, (high,) = self._travel_cells(s_from, (s_to,))
        return self._travel_columns[high] - self._travel_columns[low]

    def _travel_cells(self, s_from: float, ends: Iterable[float]) -> tuple[int, list[int]]:
        """Rows of the link-travel table for the interval from ``s_from`` to each end."""
        grid = self._travel_grid_list
        last = len(grid) - 1
        low = min(max(bisect_right(grid, s_from) - 1, 0), last)
        return low, [min(max(bisect_left(grid, s_to), low), last) for s_to in ends]


class RangeExtremum:
    """The max (or min) of any slice of a fixed array in O(1): a sparse table.

    ``table[k][i]`` is the extremum of ``values[i : i + 2**k]``; a slice is covered by two
    overlapping power-of-two windows.

    Example:
        >>> table = RangeExtremum(np.array([3.0, 1.0, 4.0, 1.0, 5.0]), np.maximum)
        >>> table.over(1, 4), table.over(0, 1), table.over(3, 99)
        (4.0, 3.0, 5.0)
    """

    def __init__(self, values: FloatArray, pick: np.ufunc) -> None:
        level = np.asarray(values, dtype=np.float64)
        self._levels: list[list[float]] = [level.tolist()]
        width = 1
        while 2 * width <= len(level):
            level = pick(level[:-width], level[width:])
            self._levels.append(level.tolist())
            width *= 2
        self._pick = max if pick is np.maximum else min
        self._size = len(values)

    def over(self, start: int, stop: int) -> float:
        """Extremum of ``values[start:stop]`` (``stop`` clipped to the length; non-empty)."""
        stop = min(stop, self._size)
        k = (stop - start).bit_length() - 1
        row = self._levels[k]
        return self._pick(row[start], row[stop - (1 << k)])


def keypoint_links(model: RobotModel, keypoint_radius_m: FloatArray) -> BoolArray:
    """(9, L) the collision capsules whose surface a robot keypoint's sphere reaches.

    A keypoint's sphere (``keypoint_radius_m``, the cell's compensation radius) stands
    for the robot's surface near it; the capsules it overlaps in the home pose are those
    the keypoint sits on (a joint's origin is the end of one link and the start of the
    next, in every pose) and near neighbours.

    Example:
        >>> from hri_env.cell import load_cell
        >>> cell = load_cell()
        >>> links = keypoint_links(RobotModel(cell.robot.urdf_path), cell.robot.radii_m)
        >>> links.shape, bool(links[-1, -1]), bool(links[-1, 0])  # the flange: link 7 only
        ((9, 8), True, False)
    """
    capsules = model.collision_capsules(np.zeros(model.nq))
    points = model.keypoint_positions(np.zeros(model.nq))
    distance, _ = point_segment_distance(
        points[:, None, :], capsules.start_m[None, :, :], capsules.end_m[None, :, :]
    )
    reach = np.asarray(keypoint_radius_m, dtype=np.float64)[:, None] + capsules.radius_m[None, :]
    return distance <= reach + 1e-9


def _stop_deceleration(timing: PathTiming) -> FloatArray:
    """(N,) smallest path deceleration of a commanded stop at each grid point.

    The executor decelerates at ``max(-rate, low)``: ``rate`` is the stop limits' path
    rate, ``low`` the motion limits' lower bound with the centripetal term, which is
    linear in sdot^2 per joint, so its worst case over [0, full_sq] is at an end.
    """
    stop = timing.stop_acceleration_limits_radps2.tolist()
    motion = timing.acceleration_limits_radps2.tolist()
    curved = np.abs(timing.curvature).max(axis=1) > 0.0
    result = np.empty(len(timing.s_grid))
    for i, (tangent, curvature, bent, top_sq) in enumerate(
        zip(
            timing.tangent.tolist(),
            timing.curvature.tolist(),
            curved,
            timing.full.sdot_sq.tolist(),
            strict=True,
        )
    ):
        rate = acceleration_bounds(tangent, None, 0.0, stop)[1]
        bend = curvature if bent else None
        low = max(acceleration_bounds(tangent, bend, v_sq, motion)[0] for v_sq in (0.0, top_sq))
        result[i] = min(rate, -low)
    if not (result > 0.0).all():
        raise ValueError("the motion limits leave no deceleration somewhere on the path")
    return result


def _link_travel_table(
    timing: PathTiming, model: RobotModel, step_rad: float
) -> tuple[FloatArray, FloatArray]:
    """The coarse grid over two laps and (L, M) cumulative bounds on each capsule's path.

    Per coarse cell: ``sum_j (max_r_j + growth) * Q_j`` with ``Q_j`` a bound on the
    cell's integral of ``|dq_j/ds|`` (from the fine grid: the larger end of each fine
    cell plus half the curvature times its length squared), ``max_r_j`` the larger of
    the cell ends' ``r_lj`` and ``growth = sum_k rho_lk Q_k`` the most ``r_lj`` can grow
    inside the cell (``rho`` the configuration-free sweep radii of the ground truth).
    """
    path = timing.path
    fine = timing.s_grid
    n_fine = len(fine)
    stride = max(1, round(step_rad / float(np.median(np.diff(fine)))))
    coarse_index = np.unique(np.concatenate((np.arange(0, n_fine, stride), [n_fine - 1])))
    tangent = np.abs(timing.tangent)
    bend = np.linalg.norm(timing.curvature, axis=1)
    ds = np.diff(fine)
    per_fine = (
        np.maximum(tangent[:-1], tangent[1:]) * ds[:, None]
        + 0.5 * np.maximum(bend[:-1], bend[1:])[:, None] * (ds * ds)[:, None]
    )  # (N-1, nq)
    cumulative = np.concatenate((np.zeros((1, path.nq)), np.cumsum(per_fine, axis=0)))
    joint_travel = np.diff(cumulative[coarse_index], axis=0)  # (M-1, nq)
    radii = np.stack([axis_distances(model, q) for q in path.positions(fine[coarse_index])])
    rho = link_sweep_radii(model)  # (L, nq)
    growth = joint_travel @ rho.T  # (M-1, L)
    reach = np.maximum(radii[:-1], radii[1:]) + growth[:, :, None]  # (M-1, L, nq)
    cell = (reach * joint_travel[:, None, :]).sum(axis=2)  # (M-1, L)
    lap = np.concatenate((np.zeros((1, cell.shape[1])), np.cumsum(cell, axis=0))).T  # (L, M)
    grid = fine[coarse_index]
    two_laps_grid = np.concatenate((grid, grid[1:] + path.length))
    two_laps = np.concatenate((lap, lap[:, 1:] + lap[:, -1:]), axis=1)
    return two_laps_grid, two_laps
