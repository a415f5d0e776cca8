"""Training: the config file, the cost wrappers and the Lagrangian, a smoke run with resume."""

from __future__ import annotations

import json
import os
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from doubles import CostlyEnv

from hri_env.cli import main
from hri_env.config import ConfigError
from hri_env.envs.wrappers import CostShaping, LagrangianPenalty, dual_ascent
from hri_env.policies import load as load_policy
from hri_env.training.config import load_train_config, parse_train_config

CONFIG = Path(__file__).parent.parent / "configs" / "ppo_discrete.toml"


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "t.toml"
    path.write_text(text)
    return path


# --- the config file ------------------------------------------------------------------------


def test_shipped_configs_load():
    config = load_train_config(CONFIG)
    assert (config.algorithm, config.action_type, config.cost.mode) == (
        "PPO",
        "discrete",
        "lagrangian",
    )
    sac = load_train_config(CONFIG.parent / "sac_continuous.toml")
    assert (sac.algorithm, sac.action_type, sac.cost.weight) == ("SAC", "continuous", 2.0)


@pytest.mark.parametrize(
    ("text", "key", "message"),
    [
        ("algoritm = 'PPO'", "algoritm", "unknown key; allowed: algorithm, env_id"),
        ("algorithm = 'SAC'", "algorithm", "SAC does not train on hri_env/IiwaCell-v3"),
        (
            "env_id = 'hri_env/IiwaCellContinuous-v2'",
            "env_id",
            "hri_env/IiwaCellContinuous-v2 is removed .*: use hri_env/IiwaCellContinuous-v3",
        ),
        ("env_id = 'hri_env/IiwaCell-v4'", "env_id", "must be one of hri_env/IiwaCell-v3, "),
        (
            "algorithm = 'DQN'\nenv_id = 'hri_env/IiwaCellContinuous-v3'",
            "algorithm",
            "allowed there: A2C, DDPG, PPO, SAC, TD3",
        ),
        ("[cost]\nmode = 'penalty'", "cost.mode", "must be one of none, shaping, lagrangian"),
        ("[cost]\nbudget = -1", "cost.budget", "must be >= 0"),
        ("operators = ['dancer']", "operators", "unknown operator 'dancer'"),
        ("shield = 'cbf'", "shield", "'cbf' is not a policy that loads: unknown policy 'cbf'"),
        ("n_envs = 0", "n_envs", "must be an integer >= 1"),
        ("[evaluation]\nseeds = [1, 1]", "evaluation.seeds", "distinct integers"),
        ("[hyperparameters]\nseed = 3", "hyperparameters.seed", "is set by the trainer"),
        ("[env]\ncycle = 2", "env.cycle", "unknown key; allowed: cycles"),
    ],
)
def test_bad_values_name_file_key_and_allowed_values(tmp_path, text, key, message):
    path = write(tmp_path, text)
    with pytest.raises(ConfigError, match=rf"t\.toml: key '{key}': .*{message}"):
        load_train_config(path)


def test_set_overrides_dotted_keys_with_toml_values(tmp_path):
    config = load_train_config(
        CONFIG,
        [
            "cost.mode=shaping",
            "cost.weight=0.5",
            "operators=['lean_in']",
            "hyperparameters.policy_kwargs.net_arch=[8]",
            "evaluation.seeds=[3, 4]",
        ],
    )
    assert config.cost.mode == "shaping" and config.cost.weight == 0.5
    assert config.operators == ("lean_in",)
    assert config.hyperparameters["policy_kwargs"] == {"net_arch": [8]}
    assert config.evaluation.seeds == (3, 4)
    with pytest.raises(ConfigError, match="key '--set': expected KEY=VALUE"):
        load_train_config(CONFIG, ["cost.mode"])
    with pytest.raises(ConfigError, match=r"key 'cost\.mode': must be one of"):
        load_train_config(CONFIG, ["cost.mode=lagrange"])


def test_cli_reports_a_bad_config_with_exit_status_2(tmp_path, capsys):
    path = write(tmp_path, "timesteps = 'many'")
    assert main(["train", str(path), "--out", str(tmp_path / "out")]) == 2
    assert "t.toml: key 'timesteps': must be an integer >= 1" in capsys.readouterr().err


