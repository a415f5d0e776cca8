"""The operator contract: where the person's keypoints are at a simulated time.

Operators produce the *true* COCO-18 keypoints in the robot base frame; the sensor
model (``perception/``) turns them into observations and the body model turns them
into capsules for ground truth and occlusion. An operator that reacts to the robot
(:class:`ReactiveOperator`) is also shown the robot each frame, as a
:class:`RobotView` (this layer defines it, so it does not import the robot's).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Final, Protocol, TypedDict, cast, runtime_checkable

import numpy as np

from hri_env.geometry import CapsuleSet
from hri_env.human.anthropometry import REFERENCE_HEIGHT_M
from hri_env.human.body import BodyModel
from hri_env.keypoints import COCO18
from hri_env.type_aliases import BoolArray, FloatArray

KEYPOINT_SHAPE: Final = (len(COCO18), 3)


class OperatorLayout(TypedDict):
    """Where a cell puts its person: the keywords every operator kind takes.

    ``sim.cell_sim.operator_layout`` reads them from a cell; the scripted, recorded,
    controlled and learned operators take them as keyword arguments.
    """

    object_positions_m: FloatArray
    standby_xy_m: FloatArray
    standby_radius_m: float
    table_edge_x_m: float
    table_y_range_m: tuple[float, float]
    floor_z_m: float
    height_range_m: tuple[float, float]


@runtime_checkable
class Operator(Protocol):
    """A (simulated or recorded) person in the cell.

    Calls to :meth:`keypoints_at` come with non-decreasing times after a
    :meth:`reset`; implementations may rely on that.
    """

    @property
    def name(self) -> str:
        """Short identifier (a variant name, or ``replay:<file>``)."""
        ...

    @property
    def height_m(self) -> float:
        """Stature of the person in the current episode (valid after ``reset``)."""
        ...

    def reset(self, rng: np.random.Generator) -> None:
        """Start a new episode; all randomness comes from ``rng``."""
        ...

    def keypoints_at(self, t_s: float) -> FloatArray:
        """(18, 3) true keypoints in the base frame at time ``t_s`` since reset.

        Rows are NaN for keypoints that do not exist at that time (a recording with
        missing points, or nobody in the cell).
        """
        ...


@dataclass(frozen=True, eq=False)
class RobotView:
    """What a person in the cell sees of the robot at one instant.

    Attributes:
        t_s: Simulated time since reset.
        keypoints_m: (9, 3) robot keypoints in the base frame: base, joints 1-7, and
            the end effector (the last row).
        capsules: The robot's collision capsules.
        ee_speed_mps: End-effector speed.
        speed_fraction: Path speed over the full-speed profile, in [0, 1] (0: at rest).
    """

    t_s: float
    keypoints_m: FloatArray
    capsules: CapsuleSet
    ee_speed_mps: float
    speed_fraction: float

    @property
    def ee_m(self) -> FloatArray:
        """(3,) end-effector position."""
        return self.keypoints_m[-1]


@runtime_checkable
class ReactiveOperator(Operator, Protocol):
    """An operator that may react to the robot.

    The caller shows it the robot each frame (:meth:`observe_robot`, with
    non-decreasing times) before asking for the keypoints of that frame. A reaction
    decided at an observation changes the motion only from that observation's time
    on, so keypoints already answered for earlier times stay valid; the keypoints are
    a deterministic function of the seed and the robot states observed.
    """

    @property
    def reacts_to_robot(self) -> bool:
        """Whether this operator uses the robot's state (False: a function of time only)."""
        ...

    def observe_robot(self, view: RobotView) -> None:
        """Show the operator the robot at ``view.t_s``."""
        ...


def reacts_to_robot(operator: Operator) -> bool:
    """Whether ``operator`` must be shown the robot each frame (and evaluated frame by frame)."""
    return bool(getattr(operator, "reacts_to_robot", False))


def check_time(t_s: float) -> float:
    """Validate a simulated time: finite and non-negative.

    Raises:
        ValueError: ``t_s`` is negative, NaN or infinite.
    """
    t = float(t_s)
    if not (math.isfinite(t) and t >= 0.0):
        raise ValueError(f"t_s must be a finite time >= 0 s since reset, got {t_s}")
    return t


class NoOperator:
    """Nobody in the cell: every keypoint is NaN at all times.

    The sensor then detects nothing, the body model yields no parts (all NaN) and
    the judge finds no human to protect; use it for task-only baselines.
    """

    name: str = "none"
    height_m: float = REFERENCE_HEIGHT_M
    """Nominal stature, only so that a body model can be built."""

    def reset(self, rng: np.random.Generator) -> None:
        """Nothing to randomize."""

    def keypoints_at(self, t_s: float) -> FloatArray:
        """All-NaN (18, 3) keypoints."""
        check_time(t_s)
        return np.full(KEYPOINT_SHAPE, np.nan)


@dataclass(frozen=True)
class HumanState:
    """The person at one instant: keypoints and the body parts built from them.

    Attributes:
        t_s: Simulated time since reset.
        keypoints_m: (18, 3) true keypoints in the base frame (NaN rows: missing).
        body: Body-part capsules (``BodyModel.capsules``); absent parts are NaN.
        regions: ISO/TS 15066 region of each part.
    """

    t_s: float
    keypoints_m: FloatArray
    body: CapsuleSet
    regions: tuple[str, ...]

    @classmethod
    def of(cls, operator: Operator, body_model: BodyModel, t_s: float) -> HumanState:
        """Evaluate an operator at ``t_s`` and build its body parts."""
        keypoints = operator.keypoints_at(t_s)
        return cls(float(t_s), keypoints, body_model.capsules(keypoints), body_model.regions)

    @property
    def present(self) -> np.ndarray:
        """(18,) mask of the keypoints that exist."""
        return cast(BoolArray, np.isfinite(self.keypoints_m).all(axis=1))  # (18,), not a scalar
