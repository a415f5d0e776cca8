"""Audit what the judge assumes about a stop against real stops of the executor on a cell.

A seeded random command schedule (full, reduced, stop, overrides; changed at random
perception frames) runs the cell's task for four cycles, so the robot is caught
accelerating, decelerating, with commands pending and at the end of a grasp dwell. From
trigger points of every stretch kind (straight, blend, grasp) and phase, the executor
follows the schedule's commands (or full speed, given at the trigger) until the stop is
given, the reaction time plus the cell's reaction jitter later, then stops to rest. The
real path of points on every collision capsule's surface and the time to rest are held
against the judge's bound in each mode:

- issued: the commands in force, pending and issued until the stop (the default judge);
- any: any command, full speed, until the stop (the cell option [judge] commands = "any");
- held: the former judge, the command in force and the pending ones without jitter; a
  reference only: its margin does not set the exit status.

Per mode it prints the smallest travel and time margins (bound minus real), where they
occur, and the smallest and median bound/real ratios. A negative margin in issued or any
means the judge would under-report on this cell. Exit status: 0 when every margin of
issued and any is >= 0, 1 when one is negative, 2 for bad input.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Any

from hri_env.commands.arguments import (
    add_cell_argument,
    add_sensor_argument,
    display_path,
    positive_int,
)

DEFAULT_POINTS = 250
"""Trigger points per stretch kind and phase of the default run."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the command's options."""
    add_cell_argument(parser)
    parser.add_argument(
        "--points",
        type=positive_int,
        default=DEFAULT_POINTS,
        metavar="N",
        help="trigger points per stretch kind and phase (default: %(default)s)",
    )
    parser.add_argument(
        "--seed", type=int, default=0, metavar="N", help="seed of the command schedule (default: 0)"
    )
    add_sensor_argument(parser, "sensor whose latency sets the reaction time")
    parser.add_argument(
        "--frame-rate-hz",
        type=float,
        default=30.0,
        metavar="HZ",
        help="perception frame rate, the rate of the schedule's commands (default: %(default)s)",
    )
    parser.add_argument(
        "--jitter-s",
        type=float,
        default=None,
        metavar="S",
        help="reaction jitter: how much later the real stop is given (default: the cell's "
        "timing.reaction_jitter_s)",
    )
    parser.add_argument("--json", action="store_true", help="print JSON instead of a table")


def audit(
    cell_path: str | None,
    points: int,
    sensor: str,
    frame_rate_hz: float,
    *,
    seed: int = 0,
    jitter_s: float | None = None,
) -> dict[str, Any]:
    """Run the audit and return its JSON-ready summary."""
    from hri_env.cell import load_cell
    from hri_env.perception.sensor_file import sensor_model
    from hri_env.robot.model import RobotModel
    from hri_env.robot.stop_audit import (
        JUDGE_MODES,
        SCHEDULE_CYCLES,
        SurfacePaths,
        audit_modes,
        mode_margin,
        summarize,
    )
    from hri_env.robot.stop_bound import StopBound
    from hri_env.robot.task import PickPlaceTask

    if not 0.0 < frame_rate_hz <= 1000.0:
        raise ValueError(f"--frame-rate-hz must be in (0, 1000], got {frame_rate_hz:g}")
    if jitter_s is not None and not (math.isfinite(jitter_s) and jitter_s >= 0.0):
        raise ValueError(f"--jitter-s must be finite and >= 0, got {jitter_s:g}")
    cell = load_cell(cell_path)
    control_period_s = 0.005
    model = RobotModel(cell.robot.urdf_path)
    task = PickPlaceTask.from_cell(cell, model, cycles=SCHEDULE_CYCLES + 1)
    bound = StopBound(task.timing, model, control_period_s=control_period_s)
    surfaces = SurfacePaths(task.path, model)
    reaction_s = sensor_model(sensor).latency_s + 1.0 / frame_rate_hz
    planning_s = cell.timing.planning_time_s
    jitter = cell.timing.reaction_jitter_s if jitter_s is None else jitter_s
    results = audit_modes(
        task,
        bound,
        reaction_time_s=reaction_s,
        planning_time_s=planning_s,
        jitter_s=jitter,
        points=points,
        seed=seed,
        frame_rate_hz=frame_rate_hz,
        surfaces=surfaces,
    )
    summary = summarize(results, model.link_names, surfaces.moving)
    holds = all(mode_margin(summary["modes"][mode]) >= 0.0 for mode in JUDGE_MODES)
    return {
        "cell": display_path(cell.path),
        "sensor": sensor,
        "seed": seed,
        "points": points,
        "cycles": SCHEDULE_CYCLES,
        "reaction_time_s": reaction_s,
        "planning_time_s": planning_s,
        "jitter_s": jitter,
        "control_period_s": bound.control_period_s,
        "follow_time_s": reaction_s + planning_s + jitter,
        "surface_points": surfaces.point_count,
        **summary,
        "exit_modes": list(JUDGE_MODES),
        "holds": holds,
    }


