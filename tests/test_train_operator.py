"""hri-env train-operator end to end: a tiny run, its model as --operator learned:PATH."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from hri_env.cell import load_cell
from hri_env.cli import main
from hri_env.config import ConfigError
from hri_env.human.factory import make_operator
from hri_env.human.learned import LearnedOperator
from hri_env.policies import load as load_policy
from hri_env.robot.command import Regime
from hri_env.sim.cell_sim import CellSimulation, SimulationConfig, operator_layout

TINY = """
algorithm = "PPO"
sensor = "perfect"
timesteps = 64
n_envs = 1
checkpoint_every_steps = 0
[env]
cycles = 1
max_episode_time_s = 2.0
[hyperparameters]
n_steps = 64
batch_size = 32
n_epochs = 1
[evaluation]
every_steps = 0
seeds = [100000]
cycles = 1
"""


@pytest.fixture(scope="module")
def tiny_model(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("train_operator")
    config = folder / "tiny.toml"
    config.write_text(TINY)
    out = folder / "out"
    args = ["train-operator", str(config), "--kind", "adversary", "--against", "scenario5"]
    assert main([*args, "--out", str(out), "--no-progress"]) == 0
    return out / "model.zip"


@pytest.mark.extras
def test_a_tiny_run_writes_an_operator_model_with_its_config(tiny_model):
    stored = json.loads((tiny_model.parent / "config.json").read_text())
    assert (stored["kind"], stored["against"]) == ("adversary", "scenario5")
    assert stored["reward"]["violation_weight"] == 30.0
    (evaluation,) = json.loads((tiny_model.parent / "evaluations.json").read_text())
    assert evaluation["violation_time_s"] >= 0.0 and evaluation["best"]
    with pytest.raises(ConfigError, match="learned:"):
        load_policy(tiny_model)  # not a robot policy


def _keypoints(operator: str, seed: int, frames: int = 40) -> np.ndarray:
    cell = load_cell()
    sim = CellSimulation(cell, SimulationConfig(cycles=1, operator=operator, sensor="perfect"))
    assert isinstance(sim.operator, LearnedOperator)
    sim.reset(np.random.default_rng(seed))
    return np.array([sim.step(Regime.FULL).true_keypoints_m for _ in range(frames)])


@pytest.mark.extras
def test_learned_operator_is_deterministic_per_seed(tiny_model):
    name = f"learned:{tiny_model}"
    first, again = _keypoints(name, 3), _keypoints(name, 3)
    np.testing.assert_array_equal(first, again)
    assert np.isfinite(first).all()
    assert not np.array_equal(first, _keypoints(name, 4))


def test_learned_names_are_checked():
    layout = operator_layout(load_cell())
    with pytest.raises(ValueError, match="no model file"):
        make_operator("learned:/nonexistent/model.zip", **layout)


@pytest.mark.expensive
def test_the_model_runs_as_operator_in_a_one_cycle_benchmark(tiny_model, tmp_path, capsys):
    out = tmp_path / "bench"
    args = ["benchmark", "--operator", f"learned:{tiny_model}", "--policies", "scenario5"]
    assert main([*args, "--seeds", "1", "--cycles", "1", "--jobs", "1", "--out", str(out)]) == 0
    results = json.loads((out / "results.json").read_text())
    (run,) = results["results"]
    assert run["cycles"] == 1 and run["task_time_s"] > 0.0
    assert results["config"]["operator"] == f"learned:{tiny_model}"


def test_wall_clock_limit_stops_learning_once_spent():
    from hri_env.training.callbacks import WallClockLimit

    spent, fresh = WallClockLimit(0.0), WallClockLimit(3600.0)
    for callback in (spent, fresh):
        callback._on_training_start()
    assert spent._on_step() is False and spent.stopped
    assert fresh._on_step() is True and not fresh.stopped


@pytest.mark.expensive
def test_worker_kind_trains_too(tmp_path):
    config = tmp_path / "tiny.toml"
    config.write_text(TINY.replace("seeds = [100000]", "seeds = [100001]"))
    args = ["train-operator", str(config), "--kind", "worker", "--against", "full"]
    assert main([*args, "--out", str(tmp_path / "out"), "--no-progress"]) == 0
    stored = json.loads((tmp_path / "out" / "config.json").read_text())
    assert (stored["kind"], stored["against"]) == ("worker", "full")
