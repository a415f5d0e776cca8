"""The deploy's watchdog limits, and the latency watchdog that holds the cell's budget.

Every watchdog latches the FRI client's category-2 stop, which then holds:

- no keypoint frame decided on for ``missing_frames`` frame periods (armed by the first
  frame; before it the robot holds), which a stalled decision process also trips;
- a frame older than ``max_age_s`` on arrival (the receiver drops it; the stop follows);
- the policy raised, answered an invalid command or missed its deadline;
- the decision process silent (no heartbeat) for as long as a missing frame;
- :class:`LatencyWatchdog`: the time from an observation to its command reaching the
  executor, beyond what the stop data count, over the cell's reaction jitter at the
  99th percentile of a window.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass


@dataclass(frozen=True)
class WatchdogConfig:
    """Limits of the deploy loop's watchdogs.

    Attributes:
        frame_period_s: The keypoint stream's frame period.
        missing_frames: Stop after this many frame periods without an accepted frame
            (3 at 30 Hz: 100 ms, the cell's reaction time t_r).
        max_age_s: Stop on a frame captured longer ago than this on arrival (the
            nominal pipeline latency is 67 ms).
        policy_deadline_s: Longest a decision may take.
        stop_grace_s: After a stop request, longest the loop waits for the robot to rest.
        latency_window: Decisions the latency watchdog rates (300: 10 s at 30 Hz).
    """

    frame_period_s: float = 1.0 / 30.0
    missing_frames: int = 3
    max_age_s: float = 0.15
    policy_deadline_s: float = 0.02
    stop_grace_s: float = 3.0
    latency_window: int = 300

    def __post_init__(self) -> None:
        for name in ("frame_period_s", "max_age_s", "policy_deadline_s", "stop_grace_s"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ValueError(f"WatchdogConfig.{name} must be a number > 0, got {value!r}")
        if not (isinstance(self.missing_frames, int) and self.missing_frames >= 1):
            raise ValueError(f"missing_frames must be an integer >= 1, got {self.missing_frames}")
        if not (isinstance(self.latency_window, int) and self.latency_window >= 100):
            raise ValueError(
                f"latency_window must be an integer >= 100 (a 99th percentile), "
                f"got {self.latency_window}"
            )

    @property
    def missing_timeout_s(self) -> float:
        """Longest time without an accepted frame."""
        return self.missing_frames * self.frame_period_s


class LatencyWatchdog:
    """Trips when the p99 of the last ``window`` latencies exceeds ``budget_s``.

    More than 1 % of the window over the budget is a p99 over it. Until the window is
    full the same count of the samples so far decides (a bad start trips early).

    Args:
        budget_s: The budget (the cell's reaction jitter).
        window: Samples rated.

    Example:
        >>> dog = LatencyWatchdog(0.010, window=100)
        >>> [dog.add(0.012) for _ in range(2)]
        [False, True]
    """

    def __init__(self, budget_s: float, window: int = 300) -> None:
        if not (math.isfinite(budget_s) and budget_s > 0.0):
            raise ValueError(f"latency budget must be > 0 s, got {budget_s!r}")
        self.budget_s = budget_s
        self.window = window
        self._allowed = window // 100
        self._over: deque[bool] = deque(maxlen=window)
        self._count = 0

    def add(self, latency_s: float) -> bool:
        """Rate one latency (NaN counts as over); True when the p99 is over the budget."""
        if len(self._over) == self.window and self._over[0]:
            self._count -= 1
        over = not latency_s <= self.budget_s
        self._over.append(over)
        self._count += over
        return self._count > self._allowed

    def describe(self) -> str:
        """Why it tripped."""
        return (
            f"latency p99 over the {self.budget_s * 1000:g} ms budget: {self._count} of the "
            f"last {len(self._over)} commands later"
        )