def test_unknown_hyperparameter_lists_the_algorithms_own():
    pytest.importorskip("stable_baselines3")
    from hri_env.training.trainer import check_hyperparameters

    config = parse_train_config({"hyperparameters": {"n_step": 8}}, "x.toml")
    with pytest.raises(
        ConfigError, match=r"hyperparameters.n_step': not a parameter of PPO.*n_steps"
    ):
        check_hyperparameters(config)


# --- cost as a signal -----------------------------------------------------------------------


def test_dual_ascent_by_hand():
    assert dual_ascent(0.0, 2.0, 1.0, 0.1) == pytest.approx(0.1)  # 0 + 0.1 (2 - 1)
    assert dual_ascent(0.1, 2.0, 1.0, 0.1) == pytest.approx(0.2)
    assert dual_ascent(0.2, 0.5, 1.0, 0.2) == pytest.approx(0.1)  # 0.2 + 0.2 (0.5 - 1)
    assert dual_ascent(0.05, 0.0, 1.0, 0.1) == 0.0  # clipped at 0


def test_wrappers_penalize_the_cost_and_keep_it_in_info():
    shaped = CostShaping(CostlyEnv(cost=0.25), weight=4.0)
    shaped.reset(seed=0)
    _, reward, *_, info = shaped.step(0)
    assert (reward, info["cost"]) == (0.0, 0.25)
    lagrangian = LagrangianPenalty(CostlyEnv(cost=0.25), multiplier=2.0)
    lagrangian.reset(seed=0)
    assert lagrangian.step(0)[1] == 0.5
    with pytest.raises(ValueError, match="multiplier must be >= 0"):
        lagrangian.set_multiplier(-1.0)
    with pytest.raises(ValueError, match="weight must be >= 0"):
        CostShaping(CostlyEnv(cost=0.0), weight=float("nan"))


@pytest.mark.parametrize(
    ("budget", "start", "expected"),
    [
        # Episodes of 4 steps at cost 0.5: episode cost 2.0; lr 0.1; two rollouts.
        (1.0, 0.0, [0.1, 0.2]),  # over budget: rises by 0.1 (2 - 1) each rollout
        (3.0, 0.15, [0.05, 0.0]),  # under: falls by 0.1, then clips at 0
    ],
)
def test_lagrangian_callback_follows_dual_ascent(budget, start, expected):
    sb3 = pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.vec_env import DummyVecEnv

    from hri_env.training.callbacks import LagrangianCallback

    def make():
        return LagrangianPenalty(gym.wrappers.TimeLimit(CostlyEnv(cost=0.5), 4))

    vec_env = DummyVecEnv([make])
    seen: list[float] = []

    class Record(LagrangianCallback):
        def _on_rollout_end(self) -> None:
            super()._on_rollout_end()
            seen.append(self.multiplier)

    model = sb3.PPO("MlpPolicy", vec_env, n_steps=8, batch_size=8, n_epochs=1, seed=0)
    model.learn(16, callback=Record(budget, 0.1, start))
    assert seen == pytest.approx(expected)
    assert vec_env.envs[0].multiplier == pytest.approx(expected[-1])  # the env got it


# --- a training run ---------------------------------------------------------------------------


