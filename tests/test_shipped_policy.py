"""The shipped learned policy (policies/ppo_shielded.zip): what it is, and that it is shielded."""

from __future__ import annotations

import json
import zipfile

import gymnasium as gym
import numpy as np
import pytest

from hri_env import ENV_IDS
from hri_env.resources import POLICY_DIR

pytest.importorskip("stable_baselines3")

from hri_env.cli import main
from hri_env.policies import load
from hri_env.policies.shield import ShieldedPolicy
from hri_env.robot.command import command_fraction, encode_action
from hri_env.training.config import load_train_config

MODEL = POLICY_DIR / "ppo_shielded.zip"
CONFIG = POLICY_DIR.parent / "configs" / "ppo_shielded.toml"


def test_the_model_was_trained_by_its_config_under_the_ssm_dynamic_shield():
    with zipfile.ZipFile(MODEL) as archive:
        metadata = json.loads(archive.read("hri_env_metadata.json"))
    trained = metadata["training_config"]
    config = load_train_config(CONFIG).as_dict()
    for key in ("algorithm", "env_id", "operators", "shield", "hyperparameters", "cost", "env"):
        assert trained[key] == config[key], key
    assert metadata["env_id"] == config["env_id"] in ENV_IDS  # not a removed id: it loads
    assert metadata["shield"]["name"] == "ssm_dynamic"
    card = (POLICY_DIR / "ppo_shielded.md").read_text()
    assert "make train" in card and "wall time" in card


def test_it_loads_shielded_and_never_commands_faster_than_its_shield(paper_cell):
    policy = load(MODEL, paper_cell)
    assert isinstance(policy, ShieldedPolicy) and policy.shield.name == "ssm_dynamic"
    bare = load(MODEL, paper_cell, shield=False)
    own = load("ssm_dynamic", paper_cell)
    env = gym.make(ENV_IDS[1], cell=paper_cell, cycles=1, operator="reach_into_path")
    obs, _ = env.reset(seed=3)
    policy.reset(3)
    own.reset(3)
    bare.reset(3)
    fraction = paper_cell.robot.reduced_speed_mps / paper_cell.robot.full_speed_mps
    for _ in range(150):
        command = policy.act(obs)
        shield_says = own.act(obs)
        assert command_fraction(command, fraction) <= command_fraction(shield_says, fraction)
        assert command == pytest.approx(min(bare.act(obs), shield_says), abs=1e-6)  # float32
        obs, _, terminated, truncated, _ = env.step(encode_action(policy.action_kind, command))
        if terminated or truncated:
            break
    assert policy.decisions > 0


def test_the_makefile_ships_the_checkpoint_at_the_configs_last_step():
    """``make train`` copies ``checkpoints/step_<SHIPPED_STEP>.zip``; the config stops there."""
    makefile = (POLICY_DIR.parent / "Makefile").read_text()
    (line,) = [row for row in makefile.splitlines() if row.startswith("SHIPPED_STEP :=")]
    step = int(line.split(":=")[1])
    assert step == load_train_config(CONFIG).timesteps
    with zipfile.ZipFile(MODEL) as archive:
        assert json.loads(archive.read("hri_env_metadata.json"))["timesteps"] == step


@pytest.mark.expensive
def test_make_train_reproduces_the_shipped_policy_with_less_violation_than_scenario5(tmp_path):
    """The whole training (about 8 min on 2 cores): the shipped checkpoint bit for bit, then
    scenario 5 against it on lean_in (the model trains on ``-v3``, the benchmark's envs).
    """
    assert main(["train", str(CONFIG), "--out", str(tmp_path), "--no-progress"]) == 0
    config = load_train_config(CONFIG)
    checkpoint = tmp_path / "checkpoints" / f"step_{config.timesteps}.zip"
    with zipfile.ZipFile(checkpoint) as fresh, zipfile.ZipFile(MODEL) as shipped:
        assert fresh.read("policy.pth") == shipped.read("policy.pth")
        normalization = [
            json.loads(archive.read("hri_env_metadata.json"))["normalization"]
            for archive in (fresh, shipped)
        ]
        assert normalization[0] == normalization[1]
    out = tmp_path / "bench"
    assert main(["benchmark", "--policies", f"scenario5,{checkpoint}",
                 "--seeds", "2", "--cycles", "2", "--operator", "lean_in", "--out",
                 str(out)]) == 0  # fmt: skip
    summary = json.loads((out / "results.json").read_text())["summary"]
    scenario5 = summary["scenario5"]
    learned = summary[f"step_{config.timesteps}+ssm_dynamic"]
    assert learned["violation_time_s"]["mean"] < scenario5["violation_time_s"]["mean"]
    assert learned["unsafe_contacts"]["mean"] <= scenario5["unsafe_contacts"]["mean"]
    assert np.isfinite(learned["task_time_s"]["mean"])
