"""The speed command a policy gives the executor, and the one boundary to env actions.

A command is a :class:`Regime` or a continuous override in [0, 1]. Everything that turns
input into a command goes through this module: :func:`parse_command` (the executor's
and the CLI's input), :func:`decode_action` (an env action) and :func:`encode_action`
(a policy's command as an env action).
"""

from __future__ import annotations

import math
from enum import IntEnum, StrEnum
from typing import Any

import numpy as np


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


def parse_command(command: SpeedCommand | str) -> SpeedCommand:
    """Validate a speed command: a :class:`Regime`, a regime name, or an override in [0, 1].

    A plain integer is refused: ``1`` could mean ``Regime.REDUCED`` (a discrete
    action) or a full-speed override; pass ``Regime(action)`` or ``float(u)``.

    Raises:
        ValueError: for an unknown regime, a NaN or out-of-range override, an
            integer, or another type.
    """
    if isinstance(command, Regime | str):
        return Regime.parse(command)
    if isinstance(command, bool | int | np.integer):
        raise ValueError(
            f"speed command {command!r} is ambiguous or not a command: pass Regime(action) "
            "for a regime or float(u) for an override in [0, 1]"
        )
    try:
        return validate_override(command)
    except TypeError:
        raise ValueError(
            f"speed command must be a Regime or an override in [0, 1], got {command!r}"
        ) from None


def regime_name(command: SpeedCommand) -> str:
    """The regime a command counts as in the metrics: ``stop``, ``reduced`` or ``full``.

    An override counts as stop at 0, full at 1 and reduced in between.

    Example:
        >>> [regime_name(c) for c in (Regime.REDUCED, 0.0, 0.5, 1.0)]
        ['reduced', 'stop', 'reduced', 'full']
    """
    if isinstance(command, Regime):
        return command.name.lower()
    if command <= 0.0:
        return "stop"
    return "full" if command >= 1.0 else "reduced"


SHIELD_MODES: tuple[str, ...] = ("min", "scale")
"""How a shield combines the inner command and its own: the slower one, or their product
(:mod:`hri_env.policies.shield`; stored in a model's metadata)."""


class ActionKind(StrEnum):
    """How an env's actions encode commands (a policy declares which it gives)."""

    DISCRETE = "discrete"
    """``Discrete(3)``: 0 stop, 1 reduced, 2 full (the :class:`Regime` values)."""
    CONTINUOUS = "continuous"
    """``Box(0, 1, (1,))``: a speed override."""


def decode_action(kind: ActionKind, action: Any) -> SpeedCommand:
    """The command of an env action; bad input raises and never becomes a command.

    Discrete: only integers 0-2 (a float, bool or string is a bug upstream, never a
    regime). Continuous: one finite value in [0, 1], as a number or a 1-element array.

    Raises:
        ValueError: for an action that is not a valid action of ``kind``.
    """
    if kind is ActionKind.DISCRETE:
        value = action
        if isinstance(value, np.ndarray) and value.shape in ((), (1,)) and value.dtype.kind in "iu":
            value = value.reshape(-1)[0]
        if isinstance(value, int | np.integer) and not isinstance(value, bool) and 0 <= value <= 2:
            return Regime(int(value))
        raise ValueError(f"invalid action {action!r}: expected 0 (stop), 1 (reduced), 2 (full)")
    try:
        value = np.asarray(action, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        value = np.empty(0)
    if value.shape != (1,):
        raise ValueError(f"action must hold one override in [0, 1], got {action!r}")
    return validate_override(float(value[0]))


def encode_action(kind: ActionKind, command: SpeedCommand) -> int | np.ndarray:
    """The env action of a policy's command: the inverse of :func:`decode_action`.

    Raises:
        TypeError: if the command does not fit the kind (a regime for the continuous
            env, an override for the discrete one).
    """
    if kind is ActionKind.DISCRETE:
        if isinstance(command, Regime):
            return int(command)
        raise TypeError(f"policy returned {command!r} but the discrete env needs a Regime")
    if isinstance(command, Regime) or not isinstance(command, float | np.floating):
        raise TypeError(f"policy returned {command!r} but the continuous env needs a float")
    return np.array([command], dtype=np.float32)


def stop_action(kind: ActionKind) -> int | np.ndarray:
    """The env action that stops the robot: the stop regime, or an override of 0."""
    return encode_action(kind, Regime.STOP if kind is ActionKind.DISCRETE else 0.0)


def command_fraction(command: SpeedCommand, reduced_fraction: float) -> float:
    """The fraction of the full-speed path speed a command asks for.

    Args:
        command: A :class:`Regime` or an override in [0, 1].
        reduced_fraction: The reduced regime's fraction (the cell's reduced over full
            speed; ``PathTiming.reduced_fraction``).

    Example:
        >>> command_fraction(Regime.REDUCED, 0.42), command_fraction(0.7, 0.42)
        (0.42, 0.7)
    """
    if isinstance(command, Regime):
        return (0.0, reduced_fraction, 1.0)[command]
    return float(command)


def regime_within(fraction: float, reduced_fraction: float) -> Regime:
    """The fastest regime whose speed is not above ``fraction`` of full speed.

    Example:
        >>> [regime_within(f, 0.42).name for f in (1.0, 0.99, 0.42, 0.41)]
        ['FULL', 'REDUCED', 'REDUCED', 'STOP']
    """
    if fraction >= 1.0:
        return Regime.FULL
    return Regime.REDUCED if fraction >= reduced_fraction else Regime.STOP
