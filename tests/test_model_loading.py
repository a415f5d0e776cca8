"""Models that load everywhere: bare SB3 zips, rl-zoo3 run folders, normalization, cell checks."""

from __future__ import annotations

import warnings
import zipfile
from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest

from hri_env.config import ConfigError
from hri_env.model_file import (
    METADATA_MEMBER,
    ModelMetadata,
    ModelMetadataWarning,
    save_with_metadata,
)
from hri_env.policies import load
from hri_env.policies.loading import CellMismatchWarning
from hri_env.resources import CELL_DIR
from hri_env.robot.command import Regime
from tests.test_policies import TinyEnv, observation

sb3 = pytest.importorskip("stable_baselines3")


def tiny(algorithm: str = "PPO", space: gym.Space | None = None):
    space = gym.spaces.Discrete(3) if space is None else space
    kwargs = {"n_steps": 8, "batch_size": 8} if algorithm == "PPO" else {"buffer_size": 8}
    return getattr(sb3, algorithm)("MultiInputPolicy", TinyEnv(space), seed=1, **kwargs)


@pytest.mark.parametrize(
    ("algorithm", "space", "kind"),
    [
        ("PPO", gym.spaces.Discrete(3), "discrete"),
        ("DQN", gym.spaces.Discrete(3), "discrete"),
        ("SAC", gym.spaces.Box(0.0, 1.0, (1,), np.float32), "continuous"),
    ],
)
def test_bare_model_save_zip_loads_with_inferred_metadata_and_a_warning(
    tmp_path, algorithm, space, kind
):
    model = tiny(algorithm, space)
    model.save(tmp_path / "bare.zip")
    with pytest.warns(ModelMetadataWarning, match=rf"bare\.zip: no hri_env metadata.*{algorithm}"):
        policy = load(tmp_path / "bare.zip")
    assert policy.metadata.algorithm == algorithm
    assert policy.metadata.action_type == kind
    assert policy.metadata.source == "inferred" and policy.metadata.cell_file == ""
    o = observation(0.3, seed=4)
    expected = model.predict(o, deterministic=True)[0]
    command = policy.act(o)
    if kind == "discrete":
        assert command is Regime(int(expected))
    else:
        assert command == pytest.approx(float(expected[0]), abs=1e-6)


def rl_zoo_run(tmp_path, env: str = "hri_env-IiwaCell-v3"):
    """An rl-zoo3 run folder as rl-zoo3 writes it: the zip, and ENV/vecnormalize.pkl."""
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    venv = VecNormalize(
        DummyVecEnv([lambda: TinyEnv(gym.spaces.Discrete(3))]),
        norm_reward=False,
        norm_obs_keys=["distances_m", "closing_speed_mps", "robot_speed_fraction", "time_s"],
    )
    rng = np.random.default_rng(0)
    for i in range(20):  # give the statistics something other than mean 0, var 1
        batch = {k: np.stack([v]) for k, v in observation(0.1 * i, seed=i).items()}
        batch["distances_m"] = batch["distances_m"] * rng.uniform(0.5, 2.0)
        venv.obs_rms["distances_m"].update(batch["distances_m"])
    model = sb3.PPO("MultiInputPolicy", venv, n_steps=8, batch_size=8, seed=1)
    run = tmp_path / "logs" / "ppo" / f"{env}_1"
    (run / env).mkdir(parents=True)
    model.save(run / f"{env}.zip")
    venv.save(str(run / env / "vecnormalize.pkl"))
    return run, model, venv


def test_rl_zoo3_folder_loads_with_its_vecnormalize_statistics(tmp_path):
    run, model, venv = rl_zoo_run(tmp_path)
    with pytest.warns(ModelMetadataWarning, match="vecnormalize.pkl"):
        policy = load(run)
    assert policy.name == "hri_env-IiwaCell-v3_1"
    assert policy.model_path.name == "hri_env-IiwaCell-v3.zip"
    assert policy.metadata.normalization is not None
    venv.training = False
    for i in range(15):
        o = observation(0.2 * i, seed=10 + i)
        batch = {k: v[None] for k, v in o.items()}
        expected = model.predict(venv.normalize_obs(batch), deterministic=True)[0][0]
        assert policy.act(o) is Regime(int(expected))
    # The zip alone finds the statistics in the folder beside it, too.
    with pytest.warns(ModelMetadataWarning):
        alone = load(run / "hri_env-IiwaCell-v3.zip")
    assert alone.metadata.normalization is not None


