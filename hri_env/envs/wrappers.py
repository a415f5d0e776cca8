"""Training wrappers around the cell env, one concern each (as Gymnasium's ``TransformReward``).

- :class:`CostShaping`: a fixed penalty, ``reward - weight * info["cost"]``.
- :class:`LagrangianPenalty`: ``reward - multiplier * info["cost"]``, with a multiplier that
  a training callback sets (dual ascent toward a cost budget, :func:`dual_ascent`).
- :class:`OperatorMix`: each episode draws its operator from a list.
- :class:`ShieldAction`: the agent's action made no faster than a shield policy's command
  before the env steps (the agent learns under the shield).
- :class:`ContinuingTask`: the end of the last cycle reported as a cut-off, not an end.

Each step-changing wrapper is a :class:`StepHooks`: what it does to the action before
the inner env steps (:meth:`~StepHooks.before_step`) and to the step's result after
(:meth:`~StepHooks.after_step`). Its ``step`` is the two around the inner env's step, and
the native vector env applies the same two around each cell's staged step, so a
wrapped cell of the vector env is the wrapped single env, by construction.

The env's own ``info["cost"]`` (the judge's cost: violation time plus 10 per unsafe
contact) is left as it is, so evaluation and logging see the true cost.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any, SupportsFloat, cast

import gymnasium as gym

from hri_env.observation import Observation
from hri_env.policies.base import Policy
from hri_env.policies.shield import (
    ask_command,
    check_shield_mode,
    reduced_fraction_of,
    shield_command,
    shield_metrics,
)
from hri_env.robot.command import (
    ActionKind,
    Regime,
    SpeedCommand,
    command_fraction,
    decode_action,
    encode_action,
)

if TYPE_CHECKING:
    from hri_env.envs.cell_env import IiwaCellEnv


StepResult = tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]
"""An env step's observation, reward, terminated, truncated and info."""


class StepHooks(gym.Wrapper):
    """A wrapper whose step is a change of the action before and of the result after.

    Subclasses override :meth:`before_step` and :meth:`after_step` (each is the
    identity here), never ``step``.
    """

    def before_step(self, action: Any) -> Any:
        """The action the inner env steps with."""
        return action

    def after_step(self, result: StepResult) -> StepResult:
        """The step's result as this wrapper returns it."""
        return result

    def step(self, action: Any) -> StepResult:
        """:meth:`after_step` of the inner env's step with :meth:`before_step` of ``action``."""
        return self.after_step(self.env.step(self.before_step(action)))


def dual_ascent(multiplier: float, episode_cost: float, budget: float, lr: float) -> float:
    """One dual ascent step on the Lagrange multiplier, projected onto ``>= 0``.

    ``lambda <- max(0, lambda + lr * (J_c - d))`` with ``J_c`` the mean episode cost and
    ``d`` the budget (PPO-Lagrangian's update).

    Example:
        >>> dual_ascent(0.5, episode_cost=3.0, budget=1.0, lr=0.1)  # over budget: rises
        0.7
        >>> dual_ascent(0.05, episode_cost=0.0, budget=1.0, lr=0.1)  # under: falls, clips at 0
        0.0
    """
    return max(0.0, multiplier + lr * (episode_cost - budget))


class CostShaping(StepHooks):
    """Reward minus a fixed multiple of the step's cost.

    Example:
        >>> class Costly(gym.Env):  # reward 1.0 and cost 0.5 every step
        ...     observation_space = action_space = gym.spaces.Discrete(1)
        ...     def reset(self, *, seed=None, options=None):
        ...         return 0, {}
        ...     def step(self, action):
        ...         return 0, 1.0, False, False, {"cost": 0.5}
        >>> env = CostShaping(Costly(), weight=2.0)
        >>> _ = env.reset(seed=0)
        >>> _, reward, _, _, info = env.step(0)
        >>> reward, info["cost"]  # 1.0 - 2.0 * 0.5; the cost itself is untouched
        (0.0, 0.5)
    """

    def __init__(self, env: gym.Env, weight: float) -> None:
        if not weight >= 0.0:
            raise ValueError(f"weight must be >= 0, got {weight!r}")
        super().__init__(env)
        self.weight = float(weight)

    def after_step(self, result: StepResult) -> StepResult:
        """Subtract ``weight * info["cost"]`` from the reward."""
        obs, reward, terminated, truncated, info = result
        return obs, float(reward) - self.weight * float(info["cost"]), terminated, truncated, info


