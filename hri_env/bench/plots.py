"""Benchmark figures: task time per policy with its safety outcome, and per-run timelines.

Figures are drawn on :class:`matplotlib.figure.Figure` objects with the Agg canvas, never
through ``pyplot``, so plotting changes no global backend state and needs no display.
"""

from __future__ import annotations

import io
from collections.abc import Mapping
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Patch

from hri_env.bench.records import REGIME_NAMES, Timeline
from hri_env.bench.stats import COUNT, PolicySummary
from hri_env.fileio import atomic_write
from hri_env.policies.spec import ResolvedPolicy

REGIME_COLORS: Mapping[str, str] = {"stop": "#d62728", "reduced": "#ff7f0e", "full": "#2ca02c"}
"""Colour of each regime in the timeline band and the threshold lines."""

OUTCOME_COLORS: Mapping[str, str] = {
    "safe": "#4c9f70",
    "violations": "#f0a030",
    "head contact, robot at rest": "#8e44ad",
    "unsafe contacts": "#c0392b",
}
"""Bar colour by the worst safety outcome of any seed (an admissible head contact, with
the robot at rest, apart from an unsafe one)."""

VIOLATION_COLOR = "#7b1fa2"
"""Shading of the judge's violation spans on the timeline (apart from the stop red)."""

CONTACT_MARKERS: Mapping[str, tuple[str, str]] = {
    "admissible contact": ("o", "#2ca02c"),
    "unsafe contact": ("X", "#b00020"),
}
"""Timeline contact markers: label -> (matplotlib marker, colour)."""


def threshold_ranges(policy: ResolvedPolicy) -> dict[str, tuple[float, float]]:
    """Per regime a rule triggers, the smallest and largest pair threshold h_i + S + r_j in m.

    A pair triggers the regime when its distance is below its own threshold, so the range
    shows where the trigger can happen; the closest pair alone does not decide it.
    """
    ranges = {}
    for rule in policy.rules:
        values = rule.threshold_m
        ranges[rule.regime.name.lower()] = (float(values.min()), float(values.max()))
    return dict(sorted(ranges.items(), key=lambda item: REGIME_NAMES.index(item[0])))


def _save(figure: Figure, path: str | Path) -> Path:
    FigureCanvasAgg(figure)
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=120)
    return atomic_write(path, buffer.getvalue())


def outcome(summary: PolicySummary) -> str:
    """The worst safety outcome over a policy's seeds (a key of :data:`OUTCOME_COLORS`)."""
    worst = {key: stat.max for key, stat in summary.stats.items()}
    if worst.get("unsafe_contacts", 0) > 0:
        return "unsafe contacts"
    if worst.get("head_contacts", 0) > 0:
        return "head contact, robot at rest"
    if worst.get("violations", 0) > 0:
        return "violations"
    return "safe"


def bar_annotation(summary: PolicySummary) -> list[str]:
    """The lines over a policy's bar: violation time first, then the events and contacts.

    Counts as in the table (the integer when the seeds agree, else mean ± std); head
    contacts only where there were any; the ratio to full speed where known.

    Example:
        >>> from hri_env.bench.records import RunRecord
        >>> from hri_env.bench.stats import summarize
        >>> runs = [RunRecord("p", s, {"violation_time_s": 3.74, "violations": 5,
        ...     "unsafe_contacts": 0, "head_contacts": 2}) for s in range(2)]
        >>> bar_annotation(summarize(runs)["p"])
        ['viol 3.74 s', '5 events', 'unsafe 0', 'head 2']
    """
    stats = summary.stats
    lines = []
    if "violation_time_s" in stats:
        lines.append(f"viol {stats['violation_time_s'].mean:.2f} s")
    if "violations" in stats:
        lines.append(f"{stats['violations'].format(COUNT)} events")
    if "unsafe_contacts" in stats:
        lines.append(f"unsafe {stats['unsafe_contacts'].format(COUNT)}")
    if "head_contacts" in stats and stats["head_contacts"].max > 0:
        lines.append(f"head {stats['head_contacts'].format(COUNT)}")
    if "task_time_ratio" in stats:
        lines.append(f"x{stats['task_time_ratio'].mean:.2f}")
    return lines


def plot_task_time(summaries: Mapping[str, PolicySummary], path: str | Path) -> Path:
    """Bar chart of mean task time per policy, error bars min to max over seeds.

    Bars are coloured by the worst outcome over seeds (:func:`outcome`: any unsafe
    contact, else a head contact with the robot at rest, else any violation, i.e. SSM and
    PFL both failing, else safe) and annotated with :func:`bar_annotation`: the
    violation time first, the violation events, the unsafe and head contacts, and the
    ratio to the full-speed baseline.

    Returns:
        The PNG written.
    """
    names = list(summaries)
    stats = [summaries[n].stats["task_time_s"] for n in names]
    means = np.array([s.mean for s in stats])
    errors = np.array([[s.mean - s.min for s in stats], [s.max - s.mean for s in stats]])
    errors = np.clip(errors, 0.0, None)  # the mean of equal values can round past them
    outcomes = [outcome(summaries[n]) for n in names]
    figure = Figure(figsize=(max(6.0, 1.2 * len(names) + 2.0), 4.8), layout="constrained")
    ax = figure.add_subplot()
    x = np.arange(len(names))
    ax.bar(x, means, color=[OUTCOME_COLORS[o] for o in outcomes], edgecolor="black", lw=0.6)
    ax.errorbar(x, means, yerr=errors, fmt="none", ecolor="black", capsize=4, lw=1)
    top = float(np.max(means + errors[1])) if len(names) else 1.0
    for xi, name in enumerate(names):
        ax.text(
            xi,
            means[xi] + errors[1][xi] + 0.02 * top,
            "\n".join(bar_annotation(summaries[name])),
            ha="center",
            va="bottom",
            fontsize=8,
        )
    ax.set_xticks(x, names, rotation=20, ha="right")
    ax.set_ylim(0, top * 1.2)
    ax.set_ylabel("task time (s)")
    runs = max((s.n for s in stats), default=0)
    ax.set_title(f"Task time per policy (mean, bars min-max over {runs} seed(s))")
    figure.legend(
        handles=[Patch(color=c, label=label) for label, c in OUTCOME_COLORS.items()],
        loc="outside lower center",
        ncols=len(OUTCOME_COLORS),
        fontsize=8,
        title="worst outcome over seeds",
        title_fontsize=8,
    )
    ax.grid(axis="y", alpha=0.3)
    return _save(figure, path)


