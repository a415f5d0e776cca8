"""Benchmark results: per-run records, timelines, aggregation over seeds, and the output files.

Every file is written atomically (a temporary file in the same folder, then ``os.replace``),
so a reader never sees half a ``results.json``. Non-finite numbers (an ``inf`` minimum
separation that was never measured, an infinite contact speed ratio after a head contact)
are written as JSON ``null`` so the files stay strict JSON.

Example:
    >>> records = [RunRecord("full", 0, {"task_time_s": 100.0}), RunRecord("reduced", 0,
    ...     {"task_time_s": 150.0})]
    >>> summarize(records)["reduced"].stats["task_time_ratio"].mean
    1.5
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hri_env.fileio import atomic_write
from hri_env.keypoints import HUMAN_KEYPOINTS, ROBOT_KEYPOINTS

REFERENCE_POLICY = "full"
"""The policy whose task time the others are compared with (``task_time_ratio``)."""

RECORD_KEYS: tuple[str, ...] = ("policy", "seed", "completed", "steps", "wall_time_s")
"""Keys every per-run object has besides the judge's metrics."""

REGIME_NAMES: tuple[str, ...] = ("stop", "reduced", "full")
"""Regime names by action index (``Regime`` order)."""

COUNT = "count"
"""Number format of a column of counts: see :meth:`Stat.format`."""

TABLE_COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("task_time_s", "task time s", ".1f"),
    ("task_time_ratio", "x full", ".2f"),
    ("time_stopped_s", "stopped s", ".1f"),
    ("time_reduced_s", "reduced s", ".1f"),
    ("time_full_s", "full s", ".1f"),
    ("min_separation_m", "min sep m", ".3f"),
    ("violation_time_s", "viol time s", ".2f"),
    ("violation_time_untracked_s", "untracked s", ".2f"),
    ("violations", "viol events", COUNT),
    ("unsafe_contacts", "unsafe", COUNT),
    ("head_contacts", "head", COUNT),
    ("contacts", "contacts", COUNT),
    ("admissible_contacts", "admissible", COUNT),
    ("max_contact_speed_ratio", "max v/v_PFL", ".2f"),
    ("cycles", "cycles", COUNT),
    ("shield_intervention_share", "shielded", ".0%"),
)
"""Every summary table column (``--wide`` and ``results.md``): (statistic key, header,
number format or :data:`COUNT`)."""

DEFAULT_TABLE_KEYS: tuple[str, ...] = (
    "task_time_s",
    "task_time_ratio",
    "violation_time_s",
    "violations",
    "unsafe_contacts",
    "min_separation_m",
)
"""The columns of the printed table by default, in this order, after ``policy`` and
``done``: what a safety engineer reads first. It fits :data:`TABLE_WIDTH` columns."""

RATIO_KEY = "task_time_ratio"
"""The ``x full`` statistic (absent when the reference policy did not run)."""

SHIELD_TABLE_KEY = "shield_intervention_share"
"""The column (share of decisions a shield overrode) that the default table adds when a
policy ran under a shield."""

SHARE_COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("episodes_with_violation", "P(viol) %", ""),
    ("episodes_with_unsafe_contact", "P(unsafe) %", ""),
    ("episodes_with_head_contact", "P(head) %", ""),
)
"""The columns of the shares of :data:`SHARE_OF`, in the tables with confidence intervals."""

CI_TABLE_KEYS: tuple[str, ...] = (
    "task_time_s",
    "task_time_ratio",
    "violation_time_s",
    "unsafe_contacts",
    "episodes_with_violation",
    "episodes_with_unsafe_contact",
)
"""The printed table's columns with confidence intervals (a sweep, ``--episodes``)."""

TABLE_WIDTH = 100
"""Width the default printed table keeps to (policy names are shortened to fit)."""

TIMELINE_DECIMALS = 4
"""Decimals kept in ``timelines.json`` (0.1 ms, 0.1 mm)."""

MetricValue = int | float | bool


