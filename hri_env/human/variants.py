"""The scripted operator's variants: one visit planner per variant.

Each planner appends one visit (walk in, act, leave) to the operator's schedule with the
motion primitives of :class:`~hri_env.human.scripted.ScriptedOperator`, randomized by
the episode's generator, and returns its :class:`Visit` (None when it gave up).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Final

import numpy as np

from hri_env.human.anthropometry import Anthropometry
from hri_env.human.operator import RobotView
from hri_env.human.scripted import (
    _FACING_CELL_RAD,
    _LIFTS_M,
    _MOVING_MPS,
    _REACH_MIN_S,
    _SIDES,
    _WORK_OFFSET_M,
    ScriptedOperator,
    Visit,
    _Limits,
    _Schedule,
)
from hri_env.human.skeleton import PITCH, Side
from hri_env.type_aliases import FloatArray

_REACTION_DELAY_S: Final = (0.0, 1.5)
_REACH_MOMENT_S: Final = (0.0, 3.0)
_LEAN_OVER_PITCH_RAD: Final = (0.9, 1.25)
_LEAN_OVER_EXTRA_DWELL_S: Final = 1.5
_HANDOVER_RADIUS_M: Final = 0.25
"""The robot's hand counts as coming to an object within this distance of it (horizontal) ..."""
_HANDOVER_HEIGHT_M: Final = 0.35
"""... and this height above it."""


def _hold_then_return(
    op: ScriptedOperator,
    schedule: _Schedule,
    rng: np.random.Generator,
    rest: FloatArray,
    limits: _Limits,
    dwell_s: float,
    *,
    leave: bool = False,
) -> tuple[float, float]:
    """Hold the pose reached for ``dwell_s``, move back to ``rest``, then walk back.

    Every visit ends so; ``leave``: off to the side (``_leave_table``) instead of back to
    the standby spot. Returns the dwell's (start, end) times.
    """
    dwell = (schedule.end_s, schedule.end_s + dwell_s)
    schedule.hold(dwell_s)
    op._move_clear(schedule, rest, limits, _REACH_MIN_S)
    (op._leave_table if leave else op._come_back)(schedule, rng)
    return dwell


def plan_replace_object(
    op: ScriptedOperator, body: Anthropometry, schedule: _Schedule, rng: np.random.Generator
) -> Visit:
    """Walk in, swap an object on the table and leave."""
    start_s = schedule.end_s
    index = int(rng.integers(len(op._objects)))
    target = op._objects[index]
    side = op._arm_for(target, rng)
    work = op._work_position(body, side, target, rng.uniform(-_WORK_OFFSET_M, _WORK_OFFSET_M))
    limits = op._reach_limits(rng.uniform(*op._hand_speeds))
    op._approach(schedule, rng, work, _FACING_CELL_RAD)
    schedule.hold(rng.uniform(0.2, 0.6))
    rest = schedule.pose.copy()
    reach, reached, goal = op._reach_pose(rest, body, side, [target], rng)
    op._move_clear(schedule, reach, limits, _REACH_MIN_S)
    dwell = _hold_then_return(op, schedule, rng, rest, limits, rng.uniform(*op._dwells))
    grasped = goal if reached else None
    return Visit("replace_object", start_s, *dwell, schedule.end_s, side, grasped, index)


def plan_lean_in(
    op: ScriptedOperator, body: Anthropometry, schedule: _Schedule, rng: np.random.Generator
) -> Visit:
    """Walk to the table, lean over it on both hands and look into the cell."""
    start_s = schedule.end_s
    centre = 0.5 * (op._table_y[0] + op._table_y[1])
    y = centre + 0.5 * (rng.uniform(*op._table_y) - centre)
    limits = op._reach_limits(rng.uniform(*op._hand_speeds))
    op._approach(schedule, rng, np.array([op._work_x(body), y]), _FACING_CELL_RAD)
    schedule.hold(rng.uniform(0.2, 0.6))
    rest = schedule.pose.copy()
    lean = rest.copy()
    lean[PITCH] = rng.uniform(0.5, 0.9)
    for side in _SIDES:
        op._with_arm(lean, body, side, op._support_target(lean, body, side, rng))
    op._look_at(lean, body, np.array([0.0, 0.0, op._table_top_z + 0.4]))
    op._move_clear(schedule, lean, limits, _REACH_MIN_S)
    dwell = _hold_then_return(op, schedule, rng, rest, limits, rng.uniform(*op._dwells))
    return Visit("lean_in", start_s, *dwell, schedule.end_s, None, None, None)


