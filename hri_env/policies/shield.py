"""The shield: a policy whose command is never less restrictive than another policy's.

:class:`ShieldedPolicy` wraps an inner policy (a trained model, a rule policy, any
:class:`~hri_env.policies.Policy`) and a *shield* (any policy: a rule policy file, the
dynamic SSM policy). Each decision it asks both and sends the inner's command made no
faster than the shield's, compared as fractions of the full-speed path speed
(:func:`~hri_env.robot.command.command_fraction`). A decision where the shield made the
command slower than the inner's own is an *intervention*.

:func:`shield_command` is that one comparison; the training wrapper
(:class:`hri_env.envs.wrappers.ShieldAction`) uses it on the agent's action. In the
``"scale"`` mode (:data:`SHIELD_MODES`) the inner's fraction scales the shield's instead
of capping it: the command is ``inner x shield``, never faster than the shield either,
and the inner's answer counts wherever the shield lets the robot move (under ``"min"``
it counts only where it is the slower of the two).

Example:
    >>> from hri_env.policies.constant import ConstantPolicy
    >>> shielded = ShieldedPolicy(ConstantPolicy("full"), ConstantPolicy("reduced"), 0.42)
    >>> shielded.name, shielded.act({}).name, shielded.interventions
    ('full+reduced', 'REDUCED', 1)
"""

from __future__ import annotations

import math

import numpy as np

from hri_env.cell import CellSpec
from hri_env.observation import Observation
from hri_env.policies.base import Policy, observation_keys
from hri_env.robot.command import (
    SHIELD_MODES,
    ActionKind,
    Regime,
    SpeedCommand,
    command_fraction,
    parse_command,
    regime_within,
)


def check_shield_mode(mode: str) -> str:
    """``mode`` if it is one of :data:`SHIELD_MODES`.

    Raises:
        ValueError: Otherwise.
    """
    if mode not in SHIELD_MODES:
        raise ValueError(f"shield mode must be one of {', '.join(SHIELD_MODES)}, got {mode!r}")
    return mode


def reduced_fraction_of(cell: CellSpec) -> float:
    """The reduced regime's fraction of full speed in ``cell`` (``PathTiming.reduced_fraction``)."""
    return cell.robot.reduced_speed_mps / cell.robot.full_speed_mps


def float32_at_most(value: float) -> float:
    """The largest float32 not above ``value`` (an env action is float32: never round up).

    Example:
        >>> x = 0.1; float32_at_most(x) <= x < float(np.float32(x))
        True
    """
    single = np.float32(value)
    if float(single) > value:
        single = np.nextafter(single, np.float32(-np.inf))
    return float(single)


def shield_command(
    kind: ActionKind,
    command: SpeedCommand,
    shield: SpeedCommand,
    reduced_fraction: float,
    mode: str = "min",
) -> tuple[SpeedCommand, bool]:
    """``command`` made no faster than ``shield``, as a command of ``kind``.

    The fraction is the smaller of the two (``mode`` ``"min"``) or their product
    (``"scale"``: both in [0, 1], so never above the shield's either). Discrete: the
    fastest regime within that fraction (:func:`regime_within`); continuous: the
    fraction as a float32 value (what the env's action holds) not above it.

    Args:
        kind: The action kind of the result.
        command: The inner policy's command (a regime or an override).
        shield: The shield's command.
        reduced_fraction: The reduced regime's fraction of full speed.
        mode: One of :data:`SHIELD_MODES`.

    Returns:
        The command, and whether it is slower than ``command`` (an intervention).

    Example:
        >>> shield_command(ActionKind.DISCRETE, Regime.FULL, 0.9, 0.42)
        (<Regime.REDUCED: 1>, True)
        >>> shield_command(ActionKind.CONTINUOUS, 0.25, Regime.REDUCED, 0.42)
        (0.25, False)
        >>> shield_command(ActionKind.CONTINUOUS, 0.5, 0.5, 0.42, mode="scale")
        (0.25, True)
    """
    own = command_fraction(command, reduced_fraction)
    limit = command_fraction(shield, reduced_fraction)
    fraction = min(own, limit) if mode == "min" else own * limit
    if kind is ActionKind.DISCRETE:
        regime = regime_within(fraction, reduced_fraction)
        return regime, command_fraction(regime, reduced_fraction) < own
    # The float32 rounding below the smaller fraction is no intervention.
    return float32_at_most(fraction), fraction < own