@dataclass(frozen=True)
class RunRecord:
    """The outcome of one episode of one policy on one seed.

    Attributes:
        policy: Policy name.
        seed: The episode's seed (the same seed gives every policy the same operator).
        metrics: The judge's episode metrics (``EpisodeMetrics.as_dict()``).
        completed: Whether the episode ended with all requested cycles done (not truncated).
        steps: Environment steps taken.
        wall_time_s: Wall-clock seconds the episode took in its worker.
    """

    policy: str
    seed: int
    metrics: Mapping[str, MetricValue]
    completed: bool = True
    steps: int = 0
    wall_time_s: float = 0.0

    def as_dict(self) -> dict[str, Any]:
        """The flat per-run object of ``results.json`` and one row of ``results.csv``."""
        return {
            "policy": self.policy,
            "seed": self.seed,
            **self.metrics,
            "completed": self.completed,
            "steps": self.steps,
            "wall_time_s": self.wall_time_s,
        }


@dataclass(frozen=True)
class Timeline:
    """A decimated per-step trace of one episode, for the timeline plots.

    All arrays have one entry per kept step.

    Attributes:
        policy: Policy name.
        seed: Episode seed.
        time_s: Simulated time of the step.
        regime: Regime applied during the step (0 stop, 1 reduced, 2 full).
        distance_m: Observed distance of the closest watched keypoint pair (NaN when none
            is visible); watched = the pairs the policy's rules look at, all pairs for a
            policy without rules.
        human_index: Human keypoint of that pair (index into ``HUMAN_KEYPOINTS``, -1 if none).
        robot_index: Robot keypoint of that pair (index into ``ROBOT_KEYPOINTS``, -1 if none).
        observed_min_m: Closest observed pair over all pairs (the env's
            ``min_observed_pair_distance_m``; NaN when nothing is visible).
        true_separation_m: Ground-truth minimum separation between robot and human bodies.
        speed_fraction: Executor path speed as a fraction of the full-speed path speed.
        violation: Whether the judge found a violation in any ground-truth sample of the
            step (the env's ``info["violation"]``).
        contacts: Contact samples in the step, admissible or not (``info["contacts"]``).
        unsafe_contacts: Unsafe (not admissible) contact samples in the step
            (``info["unsafe_contacts"]``).
    """

    policy: str
    seed: int
    time_s: NDArray[np.float64]
    regime: NDArray[np.int8]
    distance_m: NDArray[np.float64]
    human_index: NDArray[np.int8]
    robot_index: NDArray[np.int8]
    observed_min_m: NDArray[np.float64]
    true_separation_m: NDArray[np.float64]
    speed_fraction: NDArray[np.float64]
    violation: NDArray[np.bool_]
    contacts: NDArray[np.int16]
    unsafe_contacts: NDArray[np.int16]

    def __len__(self) -> int:
        return len(self.time_s)

    def as_dict(self) -> dict[str, Any]:
        """The ``timelines.json`` entry, values rounded to 4 decimals (0.1 ms, 0.1 mm).

        :func:`write_json` writes its NaNs as null.
        """

        def rounded(values: NDArray[np.float64]) -> list[float]:
            return np.round(values, TIMELINE_DECIMALS).tolist()

        return {
            "policy": self.policy,
            "seed": self.seed,
            "time_s": rounded(self.time_s),
            "regime": [REGIME_NAMES[r] for r in self.regime],
            "closest_watched_pair": [
                [HUMAN_KEYPOINTS[h], ROBOT_KEYPOINTS[r]] if h >= 0 else None
                for h, r in zip(self.human_index, self.robot_index, strict=True)
            ],
            "closest_watched_distance_m": rounded(self.distance_m),
            "min_observed_pair_distance_m": rounded(self.observed_min_m),
            "min_true_separation_m": rounded(self.true_separation_m),
            "speed_fraction": rounded(self.speed_fraction),
            "violation": self.violation.tolist(),
            "contacts": self.contacts.tolist(),
            "unsafe_contacts": self.unsafe_contacts.tolist(),
        }

    def violation_spans_s(self) -> list[tuple[float, float]]:
        """(start, end) in s of every run of violated steps.

        A step's entry carries the time at its end, so a span starts at the end of the
        step before its first violated one (both sides of every change are kept by the
        runner's decimation, so that entry is the step just before) and ends at its last
        violated step's end. A span open at the first entry starts there.
        """
        flags = np.asarray(self.violation, dtype=bool)
        if not flags.any():
            return []
        padded = np.concatenate([[False], flags, [False]])
        starts = np.flatnonzero(~padded[:-1] & padded[1:])
        ends = np.flatnonzero(padded[:-1] & ~padded[1:]) - 1
        t = self.time_s
        return [(float(t[max(s - 1, 0)]), float(t[e])) for s, e in zip(starts, ends, strict=True)]


