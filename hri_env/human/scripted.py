"""Scripted operators: a person who waits outside the cell and visits it now and then.

At ``reset`` the operator draws its stature, standby spot and a private random
generator; visits are then planned one at a time as simulated time reaches them,
each as a chain of motion segments. A segment interpolates the whole pose vector
(``skeleton.Pose``) from one pose to the next with a minimum-jerk profile
s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 (zero velocity and acceleration at both
ends), so ``keypoints_at`` is a closed-form evaluation. Each segment is given the
shortest duration at which its sampled keypoint speeds and accelerations respect
the limits of the segment kind (walking, turning, reaching), with a 1 % margin.

Variants (``SCRIPTED_VARIANTS``):

- ``replace_object``: walks to the table edge in front of one of the objects,
  reaches it with the hand on its side (middle of the hand at the object centre),
  dwells, retracts and walks back.
- ``lean_in``: walks to the table edge, leans the trunk and head over the table
  toward the robot with both hands on the table, dwells, straightens up, leaves.
- ``reach_across``: reaches into the robot's path between the objects and sweeps
  the hand across it to the other side of the path, then leaves.
- ``walk_past``: walks along the table edge from one side of the cell to the other
  without reaching, then returns to the standby spot.

Variants that react to the robot (``REACTING_VARIANTS``; shown the robot each frame
through ``observe_robot``, they wait at the table holding still until they see what
they wait for, then move from that moment on):

- ``lean_over``: walks round to a side edge beside the transfer path and, once the
  robot moves, leans trunk and head deep over the table into its path.
- ``reach_into_path``: at the +x edge, puts a hand and forearm into the transfer path
  at a random moment while the robot moves.
- ``handover_early``: reaches for an object as the robot's hand comes down to it,
  before the robot has let it go.

Walks and turns step (``gait.py``); no hand goes below the table top over the
table (``table.py``): targets are raised, hands are lifted over the table's height
before they move over it, and the operator steps back from the table before it turns.

The operator works from the +x edge of the table, facing -x (the robot base at the
origin); the standby spot lies beyond it (larger x).
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Final

import numpy as np

from hri_env.human.anthropometry import MAX_HEIGHT_M, MIN_HEIGHT_M, Anthropometry
from hri_env.human.body import PART_INDEX, BodyModel, grasp_points
from hri_env.human.gait import ANKLES, LEG_POINTS, Gait, plan_gait
from hri_env.human.motions import is_motions, motion_operator
from hri_env.human.operator import NoOperator, Operator, RobotView, check_time
from hri_env.human.replay import ReplayOperator
from hri_env.human.skeleton import (
    ARM_SLICE,
    FOOT_SPREAD,
    HEAD_PITCH,
    HEAD_YAW,
    PELVIS_X,
    PELVIS_Y,
    PITCH,
    SHOULDER_INDEX,
    STRIDE,
    YAW,
    Pose,
    Side,
    head_pivot,
    solve_arm,
    synthesize_skeleton,
    trunk_rotation,
)
from hri_env.human.table import TableTop
from hri_env.keypoints import COCO18_INDEX
from hri_env.presets import OPERATOR_NAMES, REACTING_VARIANTS, SCRIPTED_VARIANTS
from hri_env.type_aliases import FloatArray

MAX_WALKING_SPEED_MPS: Final = 1.6
"""Human walking speed of ISO 13855 (FACTS.md section 1): the upper bound for walking."""
MAX_HAND_SPEED_MPS: Final = 2.0
"""Arm-reach speed of ISO 13855: the upper bound for the hands."""
MAX_ARM_ACCEL_MPS2: Final = 50.0
"""Upper end of the 20-50 m/s^2 arm accelerations of human motion models (FACTS.md 4)."""

_SAMPLES: Final = 32
_MARGIN: Final = 1.01
_TAU: Final = np.linspace(0.0, 1.0, _SAMPLES + 1)
_MIN_JERK: Final = _TAU**3 * (10.0 + _TAU * (-15.0 + 6.0 * _TAU))
_ARM_POINTS: Final = np.array(
    [COCO18_INDEX[n] for n in ("r_elbow", "r_wrist", "l_elbow", "l_wrist")]
)
_BODY_POINTS: Final = np.setdiff1d(np.arange(18), np.concatenate([_ARM_POINTS, LEG_POINTS]))
"""Trunk, head and hips: the points held to the body speed (a swinging foot is faster)."""
_GAIT_PROGRESS: Final = np.linspace(0.0, 1.0, _SAMPLES + 1)
_REST: Final = Pose().as_vector()
_FACING_CELL_RAD: Final = math.pi
_MAX_LEAN_RAD: Final = 1.3
_REACH_FRACTION: Final = 0.9
"""Targets are reached with the shoulder-to-hand distance at most this share of the arm."""
_WORK_OFFSET_M: Final = 0.05
"""Largest sideways offset of the work position from in front of the object."""
_TURN_MIN_S: Final = 0.6
_REACH_MIN_S: Final = 0.4
_SIDES: Final[tuple[Side, Side]] = ("right", "left")
_SIDE_ROW: Final[dict[Side, int]] = {"right": 0, "left": 1}
_TABLE_MARGIN_M: Final = 0.005
"""Least height of a hand's surface over the table top at a target."""
_LIFTS_M: Final = (0.12, 0.25)
"""Heights over the table top a hand is raised to before it moves over the table."""
_CLEAR_M: Final = 0.45
"""Pelvis distance from the table (at 1.75 m stature) beyond which the hanging hands
swing clear of it when the operator turns."""
_STEP_SPEED_FRACTION: Final = 0.5
_TRUNK_PARTS: Final = tuple(PART_INDEX[p] for p in ("shoulders", "chest", "abdomen", "pelvis"))
_MAX_WAIT_S: Final = 10.0
"""A reacting variant that has not seen what it waits for gives up and moves anyway."""
_MOVING_MPS: Final = 0.1
"""End-effector speed above which the robot counts as moving."""