def test_an_rl_zoo3_run_of_a_removed_env_id_is_an_error_that_says_to_retrain(tmp_path):
    run, _, _ = rl_zoo_run(tmp_path, "hri_env-IiwaCell-v2")
    message = (
        r"hri_env-IiwaCell-v2\.zip: key '<file>': an rl-zoo3 run \(by its name\): the model "
        r"was trained on hri_env/IiwaCell-v2, which is removed .*retrain it on hri_env/IiwaCell-v3"
    )
    with pytest.raises(ConfigError, match=message):
        load(run)
    best = run / "best_model.zip"  # another zip of the run: the folder's name says it
    (run / "hri_env-IiwaCell-v2.zip").rename(best)
    with pytest.raises(
        ConfigError, match=r"best_model\.zip: .*hri_env/IiwaCell-v2, which is removed"
    ):
        load(best)


def metadata(cell_file: str) -> ModelMetadata:
    return ModelMetadata(
        algorithm="PPO",
        env_id="hri_env/IiwaCell-v3",
        observation_keys=tuple(TinyEnv(gym.spaces.Discrete(3)).observation_space.spaces),
        action_type="discrete",
        training_seed=0,
        timesteps=0,
        cell_file=cell_file,
    )


def test_metadata_lives_inside_the_zip_and_another_cell_warns(tmp_path):
    path = save_with_metadata(tiny(), tmp_path / "m", metadata(str(CELL_DIR / "paper.toml")))
    with zipfile.ZipFile(path) as archive:
        assert METADATA_MEMBER in archive.namelist()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        load(path)  # the default cell is the one it trained on: silent
        load(path, CELL_DIR / "paper.toml")
    with pytest.warns(CellMismatchWarning, match=r"trained on cell .*paper\.toml .*paper_measured"):
        load(path, CELL_DIR / "paper_measured.toml")


@pytest.mark.parametrize(
    ("removed", "replacement"),
    [
        ("hri_env/IiwaCell-v2", "hri_env/IiwaCell-v3"),
        ("hri_env/IiwaCellContinuous-v2", "hri_env/IiwaCellContinuous-v3"),
    ],
)
def test_a_model_of_a_removed_env_id_is_an_error_that_says_to_retrain(
    tmp_path, removed, replacement
):
    trained = replace(metadata(str(CELL_DIR / "paper.toml")), env_id=removed)
    path = save_with_metadata(tiny(), tmp_path / "old", trained)  # as such a model was saved
    message = (
        rf"old\.zip:hri_env_metadata\.json: key 'env_id': the model was trained on {removed}, "
        rf"which is removed .*: retrain it on {replacement} \(hri-env train with env_id = "
        rf'"{replacement}"\)'
    )
    with pytest.raises(ConfigError, match=message):
        load(path)
    with zipfile.ZipFile(path) as archive:  # the older layout: a side-car NAME.json
        (tmp_path / "sidecar.json").write_bytes(archive.read(METADATA_MEMBER))
    tiny().save(tmp_path / "sidecar.zip")
    with pytest.raises(ConfigError, match=rf"sidecar\.json: key 'env_id': .*{removed}, which"):
        load(tmp_path / "sidecar.zip")


def test_errors_name_the_really_missing_file(tmp_path):
    with pytest.raises(ConfigError, match=r"gone\.zip: key '<file>': model file not found"):
        load(tmp_path / "gone.zip")
    (tmp_path / "empty").mkdir()
    with pytest.raises(ConfigError, match=r"empty: key '<file>': no model \.zip"):
        load(tmp_path / "empty")
    (tmp_path / "junk.zip").write_bytes(b"not a zip")
    with pytest.raises(ConfigError, match=r"junk\.zip: .*not a zip file"):
        load(tmp_path / "junk.zip")


def test_unknown_policy_message_mentions_model_files():
    with pytest.raises(ValueError, match=r"unknown policy 'ppo'.*trained model \.zip.*rl-zoo3"):
        load("ppo")
