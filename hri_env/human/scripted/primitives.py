"""The motion primitives of a person at the cell's table: walk, turn, reach, lean.

Each primitive appends segments to a :class:`~hri_env.human.scripted.schedule.Schedule`
(drawing from the episode's generator where it randomizes) and keeps the hands out of
the table top: targets are raised, hands are lifted over the table's height before they
move over it, and the person steps back from the table before turning. The visit
planners of :mod:`~hri_env.human.scripted.variants` are built from them.

The person works from the +x edge of the table, facing -x (the robot base at the
origin); the standby spot lies beyond it (larger x).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Final

import numpy as np

from hri_env.human.anthropometry import MAX_HAND_SPEED_MPS, MAX_WALKING_SPEED_MPS, Anthropometry
from hri_env.human.body import PART_INDEX, BodyModel, grasp_points
from hri_env.human.scripted.schedule import MIN_JERK, Limits, Schedule, Segment
from hri_env.human.skeleton import (
    ARM_SLICE,
    HEAD_PITCH,
    HEAD_YAW,
    PELVIS_X,
    PELVIS_Y,
    PITCH,
    SHOULDER_INDEX,
    YAW,
    Pose,
    Side,
    head_pivot,
    solve_arm,
    synthesize_skeleton,
    trunk_rotation,
)
from hri_env.human.table import TableTop
from hri_env.type_aliases import FloatArray

FACING_CELL_RAD: Final = math.pi
"""Heading of a person facing the cell from the +x side."""
REACH_MIN_S: Final = 0.4
"""Shortest duration of a reach."""
SIDES: Final[tuple[Side, Side]] = ("right", "left")
WORK_OFFSET_M: Final = 0.05
"""Largest sideways offset of the work position from in front of the object."""
LIFTS_M: Final = (0.12, 0.25)
"""Heights over the table top a hand is raised to before it moves over the table."""
_REST: Final = Pose().as_vector()
_MAX_LEAN_RAD: Final = 1.3
_REACH_FRACTION: Final = 0.9
"""Targets are reached with the shoulder-to-hand distance at most this share of the arm."""
_TURN_MIN_S: Final = 0.6
_SIDE_ROW: Final[dict[Side, int]] = {"right": 0, "left": 1}
_TABLE_MARGIN_M: Final = 0.005
"""Least height of a hand's surface over the table top at a target."""
_CLEAR_M: Final = 0.45
"""Pelvis distance from the table (at 1.75 m stature) beyond which the hanging hands
swing clear of it when the operator turns."""
_STEP_SPEED_FRACTION: Final = 0.5
_TRUNK_PARTS: Final = tuple(PART_INDEX[p] for p in ("shoulders", "chest", "abdomen", "pelvis"))


