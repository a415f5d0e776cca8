"""Per-run records and timelines: what one benchmark run leaves behind.

A :class:`RunRecord` holds one episode's metrics (a row of ``results.csv``), a
:class:`Timeline` its decimated per-step trace (an entry of ``timelines.json``).

Example:
    >>> RunRecord("full", 0, {"task_time_s": 100.0}).as_dict()["task_time_s"]
    100.0
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hri_env.keypoints import HUMAN_KEYPOINTS, ROBOT_KEYPOINTS

RECORD_KEYS: tuple[str, ...] = ("policy", "seed", "completed", "steps", "wall_time_s")
"""Keys every per-run object has besides the judge's metrics."""

REGIME_NAMES: tuple[str, ...] = ("stop", "reduced", "full")
"""Regime names by action index (``Regime`` order)."""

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
        binding_pair: The (robot link, body part) pair that binds the judge in the step
            (``info["binding_pair"]``; None where no part is present).
        binding_separation_m: That pair's true separation d (NaN: none).
        binding_required_m: The protective separation S the judge required of it.
        head_contacts: Head contact samples in the step (``info["head_contacts"]``).
        clamp_contacts: Clamp contact samples (``info["clamp_contacts"]``).
        robot_caused_contacts: Unsafe contact samples the robot caused
            (``info["robot_caused_unsafe_contacts"]``).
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
    binding_pair: Sequence[Sequence[str] | None]
    binding_separation_m: NDArray[np.float64]
    binding_required_m: NDArray[np.float64]
    head_contacts: NDArray[np.int16]
    clamp_contacts: NDArray[np.int16]
    robot_caused_contacts: NDArray[np.int16]

    def __len__(self) -> int:
        """Number of kept steps."""
        return len(self.time_s)

    def as_dict(self) -> dict[str, Any]:
        """The ``timelines.json`` entry, values rounded to 4 decimals (0.1 ms, 0.1 mm).

        :func:`~hri_env.bench.writers.write_json` writes its NaNs as null.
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
            "binding_pair": [None if p is None else list(p) for p in self.binding_pair],
            "binding_separation_m": rounded(self.binding_separation_m),
            "binding_required_separation_m": rounded(self.binding_required_m),
            "head_contacts": self.head_contacts.tolist(),
            "clamp_contacts": self.clamp_contacts.tolist(),
            "robot_caused_unsafe_contacts": self.robot_caused_contacts.tolist(),
        }

    def violation_spans_s(self) -> list[tuple[float, float]]:
        """(start, end) in s of every run of violated steps.

        A step's entry carries the time at its end, so a span starts at the end of the
        step before its first violated one (both sides of every change are kept by the
        runner's decimation, so that entry is the step just before) and ends at its last
        violated step's end. A span open at the first entry starts there.
        """
        t = self.time_s
        return [(float(t[max(s - 1, 0)]), float(t[e])) for s, e in runs_of(self.violation)]


def runs_of(flags: NDArray[np.bool_]) -> list[tuple[int, int]]:
    """(first, last) index of every run of True.

    Example:
        >>> runs_of(np.array([True, False, True, True, False]))
        [(0, 0), (2, 3)]
    """
    padded = np.concatenate([[False], np.asarray(flags, dtype=bool), [False]])
    starts = np.flatnonzero(~padded[:-1] & padded[1:])
    ends = np.flatnonzero(padded[:-1] & ~padded[1:]) - 1
    return [(int(a), int(b)) for a, b in zip(starts, ends, strict=True)]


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
