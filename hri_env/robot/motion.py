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

No simulator here: the same executor feeds PyBullet and the FRI client. Its control
step is compiled over N cells at once (:mod:`hri_env.robot.executor_kernel`):
:class:`ExecutorBatch` holds N executors' states as arrays, and :class:`SpeedExecutor`,
the one-robot executor, is its N = 1 case.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from hri_env.robot import executor_kernel as kernel
from hri_env.robot.command import Regime, SpeedCommand, parse_command
from hri_env.robot.path import PathTiming, acceleration_bounds
from hri_env.type_aliases import BoolArray, FloatArray, IntArray

_REGIMES = (Regime.STOP, Regime.REDUCED, Regime.FULL)
_PENDING_ROOM = 4
"""Pending commands a cell has room for at first (the room doubles when it fills)."""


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


def _code(command: SpeedCommand) -> tuple[int, float]:
    """A parsed command as the kernel's (code, override value)."""
    if isinstance(command, Regime):
        return int(command), 0.0
    return kernel.OVERRIDE, command


def _command(code: int, value: float) -> SpeedCommand:
    return value if code == kernel.OVERRIDE else _REGIMES[code]


def _path_arrays(
    timing: PathTiming, control_period_s: float, planning_time_s: float, passes: int, dwell: int
) -> kernel.PathArrays:
    """The kernel's constants of a timed path."""
    path = timing.path
    accel = timing.acceleration_limits_radps2.tolist()
    stop = timing.stop_acceleration_limits_radps2.tolist()
    starts = path.piece_starts_s
    ends = np.append(np.where(np.isin(starts[1:], path.rest_s), math.inf, starts[1:]), math.inf)
    tangents = path.tangents(starts).tolist()
    piece = np.column_stack(
        [
            starts,
            path.piece_curvatures,
            ends,
            [acceleration_bounds(u, None, 0.0, accel)[1] for u in tangents],
            [acceleration_bounds(u, None, 0.0, stop)[1] for u in tangents],
        ]
    )
    grid, full_sq, gain = timing.full.s_grid, timing.full.sdot_sq, timing.ee_gain
    gain_slope = (timing.ee_gain_arriving[1:] - gain[:-1]) / np.diff(grid)
    full_slope = np.diff(full_sq) / np.diff(grid)
    curves = np.stack([grid, full_sq, np.append(full_slope, 0.0), gain, np.append(gain_slope, 0.0)])
    scalars = [control_period_s, timing.reduced_fraction**2, path.length, passes, dwell]
    return kernel.PathArrays(
        scalars=np.array([*scalars, planning_time_s], dtype=np.float64),
        piece=np.ascontiguousarray(piece),
        piece_vectors=path.piece_frames(),
        rest=np.array(path.rest_s, dtype=np.float64),
        curves=np.ascontiguousarray(curves),
        limits=np.array([accel, stop], dtype=np.float64),
    )


class StepRecords(NamedTuple):
    """The states of :meth:`ExecutorBatch.run`, one per cell and control period.

    Attributes:
        fstate: (N, K, F) float state rows (columns: :mod:`~hri_env.robot.executor_kernel`).
        istate: (N, K, I) integer state rows.
        joints: (N, K, 2, nq) joint positions (rad) and velocities (rad/s).
    """

    fstate: FloatArray
    istate: IntArray
    joints: FloatArray


