"""The mock pick-and-place task: waypoints by IK, the joint path, its profiles, cycle counting.

One cycle visits both objects and comes back (A -> B -> A), so the path is
closed and cycles chain without a seam::

    0 grasp A (rest) -> 1 above A -> 2 above B -> 3 grasp B (rest)
      -> 4 above B -> 5 above A -> 6 grasp A (rest, = waypoint 0)

"Grasp" is the flange ``grasp_clearance_m`` above the object centre (no
gripper), pointing down and turned to face the object from the base (its yaw
follows the object's azimuth); "above" is ``approach_height_m`` higher. The robot
rests at each grasp (the motion reverses there); the corners above the objects
are blended. Progress is measured along the path parameter s (joint-space arc
length), so reward can be spread evenly along the motion.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from hri_env.robot.model import FLANGE_DOWN_ROTATION, READY_CONFIGURATION_RAD, RobotModel
from hri_env.robot.motion import JointState, SpeedExecutor
from hri_env.robot.path import JointPath, PathTiming
from hri_env.robot.stop_data import check_stop_data
from hri_env.type_aliases import FloatArray

if TYPE_CHECKING:
    from hri_env.cell import CellSpec

WAYPOINT_NAMES: tuple[str, ...] = (
    "grasp_a",
    "above_a",
    "above_b",
    "grasp_b",
    "above_b",
    "above_a",
    "grasp_a",
)
"""The waypoints of one cycle, in order."""

REST_WAYPOINTS: tuple[int, ...] = (0, 3, 6)
"""Indices of the waypoints where the robot comes to rest (the grasps)."""


class PickPlaceTask:
    """Pick-and-place between two objects, repeated for a number of cycles.

    Args:
        model: The robot model (IK, EE Jacobian, joint velocity limits).
        object_positions_m: (2, 3) centres of object A and object B.
        full_speed_mps: EE speed limit at full speed.
        reduced_speed_mps: EE speed limit at reduced speed.
        joint_acceleration_limit_radps2: (nq,) stop limits: commanded speed changes
            (category-2 stops, slow-downs, speed-ups after a release) run at them.
        motion_acceleration_limit_radps2: (nq,) joint acceleration limits of the
            planned motion (each >= the stop limit); None: the stop limits.
        cycles: Number of A -> B -> A cycles of an episode.
        grasp_clearance_m: Flange height above an object centre at the grasp.
        approach_height_m: Height of the approach point above the grasp.
        blend_radius_rad: Largest corner blend of the joint path (see :class:`JointPath`).
        grid_step_rad: Grid spacing of the speed profiles.
        grasp_dwell_s: Rest at each grasp and release (the gripper at work).

    Raises:
        ValueError: on malformed positions or parameters out of range.
        InverseKinematicsError: when a waypoint is out of reach.
    """

    def __init__(
        self,
        model: RobotModel,
        object_positions_m: ArrayLike,
        *,
        full_speed_mps: float,
        reduced_speed_mps: float,
        joint_acceleration_limit_radps2: ArrayLike,
        motion_acceleration_limit_radps2: ArrayLike | None = None,
        cycles: int = 20,
        grasp_clearance_m: float = 0.10,
        approach_height_m: float = 0.15,
        blend_radius_rad: float = 0.2,
        grid_step_rad: float = 0.002,
        grasp_dwell_s: float = 0.0,
    ) -> None:
        objects = np.array(object_positions_m, dtype=np.float64)
        if objects.shape != (2, 3) or not np.isfinite(objects).all():
            raise ValueError(f"object_positions_m must be 2 finite 3D points, got {objects!r}")
        if isinstance(cycles, bool) or not isinstance(cycles, int) or cycles < 1:
            raise ValueError(f"cycles must be an integer >= 1, got {cycles!r}")
        for name, value in (
            ("grasp_clearance_m", grasp_clearance_m),
            ("approach_height_m", approach_height_m),
        ):
            if not (np.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be > 0, got {value}")
        if not (np.isfinite(grasp_dwell_s) and grasp_dwell_s >= 0.0):
            raise ValueError(f"grasp_dwell_s must be >= 0, got {grasp_dwell_s}")
        self.model = model
        self.grasp_dwell_s = float(grasp_dwell_s)
        self.object_positions_m: FloatArray = objects
        self.cycles = cycles
        up = np.array([0.0, 0.0, 1.0])
        above, grasp = [], []
        for position in objects:
            rotation, seed = _facing(position)
            q_above = model.inverse_kinematics(
                position + (grasp_clearance_m + approach_height_m) * up, rotation, seed
            )
            above.append(q_above)
            grasp.append(
                model.inverse_kinematics(position + grasp_clearance_m * up, rotation, q_above)
            )
        self.waypoints_rad: FloatArray = np.array(
            [grasp[0], above[0], above[1], grasp[1], above[1], above[0], grasp[0]]
        )
        self.path = JointPath(
            self.waypoints_rad, rest_indices=REST_WAYPOINTS, blend_radius_rad=blend_radius_rad
        )
        self.timing = PathTiming(
            self.path,
            model.ee_linear_jacobian,
            velocity_limits_radps=model.velocity_limits_radps,
            acceleration_limits_radps2=(
                joint_acceleration_limit_radps2
                if motion_acceleration_limit_radps2 is None
                else motion_acceleration_limit_radps2
            ),
            full_speed_mps=full_speed_mps,
            reduced_speed_mps=reduced_speed_mps,
            stop_acceleration_limits_radps2=joint_acceleration_limit_radps2,
            grid_step_rad=grid_step_rad,
        )

    @classmethod
    def from_cell(
        cls,
        cell: CellSpec,
        model: RobotModel | None = None,
        *,
        cycles: int = 20,
        control_period_s: float = 0.005,
        check_stops: bool = True,
    ) -> PickPlaceTask:
        """The task of a cell: its two objects, speeds, stop and motion acceleration limits.

        Every executor built for a cell (simulation, benchmark, deploy) runs a task built
        here, so here the cell's stated stopping figures are checked against what an
        executor does on the task (:func:`hri_env.robot.stop_data.check_stop_data`,
        cached per process).

        Args:
            cell: A loaded cell (:func:`hri_env.cell.load_cell`).
            model: The robot model; built from the cell's URDF when omitted.
            cycles: Number of cycles.
            control_period_s: Control period of the executors that will run the task.
            check_stops: Check the cell's stop data; False where no executor is built
                for the cell, or where the stop data are being measured
                (``characterize-stop``).

        Raises:
            StaleStopDataError: when the cell states a stopping time or distance below
                the executor's (a :class:`~hri_env.robot.stop_data.StaleStopDataWarning`
                instead where the file says ``stop_data = "stated"``).
        """
        robot = cell.robot
        objects = cell.layout.objects.positions_m
        if len(objects) != 2:
            raise ValueError(
                f"{cell.path}: the pick-and-place task needs exactly 2 objects, got {len(objects)}"
            )
        task = cls(
            RobotModel(robot.urdf_path) if model is None else model,
            objects,
            full_speed_mps=robot.full_speed_mps,
            reduced_speed_mps=robot.reduced_speed_mps,
            joint_acceleration_limit_radps2=robot.joint_acceleration_limit_radps2,
            motion_acceleration_limit_radps2=robot.motion_acceleration_limit_radps2,
            cycles=cycles,
            grasp_dwell_s=cell.timing.grasp_dwell_s,
        )
        if check_stops:
            check_stop_data(cell, task.timing, control_period_s=control_period_s)
        return task

    @property
    def cycle_length_rad(self) -> float:
        """Length of one cycle in s (joint-space arc length)."""
        return self.path.length

    def segment_at(self, s_rad: float) -> str:
        """The stretch of the cycle holding ``s_rad``, e.g. ``"above_a -> above_b"``."""
        index = int(np.searchsorted(self.path.waypoint_s, s_rad, side="right")) - 1
        index = min(max(index, 0), len(WAYPOINT_NAMES) - 2)
        return f"{WAYPOINT_NAMES[index]} -> {WAYPOINT_NAMES[index + 1]}"

    def make_executor(
        self, *, control_period_s: float = 0.005, planning_time_s: float = 0.02
    ) -> SpeedExecutor:
        """An executor that runs the task's cycles (one pass per cycle, dwelling at grasps)."""
        return SpeedExecutor(
            self.timing,
            control_period_s=control_period_s,
            planning_time_s=planning_time_s,
            passes=self.cycles,
            dwell_s=self.grasp_dwell_s,
        )

    def progress(self, state: JointState) -> float:
        """Progress through the current cycle, in [0, 1]."""
        return min(max(state.s_rad / self.path.length, 0.0), 1.0)

    def total_progress(self, state: JointState) -> float:
        """Cycles done plus progress through the current one, in [0, cycles]."""
        return state.pass_index + self.progress(state)

    def cycles_completed(self, state: JointState) -> int:
        """Number of cycles completed."""
        return state.pass_index + (1 if state.s_rad >= self.path.length else 0)


def _facing(position_m: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Flange-down orientation turned to the object's azimuth, and an IK seed facing it.

    Turning the flange with the arm (a symmetric grasp) keeps joint 7 still: with a
    fixed flange yaw, joint 7 would counter-rotate joint 1 through every transfer.
    """
    azimuth = float(np.arctan2(position_m[1], position_m[0]))
    c, s = np.cos(azimuth), np.sin(azimuth)
    turn = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    seed = READY_CONFIGURATION_RAD.copy()
    seed[0] = azimuth
    return turn @ FLANGE_DOWN_ROTATION, seed