@pytest.mark.extras
def test_training_smoke_then_resume_then_benchmark(tmp_path):
    """A few hundred steps on the real env, resumed from its checkpoint, then benchmarked."""
    pytest.importorskip("stable_baselines3")
    from hri_env.bench.runner import BenchmarkConfig, run_benchmark
    from hri_env.policies import load
    from hri_env.training.trainer import Trainer

    overrides = [
        "n_envs=1",
        "operators=['replace_object', 'walk_past']",
        "env.cycles=1",
        "hyperparameters.n_steps=128",
        "hyperparameters.batch_size=64",
        "hyperparameters.n_epochs=2",
        "hyperparameters.policy_kwargs.net_arch=[16]",
        "checkpoint_every_steps=128",
        "evaluation.every_steps=0",
        "evaluation.seeds=[7]",
        "evaluation.cycles=1",
        "cost.budget=0.0",
        "cost.lr=0.5",
    ]
    config = load_train_config(CONFIG, overrides)
    out = tmp_path / "run"
    first = Trainer(config, out, progress=False).run(256)
    assert first.timesteps == 256 and first.steps_per_s > 0
    state = json.loads((out / "checkpoints" / "latest.json").read_text())
    assert state["timesteps"] == 256 and state["multiplier"] >= 1.0  # cost > budget 0
    evaluation = first.evaluations[-1]
    assert evaluation["timesteps"] == 256
    # 256 steps teach nothing: the run may finish its cycle or end at the time limit
    # (60 s a cycle), and the record says which.
    if evaluation["completed"] != 1.0:
        assert evaluation["completed"] == 0.0 and evaluation["task_time_s"] == pytest.approx(60.0)
    assert evaluation["task_time_over_full"] >= 1.0 - 1e-9

    resumed = Trainer(config, out, progress=False).run(384, resume=True)
    assert resumed.timesteps == 384
    assert [e["timesteps"] for e in resumed.evaluations] == [256, 384]

    model = load(resumed.model_path)
    assert model.metadata.timesteps == 384
    assert model.metadata.training_config["operators"] == ["replace_object", "walk_past"]
    assert model.metadata.normalization is not None
    assert set(model.metadata.normalization.mean) == {
        "closing_speed_mps",
        "distances_m",
        "keypoint_age_s",
        "robot_closing_speed_mps",
        "robot_speed_fraction",
        "stop_time_s",
        "stop_travel_m",
        "time_s",
    }
    outcome = run_benchmark(
        BenchmarkConfig(policies=("full", str(resumed.model_path)), seeds=(7,), cycles=1),
        progress=False,
    )
    assert not outcome.failures
    full, trained = outcome.records
    # (A few hundred steps may not finish a cycle under -v3; either way both agree.)
    assert trained.completed == bool(resumed.evaluations[-1]["completed"])
    # The benchmark's runner and the training's evaluation agree on the same seed.
    assert trained.metrics["task_time_s"] == pytest.approx(resumed.evaluations[-1]["task_time_s"])
    assert trained.metrics["task_time_s"] / full.metrics["task_time_s"] == pytest.approx(
        resumed.evaluations[-1]["task_time_over_full"]
    )
    assert np.isfinite(trained.metrics["violation_time_s"])


@pytest.mark.extras
def test_continuous_training_evaluates_against_the_discrete_full_speed_run(tmp_path):
    """SAC on the override env: the x-full baseline is the benchmark's full (discrete env)."""
    pytest.importorskip("stable_baselines3")
    from hri_env.training.trainer import Trainer

    overrides = [
        "n_envs=1",
        "env.cycles=1",
        "hyperparameters={learning_starts=32, buffer_size=256, batch_size=16}",
        "hyperparameters.policy_kwargs.net_arch=[8]",
        "evaluation.every_steps=0",
        "evaluation.seeds=[2]",
        "evaluation.cycles=1",
        "checkpoint_every_steps=0",
    ]
    config = load_train_config(CONFIG.parent / "sac_continuous.toml", overrides)
    result = Trainer(config, tmp_path / "sac", progress=False).run(64)
    (evaluation,) = result.evaluations
    assert evaluation["task_time_over_full"] >= 1.0 - 1e-9
    assert load_policy(result.model_path).action_kind == "continuous"