class ExecutorBatch:
    """N speed executors on one timed path, stepped together; each cell's state is a row.

    Args:
        timing: The path with its full and reduced profiles and the joint limits
            (motion limits for tracking a profile, stop limits for commanded changes).
        count: Number of cells N.
        control_period_s: Control period (0.005 in simulation, 0.001 for FRI).
        planning_time_s: t_calc, delay between a command and its effect.
        passes: Number of passes over the path; the path must be closed (end at
            its start) when > 1. After the last pass the robot rests at the end.
        dwell_s: Rest at every rest point after a pass's start (rounded up to whole
            control periods).

    Attributes:
        fstate, istate, vectors, pending: The state arrays (layout:
            :mod:`hri_env.robot.executor_kernel`); read them, never write them.

    Raises:
        ValueError: on a count below 1, a non-positive period, a negative planning time
            or dwell, passes < 1, or passes > 1 on an open path.
    """

    def __init__(
        self,
        timing: PathTiming,
        count: int,
        *,
        control_period_s: float = 0.005,
        planning_time_s: float = 0.02,
        passes: int = 1,
        dwell_s: float = 0.0,
    ) -> None:
        if isinstance(count, bool) or not isinstance(count, int) or count < 1:
            raise ValueError(f"count must be an integer >= 1, got {count!r}")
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
        self.count = count
        self.control_period_s = float(control_period_s)
        self.planning_time_s = float(planning_time_s)
        self.passes = passes
        self.dwell_steps = math.ceil(dwell_s / self.control_period_s - 1e-9)
        """Control periods of rest at each grasp."""
        self._arrays = _path_arrays(
            timing, self.control_period_s, self.planning_time_s, passes, self.dwell_steps
        )
        self.fstate = np.zeros((count, kernel.FLOAT_COLUMNS))
        self.istate = np.zeros((count, kernel.INT_COLUMNS), dtype=np.int64)
        self.vectors = np.zeros((count, 4, path.nq))
        self.pending = np.zeros((count, _PENDING_ROOM, 3))
        self._every_cell = np.ones(count, dtype=np.bool_)
        self._one_step = self._records(1)
        self.reset()
        # Compile (or load from the cache) every call now, with no cell moving: a
        # real-time loop (the FRI client's 1 ms step) must never wait on the compiler.
        idle = np.zeros(count, dtype=np.bool_)
        self.run(1, idle)
        none, no_value = np.zeros(0, dtype=np.int64), np.zeros(0)
        kernel.give(self._arrays, self.fstate, self.istate, self.pending, none, no_value)

    def reset(
        self,
        cells: Sequence[int] | IntArray | None = None,
        *,
        command: SpeedCommand | str = Regime.STOP,
        s_rad: float = 0.0,
        sdot_radps: float = 0.0,
    ) -> None:
        """Restart cells (all when None) at time 0 on the first pass, ``command`` in force.

        Args:
            cells: Indices of the cells to restart.
            command: The command in force from the start (no planning delay).
            s_rad: Starting point on the path, in [0, length].
            sdot_radps: Starting path speed, at most the full-speed profile there
                (e.g. ``timing.full.sdot_max(s_rad)`` to start cruising at full speed).

        Raises:
            ValueError: for an invalid command, a point off the path or a speed
                above the full-speed profile.
        """
        code, value = _code(parse_command(command))
        length = self.path.length
        if not (math.isfinite(s_rad) and 0.0 <= s_rad <= length):
            raise ValueError(f"s_rad must be in [0, {length:.6g}], got {s_rad}")
        if not (math.isfinite(sdot_radps) and sdot_radps >= 0.0):
            raise ValueError(f"sdot_radps must be >= 0, got {sdot_radps}")
        limit_sq = kernel.full_sq_at(self._arrays, s_rad)
        if sdot_radps * sdot_radps > limit_sq * (1.0 + 1e-9) + 1e-18:
            raise ValueError(
                f"sdot_radps {sdot_radps:.6g} exceeds the full-speed profile "
                f"{math.sqrt(limit_sq):.6g} rad/s at s = {s_rad:.6g}"
            )
        index = np.arange(self.count) if cells is None else np.asarray(cells, dtype=np.intp)
        count = len(index)
        kernel.reset(
            self._arrays,
            self.fstate,
            self.istate,
            self.vectors,
            index,
            np.full(count, code, dtype=np.int64),
            np.full(count, value),
            np.full(count, float(s_rad)),
            np.full(count, float(sdot_radps)),
        )

    def give(self, codes: IntArray, values: FloatArray) -> None:
        """Request each cell's command (a code and override value, as the kernel's).

        The command takes effect ``planning_time_s`` from the cell's now; a command equal
        to the latest requested is not queued again.

        Args:
            codes: (N,) int64: a ``Regime`` value, or ``executor_kernel.OVERRIDE``.
            values: (N,) float64: the override where the code is ``OVERRIDE``.

        Raises:
            ValueError: On arrays of another shape or dtype, or an unknown code.
        """
        count = self.count
        if codes.shape != (count,) or codes.dtype != np.int64:
            raise ValueError(f"codes must be ({count},) int64, got {codes.shape} {codes.dtype}")
        if values.shape != (count,) or values.dtype != np.float64:
            raise ValueError(
                f"values must be ({count},) float64, got {values.shape} {values.dtype}"
            )
        if ((codes < 0) | (codes > kernel.OVERRIDE)).any():
            raise ValueError(f"codes must be in 0..{kernel.OVERRIDE}, got {codes}")
        self._queue(codes, values)

    def _queue(self, codes: IntArray, values: FloatArray) -> None:
        """:meth:`give` without its checks (for codes made here, from parsed commands)."""
        if (self.istate[:, kernel.PENDING] >= self.pending.shape[1]).any():
            grown = np.zeros((self.count, 2 * self.pending.shape[1], 3))
            grown[:, : self.pending.shape[1]] = self.pending
            self.pending = grown
        kernel.give(self._arrays, self.fstate, self.istate, self.pending, codes, values)

    def step(self, active: BoolArray | None = None) -> None:
        """Advance the active cells (all when None) one control period."""
        self.run(1, active, into=self._one_step)

    def run(
        self, steps: int, active: BoolArray | None = None, *, into: StepRecords | None = None
    ) -> StepRecords:
        """Advance the active cells (all when None) ``steps`` control periods.

        Args:
            steps: Control periods.
            active: (N,) which cells move.
            into: Records of ``steps`` periods to fill (new ones when None).

        Returns:
            The state after each period (rows of inactive cells are left as they were).
        """
        cells = self._every_cell if active is None else active
        records = self._records(steps) if into is None else into
        kernel.run(
            self._arrays,
            self.fstate,
            self.istate,
            self.vectors,
            self.pending,
            cells,
            records.fstate,
            records.istate,
            records.joints,
        )
        return records

    def _records(self, steps: int) -> StepRecords:
        return StepRecords(
            np.zeros((self.count, steps, kernel.FLOAT_COLUMNS)),
            np.zeros((self.count, steps, kernel.INT_COLUMNS), dtype=np.int64),
            np.zeros((self.count, steps, 2, self.path.nq)),
        )

    def copy(self) -> ExecutorBatch:
        """An independent copy in the same state (the path's constants shared)."""
        twin = copy.copy(self)
        for name in ("fstate", "istate", "vectors", "pending"):
            setattr(twin, name, getattr(self, name).copy())
        return twin

    @property
    def finished(self) -> BoolArray:
        """(N,) whether each cell's last pass is complete (at rest at the end of the path)."""
        return self.istate[:, kernel.FINISHED] != 0