def _ratio(value: float | None) -> str:
    return "-" if value is None else f"{value:.3f}"


def _where(at: dict[str, Any]) -> str:
    pending = f", pending {'/'.join(at['pending'])}" if at["pending"] else ""
    issued = f", issued {'/'.join(at['issued'])}" if at["issued"] else ""
    return (
        f"{at['kind']} {at['phase']}, {at['segment']} (t = {at['t_s']:.3f} s, "
        f"s = {at['s_rad']:.3f}, speed {at['speed_fraction']:.2f}), {at['command']}"
        f"{pending}{issued}; roll-out {at['rollout']}"
    )


def render(data: dict[str, Any]) -> str:
    """A plain-text report of :func:`audit`'s summary."""
    phases = ", ".join(f"{name} {count}" for name, count in data["per_phase"].items())
    lines = [
        f"cell {data['cell']}: {data['triggers']} triggers of a random command schedule "
        f"(seed {data['seed']}, {data['cycles']} cycles; up to {data['points']} per stretch "
        f"kind and phase: {phases}); {data['surface_points']} capsule surface points",
        f"stop given {data['reaction_time_s']:.4f} s ({data['sensor']} sensor: latency + one "
        f"frame) + jitter {data['jitter_s']:.3f} s after the trigger; planning "
        f"{data['planning_time_s']:.3f} s; longest real stop {data['max_real_time_s']:.3f} s",
        "",
        f"{'mode':<8} {'travel margin mm':>16} {'link':<12} {'time margin ms':>14} "
        f"{'min ratio':>9} {'median':>7} {'time ratio':>10} {'exceeded':>9}",
    ]
    for mode, row in data["modes"].items():
        lines.append(
            f"{mode:<8} {1e3 * row['min_travel_margin_m']:>16.3f} "
            f"{row['min_travel_margin_link']:<12} {1e3 * row['min_time_margin_s']:>14.2f} "
            f"{_ratio(row['min_ratio']):>9} "
            f"{_ratio(row['median_ratio']):>7} {_ratio(row['min_time_ratio']):>10} "
            f"{row['violations']['triggers']:>9}"
        )
    lines.append("")
    for mode, row in data["modes"].items():
        lines.append(f"{mode}: {row['bound']}; against roll-outs {', '.join(row['rollouts'])}")
        lines.append(f"  travel worst: {_where(row['min_travel_margin_at'])}")
        lines.append(f"  time worst:   {_where(row['min_time_margin_at'])}")
    lines += [
        "",
        "held is the former judge's assumption, for reference: its margin does not set the "
        "exit status",
        "bound holds in " + " and ".join(data["exit_modes"])
        if data["holds"]
        else "BOUND VIOLATED in "
        + " or ".join(data["exit_modes"])
        + ": the judge would under-report on this cell",
    ]
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """Audit and print; 1 if the judge's bound fails somewhere, 2 with a message for bad input."""
    from hri_env.config import ConfigError

    try:
        data = audit(
            args.cell,
            args.points,
            args.sensor,
            args.frame_rate_hz,
            seed=args.seed,
            jitter_s=args.jitter_s,
        )
    except (ConfigError, ValueError, OSError) as error:
        print(f"hri-env audit-judge: {error}", file=sys.stderr)
        return 2
    print(json.dumps(data, indent=2) if args.json else render(data))
    return 0 if data["holds"] else 1