@pytest.mark.extras
def test_off_policy_resume_keeps_the_replay_buffer(tmp_path):
    """SAC resumed from a checkpoint goes on with the transitions it had, not an empty buffer."""
    pytest.importorskip("stable_baselines3")
    from hri_env.training.trainer import REPLAY_BUFFER, Trainer

    overrides = [
        "n_envs=1",
        "env.cycles=1",
        "hyperparameters={learning_starts=32, buffer_size=512, batch_size=16}",
        "hyperparameters.policy_kwargs.net_arch=[8]",
        "evaluation.every_steps=0",
        "evaluation.seeds=[2]",
        "evaluation.cycles=1",
        "checkpoint_every_steps=64",
    ]
    config = load_train_config(CONFIG.parent / "sac_continuous.toml", overrides)
    out = tmp_path / "sac"
    first = Trainer(config, out, progress=False)
    first.run(64)
    state = json.loads((out / "checkpoints" / "latest.json").read_text())
    assert state["replay_buffer"] == REPLAY_BUFFER
    assert not list((out / "checkpoints").glob("*.partial*"))

    resumed = Trainer(config, out, progress=False)
    resumed.run(96, resume=True)
    # The checkpoint is taken in step 64's callback, before SB3 stores that step's
    # transition: 63 restored + 32 new. An empty buffer at the resume would hold 32.
    assert resumed.model.replay_buffer.size() == 63 + 32
    assert resumed.model.num_timesteps == 96


@pytest.mark.extras
def test_on_policy_checkpoints_have_no_replay_buffer(tmp_path):
    """PPO keeps no buffer between rollouts, so its checkpoint names none."""
    pytest.importorskip("stable_baselines3")
    from hri_env.training.trainer import REPLAY_BUFFER, Trainer

    overrides = [
        "n_envs=1",
        "env.cycles=1",
        "hyperparameters.n_steps=32",
        "hyperparameters.batch_size=32",
        "hyperparameters.n_epochs=1",
        "hyperparameters.policy_kwargs.net_arch=[8]",
        "evaluation.every_steps=0",
        "evaluation.seeds=[2]",
        "evaluation.cycles=1",
        "checkpoint_every_steps=32",
    ]
    out = tmp_path / "ppo"
    Trainer(load_train_config(CONFIG, overrides), out, progress=False).run(32)
    assert json.loads((out / "checkpoints" / "latest.json").read_text())["replay_buffer"] is None
    assert not (out / "checkpoints" / REPLAY_BUFFER).exists()


@pytest.mark.expensive
@pytest.mark.parametrize(
    ("config_name", "overrides"),
    [
        ("sac_continuous.toml", ["hyperparameters.learning_starts=200"]),
        ("ppo_discrete.toml", ["algorithm='DQN'", "hyperparameters={learning_starts=200}"]),
        ("ppo_discrete.toml", ["n_envs=2", "hyperparameters.n_steps=512"]),
    ],
)
def test_longer_runs_of_each_algorithm_train_save_and_benchmark(tmp_path, config_name, overrides):
    """2048 steps of SAC (continuous), DQN and PPO over 2 subprocess envs, then benchmarked."""
    pytest.importorskip("stable_baselines3")
    from hri_env.bench.runner import BenchmarkConfig, run_benchmark
    from hri_env.training.trainer import Trainer

    config = load_train_config(
        CONFIG.parent / config_name,
        [
            "env.cycles=1",
            "evaluation.every_steps=1024",
            "evaluation.seeds=[3]",
            "evaluation.cycles=1",
            *overrides,
        ],
    )
    result = Trainer(config, tmp_path / "run", progress=False).run(2048)
    assert result.timesteps >= 2048 and result.best_path is not None
    assert [e["timesteps"] for e in result.evaluations][-1] == result.timesteps
    outcome = run_benchmark(
        BenchmarkConfig(policies=(str(result.best_path),), seeds=(3,), cycles=1),
        progress=False,
    )
    assert not outcome.failures and outcome.records[0].completed


def test_initial_action_sets_the_untrained_mean(tmp_path):
    from hri_env import ENV_IDS
    from hri_env.training.trainer import Trainer, build_vec_env

    data = {
        "algorithm": "PPO",
        "env_id": ENV_IDS[1],
        "initial_action": 0.8,
        "n_envs": 1,
        "env": {"cycles": 1},
        "hyperparameters": {"n_steps": 64, "batch_size": 32},
    }
    trainer = Trainer(parse_train_config(data), tmp_path, progress=False)
    model = trainer._new_model(build_vec_env(trainer.config))
    obs = model.observation_space.sample()
    distribution = model.policy.get_distribution(model.policy.obs_to_tensor(obs)[0])
    mean = distribution.distribution.mean.detach()
    assert float(mean.reshape(-1)[0]) == pytest.approx(0.8, abs=0.05)  # weights start near 0
    with pytest.raises(ConfigError, match="initial_action"):
        parse_train_config({**data, "env_id": ENV_IDS[0]})
    with pytest.raises(ConfigError, match="initial_action"):
        parse_train_config({**data, "initial_action": 1.5})


