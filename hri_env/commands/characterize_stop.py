"""Measure the executor's stopping time and distance on the cell's pick-and-place task.

Each transition (stop from full speed, full -> reduced, stop from reduced speed)
is triggered at many points along one task cycle while the robot runs on its
initial regime's profile, as ISO 10218-1 Annex B gathers stopping data; the
maximum (with where it occurs) and the median are printed. Times run from the
command, so they include the planning time t_calc. Stops and slow-downs run at
the cell's stop limit (robot.joint_acceleration_limit_radps2); the cycle is
planned with its motion limit (robot.motion_acceleration_limit_radps2). With
--write, the maxima go into a copy of the cell file as its [stopping_measured] table.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import TYPE_CHECKING, Any

import numpy as np

from hri_env.cell import CellSpec, load_cell, write_measured_stopping
from hri_env.commands.arguments import add_cell_argument, display_path
from hri_env.config import ConfigError

if TYPE_CHECKING:
    from hri_env.robot.stopping import StoppingCharacterization
    from hri_env.robot.task import PickPlaceTask

FORMATS = ("table", "json")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the command's options."""
    add_cell_argument(parser)
    parser.add_argument(
        "--points", type=int, default=200, metavar="N", help="trigger points per transition"
    )
    parser.add_argument(
        "--control-period-s",
        type=float,
        default=0.005,
        metavar="T",
        help="executor control period in s, 0.001 for FRI (default: %(default)s, the simulation's)",
    )
    parser.add_argument(
        "--write",
        metavar="CELL_OUT",
        help="write a copy of the cell file with the measured data as [stopping_measured]",
    )
    parser.add_argument("--format", choices=FORMATS, default="table", help="output format")


def run(args: argparse.Namespace) -> int:
    """Measure and print; 2 with a message on stderr for bad input."""
    from hri_env.robot.stopping import characterize_stops  # the compiled executor
    from hri_env.robot.task import PickPlaceTask  # pinocchio, loaded only to run

    try:
        cell = load_cell(args.cell)
        task = PickPlaceTask.from_cell(cell, cycles=1, check_stops=False)  # measures them
        result = characterize_stops(
            task.timing,
            control_period_s=args.control_period_s,
            planning_time_s=cell.timing.planning_time_s,
            points=args.points,
        )
        data = report(cell, task, result)
        if args.write:
            source = (
                f"hri-env characterize-stop: maxima over {args.points} trigger points of the "
                f"pick-and-place cycle, control period {result.control_period_s:g} s, "
                f"t_calc {result.planning_time_s:g} s"
            )
            data["written"] = str(
                write_measured_stopping(cell.path, args.write, result.measured(source))
            )
    except (ConfigError, ValueError, OSError) as exc:
        print(f"hri-env characterize-stop: error: {exc}", file=sys.stderr)
        return 2
    if args.format == "json":
        print(json.dumps(data, indent=2))
    else:
        print(render(data), end="")
    return 0


def report(cell: CellSpec, task: PickPlaceTask, result: StoppingCharacterization) -> dict[str, Any]:
    """The command's output as a JSON-ready dict: settings, then per transition its summary."""
    timing = task.timing
    dwell_s = task.grasp_dwell_s * (len(task.path.rest_s) - 1)  # every grasp after the start
    data: dict[str, Any] = {
        "cell": display_path(cell.path),
        **result.as_dict(),
        "stop_acceleration_limit_radps2": timing.stop_acceleration_limits_radps2.tolist(),
        "motion_acceleration_limit_radps2": timing.acceleration_limits_radps2.tolist(),
        "cycle_time_full_s": timing.full.duration_s() + dwell_s,
        "cycle_time_reduced_s": timing.reduced.duration_s() + dwell_s,
        "grasp_dwell_s": task.grasp_dwell_s,
        "peak_ee_speed_full_mps": float(np.max(np.sqrt(timing.full.sdot_sq) * timing.ee_gain)),
        "peak_ee_speed_reduced_mps": float(
            np.max(np.sqrt(timing.reduced.sdot_sq) * timing.ee_gain)
        ),
        "stated_stopping_time_full_s": cell.ssm.stopping_time_full_s,
    }
    for summary in data["transitions"].values():
        for key in [k for k in summary if k.endswith("_at_s_rad")]:
            summary[key.replace("_at_s_rad", "_at")] = task.segment_at(summary[key])
    return data


def _limits(values: list[float]) -> str:
    """One number when all joints share it, else the list."""
    if len(set(values)) == 1:
        return f"{values[0]:g}"
    return "[" + ", ".join(f"{v:g}" for v in values) + "]"


def render(data: dict[str, Any]) -> str:
    """The table format."""
    lines = [
        f"Stopping data of the executor on the pick-and-place cycle of {data['cell']}",
        f"{data['points']} trigger points per transition, control period "
        f"{data['control_period_s']:g} s, t_calc {data['planning_time_s']:g} s (included); "
        f"cycle {data['path_length_rad']:.3f} rad, {data['cycle_time_full_s']:.2f} s at full, "
        f"{data['cycle_time_reduced_s']:.2f} s at reduced speed, grasp dwells of "
        f"{data['grasp_dwell_s']:g} s included "
        f"(peak EE {data['peak_ee_speed_full_mps']:.3f} / "
        f"{data['peak_ee_speed_reduced_mps']:.3f} m/s)",
        f"joint limits (rad/s^2): stops and speed changes "
        f"{_limits(data['stop_acceleration_limit_radps2'])}, planned motion "
        f"{_limits(data['motion_acceleration_limit_radps2'])}",
        "",
        f"{'transition':<16} {'quantity':<20} {'max':>8} {'median':>8}  worst at",
    ]
    quantities = (
        ("time_s", "time (s)"),
        ("ee_distance_m", "EE distance (m)"),
        ("joint_distance_rad", "joint distance (rad)"),
    )
    for name, summary in data["transitions"].items():
        for index, (key, label) in enumerate(quantities):
            where = f"s = {summary[f'max_{key}_at_s_rad']:.3f} rad ({summary[f'max_{key}_at']})"
            lines.append(
                f"{name if index == 0 else '':<16} {label:<20} {summary[f'max_{key}']:>8.3f} "
                f"{summary[f'median_{key}']:>8.3f}  {where}"
            )
        lines.append(
            f"{'':<16} {'start EE speed (m/s)':<20} {summary['max_initial_ee_speed_mps']:>8.3f}"
        )
    lines += [
        "",
        f"The cell states t_s = {data['stated_stopping_time_full_s']:g} s from full speed.",
    ]
    if "written" in data:
        lines.append(f"Wrote the maxima as [stopping_measured] to {data['written']}")
    return "\n".join(lines) + "\n"
