"""A person moved by velocity commands: the body of a learned operator.

The action (:data:`ACTION_SIZE` values in [-1, 1]) asks for target velocities of the
pelvis over the floor, the heading, the trunk (pitch, roll), the head (yaw, pitch) and
each hand's grasp point relative to its shoulder (in the trunk frame). A command holds
from the instant it is given (the last robot view) until the next one. The pose changes
only by integrating velocities that approach the targets at bounded acceleration, so
nothing teleports: within a command each group of degrees of freedom moves with
constant acceleration toward its target velocity and then at it, a closed form that
answers any time exactly (the ground truth looks back inside a frame). Then:

- speeds: the pelvis at most :data:`~hri_env.human.anthropometry.MAX_WALKING_SPEED_MPS`
  (1.6 m/s, ISO 13855 walking), each hand at most ``MAX_HAND_SPEED_MPS`` (2.0 m/s,
  the ISO 13855 arm-reach speed) relative to its shoulder, the angles at
  :data:`ANGULAR_SPEED_LIMITS_RADPS`; a target beyond a limit is clipped to it (the
  pelvis and hand limits are on the speed, so the direction is kept);
- ranges (:data:`ANGLE_RANGES_RAD`, clinical ranges of motion) and the reach of the arm
  (from the anthropometry: at most 0.999 of upper arm + forearm + half the hand) are
  enforced: a degree of freedom that reaches a bound stops there; the pelvis cannot
  enter the table (it stays a belly's depth outside its footprint) nor leave the cell's
  floor area; a hand over the table stays above its top;
- legs glide with the pelvis (no steps), as in the imported clips; the arms follow the
  hands by ``skeleton.solve_arm`` (elbow outward and down).

Everything a training reward needs to judge plausibility is measured per command
(:class:`Effort`): the change of the commanded target (jerk), the share of groups at
their speed limit, and how far the command pushed beyond a range. Worker events
(fetch at an object spot, replace at the tray spot in front of it) are counted too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Final

import numpy as np

from hri_env.geometry import point_capsule_distances
from hri_env.human.anthropometry import MAX_HAND_SPEED_MPS, MAX_WALKING_SPEED_MPS, Anthropometry
from hri_env.human.body import grasp_points
from hri_env.human.operator import RobotView, check_time
from hri_env.human.skeleton import (
    ARM_SLICE,
    HEAD_PITCH,
    HEAD_YAW,
    PELVIS_X,
    PELVIS_Y,
    PITCH,
    ROLL,
    SHOULDER_INDEX,
    YAW,
    Pose,
    Side,
    solve_arm,
    synthesize_skeleton,
    trunk_rotation,
)
from hri_env.keypoints import COCO18_INDEX
from hri_env.type_aliases import FloatArray

ACTION_NAMES: Final = (
    "pelvis_vx",
    "pelvis_vy",
    "yaw_rate",
    "trunk_pitch_rate",
    "trunk_roll_rate",
    "head_yaw_rate",
    "head_pitch_rate",
    "r_hand_vx",
    "r_hand_vy",
    "r_hand_vz",
    "l_hand_vx",
    "l_hand_vy",
    "l_hand_vz",
)
"""The action's components, each in [-1, 1] of its limit (pelvis in the base frame,
hands in the trunk frame: forward, left, up)."""
ACTION_SIZE: Final = len(ACTION_NAMES)

ANGULAR_SPEED_LIMITS_RADPS: Final = {
    "yaw": 3.0,
    "trunk_pitch": 1.5,
    "trunk_roll": 1.0,
    "head_yaw": 3.0,
    "head_pitch": 2.0,
}
"""Largest angular speeds (a brisk turn on the spot, a fast bow, a quick glance)."""

ANGLE_RANGES_RAD: Final = {
    "trunk_pitch": (-0.3, 1.3),
    "trunk_roll": (-0.5, 0.5),
    "head_yaw": (-1.3, 1.3),
    "head_pitch": (-1.0, 0.85),
}
"""Ranges of motion: trunk flexion 75 deg (hips and lumbar spine; the scripted lean_over
goes to 1.25 rad) and extension 17 deg, lateral flexion 29 deg, cervical rotation 75 deg,
extension 57 deg and flexion 49 deg, inside the clinical normal ranges (AAOS: lumbar
flexion 80-90 deg with the hips, lateral flexion 35 deg, cervical rotation 80 deg,
extension 60 deg, flexion 50 deg)."""

PELVIS_ACCEL_MPS2: Final = 4.0
"""Walking acceleration limit (the scripted operators' default)."""
HAND_ACCEL_MPS2: Final = 25.0
"""Hand acceleration limit (the scripted default; human models: 20-50 m/s^2, FACTS.md 4)."""
ANGULAR_ACCEL_RADPS2: Final = 12.0
"""Angular acceleration limit of the heading, trunk and head."""

FLOOR_AREA_M: Final = ((0.0, 3.5), (-2.0, 2.0))
"""Where the pelvis may go: x and y ranges over the floor (the cell's operator side)."""
HAND_MIN_FORWARD_M: Final = -0.25
"""A hand may be at most this far behind its shoulder (trunk frame)."""
HAND_MAX_INWARD_FRACTION: Final = 0.9
"""A hand may cross inward at most this share of the shoulder width."""
REACH_FRACTION: Final = 0.999
"""Largest shoulder-to-grasp distance as a share of the arm (``solve_arm``'s stretch)."""
TABLE_CLEARANCE_M: Final = 0.005
"""A grasp point over the table stays this far plus a hand radius above its top."""
WORKER_REACH_M: Final = 0.08
"""A worker's hand fetches at an object spot, and replaces at the tray, within this."""
WORKER_HAND_SPEED_MPS: Final = 0.5
"""... while slower than this (a grasp, not a swipe)."""
TRAY_OFFSET_M: Final = 0.15
"""The tray spot: this far inside the operator's table edge, in front of each object."""

_GROUPS: Final = (slice(0, 2), slice(2, 3), slice(3, 4), slice(4, 5), slice(5, 6), slice(6, 7))
_HANDS: Final[dict[Side, slice]] = {"right": slice(7, 10), "left": slice(10, 13)}
_SIDES: Final[tuple[Side, Side]] = ("right", "left")
_ANGLE_STATE: Final = {"trunk_pitch": 3, "trunk_roll": 4, "head_yaw": 5, "head_pitch": 6}
_NECK: Final = COCO18_INDEX["neck"]
_NOSE: Final = COCO18_INDEX["nose"]
_HIPS: Final = np.array([COCO18_INDEX["r_hip"], COCO18_INDEX["l_hip"]])
STATE_SIZE: Final = 13
"""pelvis x, y, yaw, trunk pitch, roll, head yaw, pitch, right and left hand offsets."""


def _limits() -> tuple[FloatArray, FloatArray, list[tuple[slice, float, float]]]:
    """Per action component its speed scale; per group (slice, speed limit, accel limit)."""
    scale = np.empty(ACTION_SIZE)
    groups: list[tuple[slice, float, float]] = [
        (slice(0, 2), MAX_WALKING_SPEED_MPS, PELVIS_ACCEL_MPS2)
    ]
    scale[0:2] = MAX_WALKING_SPEED_MPS
    for index, name in enumerate(("yaw", "trunk_pitch", "trunk_roll", "head_yaw", "head_pitch")):
        limit = ANGULAR_SPEED_LIMITS_RADPS[name]
        scale[2 + index] = limit
        groups.append((slice(2 + index, 3 + index), limit, ANGULAR_ACCEL_RADPS2))
    for hand in _HANDS.values():
        scale[hand] = MAX_HAND_SPEED_MPS
        groups.append((hand, MAX_HAND_SPEED_MPS, HAND_ACCEL_MPS2))
    return scale, scale.copy(), groups


_SCALE, _SPEED_LIMIT, _GROUP_LIMITS = _limits()


def target_velocity(action: FloatArray) -> FloatArray:
    """The clipped target velocities of an action (non-finite values count as 0).

    Each component is clipped to [-1, 1] and scaled by its limit; the pelvis and each
    hand are then limited in speed (the vector's norm), keeping the direction.
    """
    a = np.asarray(action, dtype=float).reshape(-1)
    if a.shape != (ACTION_SIZE,):
        raise ValueError(f"an operator action has {ACTION_SIZE} values, got shape {a.shape}")
    a = np.where(np.isfinite(a), a, 0.0)
    v = np.clip(a, -1.0, 1.0) * _SCALE
    for group, limit, _ in _GROUP_LIMITS:
        norm = float(np.linalg.norm(v[group]))
        if norm > limit:
            v[group] *= limit / norm
    return v


@dataclass(frozen=True)
class Effort:
    """How plausible the last command was (the adversary's penalty terms).

    Attributes:
        jerk: Mean square change of the normalized target velocity since the last command.
        at_limit: Share of the groups (pelvis, 5 angles, 2 hands) moving at >= 95 % of
            their speed limit at the end of the command.
        out_of_range: How far the motion pushed beyond ranges and the reach (m or rad,
            summed) over the command.
    """

    jerk: float = 0.0
    at_limit: float = 0.0
    out_of_range: float = 0.0


@dataclass(frozen=True)
class _Segment:
    """One command: from ``t0_s`` at state ``q0`` and velocity ``v0`` toward ``vt``."""

    t0_s: float
    q0: FloatArray
    v0: FloatArray
    vt: FloatArray

    def at(self, t_s: float) -> tuple[FloatArray, FloatArray]:
        """Unconstrained state and velocity at ``t_s``."""
        tau = max(t_s - self.t0_s, 0.0)
        q = self.q0 + self.v0 * tau
        v = self.vt.copy()
        for group, _, accel in _GROUP_LIMITS:
            dv = self.vt[group] - self.v0[group]
            change = float(np.linalg.norm(dv))
            if change <= 0.0:
                continue
            reach_s = change / accel
            if tau < reach_s:
                q[group] += dv * (tau * tau / (2.0 * reach_s))
                v[group] = self.v0[group] + dv * (tau / reach_s)
            else:
                q[group] += dv * (tau - 0.5 * reach_s)
        return q, v


class ControlledOperator:
    """A person in the cell whose motion follows velocity commands (module docstring).

    Args:
        object_positions_m: (N, 3) task object spots (fetch spots of the worker).
        standby_xy_m: Centre of the standby area (where an episode starts).
        standby_radius_m: Radius of the standby area.
        table_edge_x_m: x of the table edge the operator works at.
        table_y_range_m: y extent of the table.
        table_top_z_m: Height of the table top.
        floor_z_m: Height of the floor.
        height_range_m: Stature range; each episode draws one uniformly.
        name: The operator's name.

    The same layout keywords as :class:`~hri_env.human.scripted.ScriptedOperator` take
    (``sim.cell_sim.operator_layout``); the others are accepted and ignored.
    """

    reacts_to_robot: bool = True

    def __init__(
        self,
        object_positions_m: FloatArray,
        standby_xy_m: FloatArray,
        standby_radius_m: float,
        table_edge_x_m: float,
        table_y_range_m: tuple[float, float],
        floor_z_m: float,
        height_range_m: tuple[float, float],
        table_top_z_m: float = 0.0,
        name: str = "controlled",
        **_ignored: object,
    ) -> None:
        self.name = name
        self.objects_m = np.asarray(object_positions_m, dtype=float).reshape(-1, 3)
        self.trays_m = self.objects_m.copy()
        self.trays_m[:, 0] = table_edge_x_m - TRAY_OFFSET_M
        self.standby_xy_m = np.asarray(standby_xy_m, dtype=float)
        self.standby_radius_m = float(standby_radius_m)
        self.edge_x_m = float(table_edge_x_m)
        self.table_y_m = (float(table_y_range_m[0]), float(table_y_range_m[1]))
        self.top_z_m = float(table_top_z_m)
        self.floor_z_m = float(floor_z_m)
        self.height_range_m = (float(height_range_m[0]), float(height_range_m[1]))
        self.height_m = 0.5 * sum(self.height_range_m)
        self.body = Anthropometry(self.height_m)
        self._segments: list[_Segment] = []
        self._view: RobotView | None = None
        self._previous_view: RobotView | None = None
        self._last_target = np.zeros(ACTION_SIZE)
        self.effort = Effort()
        self.events = 0
        self._holding: list[int | None] = [None, None]
        self._cache: tuple[float, FloatArray] | None = None

    # -- episode ------------------------------------------------------------------

    def reset(self, rng: np.random.Generator) -> None:
        """Draw the stature and the start spot in the standby area (one draw of ``rng``)."""
        private = np.random.default_rng(int(rng.integers(2**63)))
        self.height_m = float(private.uniform(*self.height_range_m))
        self.body = Anthropometry(self.height_m)
        angle, radius = private.uniform(0.0, 2.0 * math.pi), private.uniform(0.0, 1.0)
        start = self.standby_xy_m + self.standby_radius_m * math.sqrt(radius) * np.array(
            [math.cos(angle), math.sin(angle)]
        )
        q = np.zeros(STATE_SIZE)
        q[0:2] = self._floor(start)[0]
        q[2] = math.pi  # facing the robot from the +x side
        pose = self._pose(q, arms=False)
        keypoints = synthesize_skeleton(pose, self.body, self.floor_z_m)
        hands = grasp_points(keypoints, self.body)
        rotation = trunk_rotation(pose)
        for row, side in enumerate(_SIDES):
            q[_HANDS[side]] = rotation.T @ (hands[row] - keypoints[SHOULDER_INDEX[side]])
        self._segments = [_Segment(0.0, q, np.zeros(STATE_SIZE), np.zeros(STATE_SIZE))]
        self._view = self._previous_view = None
        self._last_target = np.zeros(ACTION_SIZE)
        self.effort = Effort()
        self.events = 0
        self._holding = [None, None]
        self._cache = None

    def set_command(self, action: FloatArray) -> FloatArray:
        """Follow ``action`` from the last robot view on (time 0 before any view).

        Returns:
            The clipped target velocity.
        """
        self._require()
        t0 = self._view.t_s if self._view is not None else 0.0
        q, v, pushed = self._constrained(t0)
        target = target_velocity(action)
        normalized = target / _SCALE
        jerk = float(np.mean((normalized - self._last_target / _SCALE) ** 2))
        self._last_target = target
        self._segments = [*self._segments[-3:], _Segment(t0, q, v, target)]
        self._cache = None
        speeds = [float(np.linalg.norm(v[g])) / limit for g, limit, _ in _GROUP_LIMITS]
        at_limit = float(np.mean([s >= 0.95 for s in speeds]))
        self.effort = Effort(jerk, at_limit, pushed)
        return target

    def observe_robot(self, view: RobotView) -> None:
        """Remember the robot as seen now, and count the worker's events up to now."""
        self._previous_view, self._view = self._view, view
        self._count_events(view.t_s)

    # -- motion -------------------------------------------------------------------

    def state_at(self, t_s: float) -> tuple[FloatArray, FloatArray]:
        """(13,) constrained state and velocity at ``t_s`` (see :data:`STATE_SIZE`)."""
        q, v, _ = self._constrained(check_time(t_s))
        return q, v

    def keypoints_at(self, t_s: float) -> FloatArray:
        """(18, 3) keypoints at ``t_s``."""
        t = check_time(t_s)
        if self._cache is not None and self._cache[0] == t:
            return self._cache[1].copy()
        q, _, _ = self._constrained(t)
        keypoints = synthesize_skeleton(self._pose(q), self.body, self.floor_z_m)
        self._cache = (t, keypoints)
        return keypoints.copy()

    def _require(self) -> None:
        if not self._segments:
            raise RuntimeError("call reset(rng) before using the operator")

    def _segment(self, t_s: float) -> _Segment:
        for segment in reversed(self._segments):
            if segment.t0_s <= t_s:
                return segment
        return self._segments[0]

    def _constrained(self, t_s: float) -> tuple[FloatArray, FloatArray, float]:
        """State and velocity at ``t_s`` within the ranges, and how far they were exceeded.

        A component held at a bound has its velocity zeroed (it stops there).
        """
        self._require()
        segment = self._segment(t_s)
        raw, v = segment.at(t_s)
        q = raw.copy()
        for name, index in _ANGLE_STATE.items():
            low, high = ANGLE_RANGES_RAD[name]
            q[index] = min(max(q[index], low), high)
        q[0:2], pushed_out = self._floor(raw[0:2], segment.q0[0:2])
        for axis, (low, high) in enumerate(FLOOR_AREA_M):
            if not low <= raw[axis] <= high:
                v[axis] = 0.0
        if pushed_out is not None:
            v[0:2] -= min(float(v[0:2] @ pushed_out), 0.0) * pushed_out
        for side in _SIDES:
            hand = _HANDS[side]
            q[hand], v[hand] = self._hand_range(raw[hand], v[hand], side)
        excess = np.abs(raw - q)
        for index in _ANGLE_STATE.values():
            if excess[index] > 1e-12:
                v[index] = 0.0
        return q, v, float(excess.sum())

    def _floor(
        self, xy: FloatArray, from_xy: FloatArray | None = None
    ) -> tuple[FloatArray, FloatArray | None]:
        """Pelvis position kept on the floor area and out of the table.

        Args:
            xy: The position to constrain.
            from_xy: Where the motion came from (outside the table): the position is pushed
                back out through the side it entered by; the nearest side when None.

        Returns:
            The position and, when it was pushed out of the table, the outward normal.
        """
        (x_lo, x_hi), (y_lo, y_hi) = FLOOR_AREA_M
        p = np.array([min(max(xy[0], x_lo), x_hi), min(max(xy[1], y_lo), y_hi)])
        margin = self.body.radius_m("chest") + 0.02
        edge, low, high = self.edge_x_m + margin, self.table_y_m[0] - margin, self.table_y_m[1]
        high += margin
        if p[0] < edge and low < p[1] < high:
            depths = {(1.0, 0.0): edge - p[0], (0.0, -1.0): p[1] - low, (0.0, 1.0): high - p[1]}
            normal, depth = min(depths.items(), key=lambda item: item[1])
            if from_xy is not None and from_xy[0] >= edge:
                normal, depth = (1.0, 0.0), depths[(1.0, 0.0)]
            elif from_xy is not None and (from_xy[1] <= low or from_xy[1] >= high):
                normal = (0.0, -1.0) if from_xy[1] <= low else (0.0, 1.0)
                depth = depths[normal]
            p = p + depth * np.array(normal)
            return p, np.array(normal)
        return p, None

    def _hand_range(
        self, offset: FloatArray, velocity: FloatArray, side: Side
    ) -> tuple[FloatArray, FloatArray]:
        """A grasp offset (trunk frame, from the shoulder) within reach and range.

        A component held at a bound loses its velocity; at the reach sphere only the
        outward (radial) part is removed, so the hand slides along it.
        """
        body = self.body
        o, v = offset.copy(), velocity.copy()
        if o[0] < HAND_MIN_FORWARD_M:
            o[0], v[0] = HAND_MIN_FORWARD_M, max(v[0], 0.0)
        inward = HAND_MAX_INWARD_FRACTION * body.shoulder_width_m
        if side == "right" and o[1] > inward:
            o[1], v[1] = inward, min(v[1], 0.0)
        if side == "left" and o[1] < -inward:
            o[1], v[1] = -inward, max(v[1], 0.0)
        reach = REACH_FRACTION * (body.upper_arm_m + body.forearm_m + body.grasp_offset_m)
        shortest = abs(body.upper_arm_m - body.forearm_m - body.grasp_offset_m) + 0.05
        norm = float(np.linalg.norm(o))
        radial = o / norm if norm > 1e-9 else np.array([1.0, 0.0, 0.0])
        if norm > reach:
            o = radial * reach
            v -= max(float(v @ radial), 0.0) * radial
        elif norm < shortest:
            o = radial * shortest
            v -= min(float(v @ radial), 0.0) * radial
        return o, v

    def _pose(self, q: FloatArray, *, arms: bool = True) -> FloatArray:
        """The (17,) skeleton pose of a state (the arms solved for the hands)."""
        pose = Pose().as_vector()
        pose[PELVIS_X], pose[PELVIS_Y], pose[YAW] = q[0], q[1], q[2]
        pose[PITCH], pose[ROLL], pose[HEAD_YAW], pose[HEAD_PITCH] = q[3], q[4], q[5], q[6]
        if arms:
            for side, target in zip(_SIDES, self._hand_targets(q, pose), strict=True):
                pose[ARM_SLICE[side]] = solve_arm(
                    pose, side, target, self.body, self.floor_z_m
                ).angles
        return pose

    def _hand_targets(self, q: FloatArray, pose: FloatArray) -> FloatArray:
        """(2, 3) grasp targets in the base frame, kept above the table top over it."""
        keypoints = synthesize_skeleton(pose, self.body, self.floor_z_m)
        rotation = trunk_rotation(pose)
        targets = np.array([keypoints[SHOULDER_INDEX[s]] + rotation @ q[_HANDS[s]] for s in _SIDES])
        lowest = self.top_z_m + self.body.radius_m("hand") + TABLE_CLEARANCE_M
        over = (targets[:, 0] <= self.edge_x_m) & (
            (targets[:, 1] >= self.table_y_m[0]) & (targets[:, 1] <= self.table_y_m[1])
        )
        targets[over, 2] = np.maximum(targets[over, 2], lowest)
        targets[:, 2] = np.maximum(targets[:, 2], self.floor_z_m + 0.05)
        return targets

    # -- what the agent sees ------------------------------------------------------

    def observation(self) -> dict[str, FloatArray]:
        """The operator's observation at the last robot view (keys: :func:`observation_shapes`).

        The robot: its keypoints, their velocities (differences of the last two views;
        zero at the first), end-effector speed and speed fraction. The person: its state
        (heading as cos, sin), state velocity, grasp points, and the distance of the
        hands, nose, neck and hip midpoint to the robot's capsule surfaces.
        """
        view = self._view
        if view is None:
            raise RuntimeError("the operator has not seen the robot yet (observe_robot)")
        q, v, _ = self._constrained(view.t_s)
        keypoints = self.keypoints_at(view.t_s)
        hands = grasp_points(keypoints, self.body)
        velocities = np.zeros_like(view.keypoints_m)
        previous = self._previous_view
        if previous is not None and view.t_s > previous.t_s:
            velocities = (view.keypoints_m - previous.keypoints_m) / (view.t_s - previous.t_s)
        points = np.vstack([hands, keypoints[[_NOSE, _NECK]], keypoints[_HIPS].mean(axis=0)])
        separation = point_capsule_distances(points, view.capsules).min(axis=1)
        state = np.concatenate([q[0:2], [math.cos(q[2]), math.sin(q[2])], q[3:]])
        return {
            "robot_keypoints_m": view.keypoints_m.reshape(-1).astype(np.float32),
            "robot_velocities_mps": velocities.reshape(-1).astype(np.float32),
            "robot_speed": np.array([view.ee_speed_mps, view.speed_fraction], dtype=np.float32),
            "state": state.astype(np.float32),
            "state_velocity": v.astype(np.float32),
            "hands_m": hands.reshape(-1).astype(np.float32),
            "separation_m": separation.astype(np.float32),
        }

    # -- the worker's task --------------------------------------------------------

    def _count_events(self, t_s: float) -> None:
        """Fetch: a free hand still at an object spot; replace: that hand still at its tray."""
        if not self._segments:
            return
        keypoints = self.keypoints_at(t_s)
        hands = grasp_points(keypoints, self.body)
        _, v = self.state_at(t_s)
        for row, side in enumerate(_SIDES):
            if float(np.linalg.norm(v[_HANDS[side]])) > WORKER_HAND_SPEED_MPS:
                continue
            held = self._holding[row]
            spots = self.objects_m if held is None else self.trays_m[held : held + 1]
            near = np.linalg.norm(spots - hands[row], axis=1) <= WORKER_REACH_M
            if held is None and near.any():
                self._holding[row] = int(np.argmax(near))
                self.events += 1
            elif held is not None and near[0]:
                self._holding[row] = None
                self.events += 1


def observation_shapes() -> dict[str, tuple[int, ...]]:
    """The shape of each key of :meth:`ControlledOperator.observation`."""
    return {
        "robot_keypoints_m": (27,),
        "robot_velocities_mps": (27,),
        "robot_speed": (2,),
        "state": (STATE_SIZE + 1,),
        "state_velocity": (STATE_SIZE,),
        "hands_m": (6,),
        "separation_m": (5,),
    }
