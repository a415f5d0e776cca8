"""Where the FRI client's joint positions come from: the project's SpeedExecutor.

A motion is planned from the position the client synchronised to (the
measured position the controller holds the robot at) and then stepped once
per FRI sample time. Its speed follows a :data:`~hri_env.robot.command.SpeedCommand`
(a policy's regime or override); :meth:`ExecutorMotion.stop` is the
category-2 stop along the path, after which the executor holds.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from hri_env.cell.spec import CellSpec
from hri_env.robot.command import Regime, SpeedCommand
from hri_env.robot.model import RobotModel
from hri_env.robot.motion import JointState, SpeedExecutor, parse_command
from hri_env.robot.path import JointPath, PathTiming

Planner = Callable[[np.ndarray], PathTiming]
"""Start position (nq,) -> a timed path that starts there."""

EXCURSION_PASSES = 1_000_000
"""Passes of an excursion path: it repeats for as long as any session lasts."""

_LIMIT_MARGIN_RAD = 0.05


def excursion_planner(
    model: RobotModel, cell: CellSpec, joint: int, amplitude_rad: float
) -> Planner:
    """A planner for out-and-back moves of one joint from wherever the robot is.

    The path runs from the start, ``amplitude_rad`` along joint ``joint`` (1-based;
    clipped to ``_LIMIT_MARGIN_RAD`` inside the position limits), and back, at the
    cell's speeds and acceleration limits.

    Raises:
        ValueError: for a joint out of range or a zero amplitude.
    """
    if not 1 <= joint <= model.nq:
        raise ValueError(f"joint must be in 1..{model.nq}, got {joint}")
    if not (np.isfinite(amplitude_rad) and amplitude_rad != 0.0):
        raise ValueError(f"amplitude_rad must be finite and non-zero, got {amplitude_rad}")
    robot = cell.robot
    lower = model.lower_limits_rad + _LIMIT_MARGIN_RAD
    upper = model.upper_limits_rad - _LIMIT_MARGIN_RAD

    def plan(start_rad: np.ndarray) -> PathTiming:
        start = np.asarray(start_rad, dtype=np.float64)
        target = start.copy()
        index = joint - 1
        target[index] = np.clip(start[index] + amplitude_rad, lower[index], upper[index])
        if abs(target[index] - start[index]) < 1e-3:  # at the limit: go the other way
            target[index] = np.clip(start[index] - amplitude_rad, lower[index], upper[index])
        return PathTiming(
            JointPath([start, target, start], rest_indices=(1,)),
            model.ee_linear_jacobian,
            velocity_limits_radps=model.velocity_limits_radps,
            acceleration_limits_radps2=robot.motion_acceleration_limit_radps2,
            full_speed_mps=robot.full_speed_mps,
            reduced_speed_mps=robot.reduced_speed_mps,
            stop_acceleration_limits_radps2=robot.joint_acceleration_limit_radps2,
        )

    return plan


class ExecutorMotion:
    """Joint positions from a :class:`~hri_env.robot.motion.SpeedExecutor`, one per sample.

    Args:
        planner: Plans the path from the synchronised position.
        command: The speed command to follow (``Regime.STOP`` holds the start).
        planning_time_s: The executor's t_calc.
        passes: Passes over the (closed) path.
        dwell_s: Rest at each rest point of the path (the task's grasp dwell).
    """

    def __init__(
        self,
        planner: Planner,
        *,
        command: SpeedCommand | str = Regime.FULL,
        planning_time_s: float = 0.02,
        passes: int = EXCURSION_PASSES,
        dwell_s: float = 0.0,
    ) -> None:
        self._planner = planner
        self._command = parse_command(command)
        self._planning_time_s = planning_time_s
        self._passes = passes
        self._dwell_s = dwell_s
        self._executor: SpeedExecutor | None = None
        self._stopping = False
        self.start_rad: np.ndarray | None = None

    def sync(self, start_rad: np.ndarray, sample_time_s: float, *, stopped: bool) -> None:
        """Plan from ``start_rad`` for an executor stepped every ``sample_time_s``.

        Args:
            start_rad: The measured position the controller holds the robot at.
            sample_time_s: FRI sample time (send period x receive multiplier).
            stopped: Start held (a latched anomaly) instead of following the command.
        """
        timing = self._planner(np.array(start_rad, dtype=np.float64))
        self._executor = SpeedExecutor(
            timing,
            control_period_s=sample_time_s,
            planning_time_s=self._planning_time_s,
            passes=self._passes,
            dwell_s=self._dwell_s,
        )
        self._stopping = stopped
        self._executor.reset(command=Regime.STOP if stopped else self._command)
        self.start_rad = timing.path.positions(0.0)

    @property
    def synced(self) -> bool:
        """Whether a path is planned."""
        return self._executor is not None

    @property
    def state(self) -> JointState | None:
        """The executor's latest state."""
        return None if self._executor is None else self._executor.state

    def next_position(self) -> np.ndarray:
        """The next joint position, one sample on."""
        if self._executor is None:
            raise RuntimeError("sync() the motion before stepping it")
        return self._executor.step().q_rad

    def set_command(self, command: SpeedCommand | str) -> None:
        """Follow another regime or override (ignored while stopping for an anomaly)."""
        self._command = parse_command(command)
        if self._executor is not None and not self._stopping:
            self._executor.set_command(self._command)

    def stop(self) -> None:
        """Category-2 stop along the path, then hold (before the first step: hold at once)."""
        self._stopping = True
        executor = self._executor
        if executor is None:
            return
        state = executor.state
        if state.t_s == 0.0 and state.sdot_radps == 0.0:  # never stepped: it rests at the start
            executor.reset(command=Regime.STOP)
        else:
            executor.set_command(Regime.STOP)

    def release(self) -> None:
        """Follow the command again after a stop."""
        self._stopping = False
        if self._executor is not None:
            self._executor.set_command(self._command)

    def invalidate(self) -> None:
        """Forget the plan (the controller took the robot): sync again before commanding."""
        self._executor = None
        self.start_rad = None
