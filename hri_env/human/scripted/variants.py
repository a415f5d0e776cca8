"""The scripted operator's variants: one visit planner per variant.

Each planner appends one visit (walk in, act, leave) to the episode's schedule with the
motion primitives of :class:`~hri_env.human.scripted.primitives.Primitives`, randomized
by the episode's generator, and returns its :class:`Visit` (None when it gave up, or
when a reacting variant waits: it records the visit through ``Episode.finish`` once it
has seen what it waits for).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Final

import numpy as np

from hri_env.human.operator import RobotView
from hri_env.human.scripted.episode import Episode
from hri_env.human.scripted.primitives import (
    FACING_CELL_RAD,
    LIFTS_M,
    REACH_MIN_S,
    SIDES,
    WORK_OFFSET_M,
    Primitives,
)
from hri_env.human.scripted.schedule import Limits, Visit
from hri_env.human.skeleton import PITCH, Side
from hri_env.type_aliases import FloatArray

_MOVING_MPS: Final = 0.1
"""End-effector speed above which the robot counts as moving."""
_REACTION_DELAY_S: Final = (0.0, 1.5)
_REACH_MOMENT_S: Final = (0.0, 3.0)
_LEAN_OVER_PITCH_RAD: Final = (0.9, 1.25)
_LEAN_OVER_EXTRA_DWELL_S: Final = 1.5
_HANDOVER_RADIUS_M: Final = 0.25
"""The robot's hand counts as coming to an object within this distance of it (horizontal) ..."""
_HANDOVER_HEIGHT_M: Final = 0.35
"""... and this height above it."""


def _hold_then_return(
    cell: Primitives,
    episode: Episode,
    rest: FloatArray,
    limits: Limits,
    dwell_s: float,
    *,
    leave: bool = False,
) -> tuple[float, float]:
    """Hold the pose reached for ``dwell_s``, move back to ``rest``, then walk back.

    Every visit ends so; ``leave``: off to the side (``leave_table``) instead of back to
    the standby spot. Returns the dwell's (start, end) times.
    """
    schedule, rng = episode.schedule, episode.rng
    dwell = (schedule.end_s, schedule.end_s + dwell_s)
    schedule.hold(dwell_s)
    cell.move_clear(schedule, rest, limits, REACH_MIN_S)
    if leave:
        cell.leave_table(schedule, rng)
    else:
        cell.come_back(schedule, rng, episode.standby_xy_m)
    return dwell


def plan_replace_object(cell: Primitives, episode: Episode) -> Visit:
    """Walk in, swap an object on the table and leave."""
    body, schedule, rng = episode.body, episode.schedule, episode.rng
    start_s = schedule.end_s
    index = int(rng.integers(len(cell.objects_m)))
    target = cell.objects_m[index]
    side = cell.arm_for(target, rng)
    work = cell.work_position(body, side, target, rng.uniform(-WORK_OFFSET_M, WORK_OFFSET_M))
    limits = cell.reach_limits(rng.uniform(*cell.hand_speeds_mps))
    cell.approach(schedule, rng, work, FACING_CELL_RAD)
    schedule.hold(rng.uniform(0.2, 0.6))
    rest = schedule.pose.copy()
    reach, reached, goal = cell.reach_pose(rest, body, side, [target], rng)
    cell.move_clear(schedule, reach, limits, REACH_MIN_S)
    dwell = _hold_then_return(cell, episode, rest, limits, rng.uniform(*cell.dwells_s))
    grasped = goal if reached else None
    return Visit("replace_object", start_s, *dwell, schedule.end_s, side, grasped, index)


def plan_lean_in(cell: Primitives, episode: Episode) -> Visit:
    """Walk to the table, lean over it on both hands and look into the cell."""
    body, schedule, rng = episode.body, episode.schedule, episode.rng
    start_s = schedule.end_s
    centre = 0.5 * (cell.table_y_m[0] + cell.table_y_m[1])
    y = centre + 0.5 * (rng.uniform(*cell.table_y_m) - centre)
    limits = cell.reach_limits(rng.uniform(*cell.hand_speeds_mps))
    cell.approach(schedule, rng, np.array([cell.work_x(body), y]), FACING_CELL_RAD)
    schedule.hold(rng.uniform(0.2, 0.6))
    rest = schedule.pose.copy()
    lean = rest.copy()
    lean[PITCH] = rng.uniform(0.5, 0.9)
    for side in SIDES:
        cell.with_arm(lean, body, side, cell.support_target(lean, body, side, rng))
    cell.look_at(lean, body, np.array([0.0, 0.0, cell.table_top_z_m + 0.4]))
    cell.move_clear(schedule, lean, limits, REACH_MIN_S)
    dwell = _hold_then_return(cell, episode, rest, limits, rng.uniform(*cell.dwells_s))
    return Visit("lean_in", start_s, *dwell, schedule.end_s, None, None, None)


