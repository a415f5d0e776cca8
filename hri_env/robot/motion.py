"""The speed-override executor: follows the joint path at a commanded regime or override.

The executor's state is the path parameter ``s`` and the path speed ``sdot``;
joint positions are always ``q(s)``, so every stop and speed change stays on the
planned path. Each control period it picks one constant path acceleration
``sddot``. The target path speed of a command:

- ``Regime.FULL``: ``sdot_full(s)``; an override ``u`` in [0, 1]: ``u * sdot_full(s)``
  (the full trajectory time-scaled by ``u``); ``Regime.REDUCED``: the override
  ``timing.reduced_fraction`` (0.42 on the paper cell), exactly; ``Regime.STOP``: 0.

At each rest point after the start of a pass (the grasps) the robot dwells
``dwell_s`` from its arrival (the gripper closing or opening) whatever the command,
then goes on when its command lets it.

Two sets of joint limits (see :class:`~hri_env.robot.path.PathTiming`):

- Tracking: on its target profile the executor follows it, into rest points too,
  within the motion acceleration limits the profiles were planned with, landing
  on the profile at the end of every period.
- A commanded change of speed (a new target below or above the current speed)
  runs at the stop limits: the path speed changes at the rate that puts the
  tightest joint's tangential acceleration at its stop limit,
  ``min_j a_stop_j / |dq_j/ds|``. On a straight segment the joint velocities
  ramp linearly together and a ``Regime.STOP`` is the category-2 stop:
  ``t_stop = max_j |qdot_j| / a_stop_j``. Slowing down and speeding up after a
  release use the same bounded rate until the target profile is met; then the
  executor tracks it.
- While slowing down the speed never exceeds the profile the robot was on (its
  envelope): where that profile brakes into a rest point faster than the stop
  rate, the robot follows it, within the motion limits, so it always comes to
  rest there.

Commands take effect ``planning_time_s`` after they are given: the trajectory
in force continues unchanged for ``t_calc`` and the new plan starts from the
state at the first control instant ``>= t_now + t_calc``.

No simulator here: the same executor feeds PyBullet and the FRI client.
"""

from __future__ import annotations

import copy
import math
from bisect import bisect_right
from collections import deque
from typing import NamedTuple

import numpy as np

from hri_env.robot.command import Regime, SpeedCommand, parse_command
from hri_env.robot.path import PathTiming, SpeedProfile, acceleration_bounds
from hri_env.type_aliases import FloatArray

_SNAP_RAD = 1e-12
_TIME_TOL_S = 1e-9
_ON_PROFILE_REL = 1e-6
"""Relative tolerance on sdot^2 within which the executor counts as on a profile."""
_ON_PROFILE_ABS = 1e-18


class JointState(NamedTuple):
    """The executor's state at the end of a control period (a NamedTuple: cheap to build).

    Attributes:
        t_s: Time since reset.
        q_rad: Joint positions q(s).
        qdot_radps: Joint velocities dq/ds * sdot.
        s_rad: Path parameter (joint-space arc length) within the current pass.
        sdot_radps: Path speed.
        ee_speed_mps: End-effector speed |J_v dq/ds| * sdot.
        speed_fraction: Path speed over the full-speed profile here, in [0, 1].
        pass_index: Index of the current pass over the path (0-based).
        command: The command in force during the period that ended at ``t_s``.
        pending: Commands given but not yet in force (they take effect within the
            planning time), oldest first.
    """

    t_s: float
    q_rad: FloatArray
    qdot_radps: FloatArray
    s_rad: float
    sdot_radps: float
    ee_speed_mps: float
    speed_fraction: float
    pass_index: int
    command: SpeedCommand = Regime.STOP
    pending: tuple[SpeedCommand, ...] = ()


class _Curve:
    """sdot^2 of a profile as Python lists, for scalar interpolation without numpy."""

    def __init__(self, profile: SpeedProfile) -> None:
        grid = profile.s_grid
        self.x: list[float] = profile.sdot_sq.tolist()
        self.slope: list[float] = (np.diff(profile.sdot_sq) / np.diff(grid)).tolist()
        self.grid: list[float] = grid.tolist()
        self.last = len(self.grid) - 2

    def at(self, s: float) -> float:
        i = min(max(bisect_right(self.grid, s) - 1, 0), self.last)
        return self.x[i] + self.slope[i] * (s - self.grid[i])


