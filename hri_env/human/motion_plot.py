"""A figure of an imported clip: top view, side view, heights and hand speeds.

Drawn on a :class:`matplotlib.figure.Figure` with the Agg canvas, never through ``pyplot``.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from hri_env.fileio import atomic_write
from hri_env.human.motion_import import HAND_SPEED_P99_MAX_MPS, wrist_speeds_mps
from hri_env.keypoints import COCO18_INDEX, COCO18_LIMBS
from hri_env.type_aliases import FloatArray

_SNAPSHOTS = 5


def plot_motion(
    path: str | Path,
    t_s: FloatArray,
    keypoints_m: FloatArray,
    synthesized: np.ndarray,
    *,
    table_x_range_m: tuple[float, float],
    table_y_range_m: tuple[float, float],
    floor_z_m: float,
    title: str,
) -> None:
    """Write the figure of an imported clip (PNG, atomically).

    Top and side views show skeleton snapshots evenly spread over the clip
    (measured keypoints solid, synthesized ones dashed) over the pelvis track and
    the table; the right-hand panels show heights above the floor and wrist speeds.
    """
    from matplotlib import colormaps
    from matplotlib.figure import Figure

    i = COCO18_INDEX
    fig = Figure(figsize=(12, 8), layout="constrained")
    axes = fig.subplots(2, 2)
    top, side, heights, speeds = axes[0, 0], axes[1, 0], axes[0, 1], axes[1, 1]
    frames = np.linspace(0, len(t_s) - 1, _SNAPSHOTS).astype(int)
    colors = colormaps["viridis"](np.linspace(0, 0.9, _SNAPSHOTS))
    pelvis = 0.5 * (keypoints_m[:, i["r_hip"]] + keypoints_m[:, i["l_hip"]])
    (x0, x1), (y0, y1) = table_x_range_m, table_y_range_m
    top.fill([x0, x1, x1, x0], [y0, y0, y1, y1], color="0.85", label="table")
    top.plot(pelvis[:, 0], pelvis[:, 1], color="0.5", lw=0.8, label="pelvis track")
    top.plot([0.0], [0.0], "ks", label="robot base")
    side.fill([x0, x1, x1, x0], [floor_z_m, floor_z_m, 0.0, 0.0], color="0.85", label="table")
    side.axhline(floor_z_m, color="0.3", lw=1.0)
    for frame, color in zip(frames, colors, strict=True):
        kp = keypoints_m[frame]
        for a, b in COCO18_LIMBS:
            style = "--" if synthesized[a] or synthesized[b] else "-"
            top.plot(kp[[a, b], 0], kp[[a, b], 1], style, color=color, lw=1.2)
            side.plot(kp[[a, b], 0], kp[[a, b], 2], style, color=color, lw=1.2)
        side.plot([], [], color=color, label=f"t = {t_s[frame]:.1f} s")
    for ax, ylabel in ((top, "y (m)"), (side, "z (m)")):
        ax.set_aspect("equal")
        ax.set_xlabel("x (m), robot base frame")
        ax.set_ylabel(ylabel)
        ax.legend(fontsize=7, loc="best")
    top.set_title("top view (dashed: synthesized)")
    side.set_title("side view")
    for name in ("nose", "neck", "r_wrist", "l_wrist"):
        heights.plot(t_s, keypoints_m[:, i[name], 2] - floor_z_m, lw=0.8, label=name)
    heights.axhline(-floor_z_m, color="0.5", ls=":", label="table top")
    heights.set_ylabel("height above floor (m)")
    heights.set_xlabel("t (s)")
    heights.legend(fontsize=7)
    v = wrist_speeds_mps(t_s, keypoints_m)
    speeds.plot(t_s[1:], v[:, 0], lw=0.6, label="right wrist")
    speeds.plot(t_s[1:], v[:, 1], lw=0.6, label="left wrist")
    speeds.axhline(2.0, color="0.4", ls="--", label="2.0 m/s (ISO 13855)")
    speeds.axhline(HAND_SPEED_P99_MAX_MPS, color="r", ls=":", label="plausibility limit (p99)")
    speeds.set_ylabel("speed (m/s)")
    speeds.set_xlabel("t (s)")
    speeds.legend(fontsize=7)
    fig.suptitle(title)
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=110)
    atomic_write(path, buffer.getvalue())