def plan_reach_across(cell: Primitives, episode: Episode) -> Visit:
    """Reach across the table toward the far side with one hand."""
    body, schedule, rng = episode.body, episode.schedule, episode.rng
    start_s = schedule.end_s
    side: Side = "right" if rng.uniform() < 0.5 else "left"
    outward = 1.0 if side == "right" else -1.0
    y_mid = float(cell.objects_m[:, 1].mean())
    x_path = float(cell.objects_m[:, 0].mean())
    limits = cell.reach_limits(rng.uniform(*cell.hand_speeds_mps))
    work = np.array([cell.work_x(body), y_mid + rng.uniform(-0.1, 0.1)])
    cell.approach(schedule, rng, work, FACING_CELL_RAD)
    schedule.hold(rng.uniform(0.2, 0.6))
    rest = schedule.pose.copy()
    height = cell.table_top_z_m + rng.uniform(0.1, 0.25, size=2)
    near = np.array(
        [x_path + rng.uniform(0.0, 0.1), y_mid + outward * rng.uniform(0.15, 0.25), height[0]]
    )
    far = np.array(
        [x_path + rng.uniform(0.0, 0.1), y_mid - outward * rng.uniform(0.0, 0.15), height[1]]
    )
    first, _, _ = cell.reach_pose(rest, body, side, [near, far], rng)
    across = first.copy()
    cell.look_at(across, body, far)
    reached, far = cell.with_arm(across, body, side, far)
    cell.move_clear(schedule, first, limits, REACH_MIN_S)
    cell.move_clear(schedule, across, limits, REACH_MIN_S)
    dwell = _hold_then_return(cell, episode, rest, limits, 0.5 * rng.uniform(*cell.dwells_s))
    target = far if reached else None
    return Visit("reach_across", start_s, *dwell, schedule.end_s, side, target, None)


def plan_walk_past(cell: Primitives, episode: Episode) -> Visit:
    """Walk past the table at a distance without touching anything."""
    body, schedule, rng = episode.body, episode.schedule, episode.rng
    start_s = schedule.end_s
    x = cell.edge_x_m + cell.clear_distance_m(body) + rng.uniform(0.0, 0.15)
    ends = (cell.table_y_m[0] - rng.uniform(0.6, 1.0), cell.table_y_m[1] + rng.uniform(0.6, 1.0))
    first, last = ends if rng.uniform() < 0.5 else ends[::-1]
    cell.walk_to(schedule, rng, np.array([x, first]), None)
    dwell_start = schedule.end_s
    cell.walk_to(schedule, rng, np.array([x, last]), None)
    dwell_end = schedule.end_s
    cell.come_back(schedule, rng, episode.standby_xy_m)
    return Visit("walk_past", start_s, dwell_start, dwell_end, schedule.end_s, None, None, None)


def plan_lean_over(cell: Primitives, episode: Episode) -> None:
    """Lean deep over a side edge of the table into the transfer path while the robot moves.

    Walks round the corner to the side edge beside the path, faces the table and,
    once the robot moves, leans the trunk and head over the table into its path.
    """
    body, schedule, rng = episode.body, episode.schedule, episode.rng
    start_s = schedule.end_s
    sign = 1.0 if rng.uniform() < 0.5 else -1.0
    edge_y = cell.table_y_m[1] if sign > 0 else cell.table_y_m[0]
    clear = cell.clear_distance_m(body)
    x = float(cell.objects_m[:, 0].mean()) + rng.uniform(-0.05, 0.1)
    spot = np.array([x, edge_y + sign * (body.radius_m("chest") + 0.02)])
    corner = np.array([cell.edge_x_m + clear, edge_y + sign * clear])
    cell.walk_to(schedule, rng, corner, None)
    cell.approach(schedule, rng, spot, -sign * 0.5 * math.pi)
    schedule.hold(rng.uniform(0.2, 0.6))
    rest = schedule.pose.copy()
    lean = rest.copy()
    lean[PITCH] = rng.uniform(*_LEAN_OVER_PITCH_RAD)
    while lean[PITCH] > 0.3 and not cell.trunk_clear(lean, body):
        lean[PITCH] -= 0.05
    for side in SIDES:
        cell.with_arm(lean, body, side, cell.support_target(lean, body, side, rng))
    cell.look_at(lean, body, np.array([x, 0.0, cell.table_top_z_m + 0.3]))
    limits = cell.reach_limits(rng.uniform(*cell.hand_speeds_mps))
    dwell_s = rng.uniform(*cell.dwells_s) + _LEAN_OVER_EXTRA_DWELL_S
    since = schedule.end_s + rng.uniform(*_REACTION_DELAY_S)

    def resume(t_s: float | None) -> None:
        cell.move_clear(schedule, lean, limits, REACH_MIN_S)
        dwell = _hold_then_return(cell, episode, rest, limits, dwell_s, leave=True)
        cell.walk_to(schedule, rng, corner, None)
        cell.come_back(schedule, rng, episode.standby_xy_m)
        episode.finish(Visit("lean_over", start_s, *dwell, schedule.end_s, None, None, None, t_s))

    episode.wait_for(lambda view: view.t_s >= since and view.ee_speed_mps > _MOVING_MPS, resume)