def plan_reach_across(
    op: ScriptedOperator, body: Anthropometry, schedule: _Schedule, rng: np.random.Generator
) -> Visit:
    """Reach across the table toward the far side with one hand."""
    start_s = schedule.end_s
    side: Side = "right" if rng.uniform() < 0.5 else "left"
    outward = 1.0 if side == "right" else -1.0
    y_mid = float(op._objects[:, 1].mean())
    x_path = float(op._objects[:, 0].mean())
    limits = op._reach_limits(rng.uniform(*op._hand_speeds))
    work = np.array([op._work_x(body), y_mid + rng.uniform(-0.1, 0.1)])
    op._approach(schedule, rng, work, _FACING_CELL_RAD)
    schedule.hold(rng.uniform(0.2, 0.6))
    rest = schedule.pose.copy()
    height = op._table_top_z + rng.uniform(0.1, 0.25, size=2)
    near = np.array(
        [x_path + rng.uniform(0.0, 0.1), y_mid + outward * rng.uniform(0.15, 0.25), height[0]]
    )
    far = np.array(
        [x_path + rng.uniform(0.0, 0.1), y_mid - outward * rng.uniform(0.0, 0.15), height[1]]
    )
    first, _, _ = op._reach_pose(rest, body, side, [near, far], rng)
    across = first.copy()
    op._look_at(across, body, far)
    reached, far = op._with_arm(across, body, side, far)
    op._move_clear(schedule, first, limits, _REACH_MIN_S)
    op._move_clear(schedule, across, limits, _REACH_MIN_S)
    dwell = _hold_then_return(op, schedule, rng, rest, limits, 0.5 * rng.uniform(*op._dwells))
    target = far if reached else None
    return Visit("reach_across", start_s, *dwell, schedule.end_s, side, target, None)


def plan_walk_past(
    op: ScriptedOperator, body: Anthropometry, schedule: _Schedule, rng: np.random.Generator
) -> Visit:
    """Walk past the table at a distance without touching anything."""
    start_s = schedule.end_s
    x = op._edge_x + op._clear_distance_m(body) + rng.uniform(0.0, 0.15)
    ends = (op._table_y[0] - rng.uniform(0.6, 1.0), op._table_y[1] + rng.uniform(0.6, 1.0))
    first, last = ends if rng.uniform() < 0.5 else ends[::-1]
    op._walk_to(schedule, rng, np.array([x, first]), None)
    dwell_start = schedule.end_s
    op._walk_to(schedule, rng, np.array([x, last]), None)
    dwell_end = schedule.end_s
    op._come_back(schedule, rng)
    return Visit("walk_past", start_s, dwell_start, dwell_end, schedule.end_s, None, None, None)


def plan_lean_over(
    op: ScriptedOperator, body: Anthropometry, schedule: _Schedule, rng: np.random.Generator
) -> None:
    """Lean deep over a side edge of the table into the transfer path while the robot moves.

    Walks round the corner to the side edge beside the path, faces the table and,
    once the robot moves, leans the trunk and head over the table into its path.
    """
    start_s = schedule.end_s
    sign = 1.0 if rng.uniform() < 0.5 else -1.0
    edge_y = op._table_y[1] if sign > 0 else op._table_y[0]
    clear = op._clear_distance_m(body)
    x = float(op._objects[:, 0].mean()) + rng.uniform(-0.05, 0.1)
    spot = np.array([x, edge_y + sign * (body.radius_m("chest") + 0.02)])
    corner = np.array([op._edge_x + clear, edge_y + sign * clear])
    op._walk_to(schedule, rng, corner, None)
    op._approach(schedule, rng, spot, -sign * 0.5 * math.pi)
    schedule.hold(rng.uniform(0.2, 0.6))
    rest = schedule.pose.copy()
    lean = rest.copy()
    lean[PITCH] = rng.uniform(*_LEAN_OVER_PITCH_RAD)
    while lean[PITCH] > 0.3 and not op._trunk_clear(lean, body):
        lean[PITCH] -= 0.05
    for side in _SIDES:
        op._with_arm(lean, body, side, op._support_target(lean, body, side, rng))
    op._look_at(lean, body, np.array([x, 0.0, op._table_top_z + 0.3]))
    limits = op._reach_limits(rng.uniform(*op._hand_speeds))
    dwell_s = rng.uniform(*op._dwells) + _LEAN_OVER_EXTRA_DWELL_S
    since = schedule.end_s + rng.uniform(*_REACTION_DELAY_S)

    def resume(t_s: float | None) -> None:
        op._move_clear(schedule, lean, limits, _REACH_MIN_S)
        dwell = _hold_then_return(op, schedule, rng, rest, limits, dwell_s, leave=True)
        op._walk_to(schedule, rng, corner, None)
        op._come_back(schedule, rng)
        op._finish(Visit("lean_over", start_s, *dwell, schedule.end_s, None, None, None, t_s))

    op._wait_for(
        schedule, lambda view: view.t_s >= since and view.ee_speed_mps > _MOVING_MPS, resume
    )