class SpeedExecutor:
    """Follows a timed joint path at the commanded speed, one control period per step.

    Args:
        timing: The path with its full and reduced profiles and the joint limits
            (motion limits for tracking a profile, stop limits for commanded changes).
        control_period_s: Control period (0.005 in simulation, 0.001 for FRI).
        planning_time_s: t_calc, delay between a command and its effect.
        passes: Number of passes over the path; the path must be closed (end at
            its start) when > 1. After the last pass the robot rests at the end.
        dwell_s: Rest at every rest point after a pass's start (rounded up to whole
            control periods).

    Raises:
        ValueError: on a non-positive period, a negative planning time or dwell,
            passes < 1, or passes > 1 on an open path.
    """

    def __init__(
        self,
        timing: PathTiming,
        *,
        control_period_s: float = 0.005,
        planning_time_s: float = 0.02,
        passes: int = 1,
        dwell_s: float = 0.0,
    ) -> None:
        if not (math.isfinite(dwell_s) and dwell_s >= 0.0):
            raise ValueError(f"dwell_s must be >= 0, got {dwell_s}")
        if not (math.isfinite(control_period_s) and control_period_s > 0.0):
            raise ValueError(f"control_period_s must be > 0, got {control_period_s}")
        if not (math.isfinite(planning_time_s) and planning_time_s >= 0.0):
            raise ValueError(f"planning_time_s must be >= 0, got {planning_time_s}")
        if isinstance(passes, bool) or not isinstance(passes, int) or passes < 1:
            raise ValueError(f"passes must be an integer >= 1, got {passes!r}")
        path = timing.path
        if passes > 1 and not np.allclose(path.positions(0.0), path.positions(path.length)):
            raise ValueError("passes > 1 needs a closed path (last waypoint equal to the first)")
        self.timing = timing
        self.path = path
        self.control_period_s = float(control_period_s)
        self.planning_time_s = float(planning_time_s)
        self.passes = passes
        self.dwell_steps = math.ceil(dwell_s / self.control_period_s - 1e-9)
        """Control periods of rest at each grasp."""
        self._accel: list[float] = timing.acceleration_limits_radps2.tolist()
        self._stop: list[float] = timing.stop_acceleration_limits_radps2.tolist()
        self._full = _Curve(timing.full)
        self._reduced_sq = timing.reduced_fraction**2
        gain = timing.ee_gain
        cell_slope = (timing.ee_gain_arriving[1:] - gain[:-1]) / np.diff(timing.s_grid)
        self._gain: list[float] = gain.tolist()
        self._gain_slope: list[float] = cell_slope.tolist()
        self._rest: list[float] = path.rest_s.tolist()
        self._piece_start: list[float] = path.piece_starts_s.tolist()
        ends = path.piece_starts_s[1:]
        self._piece_end: list[float] = [
            *np.where(np.isin(ends, path.rest_s), math.inf, ends).tolist(),
            math.inf,
        ]
        """End of each piece where the path runs on into the next one (inf at rest points)."""
        starts = path.tangents(path.piece_starts_s).tolist()
        self._straight_bound: list[float] = [
            acceleration_bounds(u, None, 0.0, self._accel)[1] for u in starts
        ]
        self._straight_stop_rate: list[float] = [
            acceleration_bounds(u, None, 0.0, self._stop)[1] for u in starts
        ]
        self.reset()

    def reset(
        self,
        *,
        command: SpeedCommand | str = Regime.STOP,
        s_rad: float = 0.0,
        sdot_radps: float = 0.0,
    ) -> JointState:
        """Restart at time 0 on the first pass, with ``command`` in force at once.

        Args:
            command: The command in force from the start (no planning delay).
            s_rad: Starting point on the path, in [0, length].
            sdot_radps: Starting path speed, at most the full-speed profile there
                (e.g. ``timing.full.sdot_max(s_rad)`` to start cruising at full speed).

        Raises:
            ValueError: for an invalid command, a point off the path or a speed
                above the full-speed profile.
        """
        parsed = parse_command(command)
        length = self.path.length
        if not (math.isfinite(s_rad) and 0.0 <= s_rad <= length):
            raise ValueError(f"s_rad must be in [0, {length:.6g}], got {s_rad}")
        limit_sq = self._full.at(s_rad)
        if not (math.isfinite(sdot_radps) and sdot_radps >= 0.0):
            raise ValueError(f"sdot_radps must be >= 0, got {sdot_radps}")
        if sdot_radps * sdot_radps > limit_sq * (1.0 + 1e-9) + 1e-18:
            raise ValueError(
                f"sdot_radps {sdot_radps:.6g} exceeds the full-speed profile "
                f"{math.sqrt(limit_sq):.6g} rad/s at s = {s_rad:.6g}"
            )
        self._step_index = 0
        self._s = float(s_rad)
        self._sdot = float(sdot_radps)
        self._pass = 0
        self._dwell_left = 0
        self._pending: deque[tuple[float, SpeedCommand]] = deque()
        self._envelope = (self._full, 1.0)
        self._apply(parsed)
        self._stopped_since_s: float | None = 0.0 if sdot_radps == 0.0 else None
        self._evaluate()
        return self._state

    @property
    def state(self) -> JointState:
        """The state after the latest step (or the reset)."""
        return self._state

    def clone(self) -> SpeedExecutor:
        """An independent copy in the same state (for what-if rollouts, e.g. a stop now)."""
        twin = copy.copy(self)
        twin._pending = deque(self._pending)
        return twin

    @property
    def command(self) -> SpeedCommand:
        """The command in force now (pending ones not included)."""
        return self._command

    @property
    def stopped_since_s(self) -> float | None:
        """Exact time the path speed reached zero (between steps), None while moving."""
        return self._stopped_since_s

    @property
    def finished(self) -> bool:
        """Whether the last pass is complete (at rest at the end of the path)."""
        return (
            self._pass == self.passes - 1
            and self._s >= self.path.length
            and self._sdot == 0.0
            and self._dwell_left == 0
        )

    @property
    def dwelling(self) -> bool:
        """Whether the robot rests at a grasp now (the gripper at work)."""
        return self._dwell_left > 0

    def set_command(self, command: SpeedCommand | str) -> None:
        """Request a new regime or override; it takes effect ``planning_time_s`` from now.

        Raises:
            ValueError: for an invalid command (see :func:`parse_command`).
        """
        parsed = parse_command(command)
        last = self._pending[-1][1] if self._pending else self._command
        if parsed == last and type(parsed) is type(last):
            return
        self._pending.append((self._state.t_s + self.planning_time_s, parsed))

    def _apply(self, command: SpeedCommand) -> None:
        """Make ``command`` the one in force; a change of speed starts unless already on it."""
        self._command = command
        self._curve = self._full
        if isinstance(command, Regime):
            scale = {Regime.STOP: 0.0, Regime.REDUCED: self._reduced_sq, Regime.FULL: 1.0}
            self._scale_sq = scale[command]
        else:
            self._scale_sq = command * command
        target = self._target(self._s)
        v_sq = self._sdot * self._sdot
        self._tracking = abs(v_sq - target) <= _ON_PROFILE_REL * target + _ON_PROFILE_ABS
        if v_sq <= target + _ON_PROFILE_REL * target + _ON_PROFILE_ABS:
            self._envelope = (self._curve, self._scale_sq)

    def _target(self, s: float) -> float:
        return self._scale_sq * self._curve.at(s)

    def step(self) -> JointState:
        """Advance one control period and return the new state."""
        dt = self.control_period_s
        t_now = self._step_index * dt
        while self._pending and self._pending[0][0] <= t_now + _TIME_TOL_S:
            self._apply(self._pending.popleft()[1])
        self._step_index += 1
        if self._dwell_left:
            self._dwell_left -= 1
            if not self._dwell_left and self._s >= self.path.length:
                self._at_end()
            self._evaluate()
            return self._state
        s, v = self._s, self._sdot
        rest_index = bisect_right(self._rest, s)
        if rest_index == len(self._rest):
            self._at_end()
            self._evaluate()
            return self._state
        s_rest = self._rest[rest_index]
        arc = self._arc
        if arc is None:
            high = self._straight_bound[self._piece]
            low = -high
        else:
            low, high = acceleration_bounds(arc[0], arc[1], v * v, self._accel)
        boundary = self._piece_end[self._piece]
        if s + v * dt + 0.5 * high * dt * dt > boundary:
            low_next, high_next = self._bounds_at_start(self._piece + 1, v)
            low, high = max(low, low_next), min(high, high_next)
        if self._tracking:
            accel = self._choose_acceleration(
                self._curve, self._scale_sq, s, v, s_rest - s, low, high, dt
            )
        else:
            accel = self._change_speed(s, v, s_rest - s, low, high, dt)
        if arc is not None:
            v_end = max(v + accel * dt, 0.0)
            low_end, high_end = acceleration_bounds(arc[0], arc[1], v_end * v_end, self._accel)
            accel = min(max(accel, low_end), high_end)
        v_next = v + accel * dt
        if v_next <= 0.0 < v or (v == 0.0 and accel <= 0.0):
            duration = v / -accel if accel < 0.0 else 0.0
            ds = 0.5 * v * duration
            v_next = 0.0
            if v > 0.0:
                self._stopped_since_s = t_now + duration
        else:
            ds = 0.5 * (v + v_next) * dt
            self._stopped_since_s = None
        s += ds
        if s >= s_rest - _SNAP_RAD:
            s = s_rest
            if v_next > 0.0:
                self._stopped_since_s = t_now + dt
            v_next = 0.0
            self._dwell_left = self.dwell_steps
        self._s, self._sdot = s, v_next
        if not self._tracking:
            target = self._target(s)
            landed = abs(v_next * v_next - target) <= _ON_PROFILE_REL * target + _ON_PROFILE_ABS
            self._tracking = landed
        if s >= self.path.length and not self._dwell_left:
            self._at_end()
        self._evaluate()
        return self._state

    def _change_speed(
        self, s: float, v: float, gap: float, low: float, high: float, dt: float
    ) -> float:
        """Path acceleration of a commanded speed change, at the stop limits.

        Below the target the speed rises at the stop rate until it lands on the
        target. Above it the speed falls at the stop rate, but lands on the target
        rather than pass below it, and follows the envelope (within the motion
        bounds ``low``, ``high``) rather than rise above it.
        """
        arc = self._arc
        if arc is None:
            rate = self._straight_stop_rate[self._piece]
        else:
            rate = acceleration_bounds(arc[0], None, 0.0, self._stop)[1]
        curve, scale_sq = self._curve, self._scale_sq
        target = scale_sq * curve.at(s)
        if v * v <= target + _ON_PROFILE_REL * target + _ON_PROFILE_ABS:
            self._envelope = (curve, scale_sq)
            return self._choose_acceleration(curve, scale_sq, s, v, gap, low, min(high, rate), dt)
        accel = max(-rate, low)
        v_end = v + accel * dt
        if v_end > 0.0:
            s_end = s + 0.5 * (v + v_end) * dt
        else:
            v_end = 0.0
            s_end = s + 0.5 * v * v / -accel
        s_end = min(s_end, s + gap)
        if v_end * v_end < scale_sq * curve.at(s_end):
            return self._choose_acceleration(curve, scale_sq, s, v, gap, accel, high, dt)
        envelope, envelope_sq = self._envelope
        if v_end * v_end > envelope_sq * envelope.at(s_end):
            return self._choose_acceleration(envelope, envelope_sq, s, v, gap, low, accel, dt)
        return accel

    def _bounds_at_start(self, piece: int, v: float) -> tuple[float, float]:
        """Acceleration bounds at the start of ``piece`` (a step that crosses into it)."""
        _, tangent, curvature = self.path.point(self._piece_start[piece], piece)
        bend = None if curvature is None else curvature.tolist()
        return acceleration_bounds(tangent.tolist(), bend, v * v, self._accel)

    @staticmethod
    def _choose_acceleration(
        curve: _Curve,
        scale_sq: float,
        s: float,
        v: float,
        gap: float,
        low: float,
        high: float,
        dt: float,
    ) -> float:
        """Constant path acceleration in [low, high] over the period that lands on a profile.

        The profile is ``scale_sq * curve`` (sdot^2), taken as linear between ``s``
        and a look-ahead point; the look-ahead is moved to the predicted landing
        point twice so that a kink of the profile inside the period is landed on
        exactly.
        """
        x0 = scale_sq * curve.at(s)
        reach = min(v * dt + 0.5 * high * dt * dt, gap)
        w = v + high * dt
        for _ in range(3):
            if reach <= _SNAP_RAD:
                break
            slope = (scale_sq * curve.at(s + reach) - x0) / reach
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

    def _at_end(self) -> None:
        if self._pass < self.passes - 1:
            self._pass += 1
            self._s = 0.0

    def _evaluate(self) -> None:
        s, v = self._s, self._sdot
        self._piece = piece = self.path.piece_index(s)
        q, self._tangent, curvature = self.path.point(s, piece)
        self._arc = None if curvature is None else (self._tangent.tolist(), curvature.tolist())
        full = self._full
        i = min(max(bisect_right(full.grid, s) - 1, 0), full.last)
        offset = s - full.grid[i]
        full_sq = full.x[i] + full.slope[i] * offset
        gain = self._gain[i] + self._gain_slope[i] * offset
        fraction = min(v / math.sqrt(full_sq), 1.0) if full_sq > 0.0 else 0.0
        self._state = JointState(
            t_s=self._step_index * self.control_period_s,
            q_rad=q,
            qdot_radps=self._tangent * v,
            s_rad=s,
            sdot_radps=v,
            ee_speed_mps=gain * v,
            speed_fraction=fraction,
            pass_index=self._pass,
            command=self._command,
            pending=tuple(command for _, command in self._pending) if self._pending else (),
        )
