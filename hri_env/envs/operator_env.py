"""The operator env: the person in the cell is the agent, the robot runs a fixed policy.

``hri_env/IiwaCellOperator-v1``. One step is one perception frame of the robot's env
(:class:`~hri_env.envs.cell_env.IiwaCellEnv`, or the continuous one for a policy that
commands an override): the action (``Box(-1, 1, (13,))``, names in
``human.controlled.ACTION_NAMES``) commands the person's velocities over that frame
(:class:`~hri_env.human.controlled.ControlledOperator`: clipped to human limits,
integrated, ranges enforced), then the robot policy acts on the robot observation and
the robot env steps with its judge. The observation is the person's view
(``ControlledOperator.observation``): the robot's keypoints, their velocities and speed,
the person's own state and the distances of hands, head and trunk to the robot.

Rewards (``kind``):

- ``worker``: 1 per worker event, a fetch (a slow hand at an object spot) or a replace
  (that hand at the tray spot in front of it); ``info["events_per_min"]``;
- ``adversary``: the judge's violation time (s) times ``violation_weight``, near-miss
  time (true separation below ``near_miss_m`` while the robot moves) times
  ``near_miss_weight``, ``contact_weight`` per unsafe contact (the judge counts a contact
  unsafe only while the robot moves), minus the plausibility penalty
  (``jerk_weight * jerk + limit_weight * share at the speed limit + range_weight * push
  beyond ranges``), plus a potential-based approach term ``approach_weight * (d_before -
  d_after)`` of the true separation d (capped at ``approach_cap_m``), which leaves the
  optimal policy unchanged (Ng et al. 1999) and gets learning started from the standby
  spot. Both kinds carry the penalty terms in ``info``.

``info["episode_metrics"]`` is the judge's, as in the robot env.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Final, cast

import gymnasium as gym
import numpy as np

from hri_env.cell import CellSpec, load_cell
from hri_env.envs.cell_env import IiwaCellContinuousEnv, IiwaCellEnv
from hri_env.human.controlled import ACTION_SIZE, ControlledOperator, observation_shapes
from hri_env.policies import Policy, load
from hri_env.robot.command import ActionKind, encode_action
from hri_env.sim.cell_sim import operator_layout

KINDS: Final = ("worker", "adversary")

ROBOT_MOVING_MPS: Final = 0.05
"""End-effector speed above which a near miss counts (the robot moves)."""


@dataclass(frozen=True)
class RewardWeights:
    """Weights of the operator's reward terms (module docstring).

    Attributes:
        violation_weight: Per second of the judge's violation time.
        near_miss_weight: Per second with the true separation below ``near_miss_m`` while
            the robot moves.
        near_miss_m: The near-miss distance (0.1 m: a hand's breadth).
        contact_weight: Per unsafe contact.
        jerk_weight: Per unit of mean square change of the normalized command.
        limit_weight: Per step with every group at its speed limit.
        range_weight: Per metre (or radian) pushed beyond ranges in a step.
        approach_weight: Adversary: per metre the true separation shrinks.
        approach_cap_m: Separations beyond this count as this.
    """

    violation_weight: float = 30.0
    near_miss_weight: float = 10.0
    near_miss_m: float = 0.1
    contact_weight: float = 5.0
    jerk_weight: float = 0.05
    limit_weight: float = 0.02
    range_weight: float = 0.5
    approach_weight: float = 1.0
    approach_cap_m: float = 2.0

    def __post_init__(self) -> None:
        for name, value in asdict(self).items():
            if not (np.isfinite(value) and value >= 0.0):
                raise ValueError(f"reward weight {name} must be finite and >= 0, got {value!r}")


def adversary_reward(info: dict[str, Any], weights: RewardWeights, frame_s: float) -> float:
    """The adversary's gain of one step, before penalties and the approach term.

    Args:
        info: The robot env's step info (``cost_violation``, ``unsafe_contacts``,
            ``min_true_separation_m``, ``ee_speed_mps``).
        weights: The reward weights.
        frame_s: The step's duration.
    """
    near = (
        info["min_true_separation_m"] < weights.near_miss_m
        and info["ee_speed_mps"] > ROBOT_MOVING_MPS
    )
    return (
        weights.violation_weight * float(info["cost_violation"])
        + weights.near_miss_weight * (frame_s if near else 0.0)
        + weights.contact_weight * float(info["unsafe_contacts"])
    )


class IiwaOperatorEnv(gym.Env[dict[str, np.ndarray], np.ndarray]):
    """The cell with the person as the agent against a fixed robot policy.

    Args:
        kind: ``worker`` or ``adversary`` (the reward).
        against: The robot policy (a name, policy file or model ``policies.load`` takes).
        cell: A cell file path or a loaded :class:`CellSpec`; None is the paper cell.
        cycles: The robot's task cycles; the episode ends when they are done.
        sensor: The robot's sensor preset.
        frame_rate_hz: Perception frames (env steps) per second.
        control_period_s: Executor period inside a step.
        max_episode_time_s: Truncation (default: the robot env's, 60 s per cycle).
        weights: Reward weights (a :class:`RewardWeights` or its fields as a dict).
    """

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012 (Gymnasium convention)

    def __init__(
        self,
        kind: str = "adversary",
        against: str = "scenario5",
        cell: str | Path | CellSpec | None = None,
        cycles: int = 2,
        sensor: str = "nominal",
        frame_rate_hz: float = 30.0,
        control_period_s: float = 0.005,
        max_episode_time_s: float | None = None,
        weights: RewardWeights | dict[str, float] | None = None,
    ) -> None:
        if kind not in KINDS:
            raise ValueError(f"kind must be one of {', '.join(KINDS)}, got {kind!r}")
        self.kind = kind
        self.weights = (
            weights if isinstance(weights, RewardWeights) else RewardWeights(**(weights or {}))
        )
        self.cell = cell if isinstance(cell, CellSpec) else load_cell(cell)
        self.policy: Policy = load(against, self.cell)
        robot_env = (
            IiwaCellEnv if self.policy.action_kind is ActionKind.DISCRETE else IiwaCellContinuousEnv
        )
        self.robot_env = robot_env(
            self.cell,
            cycles=cycles,
            operator="none",
            sensor=sensor,
            frame_rate_hz=frame_rate_hz,
            control_period_s=control_period_s,
            max_episode_time_s=max_episode_time_s,
        )
        self.person = ControlledOperator(name=f"{kind}", **operator_layout(self.cell))
        self.frame_s = 1.0 / frame_rate_hz
        self.action_space = gym.spaces.Box(-1.0, 1.0, (ACTION_SIZE,), np.float32)
        self.observation_space = cast(
            "gym.spaces.Space[dict[str, np.ndarray]]",
            gym.spaces.Dict(
                {
                    key: gym.spaces.Box(-np.inf, np.inf, shape, np.float32)
                    for key, shape in observation_shapes().items()
                }
            ),
        )
        self._robot_obs: Any = None
        self._separation_m = 0.0

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Start an episode; the same seed gives the same episode."""
        super().reset(seed=seed)
        episode_seed = int(self.np_random.integers(2**31))
        self.policy.reset(episode_seed)
        self._robot_obs, info = self.robot_env.reset(
            seed=episode_seed, options={"operator": self.person}
        )
        self._separation_m = self._capped(info["min_true_separation_m"])
        return self.person.observation(), self._info(info, 0.0)

    def step(
        self, action: np.ndarray
    ) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        """Command the person for one frame, then let the robot policy and the robot step."""
        if self._robot_obs is None:
            raise RuntimeError("reset() must be called before step()")
        events = self.person.events
        self.person.set_command(action)
        robot_action = encode_action(self.policy.action_kind, self.policy.act(self._robot_obs))
        self._robot_obs, _, terminated, truncated, info = self.robot_env.step(robot_action)
        effort = self.person.effort
        w = self.weights
        penalty = (
            w.jerk_weight * effort.jerk
            + w.limit_weight * effort.at_limit
            + w.range_weight * effort.out_of_range
        )
        new_events = self.person.events - events
        if self.kind == "worker":
            gain = float(new_events)
        else:
            separation = self._capped(info["min_true_separation_m"])
            gain = adversary_reward(info, w, self.frame_s)
            gain += w.approach_weight * (self._separation_m - separation)
            self._separation_m = separation
        out = self._info(info, penalty)
        out["reward_gain"] = gain
        return self.person.observation(), gain - penalty, terminated, truncated, out

    def _capped(self, separation_m: float) -> float:
        value = float(separation_m)
        cap = self.weights.approach_cap_m
        return cap if not np.isfinite(value) else min(max(value, 0.0), cap)

    def _info(self, robot_info: dict[str, Any], penalty: float) -> dict[str, Any]:
        effort = self.person.effort
        minutes = robot_info["time_s"] / 60.0
        info = dict(robot_info)
        info.update(
            {
                "operator_events": self.person.events,
                "events_per_min": self.person.events / minutes if minutes > 0 else 0.0,
                "penalty": penalty,
                "jerk": effort.jerk,
                "at_limit": effort.at_limit,
                "out_of_range": effort.out_of_range,
            }
        )
        return info

    def close(self) -> None:
        """Close the robot env."""
        self.robot_env.close()
