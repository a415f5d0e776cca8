"""The static description of a cell as a tree of frozen dataclasses.

Everything is in SI units in the robot base frame (z up, table top at z = 0).
Keypoint radii are stored in canonical order (:data:`~hri_env.keypoints.ROBOT_KEYPOINTS`,
:data:`~hri_env.keypoints.HUMAN_KEYPOINTS`) and exposed as read-only numpy arrays.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from hri_env.keypoints import HUMAN_KEYPOINTS, ROBOT_KEYPOINTS
from hri_env.standard.ssm import StoppingModel

ROBOT_GROUPS: tuple[str, ...] = ("base", "moving", "all")
"""Names of the robot keypoint sets a policy rule can refer to."""

TRANSITIONS: tuple[str, ...] = ("stop_from_full", "full_to_reduced", "reduced_to_stop")
"""The three speed transitions whose separation distances the policies use."""

APPROACH_SIDES: tuple[str, ...] = ("+x", "-x", "+y", "-y")
"""Table edges an operator can work at."""


def _readonly(values: tuple[float, ...]) -> NDArray[np.float64]:
    array = np.array(values, dtype=np.float64)
    array.setflags(write=False)
    return array


def _lookup(groups: Mapping[str, tuple[str, ...]], name: str, what: str) -> tuple[str, ...]:
    try:
        return groups[name]
    except KeyError:
        raise ValueError(
            f"unknown {what} keypoint group '{name}'; available: {', '.join(groups)}"
        ) from None


@dataclass(frozen=True)
class RobotSpec:
    """Robot limits, masses and keypoints.

    Attributes:
        full_speed_mps: End-effector speed limit at full speed.
        reduced_speed_mps: End-effector speed limit at reduced (PFL) speed.
        reach_m: Robot reach, added by base-only policies.
        moving_mass_kg: Total moving mass M (ISO/TS 15066 Annex A).
        payload_kg: Payload m_L.
        joint_acceleration_limit_radps2: Per-joint limit of a commanded speed change
            (7 values): the category-2 stop decelerates the tightest joint at it, and
            slow-downs and speed-ups after a release run at it too.
        motion_acceleration_limit_radps2: Per-joint acceleration limit of the planned
            motion (7 values, each >= the stop limit): the task's speed profiles,
            rest points included, are planned and tracked with it.
        urdf_path: Absolute path of the robot URDF (not checked at load time).
        keypoint_radius_m: Bounding-sphere radius per keypoint, in ROBOT_KEYPOINTS order.
        moving: The moving keypoints (joint 3 and above, up to the EE).
        base: The base keypoint.
    """

    full_speed_mps: float
    reduced_speed_mps: float
    reach_m: float
    moving_mass_kg: float
    payload_kg: float
    joint_acceleration_limit_radps2: tuple[float, ...]
    motion_acceleration_limit_radps2: tuple[float, ...]
    urdf_path: Path
    keypoint_radius_m: tuple[float, ...]
    moving: tuple[str, ...]
    base: str

    @cached_property
    def radii_m(self) -> NDArray[np.float64]:
        """(9,) read-only keypoint radii in ROBOT_KEYPOINTS order."""
        return _readonly(self.keypoint_radius_m)

    @property
    def groups(self) -> dict[str, tuple[str, ...]]:
        """The named keypoint sets: ``base``, ``moving`` and ``all``."""
        return {"base": (self.base,), "moving": self.moving, "all": ROBOT_KEYPOINTS}

    def group(self, name: str) -> tuple[str, ...]:
        """Keypoint names of the set ``name`` (base, moving or all).

        Raises:
            ValueError: if ``name`` is not a robot group.
        """
        return _lookup(self.groups, name, "robot")

    def radius_m(self, keypoint: str) -> float:
        """Radius of one robot keypoint."""
        return self.keypoint_radius_m[ROBOT_KEYPOINTS.index(keypoint)]


@dataclass(frozen=True)
class HumanSpec:
    """Human speed, keypoint radii and keypoint groups.

    Attributes:
        speed_mps: Approach speed v_h.
        keypoint_radius_m: Bounding-sphere radius per keypoint, in HUMAN_KEYPOINTS order.
        groups: Group name -> keypoint names; always holds ``all``.
    """

    speed_mps: float
    keypoint_radius_m: tuple[float, ...]
    groups: Mapping[str, tuple[str, ...]]

    @cached_property
    def radii_m(self) -> NDArray[np.float64]:
        """(12,) read-only keypoint radii in HUMAN_KEYPOINTS order."""
        return _readonly(self.keypoint_radius_m)

    def group(self, name: str) -> tuple[str, ...]:
        """Keypoint names of the group ``name``.

        Raises:
            ValueError: if the cell defines no such group.
        """
        return _lookup(self.groups, name, "human")

    def radius_m(self, keypoint: str) -> float:
        """Radius of one human keypoint."""
        return self.keypoint_radius_m[HUMAN_KEYPOINTS.index(keypoint)]


@dataclass(frozen=True)
class TimingSpec:
    """Reaction and planning times.

    Attributes:
        reaction_time_s: t_r, from the hazard to the robot reacting to a stop status.
        computation_time_s: Computation part of the stopping time.
        planning_time_s: t_calc, worst-case time to plan a new trajectory.
        grasp_dwell_s: The robot rests this long at each grasp and release of the task
            (gripper closing or opening); 0 without the key.
        reaction_jitter_s: How much later than the reaction time a stop may begin (the
            decision chain's jitter); the judge's bound includes it. Default 10 ms, about
            three times the p99 decision latency deploy measured on a busy machine.
    """

    reaction_time_s: float
    computation_time_s: float
    planning_time_s: float
    grasp_dwell_s: float = 0.0
    reaction_jitter_s: float = 0.010


JUDGE_COMMAND_MODES: tuple[str, ...] = ("issued", "any")
"""What the judge assumes the robot is commanded between a hazard and its stop."""


@dataclass(frozen=True)
class JudgeSpec:
    """How the judge bounds the robot's stop (the ``[judge]`` table).

    Attributes:
        commands: ``"issued"``: the commands the policy actually issued until the stop
            takes effect (a sample's verdict may be revised by later ones); ``"any"``:
            any command (full speed) until then, which judges the cell independently of
            the policy.
    """

    commands: str = "issued"

    def __post_init__(self) -> None:
        if self.commands not in JUDGE_COMMAND_MODES:
            raise ValueError(
                f"JudgeSpec.commands must be one of {', '.join(JUDGE_COMMAND_MODES)}, "
                f"got {self.commands!r}"
            )


STOP_DATA: tuple[str, ...] = ("measured", "stated")
"""What a cell's stopping figures claim: to be the robot's (``measured``) or only stated."""


@dataclass(frozen=True)
class SsmSpec:
    """Speed and separation monitoring inputs.

    Attributes:
        stopping_model: How the robot's stopping distance S_s is modelled.
        round_to_cm: Round each term to cm before summing (the method's rounding).
        intrusion_distance_m: C.
        human_position_uncertainty_m: Z_d.
        robot_position_uncertainty_m: Z_r.
        stopping_time_full_s: t_s when stopping from full speed.
        stopping_time_reduced_s: t_s when stopping from reduced speed; when given,
            the reduced-to-stop distance is computed instead of stated.
        deceleration_mps2: End-effector deceleration a, required by the
            constant-deceleration model (S_s = v^2 / (2 a)).
        full_to_reduced_m: Stated separation for slowing from full to reduced speed.
        reduced_to_stop_m: Stated separation for stopping from reduced speed; None
            when ``stopping_time_reduced_s`` is given instead.
        stop_data: ``"measured"`` (default): the stopping figures claim to be what the
            robot does, so a stopping time or distance below what the executor does on
            the cell is an error where an executor is built for it; ``"stated"``: the
            figures are knowingly stated (e.g. a method's published ones), and the
            same finding is a warning.
    """

    stopping_model: StoppingModel
    round_to_cm: bool
    intrusion_distance_m: float
    human_position_uncertainty_m: float
    robot_position_uncertainty_m: float
    stopping_time_full_s: float
    stopping_time_reduced_s: float | None
    deceleration_mps2: float | None
    full_to_reduced_m: float
    reduced_to_stop_m: float | None
    stop_data: str = "measured"

    def __post_init__(self) -> None:
        if self.stop_data not in STOP_DATA:
            raise ValueError(
                f"SsmSpec.stop_data must be one of {', '.join(STOP_DATA)}, got {self.stop_data!r}"
            )


@dataclass(frozen=True)
class StopMeasurement:
    """One measured speed transition.

    Attributes:
        time_s: Duration of the transition.
        distance_m: End-effector path distance travelled during it.
    """

    time_s: float
    distance_m: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.time_s) and self.time_s > 0.0):
            raise ValueError(
                f"StopMeasurement.time_s must be finite and > 0 (s), got {self.time_s}"
            )
        if not (math.isfinite(self.distance_m) and self.distance_m >= 0.0):
            raise ValueError(
                f"StopMeasurement.distance_m must be finite and >= 0 (m), got {self.distance_m}"
            )


@dataclass(frozen=True)
class MeasuredStopping:
    """Measured transitions (the ``[stopping_measured]`` table).

    Attributes:
        stop_from_full: Stop from full speed.
        full_to_reduced: Slow down from full to reduced speed.
        reduced_to_stop: Stop from reduced speed.
        source: Free-text provenance (command, date, robot); may be empty.
    """

    stop_from_full: StopMeasurement
    full_to_reduced: StopMeasurement
    reduced_to_stop: StopMeasurement
    source: str = ""

    def transition(self, name: str) -> StopMeasurement:
        """The measurement of one transition (a name in :data:`TRANSITIONS`)."""
        if name not in TRANSITIONS:
            raise ValueError(f"unknown transition '{name}'; available: {', '.join(TRANSITIONS)}")
        return getattr(self, name)


@dataclass(frozen=True)
class PflSpec:
    """Power and force limiting inputs.

    Attributes:
        contact_area_cm2: Smallest contact area assumed for a transient contact.
        effective_mass: How the robot effective mass is obtained (``half_moving_mass``).
    """

    contact_area_cm2: float
    effective_mass: str


@dataclass(frozen=True)
class TableLayout:
    """The table; its top is the plane z = 0.

    Attributes:
        center_xy_m: Centre of the table top.
        size_xy_m: Extent along x and y.
    """

    center_xy_m: tuple[float, ...]
    size_xy_m: tuple[float, ...]

    @property
    def x_range_m(self) -> tuple[float, float]:
        """(min, max) x of the table top."""
        half = self.size_xy_m[0] / 2.0
        return (self.center_xy_m[0] - half, self.center_xy_m[0] + half)

    @property
    def y_range_m(self) -> tuple[float, float]:
        """(min, max) y of the table top."""
        half = self.size_xy_m[1] / 2.0
        return (self.center_xy_m[1] - half, self.center_xy_m[1] + half)


@dataclass(frozen=True)
class ObjectsLayout:
    """Task objects (cubes) resting on the table.

    Attributes:
        positions_m: Centre of each object.
        size_m: Edge length of the cubes.
    """

    positions_m: tuple[tuple[float, ...], ...]
    size_m: float


@dataclass(frozen=True)
class CameraLayout:
    """The RGB-D camera pose.

    Attributes:
        position_m: Optical centre.
        look_at_m: A point on the optical axis (differs from ``position_m``).
    """

    position_m: tuple[float, ...]
    look_at_m: tuple[float, ...]


@dataclass(frozen=True)
class OperatorLayout:
    """Where the operator waits and works, and how tall operators are.

    Attributes:
        standby_xy_m: Centre of the standby area on the floor.
        standby_radius_m: Radius of the standby area.
        approach_side: Table edge the operator works at (``+x``, ``-x``, ``+y``, ``-y``).
        height_min_m: Smallest body height of a randomized operator.
        height_max_m: Largest body height of a randomized operator.
    """

    standby_xy_m: tuple[float, ...]
    standby_radius_m: float
    approach_side: str
    height_min_m: float
    height_max_m: float


@dataclass(frozen=True)
class LayoutSpec:
    """The cell geometry.

    Attributes:
        floor_z_m: Height of the floor (negative: below the table top).
        table: The table.
        objects: The task objects.
        camera: The camera pose.
        operator: Operator standby area, work edge and height range.
    """

    floor_z_m: float
    table: TableLayout
    objects: ObjectsLayout
    camera: CameraLayout
    operator: OperatorLayout

    @property
    def approach_edge_m(self) -> float:
        """Coordinate of the table edge the operator works at (x for ±x, y for ±y)."""
        side = self.operator.approach_side
        low, high = self.table.x_range_m if side[1] == "x" else self.table.y_range_m
        return high if side[0] == "+" else low


@dataclass(frozen=True)
class CellSpec:
    """A whole cell, as loaded from one cell file.

    Attributes:
        path: The file it was loaded from.
        robot: Robot limits, masses and keypoints.
        human: Human speed and keypoints.
        timing: Reaction and planning times.
        ssm: Separation monitoring inputs.
        pfl: Power and force limiting inputs.
        layout: Cell geometry.
        stopping_measured: Measured transitions, or None when the file has none.
        judge: How the judge bounds the robot's stop.
    """

    path: Path
    robot: RobotSpec
    human: HumanSpec
    timing: TimingSpec
    ssm: SsmSpec
    pfl: PflSpec
    layout: LayoutSpec
    stopping_measured: MeasuredStopping | None
    judge: JudgeSpec = JudgeSpec()
