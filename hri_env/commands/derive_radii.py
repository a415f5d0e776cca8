"""Derive the robot keypoint compensation radii from the robot's collision geometry.

Samples the surface of the URDF's collision capsules, assigns every point to the
nearest keypoint attached to its link and takes each keypoint's largest distance
(see docs/compensation-radii.md). Prints the result beside the cell's radii (the
method's, for the default cell) with the difference, and the plain nearest-keypoint
assignment's largest radius over q = 0 and a set of folded configurations.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import TYPE_CHECKING, Any

import numpy as np

from hri_env.cell import load_cell
from hri_env.commands.arguments import add_cell_argument, int_at_least
from hri_env.config import ConfigError
from hri_env.keypoints import ROBOT_KEYPOINTS
from hri_env.robot.compensation import (
    DEFAULT_CONFIGURATION_COUNT,
    DEFAULT_SAMPLES_PER_PRIMITIVE,
    derive_compensation_radii,
    nearest_keypoint_radii,
    sample_configurations,
)

if TYPE_CHECKING:
    from hri_env.robot.model import RobotModel

FORMATS = ("table", "json")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the command's options."""
    add_cell_argument(parser)
    parser.add_argument("--format", choices=FORMATS, default="table", help="output format")
    parser.add_argument(
        "--samples",
        type=int_at_least(16),
        default=DEFAULT_SAMPLES_PER_PRIMITIVE,
        metavar="N",
        help="surface points per collision primitive",
    )
    parser.add_argument(
        "--configurations",
        type=int_at_least(0),
        default=DEFAULT_CONFIGURATION_COUNT,
        metavar="N",
        help="random collision-free configurations for the plain assignment, besides q = 0",
    )


def run(args: argparse.Namespace) -> int:
    """Print the radii; 2 with a message on stderr for a bad cell or robot file."""
    from hri_env.robot.model import RobotModel  # pinocchio, loaded only to run

    try:
        cell = load_cell(args.cell)
        model = RobotModel(cell.robot.urdf_path)
        report = radii_report(model, cell.robot.radii_m, args.samples, args.configurations)
    except (ConfigError, ValueError, OSError) as exc:
        print(f"hri-env derive-radii: error: {exc}", file=sys.stderr)
        return 2
    data = {"cell": str(cell.path), **report}
    if args.format == "json":
        print(json.dumps(data, indent=2))
    else:
        print(render(data), end="")
    return 0


def radii_report(
    model: RobotModel,
    method_radii_m: np.ndarray,
    samples_per_primitive: int,
    configuration_count: int,
) -> dict[str, Any]:
    """Derived, method and plain-assignment radii per keypoint (the JSON output).

    Args:
        model: The robot model.
        method_radii_m: (9,) the cell's radii in ``ROBOT_KEYPOINTS`` order.
        samples_per_primitive: Surface points per collision primitive.
        configuration_count: Folded configurations besides q = 0 for the plain assignment.
    """
    derived = derive_compensation_radii(model, samples_per_primitive)
    qs = [np.zeros(model.nq), *sample_configurations(model, configuration_count)]
    plain = [nearest_keypoint_radii(model, q, samples_per_primitive) for q in qs]
    keypoints = {}
    for name, method in zip(ROBOT_KEYPOINTS, method_radii_m.tolist(), strict=True):
        keypoints[name] = {
            "derived_m": round(derived[name], 6),
            "method_m": method,
            "difference_m": round(derived[name] - method, 6),
            "nearest_max_m": round(max(radii[name] for radii in plain), 6),
        }
    return {
        "urdf": str(model.urdf_path),
        "samples_per_primitive": samples_per_primitive,
        "configurations": configuration_count,
        "keypoints": keypoints,
    }


def render(data: dict[str, Any]) -> str:
    """The report as a plain-text table."""
    lines = [
        f"robot: {data['urdf']}",
        f"method radii from: {data['cell']}",
        f"{data['samples_per_primitive']} samples per primitive; "
        f"plain assignment over q = 0 and {data['configurations']} collision-free configurations",
        "",
        f"{'keypoint':<9}{'derived_m':>11}{'method_m':>10}{'diff_m':>9}{'nearest_max_m':>15}",
    ]
    for name, row in data["keypoints"].items():
        lines.append(
            f"{name:<9}{row['derived_m']:>11.3f}{row['method_m']:>10.3f}"
            f"{row['difference_m']:>+9.3f}{row['nearest_max_m']:>15.3f}"
        )
    lines += [
        "",
        "derived: each point to the nearest keypoint of its own link (holds for every q);",
        "nearest_max: each point to the nearest keypoint overall, largest over the configurations.",
    ]
    return "\n".join(lines) + "\n"
