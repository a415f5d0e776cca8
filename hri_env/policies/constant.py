"""Constant policies: the full-speed and reduced-speed baselines."""

from __future__ import annotations

from hri_env.observation import Observation
from hri_env.robot.command import ActionKind, Regime


class ConstantPolicy:
    """Always commands the same regime, whatever it observes.

    Args:
        regime: The regime, as a :class:`Regime`, its name or its action index.
        name: Identifier; defaults to the regime's lower-case name ("full", "reduced", "stop").

    Raises:
        ValueError: If ``regime`` is not a known regime.
    """

    action_kind = ActionKind.DISCRETE
    observation_keys: frozenset[str] = frozenset()

    def __init__(self, regime: Regime | str | int, name: str | None = None) -> None:
        self.regime = Regime.parse(regime)
        self.name = name if name is not None else self.regime.name.lower()

    def reset(self, seed: int | None = None) -> None:
        """Nothing to reset; ``seed`` is ignored."""

    def act(self, observation: Observation) -> Regime:
        """Return the constant regime; ``observation`` is ignored."""
        return self.regime

    def __repr__(self) -> str:
        return f"ConstantPolicy({self.regime.name.lower()!r}, name={self.name!r})"
