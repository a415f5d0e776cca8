"""The `Policy` protocol: what the env, the benchmark and the deploy runner call.

A policy maps an :data:`~hri_env.observation.Observation` to a
:data:`~hri_env.robot.command.SpeedCommand`. It never touches the simulator, so
the same object runs in simulation and on the robot.
"""

from __future__ import annotations

from typing import Final, Protocol, runtime_checkable

from hri_env.observation import Observation, observation_space
from hri_env.robot.command import ActionKind, SpeedCommand

ALL_OBSERVATION_KEYS: Final = frozenset(observation_space().spaces)
"""Every key of an observation."""


@runtime_checkable
class Policy(Protocol):
    r"""A speed-modulation policy.

    Attributes:
        name: Short identifier used in benchmark tables and logs.
        action_kind: What :meth:`act` returns: :class:`Regime`\ s for
            ``ActionKind.DISCRETE`` (the ``Discrete(3)`` env), overrides for
            ``ActionKind.CONTINUOUS`` (the ``Box`` env).

    A policy may also declare ``observation_keys``, the keys :meth:`act` reads (see
    :func:`observation_keys`): the deploy loop then skips what no key it reads needs.
    """

    name: str
    action_kind: ActionKind

    def reset(self, seed: int | None = None) -> None:
        """Forget all state (hold timers, memories) before a new episode.

        Args:
            seed: Seed for stochastic policies; deterministic ones ignore it.
        """
        ...

    def act(self, observation: Observation) -> SpeedCommand:
        """Return the speed command for one observation.

        Args:
            observation: One observation (see :mod:`hri_env.observation`).

        Returns:
            A :class:`~hri_env.robot.command.Regime` or a speed override in [0, 1].
        """
        ...


def observation_keys(policy: object) -> frozenset[str]:
    """The observation keys ``policy.act`` reads: its ``observation_keys``, else all."""
    declared = getattr(policy, "observation_keys", None)
    return ALL_OBSERVATION_KEYS if declared is None else frozenset(declared)