def _min_jerk(tau: float) -> float:
    return tau * tau * tau * (10.0 + tau * (-15.0 + 6.0 * tau))


@dataclass(frozen=True)
class _Limits:
    """Speed and acceleration caps of one segment, for trunk/head/legs and for the arms."""

    body_speed_mps: float
    body_accel_mps2: float
    arm_speed_mps: float
    arm_accel_mps2: float


@dataclass(frozen=True)
class _Segment:
    t0_s: float
    duration_s: float
    start: FloatArray
    delta: FloatArray | None
    """Pose change over the segment; None for a hold."""
    gait: Gait | None = None
    """The steps of a walk or a turn; None when the feet stay (holds, reaches, leans)."""


@dataclass(frozen=True)
class Visit:
    """One visit of the cell, as planned.

    Attributes:
        variant: The scripted variant.
        start_s: The operator leaves the standby spot.
        dwell_start_s: Reached the dwell pose (hand at the target, or fully leaned in).
        dwell_end_s: Starts retracting.
        end_s: Back at the standby spot, facing the cell.
        arm: The reaching arm, or None.
        target_m: (3,) grasp target of the hand during the dwell; None when the visit
            has none or it was out of reach (the arm then stretches toward it).
        object_index: Index of the object reached (``replace_object``, ``handover_early``),
            or None.
        reacted_s: When a reacting variant saw what it waited for and began its move
            (None: an open-loop variant, or it gave up waiting).
    """

    variant: str
    start_s: float
    dwell_start_s: float
    dwell_end_s: float
    end_s: float
    arm: Side | None
    target_m: FloatArray | None
    object_index: int | None
    reacted_s: float | None = None


class _Schedule:
    """Contiguous motion segments from t = 0, extended at the end."""

    def __init__(self, body: Anthropometry, floor_z_m: float, pose: FloatArray) -> None:
        self.body = body
        self.floor_z_m = floor_z_m
        self.pose = pose.copy()
        self.end_s = 0.0
        self.segments: list[_Segment] = []
        self.starts: list[float] = []

    def _append(
        self, duration_s: float, target: FloatArray | None, gait: Gait | None = None
    ) -> None:
        delta = None if target is None else target - self.pose
        self.segments.append(_Segment(self.end_s, duration_s, self.pose, delta, gait))
        self.starts.append(self.end_s)
        self.end_s += duration_s
        if target is not None:
            self.pose = target.copy()

    def hold(self, duration_s: float) -> None:
        """Keep the current pose."""
        if duration_s > 0.0:
            self._append(duration_s, None)

    def cut_last_hold(self, t_s: float) -> None:
        """End the last segment, a hold, at ``t_s`` (within it) instead of later."""
        last = self.segments[-1]
        if last.delta is not None or not last.t0_s <= t_s <= self.end_s:
            raise RuntimeError("only a running hold can be cut short")
        self.segments[-1] = _Segment(last.t0_s, t_s - last.t0_s, last.start, None)
        self.end_s = t_s

    def move(self, target: FloatArray, limits: _Limits, min_duration_s: float) -> None:
        """Minimum-jerk motion to ``target``, as fast as the limits allow (stepping if it walks)."""
        if np.array_equal(target, self.pose):
            return
        gait = self.gait_to(target)
        self._append(max(min_duration_s, self.duration_s(target, limits, gait)), target, gait)

    def gait_to(self, target: FloatArray) -> Gait | None:
        """The steps of a move to ``target``, or None when the feet stay where they are."""
        poses = self.pose + np.outer(_GAIT_PROGRESS, target - self.pose)
        ankles = synthesize_skeleton(poses, self.body, self.floor_z_m)[:, list(ANKLES)]
        stance = 0.5 * math.hypot(self.pose[FOOT_SPREAD], self.pose[STRIDE])
        return plan_gait(ankles, self.body, stance)

    def path(self, target: FloatArray, gait: Gait | None = None) -> FloatArray:
        """(33, 18, 3) keypoints of a move to ``target`` at evenly spaced times."""
        poses = self.pose + np.outer(_MIN_JERK, target - self.pose)
        keypoints = synthesize_skeleton(poses, self.body, self.floor_z_m)
        if gait is not None:
            keypoints = np.array(
                [
                    gait.apply(k, float(s), float(p[YAW]))
                    for k, s, p in zip(keypoints, _MIN_JERK, poses, strict=True)
                ]
            )
        return keypoints

    def duration_s(self, target: FloatArray, limits: _Limits, gait: Gait | None = None) -> float:
        """Shortest duration of a minimum-jerk move to ``target`` within the limits.

        The keypoint path (steps included) does not depend on the duration T, so
        speeds scale as 1/T and accelerations as 1/T^2 of those sampled over unit time.
        """
        keypoints = self.path(target, gait)
        speed = np.linalg.norm(np.diff(keypoints, axis=0), axis=-1) * _SAMPLES
        accel = np.linalg.norm(np.diff(keypoints, 2, axis=0), axis=-1) * _SAMPLES**2
        return _MARGIN * max(
            speed[:, _BODY_POINTS].max() / limits.body_speed_mps,
            speed[:, _ARM_POINTS].max() / limits.arm_speed_mps,
            math.sqrt(accel[:, _BODY_POINTS].max() / limits.body_accel_mps2),
            math.sqrt(accel[:, _ARM_POINTS].max() / limits.arm_accel_mps2),
        )

    def pose_at(self, t_s: float) -> tuple[int, float, FloatArray]:
        """Index of the segment holding ``t_s``, its progress there and the pose vector."""
        i = bisect.bisect_right(self.starts, t_s) - 1
        segment = self.segments[i]
        if segment.delta is None:
            return i, 0.0, segment.start
        s = _min_jerk(min((t_s - segment.t0_s) / segment.duration_s, 1.0))
        return i, s, segment.start + segment.delta * s


