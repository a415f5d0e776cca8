"""Summary and figure of one simulated run (what ``hri-env simulate`` reports).

:class:`RunTrace` collects, frame by frame, the few series the summary and the
figure need from :class:`~hri_env.sim.cell_sim.FrameResult`:

- the true minimum separation of each frame: the smallest ``min_distance_m``
  (surface distance between the robot's and the body's capsules) over the
  frame's ground-truth samples;
- the closest observed keypoint pair: the smallest distance between a tracked
  human keypoint and a robot keypoint (keypoint centres, no compensation radii);
- the end-effector speed of every control-rate state.

Figures are drawn on a :class:`matplotlib.figure.Figure` with the Agg canvas,
never through ``pyplot``.
"""

from __future__ import annotations

import io
import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hri_env.fileio import atomic_write
from hri_env.observation import closest_pair, make_observation
from hri_env.sim.cell_sim import FrameResult
from hri_env.type_aliases import FloatArray


def observed_pair_distance_m(frame: FrameResult) -> float:
    """The frame's closest observed keypoint pair, as the env's observation sees it.

    Returns:
        The distance in m; inf when no human keypoint is tracked.
    """
    observation = make_observation(
        frame.human_keypoints_m,
        frame.human_velocities_mps,
        frame.robot_keypoints_m,
        frame.robot_keypoint_velocities_mps,
        frame.robot.speed_fraction,
        frame.t_s,
    )
    return float(closest_pair(observation["distances_m"], observation["visible"])[0])


@dataclass(frozen=True)
class RunSummary:
    """The safety-relevant figures of one run.

    Attributes:
        task_time_s: Simulated time at the last frame (every cycle done when finished).
        cycles: Task cycles completed.
        finished: Whether every cycle of the task was completed.
        frames: Perception frames stepped (after the reset frame).
        min_separation_m: Smallest true surface distance robot-human (inf: nobody came).
        max_ee_speed_mps: Largest end-effector speed over the control-rate states.
        time_inside_protective_separation_s: Total duration of the frames whose true
            minimum separation was below ``protective_separation_m``.
        protective_separation_m: The S_p used (the cell's stop_from_full distance).
    """

    task_time_s: float
    cycles: int
    finished: bool
    frames: int
    min_separation_m: float
    max_ee_speed_mps: float
    time_inside_protective_separation_s: float
    protective_separation_m: float

    def as_dict(self) -> dict[str, Any]:
        """The fields as a JSON-ready dict (non-finite numbers become None)."""
        return {
            key: None if isinstance(value, float) and not math.isfinite(value) else value
            for key, value in asdict(self).items()
        }


class RunTrace:
    """Per-frame series of a run, collected with :meth:`add`."""

    def __init__(self) -> None:
        self._frame_t: list[float] = []
        self._frame_dt: list[float] = []
        self._true_m: list[float] = []
        self._observed_m: list[float] = []
        self._control_t: list[float] = []
        self._ee_speed: list[float] = []
        self._cycles = 0
        self._finished = False

    def __len__(self) -> int:
        return len(self._frame_t)

    def add(self, frame: FrameResult) -> None:
        """Record one frame (the reset frame first, then every stepped frame)."""
        previous = self._frame_t[-1] if self._frame_t else frame.t_s
        self._frame_t.append(frame.t_s)
        self._frame_dt.append(frame.t_s - previous)
        self._true_m.append(min(s.min_distance_m for s in frame.ground_truth))
        self._observed_m.append(observed_pair_distance_m(frame))
        states = frame.robot_states
        if self._control_t and states[-1].t_s <= self._control_t[-1]:
            states = ()  # a frame without new control steps (robot already finished)
        self._control_t.extend(s.t_s for s in states)
        self._ee_speed.extend(s.ee_speed_mps for s in states)
        self._cycles = frame.cycles_completed
        self._finished = frame.finished

    @property
    def frame_t_s(self) -> FloatArray:
        """(F,) frame end times."""
        return np.array(self._frame_t)

    @property
    def true_separation_m(self) -> FloatArray:
        """(F,) true minimum separation per frame (inf where nobody is present)."""
        return np.array(self._true_m)

    @property
    def observed_pair_distance_m(self) -> FloatArray:
        """(F,) closest observed keypoint-pair distance per frame (inf when none seen)."""
        return np.array(self._observed_m)

    @property
    def control_t_s(self) -> FloatArray:
        """(C,) control-rate state times."""
        return np.array(self._control_t)

    @property
    def ee_speed_mps(self) -> FloatArray:
        """(C,) end-effector speed of every control-rate state."""
        return np.array(self._ee_speed)

    def summary(self, protective_separation_m: float) -> RunSummary:
        """Summarize the run against the protective separation distance S_p.

        Raises:
            ValueError: Nothing was recorded.
        """
        if not self._frame_t:
            raise ValueError("nothing recorded yet")
        true_m = self.true_separation_m
        inside = float(np.sum(np.array(self._frame_dt)[true_m < protective_separation_m]))
        return RunSummary(
            task_time_s=self._frame_t[-1],
            cycles=self._cycles,
            finished=self._finished,
            frames=len(self._frame_t) - 1,
            min_separation_m=float(true_m.min()),
            max_ee_speed_mps=float(max(self._ee_speed)),
            time_inside_protective_separation_s=inside,
            protective_separation_m=float(protective_separation_m),
        )