def wrap_angle(angle: float) -> float:
    """``angle`` wrapped to [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


@dataclass(frozen=True, eq=False)
class Primitives:
    """The motion primitives of a person in one cell layout (validated by the operator).

    Attributes:
        objects_m: (K, 3) centres of the task objects, base frame.
        edge_x_m: x of the table edge the person works from.
        floor_z_m: Height of the floor.
        table_top_z_m: Height of the table top.
        table_y_m: (min, max) y of the table edge.
        walk_speeds_mps: Peak walking speed range, drawn per walk.
        hand_speeds_mps: Peak hand speed range, drawn per reach.
        walk_accel_mps2: Acceleration cap of trunk and head while walking.
        arm_accel_mps2: Acceleration cap of elbows and wrists.
        dwells_s: Time at a target, drawn per visit.
        table: The table top the hands keep out of.
    """

    objects_m: FloatArray
    edge_x_m: float
    floor_z_m: float
    table_top_z_m: float
    table_y_m: tuple[float, float]
    walk_speeds_mps: tuple[float, float]
    hand_speeds_mps: tuple[float, float]
    walk_accel_mps2: float
    arm_accel_mps2: float
    dwells_s: tuple[float, float]
    table: TableTop = field(init=False)

    def __post_init__(self) -> None:
        table = TableTop(self.edge_x_m, self.table_y_m, self.table_top_z_m)
        object.__setattr__(self, "table", table)

    def rest_at(self, xy: FloatArray, yaw: float) -> FloatArray:
        """The rest pose standing at ``xy`` on the floor, facing ``yaw``."""
        pose = _REST.copy()
        pose[PELVIS_X], pose[PELVIS_Y], pose[YAW] = xy[0], xy[1], yaw
        return pose

    def work_x(self, body: Anthropometry) -> float:
        """Pelvis x when standing at the table edge (belly just clear of it)."""
        return self.edge_x_m + body.radius_m("chest") + 0.02

    def walk_limits(self, speed_mps: float) -> Limits:
        """The caps of a walk at a peak speed of ``speed_mps``."""
        return Limits(
            speed_mps, self.walk_accel_mps2, MAX_HAND_SPEED_MPS * 0.95, self.arm_accel_mps2
        )

    def reach_limits(self, hand_speed_mps: float) -> Limits:
        """The caps of a reach at a peak hand speed of ``hand_speed_mps``."""
        return Limits(
            MAX_WALKING_SPEED_MPS * 0.75,
            2.5 * self.walk_accel_mps2,
            hand_speed_mps,
            self.arm_accel_mps2,
        )

    def turn_to(self, schedule: Schedule, yaw: float, limits: Limits) -> None:
        """Turn on the spot to face ``yaw`` (the short way round)."""
        target = schedule.pose.copy()
        target[YAW] = schedule.pose[YAW] + wrap_angle(yaw - schedule.pose[YAW])
        schedule.move(target, limits, _TURN_MIN_S)

    def walk_to(
        self,
        schedule: Schedule,
        rng: np.random.Generator,
        xy: FloatArray,
        final_yaw: float | None,
    ) -> None:
        """Turn toward ``xy``, walk there at a peak speed drawn per walk, turn to ``final_yaw``."""
        limits = self.walk_limits(rng.uniform(*self.walk_speeds_mps))
        step = np.asarray(xy, dtype=float) - schedule.pose[[PELVIS_X, PELVIS_Y]]
        if np.linalg.norm(step) > 1e-3:
            self.turn_to(schedule, math.atan2(step[1], step[0]), limits)
            target = schedule.pose.copy()
            target[[PELVIS_X, PELVIS_Y]] = xy
            schedule.move(target, limits, 0.0)
        if final_yaw is not None:
            self.turn_to(schedule, final_yaw, limits)

    def lean_for(
        self, pose: FloatArray, body: Anthropometry, side: Side, target: FloatArray
    ) -> float | None:
        """Smallest forward lean that brings ``target`` within comfortable reach, or None."""
        leans = np.linspace(0.0, _MAX_LEAN_RAD, 53)
        poses = np.repeat(pose[None], len(leans), axis=0)
        poses[:, PITCH] = leans
        shoulders = synthesize_skeleton(poses, body, self.floor_z_m)[:, SHOULDER_INDEX[side]]
        reach = _REACH_FRACTION * (body.upper_arm_m + body.forearm_m + body.grasp_offset_m)
        ok = np.linalg.norm(shoulders - target, axis=1) <= reach
        return float(leans[np.argmax(ok)]) if ok.any() else None

    def look_at(self, pose: FloatArray, body: Anthropometry, target: FloatArray) -> None:
        """Turn the head of ``pose`` (in place) toward ``target``."""
        gaze = trunk_rotation(pose).T @ (target - head_pivot(pose, body, self.floor_z_m))
        pose[HEAD_YAW] = float(np.clip(math.atan2(gaze[1], gaze[0]), -1.2, 1.2))
        pose[HEAD_PITCH] = float(
            np.clip(math.atan2(-gaze[2], math.hypot(gaze[0], gaze[1])), -0.5, 1.0)
        )

    def with_arm(
        self, pose: FloatArray, body: Anthropometry, side: Side, target: FloatArray
    ) -> tuple[bool, FloatArray]:
        """Put the grasp point of one arm of ``pose`` (in place) at ``target``, over the table.

        A target so low that the hand would dip into the table top is raised until the
        hand's surface clears it. Returns whether the hand got there, and where "there" is.
        """
        goal = np.array(target, dtype=float)
        for _ in range(4):
            solution = solve_arm(pose, side, goal, body, self.floor_z_m)
            pose[ARM_SLICE[side]] = solution.angles
            keypoints = synthesize_skeleton(pose, body, self.floor_z_m)
            clearance = float(self.table.hand_clearance_m(keypoints, body)[_SIDE_ROW[side]])
            if clearance >= _TABLE_MARGIN_M:
                break
            goal[2] += _TABLE_MARGIN_M - clearance
        return solution.reached, goal

    def support_target(
        self, pose: FloatArray, body: Anthropometry, side: Side, rng: np.random.Generator
    ) -> FloatArray:
        """Where a free hand rests on the table top: past the edge ahead, beside the body."""
        yaw = float(pose[YAW])
        forward = np.array([math.cos(yaw), math.sin(yaw)])
        left = np.array([-math.sin(yaw), math.cos(yaw)])
        outward = -1.0 if side == "right" else 1.0
        pelvis = pose[[PELVIS_X, PELVIS_Y]]
        ahead = self.table.distance_to_footprint_m(pelvis) + rng.uniform(0.08, 0.2)
        xy = pelvis + ahead * forward + outward * rng.uniform(0.2, 0.3) * body.scale * left
        return np.array([xy[0], xy[1], self.table_top_z_m + body.radius_m("hand")])

    def reach_pose(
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
        leans = [self.lean_for(start, body, side, t) for t in targets]
        pose = start.copy()
        pose[PITCH] = max([0.15] + [_MAX_LEAN_RAD if lean is None else lean for lean in leans])
        other: Side = "left" if side == "right" else "right"
        self.with_arm(pose, body, other, self.support_target(pose, body, other, rng))
        self.look_at(pose, body, targets[0])
        reached, goal = self.with_arm(pose, body, side, targets[0])
        return pose, reached, goal

    def hands_clear(self, schedule: Schedule, start: FloatArray, target: FloatArray) -> bool:
        """Whether a move from ``start`` to ``target`` keeps both hands out of the table top."""
        poses = start + np.outer(MIN_JERK, target - start)
        keypoints = synthesize_skeleton(poses, schedule.body, self.floor_z_m)
        return bool(self.table.hand_clearance_m(keypoints, schedule.body).min() >= 0.0)

    def segment_clear(self, schedule: Schedule, segment: Segment) -> bool:
        """Whether a planned move keeps both hands out of the table top (steps included)."""
        if segment.delta is None:
            return True
        plan = Schedule(schedule.body, self.floor_z_m, segment.start)
        keypoints = plan.path(segment.start + segment.delta, segment.gait)
        return bool(self.table.hand_clearance_m(keypoints, schedule.body).min() >= 0.0)

    def lifted(self, pose: FloatArray, body: Anthropometry, lift_m: float) -> FloatArray:
        """``pose`` with each hand lower than ``lift_m`` over the table top raised to it."""
        out = pose.copy()
        keypoints = synthesize_skeleton(pose, body, self.floor_z_m)
        level = self.table_top_z_m + body.radius_m("hand") + lift_m
        for side, point in zip(SIDES, grasp_points(keypoints, body), strict=True):
            if point[2] < level:
                solution = solve_arm(
                    out, side, np.array([point[0], point[1], level]), body, self.floor_z_m
                )
                out[ARM_SLICE[side]] = solution.angles
        return out

    def move_clear(
        self, schedule: Schedule, target: FloatArray, limits: Limits, min_duration_s: float
    ) -> None:
        """Move the arms (and trunk) to ``target`` without a hand passing through the table top.

        When the direct move would, the hands are first raised over the table's height
        where they are (or the move ends by lowering them from there).
        """
        start = schedule.pose.copy()
        if not self.hands_clear(schedule, start, target):
            for lift_m in LIFTS_M:
                for end in (start, target):
                    via = self.lifted(end, schedule.body, lift_m)
                    if self.hands_clear(schedule, start, via) and self.hands_clear(
                        schedule, via, target
                    ):
                        schedule.move(via, limits, REACH_MIN_S)
                        schedule.move(target, limits, min_duration_s)
                        return
        schedule.move(target, limits, min_duration_s)

    def step_to(self, schedule: Schedule, rng: np.random.Generator, xy: FloatArray) -> None:
        """A few steps to ``xy`` without turning (forward or backward), at a slow walk."""
        limits = self.walk_limits(_STEP_SPEED_FRACTION * rng.uniform(*self.walk_speeds_mps))
        target = schedule.pose.copy()
        target[[PELVIS_X, PELVIS_Y]] = xy
        schedule.move(target, limits, 0.0)

    def clear_distance_m(self, body: Anthropometry) -> float:
        """Pelvis distance from the table at which the hands swing clear in a turn."""
        return _CLEAR_M * body.scale

    def approach(
        self, schedule: Schedule, rng: np.random.Generator, spot: FloatArray, yaw: float
    ) -> None:
        """Walk to ``spot`` at the table and face ``yaw`` there, the hands clear of the table.

        Straight there when that keeps the hanging hands off the table top (coming at the
        table head on); else to in front of ``spot``, far enough from the table that the
        hands swing clear as the operator turns to ``yaw``, and a few steps in from there.
        """
        trial = Schedule(schedule.body, self.floor_z_m, schedule.pose)
        self.walk_to(trial, np.random.default_rng(0), spot, yaw)
        if all(self.segment_clear(trial, segment) for segment in trial.segments):
            self.walk_to(schedule, rng, spot, yaw)
            return
        clear = self.clear_distance_m(schedule.body)
        distance = self.table.distance_to_footprint_m(spot)
        before = spot + self.table.outward(spot) * max(clear - distance, 0.0)
        self.walk_to(schedule, rng, before, yaw)
        if np.linalg.norm(before - spot) > 1e-9:
            self.step_to(schedule, rng, spot)

    def leave_table(self, schedule: Schedule, rng: np.random.Generator) -> None:
        """Step straight back from the table until turning is clear of it."""
        pelvis = schedule.pose[[PELVIS_X, PELVIS_Y]].copy()
        clear = self.clear_distance_m(schedule.body)
        distance = self.table.distance_to_footprint_m(pelvis)
        if distance < clear:
            self.step_to(schedule, rng, pelvis + self.table.outward(pelvis) * (clear - distance))

    def trunk_clear(self, pose: FloatArray, body: Anthropometry) -> bool:
        """Whether the trunk parts of ``pose`` stay above the table top over its footprint."""
        parts = BodyModel(body.height_m).capsules(synthesize_skeleton(pose, body, self.floor_z_m))
        for index in _TRUNK_PARTS:
            ends = np.array([parts.start_m[index], parts.end_m[index]])
            points = ends[0] + (ends[1] - ends[0]) * np.linspace(0.0, 1.0, 9)[:, None]
            low = points[:, 2] - parts.radius_m[index] < self.table_top_z_m
            if (low & self.table.inside(points)).any():
                return False
        return True

    def check_objects_reachable(self, heights_m: tuple[float, float]) -> None:
        """Check that every object is in reach from the table edge at both statures.

        Raises:
            ValueError: Naming the object, the stature and the table edge.
        """
        for height in heights_m:
            body = Anthropometry(height)
            for i, obj in enumerate(self.objects_m):
                side = self.arm_for(obj, None)
                for offset_m in (-WORK_OFFSET_M, WORK_OFFSET_M):
                    start = self.rest_at(
                        self.work_position(body, side, obj, offset_m), FACING_CELL_RAD
                    )
                    if self.lean_for(start, body, side, obj) is None:
                        raise ValueError(
                            f"object {i} at {obj.tolist()} is out of reach for a {height:g} m "
                            f"operator at the table edge x = {self.edge_x_m:g} m (leaning up to "
                            f"{math.degrees(_MAX_LEAN_RAD):.0f} deg)"
                        )

    def arm_for(self, target: FloatArray, rng: np.random.Generator | None) -> Side:
        """The hand on the target's side (facing -x, the right hand is at +y)."""
        centre = 0.5 * (self.table_y_m[0] + self.table_y_m[1])
        if target[1] == centre and rng is not None:
            return "right" if rng.uniform() < 0.5 else "left"
        return "right" if target[1] >= centre else "left"

    def work_position(
        self, body: Anthropometry, side: Side, target: FloatArray, offset_m: float
    ) -> FloatArray:
        """Pelvis position at the table edge with the ``side`` shoulder in line with the target."""
        outward = 1.0 if side == "right" else -1.0
        return np.array(
            [self.work_x(body), target[1] - outward * 0.5 * body.shoulder_width_m + offset_m]
        )

    def come_back(
        self, schedule: Schedule, rng: np.random.Generator, standby_xy_m: FloatArray
    ) -> None:
        """Step back from the table and walk to the standby spot, facing the cell."""
        self.leave_table(schedule, rng)
        self.walk_to(schedule, rng, standby_xy_m, FACING_CELL_RAD)
