"""Report how far the body extends beyond the tracked keypoints' spheres.

For each ISO/TS 15066 region of the body model: the largest distance of a point of its
parts' capsule surfaces to the nearest sphere of the cell's tracked human keypoints
(radius h_compen), worst over a set of reference poses and standing; the keypoints
whose spheres are nearest there; and whether the region is tracked at all (built from a
tracked keypoint). See docs/coverage.md.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from hri_env.commands.arguments import display_path

if TYPE_CHECKING:
    from hri_env.human.body import BodyModel
    from hri_env.type_aliases import FloatArray

DEFAULT_HEIGHT_M = 1.75


def _height(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number (m), got '{text}'") from None


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the command's options."""
    parser.add_argument(
        "--cell", metavar="FILE", help="cell file (default: assets/cells/paper.toml)"
    )
    parser.add_argument(
        "--height",
        type=_height,
        default=DEFAULT_HEIGHT_M,
        metavar="M",
        help=f"stature of the person (default {DEFAULT_HEIGHT_M} m)",
    )
    parser.add_argument("--json", action="store_true", help="print JSON instead of a table")


def run(args: argparse.Namespace) -> int:
    """Print the coverage; 2 with a message on stderr for a bad cell or height."""
    from hri_env.cell import load_cell
    from hri_env.config import ConfigError
    from hri_env.human.body import BodyModel
    from hri_env.keypoints import HUMAN_KEYPOINTS

    try:
        cell = load_cell(args.cell)
        data = coverage_report(BodyModel(args.height), HUMAN_KEYPOINTS, cell.human.radii_m)
    except (ConfigError, ValueError, OSError) as exc:
        print(f"hri-env coverage: error: {exc}", file=sys.stderr)
        return 2
    data = {"cell": display_path(cell.path), **data}
    if args.json:
        print(json.dumps(data, indent=2))
    else:
        print(render(data), end="")
    return 0


def coverage_report(
    body: BodyModel, keypoints: Sequence[str], radii_m: Sequence[float] | FloatArray
) -> dict[str, Any]:
    """The report as JSON-ready data: the inputs, then per region and per part.

    Args:
        body: The :class:`~hri_env.human.body.BodyModel`.
        keypoints: Tracked keypoint names.
        radii_m: Their radii, in the same order.
    """
    from hri_env.human.coverage import REFERENCE_POSES, body_coverage

    parts, regions = body_coverage(body, keypoints, radii_m)

    def row(item: Any) -> dict[str, Any]:
        return {
            "uncovered_m": round(item.uncovered_m, 4),
            "standing_uncovered_m": round(item.uncovered_by_pose_m["standing"], 4),
            "exposed_uncovered_m": round(item.exposed_uncovered_m, 4),
            "pose": item.pose,
            "nearest": list(item.nearest),
            "touched": item.touched,
            "tracked": item.tracked,
        }

    return {
        "height_m": body.height_m,
        "keypoint_radius_m": {k: float(r) for k, r in zip(keypoints, radii_m, strict=True)},
        "poses": [name for name, _ in REFERENCE_POSES],
        "untracked_regions": [r.region for r in regions if not r.tracked],
        "regions": {r.region: {"part": r.part, **row(r)} for r in regions},
        "parts": {p.part: {"region": p.region, **row(p)} for p in parts},
    }


def render(data: dict[str, Any]) -> str:
    """The per-region part of the report as a plain-text table."""
    lines = [
        f"cell: {data['cell']}; stature {data['height_m']:.2f} m; "
        f"poses: {', '.join(data['poses'])}",
        "",
        f"{'region':<15}{'worst_m':>8}{'standing_m':>11}{'exposed_m':>10}  "
        f"{'worst pose':<16}{'part':<12}nearest spheres",
    ]
    for region, r in data["regions"].items():
        mark = "  UNTRACKED" if not r["tracked"] else ""
        lines.append(
            f"{region:<15}{r['uncovered_m']:>8.3f}{r['standing_uncovered_m']:>11.3f}"
            f"{r['exposed_uncovered_m']:>10.3f}  {r['pose']:<16}{r['part']:<12}"
            f"{', '.join(r['nearest'])}{mark}"
        )
    lines += [
        "",
        "worst: largest distance of a point of the region's capsule surfaces to the nearest",
        "tracked sphere over the poses; standing: in the standing pose; exposed: only the",
        "surface outside the other parts. UNTRACKED: built from no tracked keypoint.",
    ]
    return "\n".join(lines) + "\n"