class LagrangianPenalty(StepHooks):
    """Reward minus the current Lagrange multiplier times the step's cost.

    The multiplier is set from outside (``set_multiplier``; through a vectorized env:
    ``env_method("set_multiplier", value)``), by the trainer's Lagrangian callback.

    Example:
        >>> class Costly(gym.Env):  # reward 1.0 and cost 0.5 every step
        ...     observation_space = action_space = gym.spaces.Discrete(1)
        ...     def reset(self, *, seed=None, options=None):
        ...         return 0, {}
        ...     def step(self, action):
        ...         return 0, 1.0, False, False, {"cost": 0.5}
        >>> env = LagrangianPenalty(Costly(), multiplier=0.0)
        >>> _ = env.reset(seed=0)
        >>> env.step(0)[1]
        1.0
        >>> env.set_multiplier(3.0)
        >>> env.step(0)[1]  # 1.0 - 3.0 * 0.5
        -0.5
    """

    def __init__(self, env: gym.Env, multiplier: float = 0.0) -> None:
        super().__init__(env)
        self.multiplier = 0.0
        self.set_multiplier(multiplier)

    def set_multiplier(self, value: float) -> None:
        """Use ``value`` (>= 0) from the next step on."""
        if not value >= 0.0:
            raise ValueError(f"the multiplier must be >= 0, got {value!r}")
        self.multiplier = float(value)

    def after_step(self, result: StepResult) -> StepResult:
        """Subtract ``multiplier * info["cost"]`` from the reward."""
        obs, reward, terminated, truncated, info = result
        penalty = self.multiplier * float(info["cost"])
        return obs, float(reward) - penalty, terminated, truncated, info


class ContinuingTask(StepHooks):
    """The task as a continuing one: the episode's end at its last cycle is a cut-off.

    A cell repeats its cycle; an episode of N cycles is a window on that, so its end
    when the cycles are done is reported as ``truncated`` (the learner bootstraps the
    value of the cycles that would follow) instead of ``terminated``. Under a progress
    reward and a discount, a terminal end makes speed worth less and less toward the
    end of each episode (nothing follows it); cut off, a second saved is worth the same
    anywhere in the cycle.

    Example:
        >>> import hri_env
        >>> cell = gym.make("hri_env/IiwaCell-v3", cycles=1, operator="none", sensor="perfect")
        >>> env = ContinuingTask(cell)
        >>> _ = env.reset(seed=0)
        >>> while not any((step := env.step(2))[2:4]):  # full speed to the end
        ...     pass
        >>> step[2:4], step[4]["cycles_completed"]  # (terminated, truncated): a cut-off
        ((False, True), 1)
    """

    def after_step(self, result: StepResult) -> StepResult:
        """A terminal end becomes a truncation."""
        obs, reward, terminated, truncated, info = result
        return obs, reward, False, terminated or truncated, info