def without_flicker(
    spans_s: list[tuple[float, float]], flicker_s: float
) -> list[tuple[float, float]]:
    """Spans with the gaps shorter than ``flicker_s`` closed, then those shorter dropped.

    Where the separation grazes the protective distance, one judged frame on the other
    side splits a violation in two or adds one of a frame: two runs of the same motion
    that differ by a millimetre then count different events. Comparing them after this
    (``flicker_s`` 1.5 frame periods) counts the violations that last.

    Example:
        >>> without_flicker([(0.0, 0.3), (0.33, 0.6), (1.0, 1.03)], 0.05)
        [(0.0, 0.6)]
    """
    merged: list[tuple[float, float]] = []
    for start, end in spans_s:
        if merged and start - merged[-1][1] < flicker_s:
            merged[-1] = (merged[-1][0], end)
        else:
            merged.append((start, end))
    return [(start, end) for start, end in merged if end - start >= flicker_s]


CONFIDENCE = 0.95
"""Level of every confidence interval (``ci_low`` .. ``ci_high``)."""

Z_95 = 1.959963984540054
"""The standard normal's 97.5 % quantile: the z of a two-sided 95 % interval."""

SHARE_OF: dict[str, str] = {
    "violations": "episodes_with_violation",
    "unsafe_contacts": "episodes_with_unsafe_contact",
    "head_contacts": "episodes_with_head_contact",
}
"""Per-run count -> the share of a policy's runs in which it was above zero (a Wilson
interval; with 0 of 1000 runs the share is 0 but its upper bound is 0.38 %)."""


@dataclass(frozen=True)
class Stat:
    """Mean, spread and 95 % confidence interval of one quantity over the runs of a policy.

    Attributes:
        mean: Arithmetic mean (for a share: the fraction of runs).
        std: Sample standard deviation (ddof = 1); NaN for a single run.
        min: Smallest value.
        max: Largest value.
        n: Number of runs it is taken over.
        ci_low: Lower end of the 95 % confidence interval of the mean (NaN for one run
            of a ``t`` interval).
        ci_high: Upper end.
        interval: ``t`` (Student-t on the mean: mean ± t(0.975, n-1) std / sqrt(n)) or
            ``wilson`` (Wilson score interval of a share of runs).
    """

    mean: float
    std: float
    min: float
    max: float
    n: int
    ci_low: float = math.nan
    ci_high: float = math.nan
    interval: str = "t"

    @classmethod
    def of(cls, values: Sequence[float]) -> Stat:
        """Statistics of ``values`` (non-empty) with a Student-t interval on the mean.

        Raises:
            ValueError: For an empty sequence.
        """
        data = _values(values)
        with np.errstate(invalid="ignore"):
            std = float(np.std(data, ddof=1)) if len(data) > 1 else math.nan
        mean = float(np.mean(data))
        low, high = t_interval(mean, std, len(data))
        return cls(mean, std, float(np.min(data)), float(np.max(data)), len(data), low, high)

    @classmethod
    def share(cls, flags: Sequence[bool]) -> Stat:
        """The share of true ``flags`` (non-empty) with its Wilson score interval.

        Raises:
            ValueError: For an empty sequence.
        """
        data = _values(flags)
        stat = cls.of(data)
        low, high = wilson_interval(int(data.sum()), len(data))
        return replace(stat, ci_low=low, ci_high=high, interval="wilson")

    def as_dict(self) -> dict[str, float | int | str]:
        """The fields under their names."""
        return {
            "mean": self.mean,
            "std": self.std,
            "min": self.min,
            "max": self.max,
            "n": self.n,
            "ci_low": self.ci_low,
            "ci_high": self.ci_high,
            "interval": self.interval,
        }

    def format(self, spec: str, *, ci: bool = False) -> str:
        """The cell of a table: ``mean ± std`` in format ``spec``.

        Just the mean for one run, ``-`` (``inf``) if it is not finite. With ``spec``
        :data:`COUNT` (a quantity that is an integer per run): the integer when every run
        gave the same one (``min == max``), else ``mean ± std`` with one decimal.

        With ``ci``: ``mean ± h``, ``h`` the half width of the Student-t interval (counts
        with two decimals; just the mean where the interval is not finite); a share
        (Wilson interval) as percentages ``p [low, high]`` (``spec`` ignored).
        """
        if not math.isfinite(self.mean):
            return "inf" if self.mean == math.inf else "-"
        if ci and self.interval == "wilson":
            return f"{100 * self.mean:.1f} [{100 * self.ci_low:.1f}, {100 * self.ci_high:.1f}]"
        if spec == COUNT:
            if self.min == self.max and float(self.min).is_integer():
                return str(int(self.min))
            spec = ".2f" if ci else ".1f"
        spread = (self.ci_high - self.ci_low) / 2 if ci else self.std
        if self.n < 2 or not math.isfinite(spread):
            return format(self.mean, spec)
        return f"{self.mean:{spec}} ± {spread:{spec}}"


