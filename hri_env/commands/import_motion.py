"""Import a recorded motion-capture clip (BVH) as an operator recording (NPZ).

Reads the skeleton and motion, retargets it onto the COCO-18 keypoints of the
body model for a stature (hips, legs and face points synthesized and marked so),
places it in the cell (on the floor, facing the table from one side), writes the
replay format (``--operator FILE.npz`` plays it) and prints plausibility checks:
shoulder width and arm lengths for the stature, standing eye height, hand speeds.
Before retargeting, every tracked point's speed is checked per frame against a
human limit: short marker glitches are interpolated over (reported), and a clip
with faster motion that is no glitch is refused.
Mapping and placement: docs/operators.md ("Recorded motion").
Exit status: 0 when written (1 with ``--strict`` if a check fails), 2 with a
message on stderr for bad arguments, an unreadable clip or one it cannot repair.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

from hri_env.cell import load_cell
from hri_env.commands.arguments import display_path
from hri_env.config import ConfigError
from hri_env.human.motion_import import (
    BVH_UNITS_M,
    EULER_CONVENTIONS,
    SIDES,
    SYNTHESIZED,
    UP_AXES,
    Placement,
    import_clip,
    plausibility,
    read_clip,
)
from hri_env.human.replay import save_recording


def _offset(text: str) -> tuple[float, float]:
    try:
        x, y = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"must be two numbers X,Y in metres, got '{text}'"
        ) from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise argparse.ArgumentTypeError(f"must be finite, got '{text}'")
    return x, y


def _finite(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got '{text}'") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be finite, got '{text}'")
    return value


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the command's options."""
    parser.add_argument("clip", metavar="FILE.bvh", help="the motion-capture clip")
    parser.add_argument("--out", metavar="FILE.npz", required=True, help="recording to write")
    parser.add_argument(
        "--height", type=_finite, metavar="M", help="stature (default: the performer's estimate)"
    )
    parser.add_argument(
        "--side",
        choices=SIDES,
        help="table edge to work at (default: the cell's approach side); write --side=-y",
    )
    parser.add_argument(
        "--offset", type=_offset, default=(0.0, 0.0), metavar="X,Y", help="shift (m, base frame)"
    )
    parser.add_argument(
        "--yaw", type=_finite, default=0.0, metavar="DEG", help="extra turn after facing the table"
    )
    parser.add_argument("--plot", metavar="FILE.png", help="write a figure of the imported clip")
    parser.add_argument(
        "--cell", metavar="FILE", help="cell file (default: assets/cells/paper.toml)"
    )
    parser.add_argument(
        "--rotations",
        choices=EULER_CONVENTIONS,
        default=EULER_CONVENTIONS[0],
        help="how the rotation channels read (default: %(default)s, the clips' exporter; "
        "'channels' for standard BVH files)",
    )
    parser.add_argument(
        "--unit", choices=tuple(BVH_UNITS_M), default="mm", help="BVH length unit (default: mm)"
    )
    parser.add_argument(
        "--up", choices=UP_AXES, default="y", help="the BVH's vertical axis (default: y)"
    )
    parser.add_argument(
        "--mirror",
        choices=("auto", "yes", "no"),
        default="auto",
        help="mirror the input (auto: when its labels contradict its geometry)",
    )
    parser.add_argument("--strict", action="store_true", help="exit 1 when a check fails")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def run(args: argparse.Namespace) -> int:
    """Import, write, check; 2 with a message on stderr for bad input."""
    try:
        cell = load_cell(args.cell)
        layout = cell.layout
        side = args.side or layout.operator.approach_side
        low, high = layout.table.x_range_m if side[1] == "x" else layout.table.y_range_m
        placement = Placement(
            side=side,
            edge_m=high if side[0] == "+" else low,
            floor_z_m=layout.floor_z_m,
            offset_xy_m=args.offset,
            yaw_rad=math.radians(args.yaw),
        )
        mirror = {"auto": None, "yes": True, "no": False}[args.mirror]
        clip = read_clip(
            args.clip, convention=args.rotations, unit=args.unit, up_axis=args.up, mirror=mirror
        )
        recording = import_clip(
            clip,
            args.height,
            placement,
            source=f"hri-env import-motion {Path(args.clip).name} (side {side})",
        )
        save_recording(args.out, recording)
        if args.plot:
            from hri_env.human.motion_plot import plot_motion

            plot_motion(
                args.plot,
                recording.t_s,
                recording.keypoints_m,
                recording.synthesized,
                table_x_range_m=layout.table.x_range_m,
                table_y_range_m=layout.table.y_range_m,
                floor_z_m=layout.floor_z_m,
                title=f"{args.clip}: {recording.height_m:.2f} m, side {side}",
            )
    except (ConfigError, ValueError, OSError) as exc:
        print(f"hri-env import-motion: error: {exc}", file=sys.stderr)
        return 2
    assert recording.height_m is not None and clip.repair is not None
    checks = plausibility(
        recording.t_s, recording.keypoints_m, recording.height_m, layout.floor_z_m
    )
    data: dict[str, Any] = {
        "clip": args.clip,
        "out": display_path(Path(args.out)),
        "frames": clip.frames,
        "duration_s": clip.duration_s,
        "performer_stature_m": clip.stature_m,
        "height_m": recording.height_m,
        "mirrored_input": clip.mirrored,
        "side": side,
        "synthesized": list(SYNTHESIZED),
        "repair": clip.repair.as_dict(),
        "checks": [
            {
                "name": c.name,
                "value": c.value,
                "low": c.low,
                "high": c.high,
                "unit": c.unit,
                "ok": c.ok,
            }
            for c in checks
        ],
    }
    if args.plot:
        data["plot"] = display_path(Path(args.plot))
    print(json.dumps(data, indent=2) if args.json else render(data), end="\n" if args.json else "")
    return 1 if args.strict and not all(c.ok for c in checks) else 0


def render(data: dict[str, Any]) -> str:
    """The human-readable report."""
    lines = [
        f"clip {data['clip']}: {data['frames']} frames, {data['duration_s']:.2f} s",
        f"performer stature (from the arms) {data['performer_stature_m']:.2f} m; "
        f"imported at {data['height_m']:.2f} m, side {data['side']}"
        + (", input mirrored (labels contradicted the geometry)" if data["mirrored_input"] else ""),
        f"synthesized: {', '.join(data['synthesized'])}",
        f"repair: {data['repair']['summary']}",
        *(
            f"  {g['point']} {g['start_s']:.2f}-{g['end_s']:.2f} s ({g['frames']} frames, "
            f"{g['speed_mps']:.1f} m/s): interpolated"
            for g in data["repair"]["glitches"]
        ),
        "checks:",
    ]
    for c in data["checks"]:
        mark = "ok  " if c["ok"] else "FAIL"
        lines.append(
            f"  {mark} {c['name']:<28} {c['value']:7.3f} {c['unit']:<4}"
            f" (plausible {c['low']:.3f}-{c['high']:.3f})"
        )
    lines.append(f"wrote {data['out']}")
    if "plot" in data:
        lines.append(f"wrote {data['plot']}")
    return "\n".join(lines) + "\n"
