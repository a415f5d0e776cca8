"""Check the judge's stop bound against real stops of the executor on a cell's task.

At N trigger points along every kind of stretch (straight segments, blends, the
approach and retreat at the grasps), under full and reduced speed and overrides 0.75,
0.5 and 0.25, the executor runs on for the sensor's reaction time (its latency plus
one frame), then stops. The real path of every robot link and the time to rest are
compared with the bound the judge uses at the trigger; the smallest margin (bound
minus real) and where it occurs are printed. A negative margin means the judge would
under-report: run this on your own cell before trusting a benchmark. Exit status: 0
when every margin is >= 0, 1 when one is negative, 2 for bad input.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from hri_env.commands.arguments import (
    add_cell_argument,
    add_sensor_argument,
    display_path,
    positive_int,
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the command's options."""
    add_cell_argument(parser)
    parser.add_argument(
        "--points",
        type=positive_int,
        default=20,
        metavar="N",
        help="trigger points per segment kind and command (default: %(default)s)",
    )
    add_sensor_argument(parser, "sensor whose latency sets the reaction time")
    parser.add_argument(
        "--frame-rate-hz",
        type=float,
        default=30.0,
        metavar="HZ",
        help="perception frame rate (default: %(default)s)",
    )
    parser.add_argument("--json", action="store_true", help="print JSON instead of a table")


def audit(cell_path: str | None, points: int, sensor: str, frame_rate_hz: float) -> dict[str, Any]:
    """Run the audit and return its JSON-ready summary."""
    from hri_env.cell import load_cell
    from hri_env.perception.sensor_file import sensor_model
    from hri_env.robot.model import RobotModel
    from hri_env.robot.stop_audit import AUDIT_COMMANDS, audit_stops, command_label, summarize
    from hri_env.robot.stop_bound import StopBound
    from hri_env.robot.task import PickPlaceTask

    if not 0.0 < frame_rate_hz <= 1000.0:
        raise ValueError(f"--frame-rate-hz must be in (0, 1000], got {frame_rate_hz:g}")
    cell = load_cell(cell_path)
    model = RobotModel(cell.robot.urdf_path)
    task = PickPlaceTask.from_cell(cell, model, cycles=2)
    bound = StopBound(task.timing, model, control_period_s=0.005)
    reaction_s = sensor_model(sensor).latency_s + 1.0 / frame_rate_hz
    planning_s = cell.timing.planning_time_s
    results = audit_stops(
        task, bound, reaction_time_s=reaction_s, planning_time_s=planning_s, points=points
    )
    summary = summarize(results, model.link_names)
    return {
        "cell": display_path(cell.path),
        "sensor": sensor,
        "reaction_time_s": reaction_s,
        "planning_time_s": planning_s,
        "control_period_s": bound.control_period_s,
        "commands": [command_label(c) for c in AUDIT_COMMANDS],
        "points": points,
        **summary,
    }


def render(data: dict[str, Any]) -> str:
    """A plain-text report of :func:`audit`'s summary."""
    lines = [
        f"cell {data['cell']}: {data['triggers']} stops ({data['points']} per segment kind "
        f"and command; commands {', '.join(data['commands'])})",
        f"reaction {data['reaction_time_s']:.4f} s ({data['sensor']} sensor: latency + one "
        f"frame) + planning {data['planning_time_s']:.3f} s",
        "",
        f"{'link':<12} {'min margin m':>12} {'bound/real':>10} {'max real m':>10}  where",
    ]
    for name, row in data["links"].items():
        at = row["at"]
        ratio = row["median_bound_over_real"]
        lines.append(
            f"{name:<12} {row['min_margin_m']:>12.4f} "
            f"{'-' if ratio is None else f'{ratio:.2f}':>10} {row['max_real_travel_m']:>10.3f}  "
            f"{at['kind']}, {at['command']}, {at['segment']} (s = {at['s_rad']:.3f})"
        )
    at = data["min_time_margin_at"]
    lines += [
        "",
        f"smallest travel margin: {data['min_travel_margin_m']:.4f} m "
        f"({data['min_travel_margin_link']})",
        f"smallest time margin: {data['min_time_margin_s']:.4f} s ({at['kind']}, "
        f"{at['command']}, {at['segment']}); longest real stop {data['max_real_time_s']:.3f} s",
        "bound holds"
        if min(data["min_travel_margin_m"], data["min_time_margin_s"]) >= 0
        else "BOUND VIOLATED: the judge would under-report on this cell",
    ]
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """Audit and print; 1 if the bound fails somewhere, 2 with a message for bad input."""
    from hri_env.config import ConfigError

    try:
        data = audit(args.cell, args.points, args.sensor, args.frame_rate_hz)
    except (ConfigError, ValueError, OSError) as error:
        print(f"hri-env audit-judge: {error}", file=sys.stderr)
        return 2
    print(json.dumps(data, indent=2) if args.json else render(data))
    return 0 if min(data["min_travel_margin_m"], data["min_time_margin_s"]) >= 0.0 else 1