@pytest.mark.extras
def test_a_continuing_task_ends_its_training_episodes_as_cut_offs():
    """``continuing``: the last cycle's end is a truncation in training, an end in evaluation."""
    from hri_env import ENV_IDS
    from hri_env.training.trainer import build_env

    data = {"env_id": ENV_IDS[1], "env": {"cycles": 1}, "sensor": "perfect"}

    def last_step(config, operator=None):
        env = build_env(config, operator)
        env.reset(seed=0)
        while True:
            _, _, terminated, truncated, info = env.step(np.array([1.0], dtype=np.float32))
            if terminated or truncated:
                return terminated, truncated, info

    continuing = parse_train_config({**data, "continuing": True})
    assert continuing.continuing and continuing.as_dict()["continuing"] is True
    terminated, truncated, info = last_step(continuing)
    assert (terminated, truncated) == (False, True)
    assert info["episode_metrics"]["cycles"] == 1  # the task was done, not timed out
    assert last_step(parse_train_config(data))[:2] == (True, False)
    assert last_step(continuing, "replace_object")[:2] == (True, False)  # evaluation
    with pytest.raises(ConfigError, match="continuing"):
        parse_train_config({**data, "continuing": "yes"})


def test_resume_without_a_checkpoint_says_so_at_once_and_writes_nothing(tmp_path, capsys):
    pytest.importorskip("stable_baselines3")
    out = tmp_path / "run"
    config = Path(__file__).resolve().parents[1] / "configs" / "ppo_discrete.toml"
    status = main(["train", str(config), "--out", str(out), "--resume"])
    assert status == 2
    err = capsys.readouterr().err
    assert f"--resume: no checkpoint in {out / 'checkpoints'}" in err
    assert "nothing was written" in err and "steps" in err
    assert not out.exists()  # no config.json left behind


TINY = [
    "env.cycles=1",
    "hyperparameters.n_steps=64",
    "hyperparameters.batch_size=64",
    "hyperparameters.n_epochs=1",
    "hyperparameters.policy_kwargs.net_arch=[16]",
    "evaluation.seeds=[7]",
    "evaluation.cycles=1",
]


def tensorboard_steps(folder: Path, tag: str) -> list[int]:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    steps = []
    for path in sorted(folder.rglob("events.out.tfevents.*")):
        events = EventAccumulator(str(path))
        events.Reload()
        if tag in events.Tags()["scalars"]:
            steps += [event.step for event in events.Scalars(tag)]
    return sorted(steps)


@pytest.mark.extras
def test_evaluations_are_one_per_step_and_all_in_tensorboard_after_a_resume(tmp_path):
    # Before: an evaluation inside learn() at the last step and the trainer's last one
    # gave two entries at 256 (and at 512 after a resume); the last one of each run
    # never reached TensorBoard.
    pytest.importorskip("stable_baselines3")
    from hri_env.training.trainer import Trainer

    config = load_train_config(
        CONFIG, [*TINY, "n_envs=2", "checkpoint_every_steps=128", "evaluation.every_steps=128"]
    )
    out = tmp_path / "run"
    first = Trainer(config, out, progress=False).run(256)
    assert [e["timesteps"] for e in first.evaluations] == [128, 256]
    resumed = Trainer(config, out, progress=False).run(512, resume=True)
    steps = [e["timesteps"] for e in resumed.evaluations]
    assert steps == [128, 256, 384, 512]
    assert json.loads((out / "evaluations.json").read_text())[-1]["timesteps"] == 512
    assert tensorboard_steps(out / "tb", "eval/cost") == steps


