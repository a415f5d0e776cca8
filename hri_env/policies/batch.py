"""A policy over a vector env's cells: a batch of observations in, a batch of actions out.

Policies keep per-episode state (hold timers, the memory of missing keypoints), so a
batch holds one copy per cell and each row is decided by its cell's copy, exactly as
the single policy decides it: a learned model's forward runs row by row in the
project's numpy actor, which a batched matrix product would not match bit for bit.

A cell's policy starts over with its episode: after each step, :meth:`PolicyBatch.reset`
the cells whose observation now starts an episode (next-step autoreset: the cells that
ended in the step before; same-step: those that ended in this one).

Example:
    >>> import gymnasium as gym
    >>> from hri_env.cell import load_cell
    >>> from hri_env.policies import load
    >>> envs = gym.make_vec("hri_env/IiwaCell-v3", num_envs=2, cycles=1, sensor="perfect",
    ...                     vectorization_mode="vector_entry_point")
    >>> policies = PolicyBatch(load("scenario4", load_cell()), envs.num_envs)
    >>> obs, _ = envs.reset(seed=0)
    >>> policies.act(obs)
    array([2, 2])
    >>> envs.close()
"""

from __future__ import annotations

import copy
from collections.abc import Iterable
from typing import Any

import numpy as np

from hri_env.observation import Observation
from hri_env.policies.base import Policy
from hri_env.robot.command import ActionKind, encode_action


class PolicyBatch:
    """One copy of ``policy`` per cell.

    Args:
        policy: The policy (cell 0 uses it; the others use deep copies of it).
        count: Number of cells N (>= 1).

    Raises:
        ValueError: On a count below 1.
    """

    def __init__(self, policy: Policy, count: int) -> None:
        if isinstance(count, bool) or not isinstance(count, int) or count < 1:
            raise ValueError(f"count must be an integer >= 1, got {count!r}")
        self.name = policy.name
        self.action_kind: ActionKind = policy.action_kind
        self.policies: list[Policy] = [policy] + [copy.deepcopy(policy) for _ in range(count - 1)]

    @property
    def count(self) -> int:
        """Number of cells N."""
        return len(self.policies)

    def reset(self, cells: Iterable[int] | None = None, seed: int | None = None) -> None:
        """Reset the cells' policies (all when None); cell i gets ``seed + i``, as its env."""
        for i in range(self.count) if cells is None else cells:
            self.policies[i].reset(None if seed is None else seed + i)

    def act(self, observations: dict[str, np.ndarray]) -> np.ndarray:
        """The env actions of every cell: ``(N,)`` int64 (discrete) or ``(N, 1)`` float32.

        Args:
            observations: The vector env's observations (each key's rows are the cells').

        Raises:
            ValueError: On observations of another number of cells.
        """
        rows = self._rows(observations)
        actions = [
            encode_action(self.action_kind, policy.act(row))
            for policy, row in zip(self.policies, rows, strict=True)
        ]
        if self.action_kind is ActionKind.DISCRETE:
            return np.array(actions, dtype=np.int64)
        return np.concatenate(actions).reshape(self.count, 1)

    def _rows(self, observations: dict[str, Any]) -> list[Observation]:
        sizes = {len(value) for value in observations.values()}
        if sizes != {self.count}:
            raise ValueError(f"observations must have {self.count} rows (cells), got {sizes}")
        return [{key: value[i] for key, value in observations.items()} for i in range(self.count)]
