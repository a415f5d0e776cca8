"""Seedable fault injection on the emulator's outgoing datagrams.

Each fault has a probability per monitoring message, drawn from its own
generator (``numpy.random.default_rng([seed, index])``), so turning one fault on
or off does not change when the others strike:

- drop: the datagram is not sent;
- duplicate: it is sent twice;
- reorder: it is held back and sent right after the next one;
- delay: it is held back for ``delay_cycles`` send periods;
- corrupt: one random bit of it is flipped (the only way the emulator ever sends
  a malformed datagram; KUKA's client exits on one);
- restart: the controller restarts the FRI session before this message
  (sequence counter 0, MONITORING_WAIT, quality POOR).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

FAULT_NAMES: tuple[str, ...] = ("drop", "duplicate", "reorder", "delay", "corrupt", "restart")


@dataclass(frozen=True)
class FaultConfig:
    """Probabilities per monitoring message of each fault, and their seed.

    Attributes:
        drop, duplicate, reorder, delay, corrupt, restart: Probabilities in [0, 1].
        delay_cycles: Send periods a delayed datagram is held back (>= 1).
        seed: Seed of the fault generators.
    """

    drop: float = 0.0
    duplicate: float = 0.0
    reorder: float = 0.0
    delay: float = 0.0
    corrupt: float = 0.0
    restart: float = 0.0
    delay_cycles: int = 2
    seed: int = 0

    def __post_init__(self) -> None:
        for name in FAULT_NAMES:
            value = getattr(self, name)
            if not (isinstance(value, int | float) and 0.0 <= value <= 1.0):
                raise ValueError(f"fault probability {name} must be in [0, 1], got {value!r}")
        if isinstance(self.delay_cycles, bool) or not (
            isinstance(self.delay_cycles, int) and self.delay_cycles >= 1
        ):
            raise ValueError(f"delay_cycles must be an integer >= 1, got {self.delay_cycles!r}")

    @classmethod
    def parse(cls, text: str, seed: int = 0) -> FaultConfig:
        """Faults from ``"drop=0.01,delay=0.02"`` (the CLI's ``--faults``).

        Raises:
            ValueError: for an unknown fault name or a bad value.
        """
        probabilities: dict[str, float] = {}
        delay_cycles = cls.delay_cycles  # the default unless given
        for item in filter(None, (part.strip() for part in text.split(","))):
            name, _, value = item.partition("=")
            name = name.strip()
            if name not in (*FAULT_NAMES, "delay_cycles"):
                raise ValueError(
                    f"unknown fault '{name}': expected {', '.join(FAULT_NAMES)} or delay_cycles"
                )
            try:
                if name == "delay_cycles":
                    delay_cycles = int(value)
                else:
                    probabilities[name] = float(value)
            except ValueError:
                raise ValueError(f"fault {name}: '{value}' is not a number") from None
        return cls(seed=seed, delay_cycles=delay_cycles, **probabilities)

    @property
    def any(self) -> bool:
        """Whether any fault can strike."""
        return any(getattr(self, name) > 0.0 for name in FAULT_NAMES)


class FaultInjector:
    """Applies a :class:`FaultConfig` to a stream of outgoing datagrams.

    Attributes:
        counts: How often each fault struck.
    """

    def __init__(self, config: FaultConfig) -> None:
        self.config = config
        self._rng = {
            name: np.random.default_rng([config.seed, index])
            for index, name in enumerate(FAULT_NAMES)
        }
        self._held: list[tuple[int, bool, bytes]] = []  # (release cycle, after next, datagram)
        self._cycle = 0
        self.counts: dict[str, int] = dict.fromkeys(FAULT_NAMES, 0)

    def _strikes(self, name: str) -> bool:
        probability = getattr(self.config, name)
        if probability <= 0.0:
            return False
        hit = bool(self._rng[name].random() < probability)
        self.counts[name] += hit
        return hit

    def restart_now(self) -> bool:
        """Whether the controller restarts before the next message (draw once per cycle)."""
        return self._strikes("restart")

    def outgoing(self, datagram: bytes) -> list[bytes]:
        """The datagrams to send this cycle, given the one the controller composed."""
        self._cycle += 1
        due = [(after, d) for release, after, d in self._held if release <= self._cycle]
        self._held = [item for item in self._held if item[0] > self._cycle]
        before = [d for after, d in due if not after]
        behind = [d for after, d in due if after]
        if self._strikes("corrupt"):
            data = bytearray(datagram)
            index = int(self._rng["corrupt"].integers(len(data)))
            data[index] ^= 1 << int(self._rng["corrupt"].integers(8))
            datagram = bytes(data)
        if self._strikes("drop"):
            return before + behind
        if self._strikes("delay"):
            self._held.append((self._cycle + self.config.delay_cycles, False, datagram))
            return before + behind
        if self._strikes("reorder"):  # goes out right after the next message
            self._held.append((self._cycle + 1, True, datagram))
            return before + behind
        now = [datagram, datagram] if self._strikes("duplicate") else [datagram]
        return before + now + behind