@pytest.mark.extras
def test_ctrl_c_saves_the_model_and_a_checkpoint_and_exits_130(tmp_path):
    # Before: three tracebacks (the workers' too), exit status 1, no model.zip. Then: a
    # hang when the interrupt fell inside the envs' step (a loaded machine: CI).
    pytest.importorskip("stable_baselines3")
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "run"
    sets = [f"--set={item}" for item in [*TINY, "n_envs=2", "checkpoint_every_steps=64"]]
    command = [sys.executable, "-m", "hri_env.cli", "train", str(CONFIG), *sets]
    command += ["--timesteps", "100000", "--out", str(out), "--no-progress"]
    process = subprocess.Popen(command, start_new_session=True, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 300
        while not (out / "checkpoints" / "latest.json").is_file() and time.monotonic() < deadline:
            time.sleep(0.2)
        assert process.poll() is None, process.communicate()[1]
        time.sleep(2.0)  # inside learning, most likely waiting on the envs' step
        os.killpg(process.pid, signal.SIGINT)  # what Ctrl-C does: the whole process group
        _, err = process.communicate(timeout=120)
    finally:
        if process.poll() is None:  # never leave a trainer running
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()
    assert process.returncode == 130, err
    assert "Traceback" not in err
    state = json.loads((out / "checkpoints" / "latest.json").read_text())
    assert f"interrupted at step {state['timesteps']}: saved {out / 'model.zip'}" in err
    assert (out / "checkpoints" / state["model"]).is_file()
    assert load_policy(out / "model.zip").metadata.timesteps == state["timesteps"]


def test_workers_left_mid_step_by_ctrl_c_are_stopped_not_waited_on():
    # SubprocVecEnv.close waits for a result from every worker while a step is under way;
    # after Ctrl-C inside step_wait one result is read already, and close hangs on it.
    pytest.importorskip("stable_baselines3")
    import threading

    from stable_baselines3.common.vec_env import SubprocVecEnv, VecMonitor

    from hri_env.training.trainer import stop_workers

    envs = VecMonitor(SubprocVecEnv([lambda: gym.make("CartPole-v1")] * 2))
    envs.reset()
    inner = envs.unwrapped
    inner.step_async(np.zeros(2, dtype=int))
    inner.remotes[0].recv()  # the interrupt came after the first worker's result
    ended: list[BaseException] = []

    def close() -> None:
        try:
            inner.close()
        except (EOFError, OSError) as error:  # its worker is gone
            ended.append(error)

    closing = threading.Thread(target=close, daemon=True)
    closing.start()
    closing.join(timeout=3.0)
    assert closing.is_alive()  # the plain close hangs
    stop_workers(envs)
    assert inner.closed and not any(p.is_alive() for p in inner.processes)
    closing.join(timeout=10.0)
    assert not closing.is_alive() and ended  # its wait ends with the workers
    envs.close()  # and closing again is a no-op


def test_ppo_on_the_native_vector_env_trains_the_model_dummy_vec_env_trains(tmp_path):
    """The shipped policy's recipe, shortened: the same weights to the last bit either way."""
    pytest.importorskip("stable_baselines3")
    import torch

    from hri_env.training.trainer import Trainer

    overrides = [
        "n_envs=3",
        "env.cycles=1",
        "env.max_episode_time_s=2.0",
        "hyperparameters.n_steps=48",
        "hyperparameters.batch_size=48",
        "hyperparameters.n_epochs=2",
        "checkpoint_every_steps=0",
        "evaluation.every_steps=0",
        "evaluation.seeds=[2]",
        "evaluation.cycles=1",
        "cost.budget=0.0",
    ]
    weights, multipliers = [], []
    for vec_env in ("native", "dummy"):
        config = load_train_config(
            CONFIG.parent / "ppo_shielded.toml", [*overrides, f"vec_env={vec_env}"]
        )
        trainer = Trainer(config, tmp_path / vec_env, progress=False)
        trainer.run(288)  # two rollouts, episode ends in both
        weights.append(trainer.model.policy.state_dict())
        multipliers.append(trainer.model.get_env().env_method("get_wrapper_attr", "multiplier"))
    assert weights[0].keys() == weights[1].keys()
    for key in weights[0]:
        assert torch.equal(weights[0][key], weights[1][key]), key
    assert multipliers[0] == multipliers[1] and multipliers[0][0] > 0.0
