"""rl-zoo3 trains on the cell with the repo's hyperparameter file, and its run benchmarks."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import pytest

pytest.importorskip("rl_zoo3")
yaml = pytest.importorskip("yaml")

ZOO_CONFIG = Path(__file__).parent.parent / "configs" / "rl_zoo3_ppo.yml"


def zoo_normalized_keys(env_id: str) -> list[str]:
    """The ``norm_obs_keys`` the hyperparameter file gives rl-zoo3's VecNormalize."""
    entry = yaml.safe_load(ZOO_CONFIG.read_text(encoding="utf-8"))[env_id]
    return eval(entry["normalize"])["norm_obs_keys"]  # rl-zoo3 evaluates this string too


@pytest.mark.parametrize("env_id", ["hri_env/IiwaCell-v3", "hri_env/IiwaCellContinuous-v3"])
def test_the_zoo_file_normalizes_every_box_key_of_the_current_observation(env_id):
    from hri_env.training.trainer import normalized_keys

    env = gym.make(env_id)
    try:
        assert sorted(zoo_normalized_keys(env_id)) == sorted(normalized_keys(env.observation_space))
    finally:
        env.close()


@pytest.mark.extras
def test_rl_zoo3_trains_from_the_repo_file_and_its_run_folder_benchmarks(tmp_path):
    """The documented ``python -m rl_zoo3.train`` (one short rollout), then the benchmark."""
    from hri_env.bench.runner import BenchmarkConfig, run_benchmark
    from hri_env.model_file import ModelMetadataWarning

    command = [
        sys.executable, "-m", "rl_zoo3.train", "--algo", "ppo", "--env", "hri_env/IiwaCell-v3",
        "--gym-packages", "hri_env", "--conf-file", str(ZOO_CONFIG), "--n-timesteps", "256",
        "--hyperparams", "n_envs:1", "n_steps:256", "batch_size:64", "n_epochs:1",
        "-f", str(tmp_path / "logs"), "--seed", "3",
    ]  # fmt: skip
    done = subprocess.run(command, cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    run = tmp_path / "logs" / "ppo" / "hri_env-IiwaCell-v3_1"
    assert (run / "hri_env-IiwaCell-v3.zip").is_file()
    assert (run / "hri_env-IiwaCell-v3" / "vecnormalize.pkl").is_file()

    with pytest.warns(ModelMetadataWarning, match="vecnormalize.pkl"):
        outcome = run_benchmark(
            BenchmarkConfig(policies=("full", str(run)), seeds=(5,), cycles=1), progress=False
        )
    assert not outcome.failures
    full, zoo = outcome.records
    assert zoo.policy == "hri_env-IiwaCell-v3_1"
    assert zoo.steps > 0
    # Nothing is faster than full speed on the same seed, whatever the model learned.
    if zoo.completed:
        assert zoo.metrics["task_time_s"] >= full.metrics["task_time_s"] - 1e-9