def plot_timeline(
    timeline: Timeline,
    thresholds: Mapping[str, tuple[float, float]],
    path: str | Path,
    *,
    description: str = "",
) -> Path:
    """Closest watched keypoint-pair distance over time above the regime over time.

    Top: the observed distance of the closest pair the policy watches, the ground-truth
    minimum body separation, and per triggerable regime its pair-threshold range (lines
    at the smallest and largest h_i + S + r_j, shaded between); the judge's violation
    spans shaded over the full height (:meth:`Timeline.violation_spans_s`) and a marker
    at every step with a contact (admissible or unsafe) on the time axis. Bottom: the
    regime as a coloured band with the executor's speed fraction on top.

    Args:
        timeline: One run's timeline.
        thresholds: Regime name -> (min, max) threshold in m (:func:`threshold_ranges`);
            empty for a policy without rules.
        path: PNG to write.
        description: Extra title text (e.g. the policy's description).

    Returns:
        The PNG written.
    """
    figure = Figure(figsize=(12.0, 5.6), layout="constrained")
    top, bottom = figure.subplots(2, 1, sharex=True, height_ratios=(3, 1))
    t = timeline.time_s
    top.plot(
        t, timeline.distance_m, color="#1f77b4", lw=1.0, label="closest watched pair (observed)"
    )
    top.plot(
        t,
        timeline.true_separation_m,
        color="0.35",
        lw=0.8,
        ls="--",
        label="min body separation (ground truth)",
    )
    for regime, (low, high) in thresholds.items():
        color = REGIME_COLORS[regime]
        label = (
            f"{regime} threshold {low:.2f} m"
            if np.isclose(low, high)
            else (f"{regime} thresholds {low:.2f}-{high:.2f} m (over watched pairs)")
        )
        top.axhspan(low, high, color=color, alpha=0.12, lw=0)
        top.axhline(low, color=color, lw=1.0, label=label)
        if not np.isclose(low, high):
            top.axhline(high, color=color, lw=1.0, ls=":")
    finite = np.concatenate([timeline.distance_m, timeline.true_separation_m])
    finite = finite[np.isfinite(finite)]
    ceiling = max([0.5, *(high for _, high in thresholds.values())])
    if finite.size:
        ceiling = max(ceiling, float(np.percentile(finite, 99)))
    top.set_ylim(0.0, 1.15 * ceiling)
    spans = timeline.violation_spans_s()
    for index, (start, end) in enumerate(spans):
        top.axvspan(
            start,
            end,
            color=VIOLATION_COLOR,
            alpha=0.25,
            lw=0,
            label="violation (judge: SSM and PFL fail)" if index == 0 else None,
        )
    unsafe = timeline.unsafe_contacts > 0
    for label, where in (
        ("admissible contact", (timeline.contacts > 0) & ~unsafe),
        ("unsafe contact", unsafe),
    ):
        if where.any():
            marker, color = CONTACT_MARKERS[label]
            top.scatter(
                t[where],
                np.full(int(where.sum()), 0.03 * ceiling),
                marker=marker,
                color=color,
                s=36,
                zorder=5,
                clip_on=False,
                label=f"{label} ({int(where.sum())} steps)",
            )
    top.set_ylabel("distance (m)")
    top.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    top.grid(alpha=0.3)
    title = f"{timeline.policy} (seed {timeline.seed})"
    title = f"{title}: {description}" if description else title
    violated_s = sum(end - start for start, end in spans)
    top.set_title(
        f"{title}\nviolated steps: {violated_s:.2f} s in {len(spans)} span(s); "
        f"contact steps: {int((timeline.contacts > 0).sum())}, "
        f"unsafe: {int(unsafe.sum())}",
        fontsize=10,
    )
    for index, regime in enumerate(REGIME_NAMES):
        bottom.fill_between(
            t,
            0,
            1,
            where=timeline.regime == index,
            step="post",
            color=REGIME_COLORS[regime],
            alpha=0.35,
            lw=0,
        )
    bottom.step(t, timeline.speed_fraction, where="post", color="black", lw=0.9)
    bottom.set_ylim(0.0, 1.05)
    bottom.set_ylabel("speed fraction")
    bottom.set_xlabel("time (s)")
    bottom.legend(
        handles=[Patch(color=REGIME_COLORS[r], alpha=0.35, label=r) for r in REGIME_NAMES],
        loc="upper left",
        bbox_to_anchor=(1.01, 1.0),
        fontsize=8,
        title="regime",
        title_fontsize=8,
    )
    return _save(figure, path)