def plan_reach_into_path(cell: Primitives, episode: Episode) -> None:
    """Put a hand and forearm into the transfer path at a random moment of the motion.

    From the +x edge; holds it there briefly, withdraws.
    """
    body, schedule, rng = episode.body, episode.schedule, episode.rng
    start_s = schedule.end_s
    side: Side = "right" if rng.uniform() < 0.5 else "left"
    y_low, y_high = float(cell.objects_m[:, 1].min()), float(cell.objects_m[:, 1].max())
    margin = min(0.1, 0.5 * (y_high - y_low))
    target = np.array(
        [
            float(cell.objects_m[:, 0].mean()) + rng.uniform(-0.05, 0.1),
            rng.uniform(y_low + margin, y_high - margin),
            cell.table_top_z_m + rng.uniform(0.12, 0.35),
        ]
    )
    work = cell.work_position(body, side, target, rng.uniform(-WORK_OFFSET_M, WORK_OFFSET_M))
    limits = cell.reach_limits(rng.uniform(*cell.hand_speeds_mps))
    cell.approach(schedule, rng, work, FACING_CELL_RAD)
    schedule.hold(rng.uniform(0.2, 0.6))
    rest = schedule.pose.copy()
    reach, reached, goal = cell.reach_pose(rest, body, side, [target], rng)
    dwell_s = 0.5 * rng.uniform(*cell.dwells_s)
    since = schedule.end_s + rng.uniform(*_REACH_MOMENT_S)

    def resume(t_s: float | None) -> None:
        cell.move_clear(schedule, reach, limits, REACH_MIN_S)
        dwell = _hold_then_return(cell, episode, rest, limits, dwell_s)
        grasped = goal if reached else None
        episode.finish(
            Visit("reach_into_path", start_s, *dwell, schedule.end_s, side, grasped, None, t_s)
        )

    episode.wait_for(lambda view: view.t_s >= since and view.ee_speed_mps > _MOVING_MPS, resume)


def plan_handover_early(cell: Primitives, episode: Episode) -> None:
    """Reach for an object while the robot's hand is still at it.

    Stands at the +x edge in front of the object, hands raised ready, and reaches
    when the robot comes down to it.
    """
    body, schedule, rng = episode.body, episode.schedule, episode.rng
    start_s = schedule.end_s
    index = int(rng.integers(len(cell.objects_m)))
    target = cell.objects_m[index]
    side = cell.arm_for(target, rng)
    work = cell.work_position(body, side, target, rng.uniform(-WORK_OFFSET_M, WORK_OFFSET_M))
    limits = cell.reach_limits(rng.uniform(*cell.hand_speeds_mps))
    cell.approach(schedule, rng, work, FACING_CELL_RAD)
    schedule.hold(rng.uniform(0.2, 0.6))
    rest = schedule.pose.copy()
    reach, reached, goal = cell.reach_pose(rest, body, side, [target], rng)
    dwell_s = rng.uniform(*cell.dwells_s)
    # Waits with the hands raised over the table's height, ready to take the object.
    ready = cell.lifted(rest, body, LIFTS_M[0])
    cell.move_clear(schedule, ready, limits, REACH_MIN_S)
    since = schedule.end_s

    def at_the_object(view: RobotView) -> bool:
        ee = view.ee_m
        near = math.hypot(ee[0] - target[0], ee[1] - target[1]) <= _HANDOVER_RADIUS_M
        return view.t_s >= since and near and ee[2] <= target[2] + _HANDOVER_HEIGHT_M

    def resume(t_s: float | None) -> None:
        cell.move_clear(schedule, reach, limits, REACH_MIN_S)
        dwell = _hold_then_return(cell, episode, rest, limits, dwell_s)
        grasped = goal if reached else None
        episode.finish(
            Visit("handover_early", start_s, *dwell, schedule.end_s, side, grasped, index, t_s)
        )

    episode.wait_for(at_the_object, resume)


Planner = Callable[[Primitives, Episode], Visit | None]
"""Plans one visit of a variant (appending it to the episode's schedule)."""

PLANNERS: Final[dict[str, Planner]] = {
    "replace_object": plan_replace_object,
    "lean_in": plan_lean_in,
    "reach_across": plan_reach_across,
    "walk_past": plan_walk_past,
    "lean_over": plan_lean_over,
    "reach_into_path": plan_reach_into_path,
    "handover_early": plan_handover_early,
}
