"""A policy batch over the vector env decides cell i as the single policy in the single env."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from hri_env.cell import load_cell
from hri_env.policies import load
from hri_env.policies.batch import PolicyBatch
from hri_env.robot.command import ActionKind, encode_action

SHIPPED = Path(__file__).parents[1] / "policies" / "ppo_shielded.zip"
SETTINGS = {"cycles": 1, "max_episode_time_s": 1.5, "operator": "lean_over", "sensor": "nominal"}


@pytest.mark.parametrize("name", ["scenario4", "scenario5", "ssm_dynamic", "full", str(SHIPPED)])
def test_each_row_is_the_single_policy_in_the_single_env(name):
    if name.endswith(".zip"):
        pytest.importorskip("stable_baselines3")
    cell = load_cell()
    policy = load(name, cell)
    continuous = policy.action_kind is ActionKind.CONTINUOUS
    env_id = "hri_env/IiwaCellContinuous-v3" if continuous else "hri_env/IiwaCell-v3"
    num_envs, steps, seed = 3, 50, 4
    envs = gym.make_vec(
        env_id, num_envs=num_envs, vectorization_mode="vector_entry_point", **SETTINGS
    )
    batch = PolicyBatch(load(name, cell), num_envs)
    batch.reset(seed=seed)
    obs, _ = envs.reset(seed=seed)
    taken, used, ended = [], [], np.zeros(num_envs, dtype=bool)
    for _ in range(steps):
        actions = batch.act(obs)
        taken.append(actions)
        used.append(~ended)  # next-step autoreset: an ended cell's action is not used
        obs, _, terminated, truncated, _ = envs.step(actions)
        batch.reset(np.flatnonzero(ended))  # ... and it returns the new episode's start
        ended = terminated | truncated
    envs.close()
    assert batch.policies[0] is not batch.policies[1]
    for i in range(num_envs):
        vector_actions = [row[i] for row, mask in zip(taken, used, strict=True) if mask[i]]
        assert len(vector_actions) == steps - 1  # one episode end
        env = gym.make(env_id, **SETTINGS)
        policy.reset(seed + i)
        obs, _ = env.reset(seed=seed + i)
        for expected in vector_actions:
            action = encode_action(policy.action_kind, policy.act(obs))
            np.testing.assert_array_equal(expected, action)
            obs, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                obs, _ = env.reset()
                policy.reset()
        env.close()


def test_actions_have_the_vector_env_shapes_and_a_wrong_batch_is_an_error():
    cell = load_cell()
    discrete = PolicyBatch(load("full", cell), 2)
    obs = {"distances_m": np.zeros((2, 108)), "time_s": np.zeros((2, 1))}
    assert discrete.act(obs).dtype == np.int64 and discrete.act(obs).shape == (2,)
    with pytest.raises(ValueError, match=r"3 rows \(cells\), got \{2\}"):
        PolicyBatch(load("full", cell), 3).act(obs)
    with pytest.raises(ValueError, match="count must be an integer >= 1"):
        PolicyBatch(load("full", cell), 0)
