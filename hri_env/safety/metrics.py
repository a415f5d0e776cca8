"""Episode metrics from the judge's verdicts: task time, regimes, separation, violations, contacts.

Example:
    >>> metrics = EpisodeMetrics(("chest",), ("chest",))
    >>> sorted(metrics.as_dict())[:3]
    ['admissible_contacts', 'clamp_contacts', 'contacts']
"""

from __future__ import annotations

import math
from collections.abc import Collection, Sequence

import numpy as np

from hri_env.safety.judge import Verdict
from hri_env.standard.pfl import BODY_MODEL, body_region

REGIMES: tuple[str, ...] = ("stop", "reduced", "full")
"""Regime names; an integer regime (e.g. ``robot.command.Regime``) indexes this tuple."""

MetricValue = int | float


class EpisodeMetrics:
    """Accumulates :class:`~hri_env.safety.judge.Verdict` s over one episode.

    Time terms add up each verdict's ``dt_s``. Violation events are rising edges of
    ``Verdict.violation``; contact events are contact episodes as the judge marks them
    (``onset``: per episode region, the head's two regions one), unsafe contacts the
    episodes the judge charged, robot-caused ones those it marked robot-caused
    (``robot_caused_onset``) and clamps those it found a clamp in (``clamp_onset``).
    ``violation_time_untracked_s`` adds the ``dt_s`` of the violated verdicts whose
    violated parts all lie in ``untracked_regions`` (no part the policies track is
    violated), so ``violation_time_s`` minus it is the time some tracked part is violated;
    ``violation_time_with_untracked_s`` those where some part in them is violated (others
    may be too).

    Args:
        part_names: The judge's part names (for the per-region minima).
        part_regions: Their ISO/TS 15066 regions.
        untracked_regions: Regions no tracked keypoint covers
            (``hri_env.human.coverage.untracked_regions``); each one of ``part_regions``.

    Raises:
        ValueError: On mismatched lengths or an unknown region.
    """

    def __init__(
        self,
        part_names: Sequence[str],
        part_regions: Sequence[str],
        untracked_regions: Collection[str] = (),
    ) -> None:
        names, regions = tuple(part_names), tuple(part_regions)
        if len(names) != len(regions) or not names:
            raise ValueError(
                f"part_names and part_regions must be non-empty and of equal length, "
                f"got {len(names)} names and {len(regions)} regions"
            )
        for region in regions:
            body_region(region)
        stray = sorted(set(untracked_regions) - set(regions))
        if stray:
            raise ValueError(f"untracked regions {stray} are not regions of the parts {regions}")
        self.part_names = names
        self.untracked_regions: tuple[str, ...] = tuple(
            r for r in dict.fromkeys(regions) if r in untracked_regions
        )
        """Regions whose violations count toward ``violation_time_untracked_s``."""
        self._untracked = np.array([r in untracked_regions for r in regions])
        self.regions: tuple[str, ...] = tuple(r for r in BODY_MODEL if r in regions)
        """Regions covered by the parts, in Annex A table order (keys of the minima)."""
        member = np.array([[r == region for r in regions] for region in self.regions])
        self._outside_inf = np.where(member, 0.0, math.inf)
        self.reset()

    def reset(self) -> None:
        """Start a new episode: every total back to zero, minima to infinity."""
        self.task_time_s = 0.0
        self.cycles = 0
        self.samples = 0
        self.violations = 0
        self.violation_time_s = 0.0
        self.violation_time_untracked_s = 0.0
        self.violation_time_with_untracked_s = 0.0
        self.contacts = 0
        self.unsafe_contacts = 0
        self.robot_caused_unsafe_contacts = 0
        self.clamp_contacts = 0
        self.head_contacts = 0
        self.max_contact_speed_ratio = 0.0
        self.cost = 0.0
        self.time_in_regime_s = dict.fromkeys(REGIMES, 0.0)
        self._region_min = np.full(len(self.regions), math.inf)
        self._was_violating = False

    def record(self, verdict: Verdict, regime: str | int) -> None:
        """Add one verdict, with the regime the robot was in during it.

        Args:
            verdict: The judge's verdict on the sample.
            regime: ``"stop"``, ``"reduced"``, ``"full"`` or its index 0, 1, 2 (a
                ``Regime`` works as it is an int).

        Raises:
            ValueError: On an unknown regime.
        """
        name = _regime_name(regime)
        dt_s = verdict.dt_s
        self.samples += 1
        self.task_time_s += dt_s
        self.time_in_regime_s[name] += dt_s
        self.cost += verdict.cost
        if verdict.violation:
            self.violation_time_s += dt_s
            violating = verdict.violating
            if violating[self._untracked].any():
                self.violation_time_with_untracked_s += dt_s
                if not violating[~self._untracked].any():
                    self.violation_time_untracked_s += dt_s
            if not self._was_violating:
                self.violations += 1
        self._was_violating = verdict.violation
        # fmin skips NaN (absent parts); a region with no part present stays as it was.
        nearest = np.fmin.reduce(self._outside_inf + verdict.distance_m, axis=1)
        self._region_min = np.fmin(self._region_min, nearest)
        for contact in verdict.contacts:
            if contact.onset:
                self.contacts += 1
                self.head_contacts += contact.head
            self.unsafe_contacts += contact.charged
            self.robot_caused_unsafe_contacts += contact.robot_caused_onset
            self.clamp_contacts += contact.clamp_onset
            self.max_contact_speed_ratio = max(self.max_contact_speed_ratio, contact.speed_ratio)

    @property
    def min_separation_m(self) -> float:
        """Smallest true separation of any part so far (inf before any was measured)."""
        return float(self._region_min.min())

    @property
    def min_separation_by_region_m(self) -> dict[str, float]:
        """Smallest true separation per region, in :attr:`regions` order."""
        return {r: float(v) for r, v in zip(self.regions, self._region_min, strict=True)}

    def complete_cycle(self, count: int = 1) -> None:
        """Count completed task cycles.

        Raises:
            ValueError: If ``count`` is not a non-negative integer.
        """
        if not isinstance(count, int) or isinstance(count, bool) or count < 0:
            raise ValueError(f"count must be an integer >= 0, got {count!r}")
        self.cycles += count

    def as_dict(self) -> dict[str, MetricValue]:
        """The metrics under stable snake_case keys (the benchmark's JSON).

        ``min_separation_m`` and ``min_separation_<region>_m`` are inf when never measured;
        ``max_contact_speed_ratio`` is inf after a head contact while the robot moved.
        """
        regime_time = self.time_in_regime_s
        values: dict[str, MetricValue] = {
            "task_time_s": self.task_time_s,
            "cycles": self.cycles,
            "samples": self.samples,
            "violations": self.violations,
            "violation_time_s": self.violation_time_s,
            "violation_time_untracked_s": self.violation_time_untracked_s,
            "violation_time_with_untracked_s": self.violation_time_with_untracked_s,
            "contacts": self.contacts,
            "unsafe_contacts": self.unsafe_contacts,
            "robot_caused_unsafe_contacts": self.robot_caused_unsafe_contacts,
            "clamp_contacts": self.clamp_contacts,
            "admissible_contacts": self.contacts - self.unsafe_contacts,
            "head_contacts": self.head_contacts,
            "max_contact_speed_ratio": self.max_contact_speed_ratio,
            "min_separation_m": self.min_separation_m,
            "time_stopped_s": regime_time["stop"],
            "time_reduced_s": regime_time["reduced"],
            "time_full_s": regime_time["full"],
            "cost": self.cost,
        }
        for region, value in self.min_separation_by_region_m.items():
            values[f"min_separation_{region}_m"] = value
        return values


def _regime_name(regime: str | int) -> str:
    if isinstance(regime, str) and regime in REGIMES:
        return regime
    if (
        isinstance(regime, int | np.integer)
        and not isinstance(regime, bool)
        and 0 <= regime < len(REGIMES)
    ):
        return REGIMES[int(regime)]
    raise ValueError(f"unknown regime {regime!r}: expected one of {', '.join(REGIMES)} or 0/1/2")
