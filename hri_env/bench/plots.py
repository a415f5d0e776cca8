"""Benchmark figures: task time per policy with its safety outcome, and per-run timelines.

Figures are drawn on :class:`matplotlib.figure.Figure` objects with the Agg canvas, never
through ``pyplot``, so plotting changes no global backend state and needs no display.
"""

from __future__ import annotations

import io
import math
import textwrap
from collections import Counter
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from numpy.typing import NDArray

from hri_env.bench.records import REGIME_NAMES, Timeline, runs_of
from hri_env.bench.stats import COUNT, PolicySummary, Stat
from hri_env.fileio import atomic_write
from hri_env.policies.spec import ResolvedPolicy, split_variant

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
    "head contact, robot at rest": ("^", "#8e44ad"),
    "unsafe contact, the person's speed": ("X", "#f08c00"),
    "unsafe contact, robot-caused": ("X", "#b00020"),
    "clamp": ("s", "#000000"),
}
"""Timeline contact markers by the worst kind in a step (the last is the worst): label ->
(matplotlib marker, colour)."""

REQUIRED_COLOR = "#8c564b"
"""The judge's required separation of the binding pair, and that pair's separation."""

GAP_COLOR = "0.6"
"""The band over the steps where no watched keypoint pair was seen."""


def contact_kinds(timeline: Timeline) -> dict[str, NDArray[np.bool_]]:
    """Per :data:`CONTACT_MARKERS` label, the steps whose worst contact is of that kind.

    Worst first: a clamp, an unsafe contact the robot caused, one the person's own speed
    made unsafe, a head contact while the robot was at rest (admissible), any other.
    """
    left = timeline.contacts > 0
    kinds: dict[str, NDArray[np.bool_]] = {}
    for label, where in (
        ("clamp", timeline.clamp_contacts > 0),
        ("unsafe contact, robot-caused", timeline.robot_caused_contacts > 0),
        ("unsafe contact, the person's speed", timeline.unsafe_contacts > 0),
        ("head contact, robot at rest", timeline.head_contacts > 0),
        ("admissible contact", left),
    ):
        kinds[label] = where & left
        left = left & ~where
    return {label: kinds[label] for label in CONTACT_MARKERS}


