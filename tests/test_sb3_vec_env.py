"""SB3's VecEnv contract through the adapter: what DummyVecEnv of the single envs gives."""

from __future__ import annotations

import dataclasses
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor

from hri_env.envs.vector_env import IiwaCellContinuousVectorEnv, IiwaCellVectorEnv
from hri_env.envs.wrappers import ShieldAction
from hri_env.training.config import parse_train_config
from hri_env.training.sb3_vec_env import SB3VectorEnv
from hri_env.training.trainer import build_vec_env

SETTINGS = {"cycles": 1, "max_episode_time_s": 1.0, "sensor": "nominal"}


EXTRA_KEYS = {"invalid_action", "invalid_actions"}
"""What the vector env's infos add to the single env's."""


def same(a: Any, b: Any) -> None:
    """``a`` (the adapter's) is ``b`` (DummyVecEnv's), NaN equal to NaN."""
    if isinstance(a, dict):
        assert set(a) - set(b) <= EXTRA_KEYS and set(b) <= set(a)
        for key in b:
            same(a[key], b[key])
    elif isinstance(a, list | tuple) and not isinstance(a, str):
        assert len(a) == len(b)
        for x, y in zip(a, b, strict=True):
            same(x, y)
    elif isinstance(a, np.ndarray):
        np.testing.assert_array_equal(a, b)
    else:
        assert a == b or (a != a and b != b), (a, b)


def assert_same_runs(adapter, dummy, actions, before_step=None) -> int:
    """Both venvs seeded 5, reset and stepped with ``actions``: the same at every step.

    ``before_step(venv, k)`` runs before step k in each. Returns the episode ends.
    """
    results = []
    for venv in (adapter, dummy):
        assert venv.seed(5) == list(range(5, 5 + venv.num_envs))
        run = [(venv.reset(), [dict(info) for info in venv.reset_infos])]
        for k, row in enumerate(actions):
            if before_step is not None:
                before_step(venv, k)
            run.append(venv.step(row))
        results.append(run)
        venv.close()
    (obs_a, reset_a), (obs_d, reset_d) = results[0][0], results[1][0]
    same(obs_a, obs_d)
    same(reset_a, reset_d)
    dones = 0
    for (obs_a, rew_a, done_a, infos_a), (obs_d, rew_d, done_d, infos_d) in zip(
        results[0][1:], results[1][1:], strict=True
    ):
        same(obs_a, obs_d)
        same(rew_a, rew_d)
        same(done_a, done_d)
        assert rew_a.dtype == rew_d.dtype and done_a.dtype == done_d.dtype
        for info_a, info_d in zip(infos_a, infos_d, strict=True):
            same(info_a, info_d)
        dones += int(done_a.sum())
    return dones


def test_the_adapter_gives_what_dummy_vec_env_of_the_single_envs_gives():
    num_envs, steps = 3, 70  # two episode ends per cell
    adapter = SB3VectorEnv(IiwaCellVectorEnv(num_envs, autoreset_mode="SameStep", **SETTINGS))
    dummy = DummyVecEnv(
        [lambda: gym.make("hri_env/IiwaCell-v3", **SETTINGS) for _ in range(num_envs)]
    )
    actions = np.random.default_rng(0).integers(0, 3, size=(steps, num_envs))
    dones = assert_same_runs(adapter, dummy, actions)
    assert dones == 2 * num_envs  # truncations at 1 s, with terminal observations compared


@pytest.mark.parametrize("continuing", [False, True])
def test_trainings_native_envs_are_dummy_vec_env_of_its_wrapped_single_envs(continuing):
    """The operator mix, the shield, the Lagrangian penalty (changed mid-run), continuing."""
    config = parse_train_config(
        {
            "env_id": "hri_env/IiwaCellContinuous-v3",
            "operators": ["lean_in", "walk_past", "lean_over"],
            "shield": "ssm_dynamic",
            "continuing": continuing,
            "n_envs": 3,
            "env": {"cycles": 1, "max_episode_time_s": 1.0},
            "cost": {"mode": "lagrangian", "initial_multiplier": 0.5},
        }
    )
    adapter = build_vec_env(config).venv
    dummy = build_vec_env(dataclasses.replace(config, vec_env="dummy")).venv
    assert isinstance(adapter, SB3VectorEnv) and isinstance(dummy, DummyVecEnv)
    assert adapter.env_is_wrapped(ShieldAction) == [True] * 3
    actions = np.random.default_rng(1).uniform(0.0, 1.0, size=(70, 3, 1)).astype(np.float32)

    def change_multiplier(venv, k):
        if k == 35:
            venv.env_method("set_multiplier", 2.0)

    dones = assert_same_runs(adapter, dummy, actions, change_multiplier)
    assert dones == 2 * 3


def test_ppo_learns_on_the_adapter_under_a_monitor():
    venv = VecMonitor(
        SB3VectorEnv(IiwaCellContinuousVectorEnv(4, autoreset_mode="SameStep", **SETTINGS))
    )
    model = PPO("MultiInputPolicy", venv, n_steps=16, batch_size=32, n_epochs=1, seed=0)
    model.learn(total_timesteps=128)
    assert model.num_timesteps == 128
    episodes = list(model.ep_info_buffer)  # VecMonitor's {"r", "l", "t"} per episode
    assert len(episodes) == 4 and all(ep["l"] == 30 for ep in episodes)  # 4 cells x 1 s
    venv.close()


def test_attributes_and_methods_of_selected_cells():
    adapter = SB3VectorEnv(IiwaCellVectorEnv(3, autoreset_mode="SameStep", **SETTINGS))
    assert adapter.get_attr("frame_rate_hz", indices=[0, 2]) == [30.0, 30.0]
    adapter.set_attr("max_episode_time_s", 2.0, indices=1)
    assert adapter.get_attr("max_episode_time_s") == [1.0, 2.0, 1.0]
    assert adapter.env_method("command_of", 2, indices=[1]) == [2]
    assert adapter.env_is_wrapped(gym.Wrapper) == [False] * 3
    adapter.close()


def test_the_adapter_needs_same_step_autoreset_and_one_set_of_options():
    with pytest.raises(ValueError, match="autoreset_mode='SameStep', not 'NextStep'"):
        SB3VectorEnv(IiwaCellVectorEnv(2, **SETTINGS))
    adapter = SB3VectorEnv(IiwaCellVectorEnv(2, autoreset_mode="SameStep", **SETTINGS))
    adapter.set_options([{"operator": "lean_in"}, {}])
    with pytest.raises(ValueError, match="same reset options"):
        adapter.reset()
    adapter.set_options({"operator": "lean_in"})
    adapter.reset()
    assert [op.name for op in adapter.get_attr("operator")] == ["lean_in", "lean_in"]
    adapter.close()
