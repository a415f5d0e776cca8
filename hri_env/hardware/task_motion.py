"""The task's pick-and-place cycles as the FRI client's motion source.

From the task's home pose the executor runs the task's cycles (one pass per
cycle, dwelling at the grasps), exactly as in simulation. Synchronised anywhere
else (after a controller restart left the robot mid-path) it holds: a deployed
task resumes only from home, by a person's decision.
"""

from __future__ import annotations

import numpy as np

from hri_env.cell import CellSpec
from hri_env.hardware.fri.motion import ExecutorMotion, excursion_planner
from hri_env.robot.command import Regime, SpeedCommand
from hri_env.robot.model import RobotModel
from hri_env.robot.path import PathTiming
from hri_env.robot.task import PickPlaceTask

HOME_TOLERANCE_RAD = 1e-6
"""Largest joint difference from the home pose at which the task may start."""


class TaskMotion(ExecutorMotion):
    """The task's cycles from home; a hold anywhere else.

    Args:
        task: The pick-and-place task (its path, cycles and grasp dwell).
        model: The robot.
        cell: The cell (speeds and limits of the hold path).
        command: The initial speed command.
        planning_time_s: The executor's t_calc.
    """

    def __init__(
        self,
        task: PickPlaceTask,
        model: RobotModel,
        cell: CellSpec,
        *,
        command: SpeedCommand | str = Regime.STOP,
        planning_time_s: float = 0.02,
    ) -> None:
        self.task = task
        self.home_rad = task.path.positions(0.0)
        self.off_task = False
        self._hold = excursion_planner(model, cell, 1, 0.01)
        super().__init__(
            self._plan,
            command=command,
            planning_time_s=planning_time_s,
            passes=task.cycles,
            dwell_s=task.grasp_dwell_s,
        )

    def _plan(self, start_rad: np.ndarray) -> PathTiming:
        self.off_task = float(np.max(np.abs(start_rad - self.home_rad))) > HOME_TOLERANCE_RAD
        return self._hold(start_rad) if self.off_task else self.task.timing

    def sync(self, start_rad: np.ndarray, sample_time_s: float, *, stopped: bool) -> None:
        """Plan from ``start_rad``: the task from home, else held."""
        super().sync(start_rad, sample_time_s, stopped=stopped)
        if self.off_task:
            super().stop()

    def set_command(self, command: SpeedCommand | str) -> None:
        """Follow a policy's command (off the task: hold)."""
        if self.off_task:
            return
        super().set_command(command)

    def release(self) -> None:
        """Resume after a stop (off the task: hold)."""
        if not self.off_task:
            super().release()

    @property
    def finished(self) -> bool:
        """Whether every cycle is done."""
        executor = self._executor
        return executor is not None and not self.off_task and executor.finished