def plot_run(
    trace: RunTrace,
    path: str | Path,
    *,
    protective_separation_m: float,
    full_speed_mps: float,
    reduced_speed_mps: float,
    title: str = "",
) -> Path:
    """Two-panel figure: separations over time (top), EE speed over time (bottom).

    Args:
        trace: The run.
        path: The PNG to write (atomically).
        protective_separation_m: S_p, drawn as a horizontal line in the top panel.
        full_speed_mps: Full-speed EE limit, a line in the bottom panel.
        reduced_speed_mps: Reduced-speed EE limit, a line in the bottom panel.
        title: Figure title.

    Returns:
        The path written.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=(7.0, 4.6), layout="constrained")
    FigureCanvasAgg(figure)
    top, bottom = figure.subplots(2, 1, sharex=True, height_ratios=(3, 2))
    t = trace.frame_t_s
    observed = np.where(
        np.isfinite(trace.observed_pair_distance_m), trace.observed_pair_distance_m, np.nan
    )
    true_m = np.where(np.isfinite(trace.true_separation_m), trace.true_separation_m, np.nan)
    top.plot(t, observed, color="#1f77b4", lw=1.0, label="closest observed keypoint pair")
    top.plot(t, true_m, color="black", lw=1.2, label="true minimum separation")
    top.axhline(protective_separation_m, color="#d62728", ls="--", lw=1.0)
    top.annotate(
        f"$S_p$ = {protective_separation_m:.2f} m",
        (1.0, protective_separation_m),
        xycoords=("axes fraction", "data"),
        xytext=(-4, 3),
        textcoords="offset points",
        ha="right",
        color="#d62728",
        fontsize=8,
    )
    top.set_ylabel("distance (m)")
    top.set_ylim(bottom=0.0)
    top.legend(loc="lower left", fontsize=8, frameon=False)
    bottom.plot(trace.control_t_s, trace.ee_speed_mps, color="black", lw=0.8)
    for speed, label in ((full_speed_mps, "full"), (reduced_speed_mps, "reduced")):
        bottom.axhline(speed, color="#7f7f7f", ls=":", lw=1.0)
        bottom.annotate(
            f"{label} {speed:g} m/s",
            (1.0, speed),
            xycoords=("axes fraction", "data"),
            xytext=(-4, 2),
            textcoords="offset points",
            ha="right",
            color="#555555",
            fontsize=8,
        )
    bottom.set_ylabel("EE speed (m/s)")
    bottom.set_xlabel("time (s)")
    bottom.set_ylim(0.0, 1.15 * full_speed_mps)
    for ax in (top, bottom):
        ax.grid(True, lw=0.3, alpha=0.6)
        ax.spines[["top", "right"]].set_visible(False)
        ax.set_xlim(0.0, max(float(t[-1]), 1e-3))
    if title:
        figure.suptitle(title, fontsize=10)
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=150)
    return atomic_write(path, buffer.getvalue())