def _values(values: Sequence[float]) -> NDArray[np.float64]:
    if len(values) == 0:
        raise ValueError("cannot summarize an empty sequence of values")
    return np.asarray(values, dtype=float)


def t_interval(mean: float, std: float, n: int) -> tuple[float, float]:
    """Two-sided 95 % Student-t confidence interval of a mean; NaNs for n < 2.

    Example:
        >>> low, high = t_interval(10.0, 2.0, 4)  # t(0.975, 3) = 3.182
        >>> round(low, 3), round(high, 3)
        (6.818, 13.182)
    """
    if n < 2 or not math.isfinite(std):
        return math.nan, math.nan
    from scipy.stats import t  # loaded only to summarize

    half = float(t.ppf(0.5 + CONFIDENCE / 2, n - 1)) * std / math.sqrt(n)
    return mean - half, mean + half


def wilson_interval(successes: int, n: int) -> tuple[float, float]:
    """Two-sided 95 % Wilson score interval of the share ``successes / n`` (n >= 1).

    Unlike ``p ± z sqrt(p (1 - p) / n)`` it stays inside [0, 1] and is not empty at 0 or
    n successes: 0 of 1000 gives [0, 0.38 %].

    Example:
        >>> low, high = wilson_interval(0, 1000)
        >>> low, round(high, 5)
        (0.0, 0.00383)
    """
    if n < 1 or not 0 <= successes <= n:
        raise ValueError(f"need 0 <= successes <= n and n >= 1, got {successes} of {n}")
    p = successes / n
    z2 = Z_95**2
    center = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = Z_95 / (1 + z2 / n) * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n))
    low = 0.0 if successes == 0 else max(0.0, center - half)
    high = 1.0 if successes == n else min(1.0, center + half)
    return low, high


