"""Statistics over seeds: means, spreads, 95 % confidence intervals, per-policy aggregates.

Example:
    >>> records = [RunRecord("full", 0, {"task_time_s": 100.0}), RunRecord("reduced", 0,
    ...     {"task_time_s": 150.0})]
    >>> summarize(records)["reduced"].stats["task_time_ratio"].mean
    1.5
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hri_env.bench.records import RunRecord

REFERENCE_POLICY = "full"
"""The policy whose task time the others are compared with (``task_time_ratio``)."""

COUNT = "count"
"""Number format of a column of counts: see :meth:`Stat.format`."""

CONFIDENCE = 0.95
"""Level of every confidence interval (``ci_low`` .. ``ci_high``)."""

Z_95 = 1.959963984540054
"""The standard normal's 97.5 % quantile: the z of a two-sided 95 % interval."""

SHARE_OF: dict[str, str] = {
    "violations": "episodes_with_violation",
    "unsafe_contacts": "episodes_with_unsafe_contact",
    "robot_caused_unsafe_contacts": "episodes_with_robot_caused_unsafe_contact",
    "head_contacts": "episodes_with_head_contact",
}
"""Per-run count -> the share of a policy's runs in which it was above zero (a Wilson
interval; with 0 of 1000 runs the share is 0 but its upper bound is 0.38 %)."""


SIGNED_PREFIX = "min_separation"
"""The metrics that can be negative (a separation: negative is a penetration); every
other metric (times, counts, ratios) is >= 0, and its interval is cut at 0."""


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
    def of(
        cls, values: Sequence[float] | NDArray[np.float64], *, floor: float | None = None
    ) -> Stat:
        """Statistics of ``values`` (non-empty) with a Student-t interval on the mean.

        Args:
            values: The values.
            floor: The smallest value the quantity can take: the interval is cut there
                (two seeds' counts 0 and 4 give 2 [-10.7, 14.7] uncut). None: no floor.

        Raises:
            ValueError: For an empty sequence.
        """
        data = _values(values)
        with np.errstate(invalid="ignore"):
            std = float(np.std(data, ddof=1)) if len(data) > 1 else math.nan
        mean = float(np.mean(data))
        low, high = t_interval(mean, std, len(data))
        if floor is not None and low < floor:
            low = floor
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


def _values(values: Sequence[float] | NDArray[np.float64]) -> NDArray[np.float64]:
    """``values`` as a float array; ValueError when there are none."""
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
    """Whether ``value`` is a metric to aggregate: a Python or numpy number, not a bool."""
    return isinstance(value, int | float | np.integer | np.floating) and not isinstance(
        value, bool | np.bool_
    )


def summarize(
    records: Iterable[RunRecord], reference: str = REFERENCE_POLICY
) -> dict[str, PolicySummary]:
    """Aggregate runs per policy, in the order policies first appear.

    Every numeric metric gets a :class:`Stat` over seeds (its interval cut at 0 unless
    it is a separation, :data:`SIGNED_PREFIX`), and each count of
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
            stats[key] = Stat.of(values, floor=None if key.startswith(SIGNED_PREFIX) else 0.0)
        ratios = [
            float(r.metrics["task_time_s"]) / reference_time[r.seed]
            for r in runs
            if r.seed in reference_time
            and reference_time[r.seed] > 0
            and "task_time_s" in r.metrics
        ]
        if ratios:
            stats["task_time_ratio"] = Stat.of(ratios, floor=0.0)
        for count, share in SHARE_OF.items():
            flags = [float(r.metrics[count]) > 0 for r in runs if _is_number(r.metrics.get(count))]
            if flags:
                stats[share] = Stat.share(flags)
        summaries[policy] = PolicySummary(policy, len(runs), sum(r.completed for r in runs), stats)
    return summaries
