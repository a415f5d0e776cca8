"""Audit of the stop bound: real category-2 stops rolled out against the judge's bound.

At trigger points along every kind of stretch of the task (straight segments, blends,
and the approach and retreat at the grasps), under several commands, the executor runs
on for the reaction time, then gets a stop; the path every collision capsule's axis
ends really travel until rest, and the time it takes, are compared with
:class:`~hri_env.robot.stop_bound.StopBound`'s bound at the trigger. A margin (bound
minus real) below zero would mean the judge under-reports.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from hri_env.robot.command import Regime, SpeedCommand
from hri_env.robot.model import RobotModel
from hri_env.robot.motion import JointState, SpeedExecutor
from hri_env.robot.stop_bound import StopBound
from hri_env.robot.task import PickPlaceTask

SEGMENT_KINDS: tuple[str, ...] = ("straight", "blend", "grasp")
"""Stretches audited: straight pieces, blends, and the approach/retreat at the grasps."""

AUDIT_COMMANDS: tuple[SpeedCommand, ...] = (Regime.FULL, Regime.REDUCED, 0.75, 0.5, 0.25)
"""Commands the robot runs under when the stop is triggered."""

_MAX_STOP_STEPS = 100_000


@dataclass(frozen=True, slots=True)
class AuditPoint:
    """One trigger: the bound and the real stop.

    Attributes:
        kind: One of :data:`SEGMENT_KINDS`.
        command: The command the robot ran under.
        s_rad: Path parameter at the trigger.
        segment: The task stretch, e.g. ``"above_b -> grasp_b"``.
        bound_time_s: The bound's time until rest.
        real_time_s: The rolled-out time until rest.
        bound_travel_m: (L,) the bound per capsule.
        real_travel_m: (L,) the real path of each capsule's faster axis end.
    """

    kind: str
    command: str
    s_rad: float
    segment: str
    bound_time_s: float
    real_time_s: float
    bound_travel_m: np.ndarray
    real_travel_m: np.ndarray


def command_label(command: SpeedCommand) -> str:
    """``full``, ``reduced``, ``stop`` or the override, e.g. ``0.5``."""
    return command.name.lower() if isinstance(command, Regime) else f"{command:g}"


def segment_kind(task: PickPlaceTask, state: JointState) -> str:
    """The kind of stretch the state is on (grasp approach/retreat first, then blend/straight)."""
    if "grasp" in task.segment_at(state.s_rad):
        return "grasp"
    piece = task.path.piece_index(state.s_rad)
    return "blend" if task.path.piece_curvatures[piece] > 0.0 else "straight"


def audit_stops(
    task: PickPlaceTask,
    bound: StopBound,
    *,
    reaction_time_s: float,
    planning_time_s: float,
    points: int = 20,
    commands: Sequence[SpeedCommand] = AUDIT_COMMANDS,
) -> list[AuditPoint]:
    """Roll out real stops at ``points`` triggers per segment kind and command.

    Args:
        task: The task (its path and model).
        bound: The stop bound of the task's timing.
        reaction_time_s: Hazard to command (the sensor's latency plus one frame).
        planning_time_s: The executor's t_calc.
        points: Triggers per segment kind and command (evenly spread over the moving
            states of one cycle of that kind).
        commands: The commands to audit under.

    Raises:
        ValueError: On points < 1.
    """
    if isinstance(points, bool) or not isinstance(points, int) or points < 1:
        raise ValueError(f"points must be an integer >= 1, got {points!r}")
    model = task.model
    follow_s = reaction_time_s + planning_time_s
    result = []
    for command in commands:
        executor = SpeedExecutor(
            task.timing,
            control_period_s=bound.control_period_s,
            planning_time_s=planning_time_s,
            passes=2,
        )
        executor.reset(command=command)
        candidates: dict[str, list[SpeedExecutor]] = {kind: [] for kind in SEGMENT_KINDS}
        while executor.state.pass_index == 0:
            state = executor.step()
            if state.sdot_radps > 0.0:
                candidates[segment_kind(task, state)].append(executor.clone())
        for kind, clones in candidates.items():
            if not clones:
                continue
            picks = np.unique(np.linspace(0, len(clones) - 1, points).round().astype(int))
            for index in picks.tolist():
                trigger = clones[index]
                state = trigger.state
                travel = bound.travel(state, (state.command, *state.pending), follow_s)
                real_time, real_travel = _roll_out_stop(trigger, model, reaction_time_s)
                result.append(
                    AuditPoint(
                        kind=kind,
                        command=command_label(command),
                        s_rad=state.s_rad,
                        segment=task.segment_at(state.s_rad),
                        bound_time_s=travel.time_s,
                        real_time_s=real_time,
                        bound_travel_m=travel.link_travel_m,
                        real_travel_m=real_travel,
                    )
                )
    return result


def _roll_out_stop(
    executor: SpeedExecutor, model: RobotModel, reaction_time_s: float
) -> tuple[float, np.ndarray]:
    """Follow for the reaction time, then stop: (time to rest, (L,) path of each capsule)."""
    executor = executor.clone()
    t0 = executor.state.t_s
    capsules = model.collision_capsules(executor.state.q_rad)
    count = len(capsules)
    last = np.concatenate((capsules.start_m, capsules.end_m))
    path = np.zeros(len(last))
    stopping = False
    for _ in range(_MAX_STOP_STEPS):
        if not stopping and executor.state.t_s >= t0 + reaction_time_s - 1e-9:
            executor.set_command(Regime.STOP)
            stopping = True
        state = executor.step()
        now = model.collision_capsules(state.q_rad)
        ends = np.concatenate((now.start_m, now.end_m))
        path += np.linalg.norm(ends - last, axis=1)
        last = ends
        if stopping and executor.command is Regime.STOP and state.sdot_radps == 0.0:
            stopped = executor.stopped_since_s
            return (state.t_s if stopped is None else stopped) - t0, np.maximum(
                path[:count], path[count:]
            )
    raise RuntimeError("the stop did not complete")


def summarize(points: Sequence[AuditPoint], link_names: Sequence[str]) -> dict[str, object]:
    """The smallest margins (bound minus real), per link and overall, and where they occur.

    The overall travel margin is over the links that move (a fixed base has margin 0).
    """

    def where(point: AuditPoint) -> dict[str, object]:
        return {
            "kind": point.kind,
            "command": point.command,
            "s_rad": round(point.s_rad, 6),
            "segment": point.segment,
        }

    links: dict[str, dict[str, Any]] = {}
    for i, name in enumerate(link_names):
        margins = [p.bound_travel_m[i] - p.real_travel_m[i] for p in points]
        worst = int(np.argmin(margins))
        moving = [p for p in points if p.real_travel_m[i] > 0.0]
        ratio = [p.bound_travel_m[i] / p.real_travel_m[i] for p in moving]
        links[name] = {
            "min_margin_m": float(margins[worst]),
            "at": where(points[worst]),
            "median_bound_over_real": float(np.median(ratio)) if ratio else None,
            "max_real_travel_m": float(max(p.real_travel_m[i] for p in points)),
        }
    time_margins = [p.bound_time_s - p.real_time_s for p in points]
    worst_time = int(np.argmin(time_margins))
    moving_links = [name for name in links if float(links[name]["max_real_travel_m"]) > 0.0]
    worst_link = min(moving_links or links, key=lambda name: float(links[name]["min_margin_m"]))
    return {
        "triggers": len(points),
        "min_travel_margin_m": links[worst_link]["min_margin_m"],
        "min_travel_margin_link": worst_link,
        "min_time_margin_s": float(time_margins[worst_time]),
        "min_time_margin_at": where(points[worst_time]),
        "max_real_time_s": float(max(p.real_time_s for p in points)),
        "per_kind": {kind: sum(p.kind == kind for p in points) for kind in SEGMENT_KINDS},
        "links": links,
    }