def binding_label(timeline: Timeline, start_s: float, end_s: float) -> str | None:
    """The binding pair most often named over a time span, as ``link x part``."""
    inside = (timeline.time_s >= start_s) & (timeline.time_s <= end_s)
    names = [
        f"{pair[0].removeprefix('iiwa_')} x {pair[1]}"
        for pair, keep in zip(timeline.binding_pair, inside, strict=True)
        if keep and pair is not None
    ]
    return Counter(names).most_common(1)[0][0] if names else None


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

    Counts as in the table (the integer when the seeds agree, else mean ± std); the
    robot-caused unsafe contacts, clamps and head contacts only where there were any;
    the ratio to full speed where known.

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
    for key, name in (
        ("robot_caused_unsafe_contacts", "robot-caused"),
        ("clamp_contacts", "clamps"),
        ("head_contacts", "head"),
    ):
        if key in stats and stats[key].max > 0:
            lines.append(f"{name} {stats[key].format(COUNT)}")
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
    annotations = [bar_annotation(summaries[name]) for name in names]
    for xi, lines in enumerate(annotations):
        ax.text(
            xi,
            means[xi] + errors[1][xi] + 0.02 * top,
            "\n".join(lines),
            ha="center",
            va="bottom",
            fontsize=8,
        )
    ax.set_xticks(x, names, rotation=20, ha="right")
    # Room above the tallest bar for its lines of text (about 4 % of the height each).
    ax.set_ylim(0, top * (1.08 + 0.045 * max(map(len, annotations), default=0)))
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
    """Distances and the judge's required separation over time, above the regime.

    Top: the observed distance of the closest pair the policy watches (a grey band over
    its gaps, where no watched pair was seen), the ground-truth minimum body separation,
    the protective separation S the judge required of the pair that binds it (a violated
    pair where there is one, else the smallest margin d - S) with that pair's own
    separation, and per triggerable regime its pair-threshold range (lines at the
    smallest and largest h_i + S + r_j, shaded between). The judge's violation spans are
    shaded over the full height and named by their binding pair; a marker at every step
    with a contact, by its worst kind (:func:`contact_kinds`), sits on the time axis.
    Bottom: the regime as a coloured band with the executor's speed fraction on top.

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
    required = timeline.binding_required_m
    if np.isfinite(required).any():
        top.step(
            t,
            required,
            where="pre",
            color=REQUIRED_COLOR,
            lw=1.1,
            label="required separation S of the binding link x part pair (judge)",
        )
        top.step(
            t,
            timeline.binding_separation_m,
            where="pre",
            color=REQUIRED_COLOR,
            lw=0.8,
            ls=":",
            label="that pair's separation d (ground truth)",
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
    finite = np.concatenate([timeline.distance_m, timeline.true_separation_m, required])
    finite = finite[np.isfinite(finite)]
    ceiling = max([0.5, *(high for _, high in thresholds.values())])
    if finite.size:
        ceiling = max(ceiling, float(np.percentile(finite, 99)))
    top.set_ylim(0.0, 1.15 * ceiling)
    _gaps(top, timeline)
    spans = timeline.violation_spans_s()
    for index, (start, end) in enumerate(spans):
        top.axvspan(
            start,
            end,
            color=VIOLATION_COLOR,
            alpha=0.25,
            lw=0,
            label="violation (judge: d < S and PFL fails), named by its pair"
            if index == 0
            else None,
        )
        pair = binding_label(timeline, start, end)
        if pair:
            top.text(
                start,
                0.96,
                pair,
                transform=top.get_xaxis_transform(),
                rotation=90,
                ha="right",
                va="top",
                fontsize=6,
                color=VIOLATION_COLOR,
            )
    for label, where in contact_kinds(timeline).items():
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
    unsafe = timeline.unsafe_contacts > 0
    head = int((timeline.head_contacts > 0).sum())
    top.set_title(
        f"{title}\nviolated steps: {violated_s:.2f} s in {len(spans)} span(s); "
        f"contact steps: {int((timeline.contacts > 0).sum())}, "
        f"unsafe: {int(unsafe.sum())}" + (f", head: {head}" if head else ""),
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
        handles=[
            *(Patch(color=REGIME_COLORS[r], alpha=0.35, label=r) for r in REGIME_NAMES),
            Line2D(
                [],
                [],
                color="black",
                lw=0.9,
                label="executor speed\n(0: stopped, or at a\ngrasp: the gripper)",
            ),
        ],
        loc="upper left",
        bbox_to_anchor=(1.01, 1.0),
        fontsize=8,
        title="regime",
        title_fontsize=8,
    )
    return _save(figure, path)


def _gaps(axes: Axes, timeline: Timeline) -> None:
    """A grey band along the top of ``axes`` over the steps with no watched pair seen."""
    t = timeline.time_s
    for index, (first, last) in enumerate(runs_of(np.isnan(timeline.distance_m))):
        axes.axvspan(
            float(t[max(first - 1, 0)]),
            float(t[last]),
            ymin=0.97,
            ymax=1.0,
            color=GAP_COLOR,
            lw=0,
            label="no watched pair seen (a gap in the observed distance)" if index == 0 else None,
        )


def pareto_front(points: list[tuple[float, float]]) -> list[int]:
    """Indices of the points no other point beats on both (smaller is better), by x.

    Example:
        >>> pareto_front([(1.0, 5.0), (1.5, 1.0), (1.4, 6.0), (2.0, 0.0)])
        [0, 1, 3]
    """
    order = sorted(range(len(points)), key=lambda i: (points[i][0], points[i][1]))
    front: list[int] = []
    best_y = math.inf
    for i in order:
        if points[i][1] < best_y:
            front.append(i)
            best_y = points[i][1]
    return front


def sweep_curves(names: list[str]) -> dict[str, list[int]]:
    """Per swept policy, the indices of its variants in ``names``, ordered by the value.

    A swept policy has two or more variants ``name[KEY=VALUE]`` among ``names``.

    Example:
        >>> sweep_curves(["full", "s5[stage_factor=1.2]", "s5[stage_factor=0.8]"])
        {'s5': [2, 1]}
    """
    groups: dict[str, list[tuple[Any, int]]] = {}
    for index, name in enumerate(names):
        base, override = split_variant(name)
        if override:
            groups.setdefault(str(base), []).append((next(iter(override.values())), index))
    return {
        base: [index for _, index in sorted(members)]
        for base, members in groups.items()
        if len(members) > 1
    }


def _interval(stat: Stat) -> tuple[float, float]:
    """The distances from the mean down and up to the 95 % interval (0 where unknown)."""
    low = stat.mean - stat.ci_low if math.isfinite(stat.ci_low) else 0.0
    high = stat.ci_high - stat.mean if math.isfinite(stat.ci_high) else 0.0
    return max(low, 0.0), max(high, 0.0)


def plot_pareto(
    summaries: Mapping[str, PolicySummary], path: str | Path, *, title: str = ""
) -> Path:
    """Task time against violation time per policy, 95 % intervals, the front drawn.

    The x axis is the task time over full speed's on the same seed where every policy
    has it (``task_time_ratio``), else the task time. A policy with an unsafe contact
    in any seed is a red cross, the oracles stars; the Pareto front (no other policy
    both faster and less violated) is joined by a line. A policy that violates may be
    faster than the oracle: the gap, in time and in violation, is what the plot shows.

    Returns:
        The PNG written.
    """
    names = [n for n, s in summaries.items() if "violation_time_s" in s.stats]
    ratio = all("task_time_ratio" in summaries[n].stats for n in names)
    x_key = "task_time_ratio" if ratio else "task_time_s"
    names = [n for n in names if x_key in summaries[n].stats]
    figure = Figure(figsize=(8.0, 5.6), layout="constrained")
    ax = figure.add_subplot()
    points, markers = [], set()
    means = [(summaries[n].stats[x_key], summaries[n].stats["violation_time_s"]) for n in names]
    offsets = _label_offsets([(x.mean, y.mean) for x, y in means])
    for name, offset in zip(names, offsets, strict=True):
        stats = summaries[name].stats
        x, y = stats[x_key], stats["violation_time_s"]
        points.append((x.mean, y.mean))
        unsafe = stats.get("unsafe_contacts")
        if name.startswith("oracle"):
            marker, color, size = "*", "#d4a017", 16
        elif unsafe is not None and unsafe.max > 0:
            marker, color, size = "X", "#b00020", 10
        else:
            marker, color, size = "o", "#1f77b4", 8
        markers.add(marker)
        (x_low, x_high), (y_low, y_high) = _interval(x), _interval(y)
        ax.errorbar(
            [x.mean],
            [y.mean],
            xerr=[[x_low], [x_high]],
            yerr=[[y_low], [y_high]],
            fmt="none",
            ecolor="0.6",
            lw=1,
            capsize=3,
        )
        ax.plot(
            [x.mean], [y.mean], ls="none", marker=marker, color=color, markersize=size, mec="black"
        )
        ax.annotate(name, (x.mean, y.mean), xytext=offset, textcoords="offset points", fontsize=8)
    curves = sweep_curves(names)
    for base, members in curves.items():
        ax.plot(
            [points[i][0] for i in members],
            [points[i][1] for i in members],
            color="#1f77b4",
            lw=1,
            alpha=0.6,
        )
        ax.annotate(
            f"{base}: {next(iter(split_variant(names[members[0]])[1]))}",
            (points[members[-1]][0], points[members[-1]][1]),
            xytext=(6, -12),
            textcoords="offset points",
            fontsize=7,
            color="#1f77b4",
        )
    front = pareto_front(points)
    if len(front) > 1:
        ax.step(
            [points[i][0] for i in front],
            [points[i][1] for i in front],
            where="post",
            color="0.3",
            lw=1,
            ls="--",
            label="Pareto front",
        )
    kinds = {"o": "policy", "X": "unsafe contact in some seed", "*": "oracle"}
    colours = {"o": "#1f77b4", "X": "#b00020", "*": "#d4a017"}
    handles = [
        Line2D([], [], ls="none", marker=m, color=colours[m], mec="black", label=kinds[m])
        for m in kinds
        if m in markers
    ]
    handles.append(Line2D([], [], color="0.6", label="95 % interval"))
    if curves:
        handles.append(Line2D([], [], color="#1f77b4", alpha=0.6, label="a swept policy"))
    if len(front) > 1:
        handles.append(Line2D([], [], color="0.3", ls="--", label="Pareto front"))
    ax.legend(handles=handles, fontsize=8, loc="upper right")
    ax.set_xlabel("task time over full speed (same seed)" if ratio else "task time (s)")
    ax.set_ylabel("violation time (s, the judge)")
    ax.set_ylim(bottom=0.0)
    runs = max((summaries[n].runs for n in names), default=0)
    heading = f"Task time against violation time ({runs} seed(s)){': ' + title if title else ''}"
    ax.set_title("\n".join(textwrap.wrap(heading, 90)))
    ax.grid(alpha=0.3)
    return _save(figure, path)


def _label_offsets(points: Sequence[tuple[float, float]]) -> list[tuple[int, int]]:
    """Label offsets (points) that stack the names of points lying close together.

    Points within 10 % of the x range and 4 % of the y range of each other stack: each
    later name goes one line (11 points) above the one before.
    """
    if not points:
        return []
    xs, ys = [p[0] for p in points], [p[1] for p in points]
    x_span = max(max(xs) - min(xs), 1e-9)
    y_span = max(max(ys) - min(ys), 1e-9)
    placed: list[tuple[float, float, int]] = []
    offsets = []
    for x, y in points:
        near = [
            level
            for px, py, level in placed
            if abs(px - x) < 0.1 * x_span and abs(py - y) < 0.04 * y_span
        ]
        level = max(near) + 1 if near else 0
        placed.append((x, y, level))
        offsets.append((6, 6 + 11 * level))
    return offsets