@dataclass(frozen=True)
class PolicySummary:
    """Aggregate of one policy's runs.

    Attributes:
        policy: Policy name.
        runs: Number of runs.
        completed: Runs that finished all requested cycles.
        stats: Per numeric metric key (plus ``task_time_ratio`` when the reference policy
            ran on the same seeds), its :class:`Stat` over seeds.
    """

    policy: str
    runs: int
    completed: int
    stats: Mapping[str, Stat] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready form (one entry of ``summary`` in ``results.json``)."""
        return {
            "runs": self.runs,
            "completed": self.completed,
            **{key: stat.as_dict() for key, stat in self.stats.items()},
        }


def _is_number(value: object) -> bool:
    return isinstance(value, int | float | np.integer | np.floating) and not isinstance(
        value, bool | np.bool_
    )


def summarize(
    records: Iterable[RunRecord], reference: str = REFERENCE_POLICY
) -> dict[str, PolicySummary]:
    """Aggregate runs per policy, in the order policies first appear.

    Every numeric metric gets a :class:`Stat` over seeds, and each count of
    :data:`SHARE_OF` the share of runs where it is above zero. ``task_time_ratio`` is the task
    time divided by the ``reference`` policy's task time *on the same seed*, averaged over
    the seeds both ran; it is absent when the reference did not run.

    Args:
        records: Per-run records.
        reference: Name of the reference policy.
    """
    by_policy: dict[str, list[RunRecord]] = {}
    for record in records:
        by_policy.setdefault(record.policy, []).append(record)
    reference_time = {
        r.seed: float(r.metrics["task_time_s"])
        for r in by_policy.get(reference, [])
        if "task_time_s" in r.metrics
    }
    summaries = {}
    for policy, runs in by_policy.items():
        keys = [k for k, v in runs[0].metrics.items() if _is_number(v)]
        for run in runs[1:]:
            keys += [k for k, v in run.metrics.items() if _is_number(v) and k not in keys]
        stats = {}
        for key in keys:
            values = [float(r.metrics[key]) for r in runs if _is_number(r.metrics.get(key))]
            stats[key] = Stat.of(values)
        ratios = [
            float(r.metrics["task_time_s"]) / reference_time[r.seed]
            for r in runs
            if r.seed in reference_time
            and reference_time[r.seed] > 0
            and "task_time_s" in r.metrics
        ]
        if ratios:
            stats["task_time_ratio"] = Stat.of(ratios)
        for count, share in SHARE_OF.items():
            flags = [float(r.metrics[count]) > 0 for r in runs if _is_number(r.metrics.get(count))]
            if flags:
                stats[share] = Stat.share(flags)
        summaries[policy] = PolicySummary(policy, len(runs), sum(r.completed for r in runs), stats)
    return summaries


def summary_table(
    summaries: Mapping[str, PolicySummary],
    *,
    markdown: bool = False,
    wide: bool = False,
    ci: bool = False,
) -> str:
    """The summary as an aligned text table (or a markdown table), one row per policy.

    Cells are ``mean ± std`` over seeds (just the mean for one seed; counts as in
    :meth:`Stat.format`); ``done`` counts the runs that finished all cycles. The text
    table has the :data:`DEFAULT_TABLE_KEYS` columns (and ``shielded``, the share of
    decisions a shield overrode, when a policy ran under one; then without ``x full``
    when no policy has it, as under ``--shield``, where ``full`` ran shielded) and keeps to
    :data:`TABLE_WIDTH` characters, shortening long policy names with ``…``; ``wide``
    (and ``markdown``) give every column of :data:`TABLE_COLUMNS` and full names. With
    ``ci`` cells are ``mean ± half width of the 95 % interval`` and shares ``p [low,
    high]`` in percent (:meth:`Stat.format`): the :data:`CI_TABLE_KEYS` columns, or with
    ``wide`` and ``markdown`` every column and the :data:`SHARE_COLUMNS`.
    """
    shielded = any(SHIELD_TABLE_KEY in s.stats for s in summaries.values())
    every = TABLE_COLUMNS + SHARE_COLUMNS if ci else TABLE_COLUMNS
    if wide or markdown:
        columns = tuple(c for c in every if shielded or c[0] != SHIELD_TABLE_KEY)
    else:
        by_key = {key: (key, title, spec) for key, title, spec in every}
        keys = (CI_TABLE_KEYS if ci else DEFAULT_TABLE_KEYS) + (
            (SHIELD_TABLE_KEY,) if shielded else ()
        )
        if shielded and not any(RATIO_KEY in s.stats for s in summaries.values()):
            keys = tuple(k for k in keys if k != RATIO_KEY)  # all '-': room for the names
        columns = tuple(by_key[key] for key in keys)
    header = ["policy", "done", *(title for _, title, _ in columns)]
    rows = []
    for name, summary in summaries.items():
        cells = [name, f"{summary.completed}/{summary.runs}"]
        for key, _, spec in columns:
            stat = summary.stats.get(key)
            cells.append(stat.format(spec, ci=ci) if stat is not None else "-")
        rows.append(cells)
    widths = [max(len(row[i]) for row in [header, *rows]) for i in range(len(header))]
    if markdown:
        lines = [
            "| " + " | ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)) + " |"
            for r in [header, *rows]
        ]
        lines.insert(1, "|" + "|".join("-" * (w + 2) for w in widths) + "|")
        return "\n".join(lines) + "\n"
    excess = sum(widths) + 2 * (len(widths) - 1) - TABLE_WIDTH
    if not wide and excess > 0:
        widths[0] = max(len(header[0]), widths[0] - excess)
        for row in rows:
            if len(row[0]) > widths[0]:
                row[0] = row[0][: widths[0] - 1] + "…"
    lines = [
        "  ".join(
            c.ljust(w) if i == 0 else c.rjust(w)
            for i, (c, w) in enumerate(zip(r, widths, strict=True))
        ).rstrip()
        for r in [header, *rows]
    ]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines) + "\n"


def jsonable(value: Any) -> Any:
    """``value`` with numpy scalars/arrays turned into Python and non-finite floats into None."""
    if isinstance(value, Mapping):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple | np.ndarray):
        return [jsonable(v) for v in value]
    if isinstance(value, bool | np.bool_):
        return bool(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        return float(value) if math.isfinite(value) else None
    return value


def results_document(
    records: Sequence[RunRecord],
    summaries: Mapping[str, PolicySummary],
    config: Mapping[str, Any],
) -> dict[str, Any]:
    """The ``results.json`` document: ``config``, ``summary`` per policy, ``results`` per run."""
    return jsonable(
        {
            "config": dict(config),
            "summary": {name: s.as_dict() for name, s in summaries.items()},
            "results": [r.as_dict() for r in records],
        }
    )


def write_json(path: str | Path, document: Any, *, indent: int | None = 2) -> Path:
    """Write ``document`` as strict JSON (non-finite numbers as null), atomically.

    Args:
        path: The file.
        document: Anything :func:`jsonable` accepts.
        indent: Indentation; None writes compact JSON (no spaces, no newlines).
    """
    separators = (",", ":") if indent is None else None
    text = json.dumps(jsonable(document), indent=indent, separators=separators, allow_nan=False)
    text += "\n"
    return atomic_write(path, text)


def csv_text(records: Sequence[RunRecord]) -> str:
    """One CSV row per run; columns are the union of every record's keys, in first-seen order.

    Empty cells are values a run does not have or that are not finite.
    """
    rows = [jsonable(r.as_dict()) for r in records]
    columns: list[str] = []
    for row in rows:
        columns += [k for k in row if k not in columns]
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=columns, lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    return buffer.getvalue()


def markdown_report(
    summaries: Mapping[str, PolicySummary], config: Mapping[str, Any], *, ci: bool = False
) -> str:
    """``results.md``: a line describing the run, then the summary as a markdown table.

    With ``ci`` the cells are 95 % confidence intervals (as ``summary_table(ci=True)``).
    """
    seeds = config.get("seeds", [])
    if ci:
        cells = (
            "Cells are mean ± half width of the 95 % Student-t confidence interval of the "
            "mean; `P(...) %` columns are the share of episodes with at least one violation, "
            "unsafe or head contact, with its 95 % Wilson interval [low, high] in percent; "
            "`x full` is the task time over the full-speed baseline's on the same seed; "
            "`done` counts runs that finished every cycle."
        )
    else:
        cells = (
            "Cells are mean ± sample std over seeds; `x full` is the task time over the "
            "full-speed baseline's on the same seed; `done` counts runs that finished every "
            "cycle. Counts (events, contacts, cycles) are an integer where every seed gave the "
            "same one, else mean ± std with one decimal."
        )
    intro = (
        f"Benchmark: {config.get('cycles')} cycles, operator `{config.get('operator')}`, "
        f"sensor `{config.get('sensor')}`, {len(seeds)} seed(s), cell `{config.get('cell')}`. "
        + cells
        + (
            f" Policies ran under the shield `{config['shield']}`; `shielded` is the share "
            "of decisions where it made the command slower."
            if config.get("shield", "none") != "none"
            else ""
        )
    )
    table = summary_table(summaries, markdown=True, ci=ci)
    return f"# Benchmark results\n\n{intro}\n\n{table}"