def plan_reach_into_path(
    op: ScriptedOperator, body: Anthropometry, schedule: _Schedule, rng: np.random.Generator
) -> None:
    """Put a hand and forearm into the transfer path at a random moment of the motion.

    From the +x edge; holds it there briefly, withdraws.
    """
    start_s = schedule.end_s
    side: Side = "right" if rng.uniform() < 0.5 else "left"
    y_low, y_high = float(op._objects[:, 1].min()), float(op._objects[:, 1].max())
    margin = min(0.1, 0.5 * (y_high - y_low))
    target = np.array(
        [
            float(op._objects[:, 0].mean()) + rng.uniform(-0.05, 0.1),
            rng.uniform(y_low + margin, y_high - margin),
            op._table_top_z + rng.uniform(0.12, 0.35),
        ]
    )
    work = op._work_position(body, side, target, rng.uniform(-_WORK_OFFSET_M, _WORK_OFFSET_M))
    limits = op._reach_limits(rng.uniform(*op._hand_speeds))
    op._approach(schedule, rng, work, _FACING_CELL_RAD)
    schedule.hold(rng.uniform(0.2, 0.6))
    rest = schedule.pose.copy()
    reach, reached, goal = op._reach_pose(rest, body, side, [target], rng)
    dwell_s = 0.5 * rng.uniform(*op._dwells)
    since = schedule.end_s + rng.uniform(*_REACH_MOMENT_S)

    def resume(t_s: float | None) -> None:
        op._move_clear(schedule, reach, limits, _REACH_MIN_S)
        dwell = _hold_then_return(op, schedule, rng, rest, limits, dwell_s)
        grasped = goal if reached else None
        op._finish(
            Visit("reach_into_path", start_s, *dwell, schedule.end_s, side, grasped, None, t_s)
        )

    op._wait_for(
        schedule, lambda view: view.t_s >= since and view.ee_speed_mps > _MOVING_MPS, resume
    )


def plan_handover_early(
    op: ScriptedOperator, body: Anthropometry, schedule: _Schedule, rng: np.random.Generator
) -> None:
    """Reach for an object while the robot's hand is still at it.

    Stands at the +x edge in front of the object, hands raised ready, and reaches
    when the robot comes down to it.
    """
    start_s = schedule.end_s
    index = int(rng.integers(len(op._objects)))
    target = op._objects[index]
    side = op._arm_for(target, rng)
    work = op._work_position(body, side, target, rng.uniform(-_WORK_OFFSET_M, _WORK_OFFSET_M))
    limits = op._reach_limits(rng.uniform(*op._hand_speeds))
    op._approach(schedule, rng, work, _FACING_CELL_RAD)
    schedule.hold(rng.uniform(0.2, 0.6))
    rest = schedule.pose.copy()
    reach, reached, goal = op._reach_pose(rest, body, side, [target], rng)
    dwell_s = rng.uniform(*op._dwells)
    # Waits with the hands raised over the table's height, ready to take the object.
    ready = op._lifted(rest, body, _LIFTS_M[0])
    op._move_clear(schedule, ready, limits, _REACH_MIN_S)
    since = schedule.end_s

    def at_the_object(view: RobotView) -> bool:
        ee = view.ee_m
        near = math.hypot(ee[0] - target[0], ee[1] - target[1]) <= _HANDOVER_RADIUS_M
        return view.t_s >= since and near and ee[2] <= target[2] + _HANDOVER_HEIGHT_M

    def resume(t_s: float | None) -> None:
        op._move_clear(schedule, reach, limits, _REACH_MIN_S)
        dwell = _hold_then_return(op, schedule, rng, rest, limits, dwell_s)
        grasped = goal if reached else None
        op._finish(
            Visit("handover_early", start_s, *dwell, schedule.end_s, side, grasped, index, t_s)
        )

    op._wait_for(schedule, at_the_object, resume)


Planner = Callable[[ScriptedOperator, Anthropometry, _Schedule, np.random.Generator], Visit | None]
"""Plans one visit of a variant (appending it to the schedule)."""

PLANNERS: Final[dict[str, Planner]] = {
    "replace_object": plan_replace_object,
    "lean_in": plan_lean_in,
    "reach_across": plan_reach_across,
    "walk_past": plan_walk_past,
    "lean_over": plan_lean_over,
    "reach_into_path": plan_reach_into_path,
    "handover_early": plan_handover_early,
}