class ShieldedPolicy:
    """A policy whose command is the inner policy's, made no faster than the shield's.

    Fail safe: when the shield or the inner policy raises ``ValueError`` (a malformed
    observation; a ``KeyError`` or ``IndexError`` too) or answers something that is not
    a command (a NaN override), the command is a stop. Both are asked every decision,
    so stateful policies (hold timers) see every observation.

    Args:
        policy: The inner policy; the result is of its action kind.
        shield: The shield (any policy, of either action kind).
        reduced_fraction: The reduced regime's fraction of full speed in the cell
            (:func:`reduced_fraction_of`).
        name: Identifier; defaults to ``"<inner>+<shield>"``.
        action_kind: The kind of the commands it gives; the inner's when None (a
            continuous one lets a discrete inner slow to any override a continuous
            shield allows).
        mode: How the two commands combine (:data:`SHIELD_MODES`): the slower one, or
            the inner's fraction of the shield's.

    Attributes:
        decisions: Decisions since the last :meth:`reset`.
        interventions: Decisions whose command was slower than the inner's own (the
            shield's doing, a failed shield's stop included).
        failures: Decisions where a policy raised (or answered no command), sent as a stop.
            A failed inner policy has no command of its own: no intervention.
        last_command: The command of the latest decision (None before the first).
        last_inner_command: The inner policy's own command then (None when it failed).
        last_shield_command: The shield's command then (None when it failed).
        last_intervened: Whether the latest decision was an intervention.

    Raises:
        ValueError: If ``reduced_fraction`` is not in (0, 1] or ``mode`` is unknown.
    """

    def __init__(
        self,
        policy: Policy,
        shield: Policy,
        reduced_fraction: float,
        name: str | None = None,
        action_kind: ActionKind | None = None,
        mode: str = "min",
    ) -> None:
        if not (math.isfinite(reduced_fraction) and 0.0 < reduced_fraction <= 1.0):
            raise ValueError(f"reduced_fraction must be in (0, 1], got {reduced_fraction!r}")
        self.mode = check_shield_mode(mode)
        self.policy = policy
        self.shield = shield
        self.reduced_fraction = float(reduced_fraction)
        self.action_kind = ActionKind(policy.action_kind if action_kind is None else action_kind)
        self.name = name if name is not None else f"{policy.name}+{shield.name}"
        self.reset()

    @property
    def metadata(self) -> object:
        """The inner policy's model metadata, if it has any (a trained model)."""
        return getattr(self.policy, "metadata", None)

    @property
    def observation_keys(self) -> frozenset[str]:
        """What the inner policy and the shield read."""
        return observation_keys(self.policy) | observation_keys(self.shield)

    def reset(self, seed: int | None = None) -> None:
        """Reset both policies (with ``seed``) and the counts."""
        self.policy.reset(seed)
        self.shield.reset(seed)
        self.decisions = 0
        self.interventions = 0
        self.failures = 0
        self.last_command: SpeedCommand | None = None
        self.last_inner_command: SpeedCommand | None = None
        self.last_shield_command: SpeedCommand | None = None
        self.last_intervened = False

    def act(self, observation: Observation) -> SpeedCommand:
        """The inner's command, no faster than the shield's; a stop if either fails."""
        self.decisions += 1
        shield = self.last_shield_command = ask_command(self.shield, observation)
        own = self.last_inner_command = ask_command(self.policy, observation)
        self.failures += shield is None or own is None
        intervened = False
        if own is None:
            command = Regime.STOP if self.action_kind is ActionKind.DISCRETE else 0.0
        else:
            stop = Regime.STOP if shield is None else shield
            command, intervened = shield_command(
                self.action_kind, own, stop, self.reduced_fraction, self.mode
            )
        self.interventions += intervened
        self.last_intervened = intervened
        self.last_command = command
        return command

    @property
    def intervention_share(self) -> float:
        """Interventions per decision (NaN before the first decision)."""
        return self.interventions / self.decisions if self.decisions else math.nan

    def counts(self) -> dict[str, float]:
        """The counts as metrics: ``shield_decisions``, ``shield_interventions``, ..."""
        return shield_metrics(self.decisions, self.interventions, self.failures)

    def __repr__(self) -> str:
        return f"ShieldedPolicy({self.policy!r}, shield={self.shield!r})"


def shield_metrics(decisions: int, interventions: int, failures: int = 0) -> dict[str, float]:
    """The shield's episode metrics (run records, ``info["episode_metrics"]``).

    Example:
        >>> shield_metrics(200, 50)["shield_intervention_share"]
        0.25
    """
    return {
        "shield_decisions": decisions,
        "shield_interventions": interventions,
        "shield_failures": failures,
        "shield_intervention_share": interventions / decisions if decisions else 0.0,
    }


MALFORMED: tuple[type[Exception], ...] = (ValueError, LookupError)
"""What a policy raises on a malformed observation: ``ValueError`` (the protocol), or a
``KeyError``/``IndexError`` of a missing key or a short array."""


def ask_command(policy: Policy, observation: Observation) -> SpeedCommand | None:
    """The policy's command; None (fail safe) on :data:`MALFORMED` or an invalid command."""
    try:
        return parse_command(policy.act(observation))
    except MALFORMED:
        return None
