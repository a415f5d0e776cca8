"""Test doubles shared by several test modules (import as ``from doubles import ...``)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym


class CostlyEnv(gym.Env):
    """Reward 1 and a constant cost every step, done after ``steps`` (None: never)."""

    observation_space = gym.spaces.Discrete(1)
    action_space = gym.spaces.Discrete(1)

    def __init__(self, cost: float, steps: int | None = None) -> None:
        self.cost = cost
        self.steps = steps
        self._taken = 0

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[int, dict[str, Any]]:
        """Start an episode."""
        super().reset(seed=seed)
        self._taken = 0
        return 0, {}

    def step(self, action: Any) -> tuple[int, float, bool, bool, dict[str, Any]]:
        """Reward 1.0, cost ``self.cost``; terminated at the last of ``steps``."""
        self._taken += 1
        done = self.steps is not None and self._taken >= self.steps
        return 0, 1.0, done, False, {"cost": self.cost}
