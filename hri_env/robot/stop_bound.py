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
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from hri_env.geometry import point_segment_distance
from hri_env.observation import OVERRIDE_LEVELS, StopData
from hri_env.robot import stop_bound_kernel as kernel
from hri_env.robot.command import Regime, SpeedCommand
from hri_env.robot.model import RobotModel
from hri_env.robot.motion import JointState
from hri_env.robot.path import PathTiming, acceleration_bounds
from hri_env.robot.sweep import axis_distances, link_sweep_radii
from hri_env.type_aliases import BoolArray, FloatArray

TRAVEL_GRID_STEP_RAD = 0.01
"""Spacing of the link-travel table along the path (rad of s)."""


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


_REST = JointState(0.0, np.zeros(0), np.zeros(0), 0.0, 0.0, 0.0, 0.0, 0)
"""A robot at rest at the path's start (what the kernel's warm-up calls ask about)."""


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
        two_laps_grid = np.concatenate((grid, grid[1:] + path.length))
        two_laps_full_sq = np.concatenate((full_sq, full_sq[1:]))
        speed = np.sqrt(full_sq)
        pair = speed[:-1] + speed[1:]
        cell_time = np.where(pair > 0.0, 2.0 * np.diff(grid) / np.where(pair > 0, pair, 1.0), 0.0)
        tau = np.concatenate(([0.0], np.cumsum(cell_time)))
        self._lap_time_s = float(tau[-1])
        decel = _stop_deceleration(timing)
        cell_decel = np.minimum(decel[:-1], decel[1:])
        self._min_decel = float(cell_decel.min())
        travel_grid, travel = _link_travel_table(timing, model, travel_grid_step_rad)
        self._arrays = kernel.BoundArrays(
            grid=two_laps_grid,
            # Cumulative time riding the full-speed profile (finite: it leaves rest points).
            tau=np.concatenate((tau, tau[1:] + tau[-1])),
            speed=np.sqrt(two_laps_full_sq),
            full_max=kernel.sparse_table(two_laps_full_sq, np.maximum),
            reduced_max=kernel.sparse_table(
                np.concatenate((reduced_sq, reduced_sq[1:])), np.maximum
            ),
            decel_min=kernel.sparse_table(np.concatenate((cell_decel, cell_decel)), np.minimum),
            travel_grid=travel_grid,
            travel=np.ascontiguousarray(travel.T),
            scalars=np.array([self.control_period_s, self._min_decel]),
        )
        self._levels = np.array(OVERRIDE_LEVELS, dtype=np.float64)
        # Compile (or load from the cache) every call now: a decision of the deploy loop
        # must never wait on the compiler.
        self.travel_under_cap(_REST, 0.0, 0.0)
        self.link_travel_m(0.0, 0.0)
        self.full_profile_time_s(0.0)
        self._stop_data(np.zeros(1), np.zeros(1), 0.0, np.ones((1, travel.shape[0]), np.bool_))

    @property
    def min_deceleration_radps2(self) -> float:
        """The smallest path deceleration of a stop anywhere on the path."""
        return self._min_decel

    def full_profile_time_s(self, s: float) -> float:
        """Cumulative full-profile time at ``s``: exact, sdot^2 being linear in each cell."""
        return kernel.full_profile_time(self._arrays, s)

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
        return self._travel([state], [commands], follow_time_s, [0.0])[0]

    def speed_cap_sq(
        self, state: JointState, commands: Iterable[SpeedCommand], follow_time_s: float
    ) -> float:
        """The squared path-speed cap of the follow phase under ``commands`` (rad^2/s^2).

        The fastest of the robot's speed now and the commands' profiles over the stretch
        it can reach: :meth:`travel` is :meth:`travel_under_cap` of it, and a larger cap
        never gives a smaller bound (so a caller can tell whether more commands matter).
        """
        return self._travel([state], [commands], follow_time_s, [0.0])[0][1]

    def travel_under_cap(
        self, state: JointState, cap_sq: float, follow_time_s: float
    ) -> StopTravel:
        """:meth:`travel` for a speed cap from :meth:`speed_cap_sq` (of any commands)."""
        return self._travel([state], [()], follow_time_s, [cap_sq])[0][0]

    def travel_and_cap_many(
        self,
        states: Sequence[JointState],
        commands: Sequence[Sequence[SpeedCommand]],
        follow_time_s: float,
    ) -> list[tuple[StopTravel, float]]:
        """:meth:`travel_and_cap` of several states (each with its commands) in one call.

        Entry k is ``travel_and_cap(states[k], commands[k], follow_time_s)`` to the last
        digit (which is this call with one state).

        Raises:
            ValueError: On a negative follow time or a state off the path.
        """
        return self._travel(states, commands, follow_time_s, [0.0] * len(states))

    def _travel(
        self,
        states: Sequence[JointState],
        commands: Sequence[Iterable[SpeedCommand]],
        follow_time_s: float,
        cap_floor_sq: Sequence[float],
    ) -> list[tuple[StopTravel, float]]:
        self._check_follow(follow_time_s)
        for state in states:
            self._check_s(state.s_rad)
        coded = [_command_codes(each) for each in commands]
        width = max(1, max((len(state) for state in coded), default=0))
        padding = [(kernel.STOP, 0.0)] * width
        codes = np.array([[c for c, _ in (state + padding)[:width]] for state in coded])
        values = np.array([[v for _, v in (state + padding)[:width]] for state in coded])
        floats = np.empty((len(states), 4))
        rows = np.empty((len(states), 2), dtype=np.int64)
        kernel.travel_many(
            self._arrays,
            np.array([state.s_rad for state in states], dtype=np.float64),
            np.array([state.sdot_radps for state in states], dtype=np.float64),
            float(follow_time_s),
            codes.astype(np.int64, copy=False),
            values.astype(np.float64, copy=False),
            np.array([len(state) for state in coded], dtype=np.int64),
            np.array(cap_floor_sq, dtype=np.float64),
            floats,
            rows,
        )
        table = self._arrays.travel
        link_travel = table[rows[:, 1]] - table[rows[:, 0]]
        return [
            (StopTravel(time_s, stop_s, end, link_travel[k]), cap_sq)
            for k, (time_s, stop_s, end, cap_sq) in enumerate(floats.tolist())
        ]

    @staticmethod
    def _check_follow(follow_time_s: float) -> None:
        if not (math.isfinite(follow_time_s) and follow_time_s >= 0.0):
            raise ValueError(f"follow_time_s must be finite and >= 0, got {follow_time_s!r}")

    def _check_s(self, s0: float) -> None:
        if not 0.0 <= s0 <= self.length_rad * (1.0 + 1e-12):
            raise ValueError(f"state.s_rad must be in [0, {self.length_rad:.6g}], got {s0!r}")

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
        self._check_follow(follow_time_s)
        self._check_s(state.s_rad)
        times, travel = self._stop_data(
            np.array([state.s_rad]), np.array([state.sdot_radps]), follow_time_s, keypoint_links
        )
        return StopData(times[0], travel[0])

    def stop_data_many(
        self,
        s_rad: FloatArray,
        sdot_radps: FloatArray,
        follow_time_s: float,
        keypoint_links: BoolArray,
    ) -> tuple[FloatArray, FloatArray]:
        """:meth:`stop_data` of N states (path points and speeds) in one call.

        Returns:
            (N, 11) times and (N, 11, 9) travels: each state's ``StopData`` fields.

        Raises:
            ValueError: On a negative follow time or a point off the path.
        """
        self._check_follow(follow_time_s)
        s0 = np.ascontiguousarray(s_rad, dtype=np.float64)
        sdot = np.ascontiguousarray(sdot_radps, dtype=np.float64)
        if s0.shape != sdot.shape or s0.ndim != 1:
            raise ValueError(f"s_rad and sdot_radps must be (N,), got {s0.shape}, {sdot.shape}")
        inside = (s0 >= 0.0) & (s0 <= self.length_rad * (1.0 + 1e-12))
        if not inside.all():
            self._check_s(float(s0[~inside][0]))
        return self._stop_data(s0, sdot, follow_time_s, keypoint_links)

    def _stop_data(
        self, s0: FloatArray, sdot: FloatArray, follow_time_s: float, keypoint_links: BoolArray
    ) -> tuple[FloatArray, FloatArray]:
        levels = self._levels
        times = np.empty((len(s0), len(levels)))
        travel = np.empty((len(s0), len(levels), keypoint_links.shape[0]))
        kernel.stop_data(
            self._arrays, s0, sdot, float(follow_time_s), levels, keypoint_links, times, travel
        )
        return times, travel

    def link_travel_m(self, s_from: float, s_to: float) -> FloatArray:
        """(L,) bound on each capsule surface's path while the path runs from s_from to s_to.

        Both may lie on the two-lap range [0, 2 * length]; the table's cells covering
        the interval are counted whole.
        """
        low, high = kernel.travel_rows(self._arrays, s_from, s_to)
        travel = self._arrays.travel
        return travel[high] - travel[low]


def _command_codes(commands: Iterable[SpeedCommand]) -> list[tuple[int, float]]:
    """Commands as the kernel's (code, value): a ``Regime``'s value and 0, or an override's."""
    return [
        (int(command), 0.0) if isinstance(command, Regime) else (kernel.OVERRIDE, float(command))
        for command in commands
    ]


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
