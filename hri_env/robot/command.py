"""The speed command a policy gives the executor: a regime or a continuous override."""

from __future__ import annotations

import math
from enum import IntEnum


class Regime(IntEnum):
    """Robot speed regimes, ordered from most to least restrictive.

    The integer values are the actions of the discrete environment
    (``Discrete(3)``: 0 = stop, 1 = reduced, 2 = full).
    """

    STOP = 0
    REDUCED = 1
    FULL = 2

    @classmethod
    def parse(cls, value: str | int | Regime) -> Regime:
        """Parse a regime from its name ("stop", "reduced", "full") or its action index."""
        if isinstance(value, Regime):
            return value
        if isinstance(value, str):
            try:
                return cls[value.upper()]
            except KeyError:
                raise ValueError(
                    f"unknown regime '{value}': expected one of stop, reduced, full"
                ) from None
        if isinstance(value, int) and not isinstance(value, bool) and 0 <= value <= 2:
            return cls(value)
        raise ValueError(f"unknown regime {value!r}: expected stop/reduced/full or 0/1/2")


SpeedCommand = Regime | float
"""A regime, or a speed override in [0, 1] (fraction of the full-speed path speed)."""


def validate_override(override: float) -> float:
    """Return ``override`` as a float, or raise ValueError if it is not finite or outside [0, 1]."""
    value = float(override)
    if not math.isfinite(value) or not 0.0 <= value <= 1.0:
        raise ValueError(f"speed override must be a finite number in [0, 1], got {override!r}")
    return value