class SpeedExecutor:
    """Follows a timed joint path at the commanded speed, one control period per step.

    The N = 1 case of :class:`ExecutorBatch` (the same compiled step), with each state
    as a :class:`JointState`.

    Args:
        timing: The timed path, as :class:`ExecutorBatch`'s.
        control_period_s: Control period (0.005 in simulation, 0.001 for FRI).
        planning_time_s: t_calc, delay between a command and its effect.
        passes: Number of passes over the path (:class:`ExecutorBatch`).
        dwell_s: Rest at every rest point after a pass's start (:class:`ExecutorBatch`).

    Raises:
        ValueError: As :class:`ExecutorBatch`.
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
        self._batch = batch = ExecutorBatch(
            timing,
            1,
            control_period_s=control_period_s,
            planning_time_s=planning_time_s,
            passes=passes,
            dwell_s=dwell_s,
        )
        self.timing = timing
        self.path = batch.path
        self.control_period_s = batch.control_period_s
        self.planning_time_s = batch.planning_time_s
        self.passes = passes
        self.dwell_steps = batch.dwell_steps
        """Control periods of rest at each grasp."""
        self._code = np.zeros(1, dtype=np.int64)
        self._value = np.zeros(1)
        self._requested = _code(Regime.STOP)  # ExecutorBatch starts stopped
        self._read()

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
            s_rad: Starting point on the path (:meth:`ExecutorBatch.reset`).
            sdot_radps: Starting path speed (:meth:`ExecutorBatch.reset`).

        Raises:
            ValueError: As :meth:`ExecutorBatch.reset`.
        """
        self._batch.reset(command=command, s_rad=s_rad, sdot_radps=sdot_radps)
        self._requested = _code(parse_command(command))
        return self._read()

    @property
    def state(self) -> JointState:
        """The state after the latest step (or the reset)."""
        return self._state

    def clone(self) -> SpeedExecutor:
        """An independent copy in the same state (for what-if rollouts, e.g. a stop now)."""
        twin = copy.copy(self)
        twin._batch = self._batch.copy()
        twin._code, twin._value = self._code.copy(), self._value.copy()
        return twin

    @property
    def command(self) -> SpeedCommand:
        """The command in force now (pending ones not included)."""
        return self._state.command

    @property
    def stopped_since_s(self) -> float | None:
        """Exact time the path speed reached zero (between steps), None while moving."""
        since = float(self._batch.fstate[0, kernel.STOPPED_SINCE])
        return None if math.isnan(since) else since

    @property
    def finished(self) -> bool:
        """Whether the last pass is complete (at rest at the end of the path)."""
        return self._finished

    @property
    def dwelling(self) -> bool:
        """Whether the robot rests at a grasp now (the gripper at work)."""
        return self._dwelling

    def set_command(self, command: SpeedCommand | str) -> None:
        """Request a new regime or override; it takes effect ``planning_time_s`` from now.

        Raises:
            ValueError: for an invalid command (see :func:`parse_command`).
        """
        requested = _code(parse_command(command))
        if requested == self._requested:
            return  # the latest requested (or, none pending, in force): not queued again
        self._requested = requested
        self._code[0], self._value[0] = requested
        self._batch._queue(self._code, self._value)  # valid by construction

    def step(self) -> JointState:
        """Advance one control period and return the new state."""
        self._batch.step()
        return self._read()

    def run(self, steps: int) -> list[JointState]:
        """Advance ``steps`` control periods in one call; the state after each."""
        pending = self._pending()
        records = self._batch.run(steps)
        floats, ints = records.fstate[0].tolist(), records.istate[0].tolist()
        joints = records.joints[0]
        dt = self.control_period_s
        states = [
            JointState(
                t_s=i[kernel.STEP] * dt,
                q_rad=joints[k, 0],
                qdot_radps=joints[k, 1],
                s_rad=f[kernel.S],
                sdot_radps=f[kernel.SDOT],
                ee_speed_mps=f[kernel.EE_SPEED],
                speed_fraction=f[kernel.FRACTION],
                pass_index=i[kernel.PASS],
                command=_command(i[kernel.CODE], f[kernel.VALUE]),
                pending=pending[len(pending) - i[kernel.PENDING] :] if i[kernel.PENDING] else (),
            )
            for k, (f, i) in enumerate(zip(floats, ints, strict=True))
        ]
        if states:
            last = ints[-1]
            self._finished = last[kernel.FINISHED] != 0
            self._dwelling = last[kernel.DWELL_LEFT] > 0
            self._state = states[-1]
        return states

    def run_until(self, t_s: float) -> list[JointState]:
        """Step while the clock is more than half a period short of ``t_s``; each state.

        A frame of a simulation whose frame clock is not on the control grid ends at the
        control instant nearest its tick.
        """
        dt = self.control_period_s
        now = int(self._batch.istate[0, kernel.STEP])
        steps = 0
        while (now + steps) * dt < t_s - 0.5 * dt:
            steps += 1
        return self.run(steps)

    def _pending(self) -> tuple[SpeedCommand, ...]:
        batch = self._batch
        count = int(batch.istate[0, kernel.PENDING])
        rows = batch.pending[0, :count].tolist()
        return tuple(_command(int(code), value) for _, code, value in rows)

    def _read(self) -> JointState:
        """The batch's one cell as a :class:`JointState`."""
        batch = self._batch
        f = batch.fstate[0].tolist()
        i = batch.istate[0].tolist()
        vectors = batch.vectors[0]
        self._finished = i[kernel.FINISHED] != 0
        self._dwelling = i[kernel.DWELL_LEFT] > 0
        self._state = JointState(
            t_s=i[kernel.STEP] * self.control_period_s,
            q_rad=vectors[kernel.Q].copy(),
            qdot_radps=vectors[kernel.QDOT].copy(),
            s_rad=f[kernel.S],
            sdot_radps=f[kernel.SDOT],
            ee_speed_mps=f[kernel.EE_SPEED],
            speed_fraction=f[kernel.FRACTION],
            pass_index=i[kernel.PASS],
            command=_command(i[kernel.CODE], f[kernel.VALUE]),
            pending=self._pending() if i[kernel.PENDING] else (),
        )
        return self._state