def _check_value(name: str, value: float, low: float, high: float) -> float:
    v = float(value)
    if not (math.isfinite(v) and low <= v <= high):
        raise ValueError(f"{name} must be within [{low:g}, {high:g}], got {value}")
    return v


def _check_range(
    name: str, value: tuple[float, float], low: float, high: float
) -> tuple[float, float]:
    if len(value) != 2:
        raise ValueError(f"{name} must be (min, max), got {value}")
    lo, hi = (float(v) for v in value)
    if not (math.isfinite(lo) and math.isfinite(hi) and low <= lo <= hi <= high):
        raise ValueError(
            f"{name} must be (min, max) with {low:g} <= min <= max <= {high:g}, got {value}"
        )
    return lo, hi


@dataclass(frozen=True)
class _Wait:
    """A reacting variant standing still until it sees what it waits for.

    Attributes:
        since_s: Start of the wait (the schedule holds from here to the give-up time).
        trigger: Whether a view of the robot starts the move.
        resume: Plans the rest of the visit from the end of the schedule; called with
            the time of the view that triggered it, or None when the wait ran out.
    """

    since_s: float
    trigger: Callable[[RobotView], bool]
    resume: Callable[[float | None], None]


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


class ScriptedOperator:
    """A scripted person visiting the cell (see the module docstring for the variants).

    Args:
        variant: One of ``SCRIPTED_VARIANTS``.
        object_positions_m: (K, 3) centres of the task objects, base frame.
        standby_xy_m: (x, y) of the standby point on the floor, outside the cell.
        table_edge_x_m: x of the table edge the operator works from.
        floor_z_m: Height of the floor in the base frame.
        standby_radius_m: The standby spot is drawn in the half-disc of this radius
            behind the standby point (away from the cell).
        table_y_range_m: (min, max) y of the table edge.
        table_top_z_m: Height of the table top.
        height_range_m: Stature range, drawn uniformly per episode.
        walking_speed_range_mps: Peak walking speed range, drawn per walk.
        hand_speed_range_mps: Peak hand (elbow, wrist) speed range, drawn per visit.
        walking_accel_max_mps2: Acceleration cap of trunk and head while walking.
        arm_accel_max_mps2: Acceleration cap of elbows and wrists.
        first_visit_range_s: Wait before the first visit, drawn per episode.
        interval_range_s: Wait at the standby spot between visits, drawn per visit.
        dwell_range_s: Time at the target, drawn per visit.

    Raises:
        ValueError: A value out of range, an unknown variant, or an object out of reach
            from the table edge for the shortest operator.
    """

    def __init__(
        self,
        variant: str = "replace_object",
        *,
        object_positions_m: FloatArray,
        standby_xy_m: FloatArray,
        table_edge_x_m: float,
        floor_z_m: float,
        standby_radius_m: float = 0.3,
        table_y_range_m: tuple[float, float] = (-0.6, 0.6),
        table_top_z_m: float = 0.0,
        height_range_m: tuple[float, float] = (1.55, 1.95),
        walking_speed_range_mps: tuple[float, float] = (1.0, 1.6),
        hand_speed_range_mps: tuple[float, float] = (1.2, 1.9),
        walking_accel_max_mps2: float = 4.0,
        arm_accel_max_mps2: float = 25.0,
        first_visit_range_s: tuple[float, float] = (1.0, 5.0),
        interval_range_s: tuple[float, float] = (5.0, 15.0),
        dwell_range_s: tuple[float, float] = (0.5, 2.0),
    ) -> None:
        if variant not in SCRIPTED_VARIANTS:
            hint = " (use NoOperator or make_operator('none'))" if variant == "none" else ""
            raise ValueError(
                f"unknown scripted variant {variant!r}{hint}: "
                f"expected one of {', '.join(SCRIPTED_VARIANTS)}"
            )
        self._variant = variant
        objects = np.asarray(object_positions_m, dtype=float)
        if objects.ndim != 2 or objects.shape[1] != 3 or len(objects) == 0:
            raise ValueError(
                f"object_positions_m must have shape (K, 3), K >= 1, got {objects.shape}"
            )
        standby = np.asarray(standby_xy_m, dtype=float)
        if standby.shape != (2,):
            raise ValueError(f"standby_xy_m must be (x, y), got shape {standby.shape}")
        scalars = {
            "table_edge_x_m": table_edge_x_m,
            "floor_z_m": floor_z_m,
            "table_top_z_m": table_top_z_m,
        }
        for name, value in scalars.items():
            if not math.isfinite(value):
                raise ValueError(f"{name} must be finite, got {value}")
        if not (np.isfinite(objects).all() and np.isfinite(standby).all()):
            raise ValueError("object_positions_m and standby_xy_m must be finite")
        if not (math.isfinite(standby_radius_m) and standby_radius_m >= 0.0):
            raise ValueError(f"standby_radius_m must be >= 0, got {standby_radius_m}")
        if standby[0] <= table_edge_x_m + 0.5:
            raise ValueError(
                f"standby_xy_m x ({standby[0]:g}) must be beyond the table edge "
                f"(table_edge_x_m + 0.5 = {table_edge_x_m + 0.5:g}): the operator works from +x"
            )
        if not floor_z_m < table_top_z_m:
            raise ValueError(
                f"floor_z_m ({floor_z_m}) must be below table_top_z_m ({table_top_z_m})"
            )
        self._objects = objects
        self._standby = standby
        self._standby_radius_m = float(standby_radius_m)
        self._edge_x = float(table_edge_x_m)
        self._floor_z = float(floor_z_m)
        self._table_top_z = float(table_top_z_m)
        self._table_y = _check_range("table_y_range_m", table_y_range_m, -math.inf, math.inf)
        self._table = TableTop(self._edge_x, self._table_y, self._table_top_z)
        self._heights = _check_range("height_range_m", height_range_m, MIN_HEIGHT_M, MAX_HEIGHT_M)
        self._walk_speeds = _check_range(
            "walking_speed_range_mps", walking_speed_range_mps, 0.1, MAX_WALKING_SPEED_MPS
        )
        self._hand_speeds = _check_range(
            "hand_speed_range_mps", hand_speed_range_mps, 0.1, MAX_HAND_SPEED_MPS
        )
        self._walk_accel = _check_value(
            "walking_accel_max_mps2", walking_accel_max_mps2, 0.1, MAX_ARM_ACCEL_MPS2
        )
        self._arm_accel = _check_value(
            "arm_accel_max_mps2", arm_accel_max_mps2, 1.0, MAX_ARM_ACCEL_MPS2
        )
        self._first_visit = _check_range("first_visit_range_s", first_visit_range_s, 0.0, math.inf)
        self._intervals = _check_range("interval_range_s", interval_range_s, 0.0, math.inf)
        self._dwells = _check_range("dwell_range_s", dwell_range_s, 0.0, math.inf)
        if variant in ("replace_object", "handover_early"):
            self._check_objects_reachable()
        self._rng: np.random.Generator | None = None
        self._body: Anthropometry | None = None
        self._schedule: _Schedule | None = None
        self._visits: list[Visit] = []
        self._cache: tuple[int, FloatArray] | None = None
        self._wait: _Wait | None = None

    @property
    def name(self) -> str:
        """The variant name."""
        return self._variant

    @property
    def reacts_to_robot(self) -> bool:
        """Whether the variant watches the robot (``REACTING_VARIANTS``)."""
        return self._variant in REACTING_VARIANTS

    @property
    def table(self) -> TableTop:
        """The table top the hands keep out of."""
        return self._table

    @property
    def height_m(self) -> float:
        """Stature drawn at the last reset (the middle of the range before the first)."""
        if self._body is None:
            return 0.5 * (self._heights[0] + self._heights[1])
        return self._body.height_m

    @property
    def visits(self) -> tuple[Visit, ...]:
        """Visits planned so far (they are planned as simulated time reaches them)."""
        return tuple(self._visits)

    def reset(self, rng: np.random.Generator) -> None:
        """Draw stature and standby spot, and plan the wait before the first visit.

        Takes one draw from ``rng`` to seed a private generator, so the operator's
        episode does not depend on what else consumes ``rng``.
        """
        self._rng = np.random.default_rng(int(rng.integers(0, 2**63)))
        self._body = Anthropometry(float(self._rng.uniform(*self._heights)))
        radius = self._standby_radius_m * math.sqrt(self._rng.uniform())
        bearing = self._rng.uniform(-0.5 * math.pi, 0.5 * math.pi)
        self._standby_spot = self._standby + radius * np.array(
            [math.cos(bearing), math.sin(bearing)]
        )
        pose = self._rest_at(self._standby_spot, _FACING_CELL_RAD)
        self._schedule = _Schedule(self._body, self._floor_z, pose)
        self._schedule.hold(self._rng.uniform(*self._first_visit))
        self._visits = []
        self._cache = None
        self._wait = None

    def observe_robot(self, view: RobotView) -> None:
        """See the robot at ``view.t_s``; a reacting variant that waits for it may start.

        The move starts at ``view.t_s``: keypoints of earlier times do not change.
        Open-loop variants ignore the robot.
        """
        t = check_time(view.t_s)
        if not self.reacts_to_robot:
            return
        _, schedule = self._require_reset()
        self._extend(t)
        wait = self._wait
        if wait is not None and wait.since_s <= t < schedule.end_s and wait.trigger(view):
            schedule.cut_last_hold(t)
            self._wait = None
            wait.resume(t)

    def _extend(self, t_s: float) -> None:
        """Plan until the schedule covers ``t_s``; a wait that runs out gives up there."""
        _, schedule = self._require_reset()
        while t_s >= schedule.end_s:
            wait = self._wait
            if wait is None:
                self._plan_visit()
            else:
                self._wait = None
                wait.resume(None)

    def plan_until(self, t_s: float) -> None:
        """Plan now every visit up to ``t_s`` that :meth:`keypoints_at` would plan later.

        A visit is planned in one go (tens of milliseconds) when time first reaches it; a
        real-time caller (the simulated camera of a dry run) plans ahead, so that no frame
        waits for it. The keypoints stay those of planning as time goes (the operator
        draws from its own generator); a wait still open at ``t_s`` is given up there, as
        ``keypoints_at(t_s)`` would, so a caller that shows a reacting variant the robot
        plans by observing it instead.
        """
        self._extend(check_time(t_s))

    def keypoints_at(self, t_s: float) -> FloatArray:
        """(18, 3) keypoints at ``t_s`` seconds after reset (plans visits as needed)."""
        t = check_time(t_s)
        _, schedule = self._require_reset()
        self._extend(t)
        index, s, pose = schedule.pose_at(t)
        segment = schedule.segments[index]
        if segment.delta is None:
            return self._held(index, pose, schedule).copy()
        keypoints = synthesize_skeleton(pose, schedule.body, self._floor_z)
        return keypoints if segment.gait is None else segment.gait.apply(keypoints, s, pose[YAW])

    def keypoints_at_times(self, times_s: Sequence[float]) -> FloatArray:
        """(N, 18, 3) keypoints at several times: :meth:`keypoints_at` of each, bit for bit.

        The poses of moving segments go through one batched skeleton evaluation (the same
        arithmetic as a single pose), which costs about as much as two single ones: for
        callers that know the times ahead (the cell simulation's frame ends).
        """
        times = [check_time(t) for t in times_s]
        _, schedule = self._require_reset()
        self._extend(max(times, default=0.0))
        out = np.empty((len(times), len(COCO18_INDEX), 3))
        moving_rows: list[int] = []
        moving_poses: list[FloatArray] = []
        stepping: list[tuple[int, Gait, float, float]] = []
        for row, t in enumerate(times):
            index, s, pose = schedule.pose_at(t)
            segment = schedule.segments[index]
            if segment.delta is None:
                out[row] = self._held(index, pose, schedule)
            else:
                moving_rows.append(row)
                moving_poses.append(pose)
                if segment.gait is not None:
                    stepping.append((row, segment.gait, s, float(pose[YAW])))
        if moving_rows:
            out[moving_rows] = synthesize_skeleton(
                np.array(moving_poses), schedule.body, self._floor_z
            )
        for row, gait, s, yaw in stepping:
            out[row] = gait.apply(out[row], s, yaw)
        return out

    def _held(self, index: int, pose: FloatArray, schedule: _Schedule) -> FloatArray:
        """Keypoints of the held pose of segment ``index`` (cached while it lasts)."""
        if self._cache is None or self._cache[0] != index:
            self._cache = (index, synthesize_skeleton(pose, schedule.body, self._floor_z))
        return self._cache[1]

    def _require_reset(self) -> tuple[Anthropometry, _Schedule]:
        if self._body is None or self._schedule is None:
            raise RuntimeError("call reset(rng) before using the operator")
        return self._body, self._schedule

    # -- planning -----------------------------------------------------------------

    def _rest_at(self, xy: FloatArray, yaw: float) -> FloatArray:
        pose = _REST.copy()
        pose[PELVIS_X], pose[PELVIS_Y], pose[YAW] = xy[0], xy[1], yaw
        return pose

    def _work_x(self, body: Anthropometry) -> float:
        """Pelvis x when standing at the table edge (belly just clear of it)."""
        return self._edge_x + body.radius_m("chest") + 0.02

    def _walk_limits(self, speed_mps: float) -> _Limits:
        return _Limits(speed_mps, self._walk_accel, MAX_HAND_SPEED_MPS * 0.95, self._arm_accel)

    def _reach_limits(self, hand_speed_mps: float) -> _Limits:
        return _Limits(
            MAX_WALKING_SPEED_MPS * 0.75, 2.5 * self._walk_accel, hand_speed_mps, self._arm_accel
        )

    def _turn_to(self, schedule: _Schedule, yaw: float, limits: _Limits) -> None:
        target = schedule.pose.copy()
        target[YAW] = schedule.pose[YAW] + _wrap(yaw - schedule.pose[YAW])
        schedule.move(target, limits, _TURN_MIN_S)

    def _walk_to(
        self,
        schedule: _Schedule,
        rng: np.random.Generator,
        xy: FloatArray,
        final_yaw: float | None,
    ) -> None:
        """Turn toward ``xy``, walk there at a peak speed drawn per walk, turn to ``final_yaw``."""
        limits = self._walk_limits(rng.uniform(*self._walk_speeds))
        step = np.asarray(xy, dtype=float) - schedule.pose[[PELVIS_X, PELVIS_Y]]
        if np.linalg.norm(step) > 1e-3:
            self._turn_to(schedule, math.atan2(step[1], step[0]), limits)
            target = schedule.pose.copy()
            target[[PELVIS_X, PELVIS_Y]] = xy
            schedule.move(target, limits, 0.0)
        if final_yaw is not None:
            self._turn_to(schedule, final_yaw, limits)

    def _lean_for(
        self, pose: FloatArray, body: Anthropometry, side: Side, target: FloatArray
    ) -> float | None:
        """Smallest forward lean that brings ``target`` within comfortable reach, or None."""
        leans = np.linspace(0.0, _MAX_LEAN_RAD, 53)
        poses = np.repeat(pose[None], len(leans), axis=0)
        poses[:, PITCH] = leans
        shoulders = synthesize_skeleton(poses, body, self._floor_z)[:, SHOULDER_INDEX[side]]
        reach = _REACH_FRACTION * (body.upper_arm_m + body.forearm_m + body.grasp_offset_m)
        ok = np.linalg.norm(shoulders - target, axis=1) <= reach
        return float(leans[np.argmax(ok)]) if ok.any() else None

    def _look_at(self, pose: FloatArray, body: Anthropometry, target: FloatArray) -> None:
        """Turn the head of ``pose`` (in place) toward ``target``."""
        gaze = trunk_rotation(pose).T @ (target - head_pivot(pose, body, self._floor_z))
        pose[HEAD_YAW] = float(np.clip(math.atan2(gaze[1], gaze[0]), -1.2, 1.2))
        pose[HEAD_PITCH] = float(
            np.clip(math.atan2(-gaze[2], math.hypot(gaze[0], gaze[1])), -0.5, 1.0)
        )

    def _with_arm(
        self, pose: FloatArray, body: Anthropometry, side: Side, target: FloatArray
    ) -> tuple[bool, FloatArray]:
        """Put the grasp point of one arm of ``pose`` (in place) at ``target``, over the table.

        A target so low that the hand would dip into the table top is raised until the
        hand's surface clears it. Returns whether the hand got there, and where "there" is.
        """
        goal = np.array(target, dtype=float)
        for _ in range(4):
            solution = solve_arm(pose, side, goal, body, self._floor_z)
            pose[ARM_SLICE[side]] = solution.angles
            keypoints = synthesize_skeleton(pose, body, self._floor_z)
            clearance = float(self._table.hand_clearance_m(keypoints, body)[_SIDE_ROW[side]])
            if clearance >= _TABLE_MARGIN_M:
                break
            goal[2] += _TABLE_MARGIN_M - clearance
        return solution.reached, goal

    def _support_target(
        self, pose: FloatArray, body: Anthropometry, side: Side, rng: np.random.Generator
    ) -> FloatArray:
        """Where a free hand rests on the table top: past the edge ahead, beside the body."""
        yaw = float(pose[YAW])
        forward = np.array([math.cos(yaw), math.sin(yaw)])
        left = np.array([-math.sin(yaw), math.cos(yaw)])
        outward = -1.0 if side == "right" else 1.0
        pelvis = pose[[PELVIS_X, PELVIS_Y]]
        ahead = self._table.distance_to_footprint_m(pelvis) + rng.uniform(0.08, 0.2)
        xy = pelvis + ahead * forward + outward * rng.uniform(0.2, 0.3) * body.scale * left
        return np.array([xy[0], xy[1], self._table_top_z + body.radius_m("hand")])

    def _reach_pose(
        self,
        start: FloatArray,
        body: Anthropometry,
        side: Side,
        targets: list[FloatArray],
        rng: np.random.Generator,
    ) -> tuple[FloatArray, bool, FloatArray]:
        """Pose with the ``side`` hand at ``targets[0]``, leaning enough for every target.

        The other hand rests on the table. Also returns whether the hand got there
        (if not, the lean is the deepest and the arm is stretched toward the target)
        and the grasp target it was given (raised where the table top is in the way).
        """
        leans = [self._lean_for(start, body, side, t) for t in targets]
        pose = start.copy()
        pose[PITCH] = max([0.15] + [_MAX_LEAN_RAD if lean is None else lean for lean in leans])
        other: Side = "left" if side == "right" else "right"
        self._with_arm(pose, body, other, self._support_target(pose, body, other, rng))
        self._look_at(pose, body, targets[0])
        reached, goal = self._with_arm(pose, body, side, targets[0])
        return pose, reached, goal

    def _hands_clear(self, schedule: _Schedule, start: FloatArray, target: FloatArray) -> bool:
        """Whether a move from ``start`` to ``target`` keeps both hands out of the table top."""
        poses = start + np.outer(_MIN_JERK, target - start)
        keypoints = synthesize_skeleton(poses, schedule.body, self._floor_z)
        return bool(self._table.hand_clearance_m(keypoints, schedule.body).min() >= 0.0)

    def _segment_clear(self, schedule: _Schedule, segment: _Segment) -> bool:
        """Whether a planned move keeps both hands out of the table top (steps included)."""
        if segment.delta is None:
            return True
        plan = _Schedule(schedule.body, self._floor_z, segment.start)
        keypoints = plan.path(segment.start + segment.delta, segment.gait)
        return bool(self._table.hand_clearance_m(keypoints, schedule.body).min() >= 0.0)

    def _lifted(self, pose: FloatArray, body: Anthropometry, lift_m: float) -> FloatArray:
        """``pose`` with each hand lower than ``lift_m`` over the table top raised to it."""
        out = pose.copy()
        keypoints = synthesize_skeleton(pose, body, self._floor_z)
        level = self._table_top_z + body.radius_m("hand") + lift_m
        for side, point in zip(_SIDES, grasp_points(keypoints, body), strict=True):
            if point[2] < level:
                solution = solve_arm(
                    out, side, np.array([point[0], point[1], level]), body, self._floor_z
                )
                out[ARM_SLICE[side]] = solution.angles
        return out

    def _move_clear(
        self, schedule: _Schedule, target: FloatArray, limits: _Limits, min_duration_s: float
    ) -> None:
        """Move the arms (and trunk) to ``target`` without a hand passing through the table top.

        When the direct move would, the hands are first raised over the table's height
        where they are (or the move ends by lowering them from there).
        """
        start = schedule.pose.copy()
        if not self._hands_clear(schedule, start, target):
            for lift_m in _LIFTS_M:
                for end in (start, target):
                    via = self._lifted(end, schedule.body, lift_m)
                    if self._hands_clear(schedule, start, via) and self._hands_clear(
                        schedule, via, target
                    ):
                        schedule.move(via, limits, _REACH_MIN_S)
                        schedule.move(target, limits, min_duration_s)
                        return
        schedule.move(target, limits, min_duration_s)

    def _step_to(self, schedule: _Schedule, rng: np.random.Generator, xy: FloatArray) -> None:
        """A few steps to ``xy`` without turning (forward or backward), at a slow walk."""
        limits = self._walk_limits(_STEP_SPEED_FRACTION * rng.uniform(*self._walk_speeds))
        target = schedule.pose.copy()
        target[[PELVIS_X, PELVIS_Y]] = xy
        schedule.move(target, limits, 0.0)

    def _clear_distance_m(self, body: Anthropometry) -> float:
        return _CLEAR_M * body.scale

    def _approach(
        self, schedule: _Schedule, rng: np.random.Generator, spot: FloatArray, yaw: float
    ) -> None:
        """Walk to ``spot`` at the table and face ``yaw`` there, the hands clear of the table.

        Straight there when that keeps the hanging hands off the table top (coming at the
        table head on); else to in front of ``spot``, far enough from the table that the
        hands swing clear as the operator turns to ``yaw``, and a few steps in from there.
        """
        trial = _Schedule(schedule.body, self._floor_z, schedule.pose)
        self._walk_to(trial, np.random.default_rng(0), spot, yaw)
        if all(self._segment_clear(trial, segment) for segment in trial.segments):
            self._walk_to(schedule, rng, spot, yaw)
            return
        clear = self._clear_distance_m(schedule.body)
        distance = self._table.distance_to_footprint_m(spot)
        before = spot + self._table.outward(spot) * max(clear - distance, 0.0)
        self._walk_to(schedule, rng, before, yaw)
        if np.linalg.norm(before - spot) > 1e-9:
            self._step_to(schedule, rng, spot)

    def _leave_table(self, schedule: _Schedule, rng: np.random.Generator) -> None:
        """Step straight back from the table until turning is clear of it."""
        pelvis = schedule.pose[[PELVIS_X, PELVIS_Y]].copy()
        clear = self._clear_distance_m(schedule.body)
        distance = self._table.distance_to_footprint_m(pelvis)
        if distance < clear:
            self._step_to(schedule, rng, pelvis + self._table.outward(pelvis) * (clear - distance))

    def _trunk_clear(self, pose: FloatArray, body: Anthropometry) -> bool:
        """Whether the trunk parts of ``pose`` stay above the table top over its footprint."""
        parts = BodyModel(body.height_m).capsules(synthesize_skeleton(pose, body, self._floor_z))
        for index in _TRUNK_PARTS:
            ends = np.array([parts.start_m[index], parts.end_m[index]])
            points = ends[0] + (ends[1] - ends[0]) * np.linspace(0.0, 1.0, 9)[:, None]
            low = points[:, 2] - parts.radius_m[index] < self._table_top_z
            if (low & self._table.inside(points)).any():
                return False
        return True

    def _wait_for(
        self,
        schedule: _Schedule,
        trigger: Callable[[RobotView], bool],
        resume: Callable[[float | None], None],
    ) -> None:
        """Stand still until ``trigger`` holds for a view of the robot (at most ``_MAX_WAIT_S``)."""
        self._wait = _Wait(schedule.end_s, trigger, resume)
        schedule.hold(_MAX_WAIT_S)

    def _check_objects_reachable(self) -> None:
        for height in self._heights:
            body = Anthropometry(height)
            for i, obj in enumerate(self._objects):
                side = self._arm_for(obj, None)
                for offset_m in (-_WORK_OFFSET_M, _WORK_OFFSET_M):
                    start = self._rest_at(
                        self._work_position(body, side, obj, offset_m), _FACING_CELL_RAD
                    )
                    if self._lean_for(start, body, side, obj) is None:
                        raise ValueError(
                            f"object {i} at {obj.tolist()} is out of reach for a {height:g} m "
                            f"operator at the table edge x = {self._edge_x:g} m (leaning up to "
                            f"{math.degrees(_MAX_LEAN_RAD):.0f} deg)"
                        )

    def _arm_for(self, target: FloatArray, rng: np.random.Generator | None) -> Side:
        """The hand on the target's side (facing -x, the right hand is at +y)."""
        centre = 0.5 * (self._table_y[0] + self._table_y[1])
        if target[1] == centre and rng is not None:
            return "right" if rng.uniform() < 0.5 else "left"
        return "right" if target[1] >= centre else "left"

    def _work_position(
        self, body: Anthropometry, side: Side, target: FloatArray, offset_m: float
    ) -> FloatArray:
        """Pelvis position at the table edge with the ``side`` shoulder in line with the target."""
        outward = 1.0 if side == "right" else -1.0
        return np.array(
            [self._work_x(body), target[1] - outward * 0.5 * body.shoulder_width_m + offset_m]
        )

    def _plan_visit(self) -> None:
        body, schedule = self._require_reset()
        rng = self._rng
        if rng is None:
            raise RuntimeError("call reset(rng) before using the operator")
        from hri_env.human.variants import PLANNERS  # the variants build on this module

        visit = PLANNERS[self._variant](self, body, schedule, rng)
        if visit is not None:
            self._finish(visit)

    def _finish(self, visit: Visit) -> None:
        """Record a visit and wait at the standby spot until the next one."""
        rng = self._rng
        assert rng is not None and self._schedule is not None
        self._visits.append(visit)
        self._schedule.hold(rng.uniform(*self._intervals))

    def _come_back(self, schedule: _Schedule, rng: np.random.Generator) -> None:
        self._leave_table(schedule, rng)
        self._walk_to(schedule, rng, self._standby_spot, _FACING_CELL_RAD)