class OperatorMix(gym.Env):
    """An env whose every episode draws its operator from a list (uniformly).

    One inner env (one simulation), built by ``make(operators[0])``; each reset passes
    the drawn operator to it as the ``operator`` reset option
    (:meth:`~hri_env.envs.cell_env.IiwaCellEnv.reset`), so an episode is the one an env
    built with that operator gives. The draw uses this env's ``np_random``, so a seeded
    reset draws the same operator and episode again.

    Args:
        make: Builds the env for an operator name (e.g. ``gym.make`` with ``operator=``);
            its reset takes the ``operator`` option.
        operators: The operator names.

    Example:
        >>> import hri_env
        >>> mix = OperatorMix(
        ...     lambda op: gym.make("hri_env/IiwaCell-v3", operator=op, cycles=1),
        ...     ["lean_in", "walk_past"],
        ... )
        >>> _ = mix.reset(seed=3)
        >>> first = mix.operator
        >>> _ = mix.reset(seed=3)
        >>> mix.operator == first and first in ("lean_in", "walk_past")
        True
        >>> mix.unwrapped.operator.name == first  # the one simulation runs it
        True
    """

    def __init__(self, make: Callable[[str], gym.Env], operators: Sequence[str]) -> None:
        if not operators:
            raise ValueError("operators must name at least one operator")
        self.operators = tuple(operators)
        self.operator = self.operators[0]
        self.env = make(self.operator)
        self.observation_space = self.env.observation_space
        self.action_space = self.env.action_space
        self.metadata = self.env.metadata

    @property
    def unwrapped(self) -> gym.Env:
        """The inner env's own env (the cell env)."""
        return self.env.unwrapped

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Draw an operator, then reset the env with it and a seed drawn from this env's generator.

        Raises:
            ValueError: When ``options`` names an operator (the mix draws it).
        """
        if options and "operator" in options:
            raise ValueError("OperatorMix draws the operator: options must not name one")
        super().reset(seed=seed)
        self.operator = self.operators[int(self.np_random.integers(len(self.operators)))]
        inner_seed = int(self.np_random.integers(2**31))
        options = {**(options or {}), "operator": self.operator}
        obs, info = self.env.reset(seed=inner_seed, options=options)
        return obs, {**info, "operator": self.operator}

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """Step the env."""
        return self.env.step(action)

    def close(self) -> None:
        """Close the env."""
        self.env.close()


class ShieldAction(StepHooks):
    """The agent's action made no faster than a shield's command before the env steps it.

    Each step the shield acts on the observation the agent acted on; the env executes
    the agent's command made no faster than the shield's
    (:func:`~hri_env.policies.shield.shield_command`), so the agent learns under the
    shield (its own action is what the algorithm stores). The step's ``info`` gets:

    - ``shield_intervened``: whether the executed command is slower than the agent's;
    - ``agent_action``: the agent's own action; ``shield_command``: the shield's command
      as a fraction of full speed (0 when the shield failed: a stop);
    - at the episode's end, ``episode_metrics`` gains the counts
      (:func:`~hri_env.policies.shield.shield_metrics`).

    A shield that raises on a malformed observation gives a stop (fail safe, as
    :class:`~hri_env.policies.shield.ShieldedPolicy`).
    The counts (``decisions``, ``interventions``, ``failures``) cover the episode so far.

    Args:
        env: The cell env (or a wrapper of it); its ``unwrapped`` has ``action_kind`` and
            ``cell``.
        shield: The shield policy (either action kind).
        reduced_fraction: The reduced regime's fraction of full speed; the env cell's when
            None.
        mode: How the agent's command and the shield's combine
            (:data:`~hri_env.policies.shield.SHIELD_MODES`).
    """

    def __init__(
        self,
        env: gym.Env,
        shield: Policy,
        reduced_fraction: float | None = None,
        mode: str = "min",
    ) -> None:
        super().__init__(env)
        self.shield = shield
        self.mode = check_shield_mode(mode)
        cell_env = cast("IiwaCellEnv", env.unwrapped)
        self.kind = ActionKind(cell_env.action_kind)
        if reduced_fraction is None:
            reduced_fraction = reduced_fraction_of(cell_env.cell)
        self.reduced_fraction = reduced_fraction
        self._observation: Observation | None = None
        self._step: tuple[Any, SpeedCommand, bool] = (None, Regime.STOP, False)
        """The step in progress: the agent's action, the shield's command, intervened."""
        self._reset_counts()

    def _reset_counts(self) -> None:
        self.decisions = 0
        self.interventions = 0
        self.failures = 0

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Reset the env, the shield (with ``seed``) and the counts."""
        obs, info = self.env.reset(seed=seed, options=options)
        self.shield.reset(seed)
        self._observation = obs
        self._reset_counts()
        return obs, info

    def before_step(self, action: Any) -> Any:
        """The agent's action made no faster than the shield's command."""
        if self._observation is None:
            raise RuntimeError("reset() must be called before step()")
        own = decode_action(self.kind, action)
        shield = ask_command(self.shield, self._observation)
        if shield is None:
            self.failures += 1
            shield = Regime.STOP
        command, intervened = shield_command(
            self.kind, own, shield, self.reduced_fraction, self.mode
        )
        self.decisions += 1
        self.interventions += intervened
        self._step = (action, shield, intervened)
        return encode_action(self.kind, command)

    def after_step(self, result: StepResult) -> StepResult:
        """The step's ``info`` gains the shield's entries (the class docstring)."""
        obs, reward, terminated, truncated, info = result
        action, shield, intervened = self._step
        self._observation = obs
        info["shield_intervened"] = intervened
        info["agent_action"] = action
        info["shield_command"] = command_fraction(shield, self.reduced_fraction)
        if "episode_metrics" in info:
            info["episode_metrics"] = {
                **info["episode_metrics"],
                **shield_metrics(self.decisions, self.interventions, self.failures),
            }
        return obs, reward, terminated, truncated, info
