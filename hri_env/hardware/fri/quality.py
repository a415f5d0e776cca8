"""Connection quality as the emulated controller rates it, and the FRI enum names.

The real controller's thresholds are not published (FACTS 6: *unverified*);
these are the emulator's, documented in docs/hardware.md. Each reply the
controller expects (one per ``receiveMultiplier`` monitoring messages) is good
when it arrived before the next monitoring message went out, bad when it came
later or not at all. Over the last ``window`` expected replies:

======================  =========================
bad replies in window    quality
======================  =========================
<= 2                     EXCELLENT
<= 10                    GOOD
<= 30                    FAIR
more                     POOR
======================  =========================

A session starts with a window of bad replies (quality POOR), so the quality
rises as the client answers: with the default window of 100, GOOD after 90
good replies in a row (180 ms at 2 ms).
"""

from __future__ import annotations

from collections import deque

from hri_env.hardware.fri import messages_pb2 as pb

SESSION_STATE_NAMES: dict[int, str] = {
    pb.IDLE: "IDLE",
    pb.MONITORING_WAIT: "MONITORING_WAIT",
    pb.MONITORING_READY: "MONITORING_READY",
    pb.COMMANDING_WAIT: "COMMANDING_WAIT",
    pb.COMMANDING_ACTIVE: "COMMANDING_ACTIVE",
}
QUALITY_NAMES: dict[int, str] = {
    pb.POOR: "POOR",
    pb.FAIR: "FAIR",
    pb.GOOD: "GOOD",
    pb.EXCELLENT: "EXCELLENT",
}
COMMANDING_STATES = (pb.COMMANDING_WAIT, pb.COMMANDING_ACTIVE)

DEFAULT_WINDOW = 100
QUALITY_THRESHOLDS: tuple[tuple[int, int], ...] = (
    (2, pb.EXCELLENT),
    (10, pb.GOOD),
    (30, pb.FAIR),
)
"""(most bad replies per 100, quality), best first; the thresholds scale with the window."""


class QualityMeter:
    """Sliding-window rating of the expected replies.

    Args:
        window: Number of expected replies rated (>= 10).
    """

    def __init__(self, window: int = DEFAULT_WINDOW) -> None:
        if isinstance(window, bool) or not isinstance(window, int) or window < 10:
            raise ValueError(f"quality window must be an integer >= 10, got {window!r}")
        self.window = window
        self._limits = [(round(bad * window / 100), quality) for bad, quality in QUALITY_THRESHOLDS]
        self.reset()

    def reset(self) -> None:
        """Start over with every reply in the window bad (quality POOR)."""
        self._history: deque[bool] = deque([False] * self.window, maxlen=self.window)
        self._bad = self.window

    def record(self, good: bool) -> int:
        """Rate one expected reply; returns the new quality."""
        if not self._history[0]:
            self._bad -= 1
        self._history.append(good)
        if not good:
            self._bad += 1
        return self.quality

    @property
    def bad(self) -> int:
        """Bad replies in the window."""
        return self._bad

    @property
    def quality(self) -> int:
        """The FRIConnectionQuality value."""
        for limit, quality in self._limits:
            if self._bad <= limit:
                return quality
        return pb.POOR