def make_operator(name_or_path: str | Path, **layout: object) -> Operator:
    """An operator by variant name, or a replay of a recording file.

    Args:
        name_or_path: One of ``OPERATOR_NAMES``, ``motions:DIR`` (a folder of BVH clips,
            :mod:`hri_env.human.motions`), ``learned:PATH`` (a ``train-operator`` model,
            :mod:`hri_env.human.learned`) or the path of a recording (.npz).
        **layout: Keyword arguments of :class:`ScriptedOperator` (cell layout and
            ranges); ignored by "none" and by replays.

    Raises:
        ValueError: Neither a known name nor an existing file.
    """
    if isinstance(name_or_path, str) and name_or_path in SCRIPTED_VARIANTS:
        return ScriptedOperator(name_or_path, **layout)  # type: ignore[arg-type]
    if name_or_path == "none":
        return NoOperator()
    if is_motions(name_or_path):
        return motion_operator(name_or_path, **layout)  # type: ignore[arg-type]
    if isinstance(name_or_path, str) and name_or_path.startswith("learned:"):
        from hri_env.human.learned import learned_operator  # imports this module

        return learned_operator(name_or_path, **layout)
    path = Path(name_or_path)
    if path.is_file():
        return ReplayOperator(path)
    raise ValueError(
        f"unknown operator {str(name_or_path)!r}: expected one of {', '.join(OPERATOR_NAMES)}, "
        "motions:DIR, learned:MODEL.zip or the path of an existing recording file (.npz)"
    )
