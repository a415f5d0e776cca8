"""The shield in training, in the model file, in the benchmark and its table.

The training test records every command the env executed, in training and evaluation,
and the observation it was chosen on, then runs an independent copy of the shield over
the same observations: no executed command is faster than the shield's.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from hri_env.bench.runner import BenchmarkConfig, run_benchmark
from hri_env.bench.stats import summarize
from hri_env.bench.tables import summary_table
from hri_env.cell import load_cell
from hri_env.cli import main
from hri_env.config import ConfigError
from hri_env.envs import wrappers
from hri_env.policies import load
from hri_env.policies.shield import ShieldedPolicy, reduced_fraction_of
from hri_env.robot.command import ActionKind, command_fraction, decode_action
from hri_env.training.config import load_train_config

CONFIG = Path(__file__).parent.parent / "configs" / "ppo_discrete.toml"
SCENARIOS = Path(__file__).parent.parent / "policies"


class Episodes(wrappers.StepHooks):
    """Keeps, per episode, the observations actions were chosen on and the actions executed.

    A step-hooks wrapper, as a cell of the native vector env needs its wrappers to be.
    """

    episodes: list[tuple[int | None, list]] = []  # noqa: RUF012 (shared by every env of a test)

    def reset(self, *, seed=None, options=None):
        obs, info = self.env.reset(seed=seed, options=options)
        self.steps: list = []
        Episodes.episodes.append((seed, self.steps))
        self._obs = obs
        return obs, info

    def before_step(self, action):
        self.steps.append((self._obs, action))
        return action

    def after_step(self, result):
        self._obs = result[0]
        return result


class RecordedShield(wrappers.ShieldAction):
    """The trainer's shield wrapper with a recorder between it and the env."""

    def __init__(self, env, shield, reduced_fraction=None, mode="min"):
        super().__init__(Episodes(env), shield, reduced_fraction, mode)


@pytest.mark.extras
def test_training_under_a_shield_never_sends_a_faster_command(tmp_path, monkeypatch):
    """PPO, 256 steps, 1 env, 1 cycle, under a copy of scenario 4 that is deleted before the
    model is loaded: the model carries its shield."""
    pytest.importorskip("stable_baselines3")
    from hri_env.training import trainer

    monkeypatch.setattr(trainer, "ShieldAction", RecordedShield)
    Episodes.episodes = []
    shield_file = tmp_path / "my_shield.toml"
    shield_file.write_text((SCENARIOS / "scenario4.toml").read_text().replace("scenario4", "s4"))
    overrides = [
        f"shield='{shield_file}'",
        "n_envs=1",
        "operators=['walk_past']",
        "env.cycles=1",
        "cost.mode='none'",
        "hyperparameters.n_steps=128",
        "hyperparameters.batch_size=64",
        "hyperparameters.n_epochs=1",
        "hyperparameters.policy_kwargs.net_arch=[8]",
        "checkpoint_every_steps=0",
        "evaluation.every_steps=0",
        "evaluation.seeds=[5]",
        "evaluation.cycles=1",
        "evaluation.operator='walk_past'",
    ]
    config = load_train_config(CONFIG, overrides)
    assert config.shield == str(shield_file)
    result = trainer.Trainer(config, tmp_path / "run", progress=False).run(256)
    executed = sum(len(steps) for _, steps in Episodes.episodes)
    assert executed >= 256  # training steps, plus the evaluation episode
    reference = load(shield_file)
    rf = reduced_fraction_of(load_cell(None))
    faster = overridden = 0
    for seed, steps in Episodes.episodes:
        reference.reset(seed)
        for obs, action in steps:
            theirs = command_fraction(reference.act(obs), rf)
            sent = command_fraction(decode_action(ActionKind.DISCRETE, action), rf)
            faster += sent > theirs
            overridden += theirs < 1.0
    assert faster == 0 and overridden > 0  # the shield had something to do
    (evaluation,) = result.evaluations
    assert 0.0 < evaluation["shield_intervention_share"] <= 1.0

    shield_file.unlink()  # the model carries the policy file's text
    model = load(result.model_path)
    assert isinstance(model, ShieldedPolicy) and model.name == "model+s4"
    assert model.mode == "min" and model.policy.metadata.shield["mode"] == "min"
    assert model.policy.metadata.shield["source"] == str(shield_file)
    assert load(result.model_path, shield=False).name == "model"
    # The benchmark runs it as the evaluation did: the same episode, the same shield.
    outcome = run_benchmark(
        BenchmarkConfig(
            policies=(str(result.model_path),), seeds=(5,), cycles=1, operator="walk_past"
        ),
        progress=False,
    )
    assert not outcome.failures
    (record,) = outcome.records
    assert record.policy == "model+s4"
    assert record.metrics["task_time_s"] == pytest.approx(evaluation["task_time_s"])
    assert record.metrics["shield_intervention_share"] == pytest.approx(
        evaluation["shield_intervention_share"]
    )


def test_the_scale_shield_mode_needs_the_continuous_env():
    with pytest.raises(ConfigError, match="'scale' needs the continuous env"):
        load_train_config(CONFIG, ["shield='scenario5'", "shield_mode='scale'"])
    continuous = CONFIG.parent / "ppo_shielded.toml"
    assert load_train_config(continuous, ["shield_mode='scale'"]).shield_mode == "scale"
    assert load_train_config(continuous).shield_mode == "min"


def test_a_shield_that_does_not_load_names_the_key(tmp_path):
    path = tmp_path / "t.toml"
    path.write_text("shield = 'nowhere.toml'")
    with pytest.raises(ConfigError, match=r"key 'shield': 'nowhere.toml' is not a policy"):
        load_train_config(path)


def test_benchmark_shield_counts_interventions_in_record_results_and_table(tmp_path, capsys):
    """full and scenario 5 under scenario 5 on walk_past: full is overridden in part of
    the decisions and then runs exactly as scenario 5; scenario 5 never is."""
    out = tmp_path / "bench"
    code = main(
        [
            "benchmark",
            "--policies",
            "full,scenario5",
            "--shield",
            "scenario5",
            "--seeds",
            "1",
            "--cycles",
            "1",
            "--operator",
            "walk_past",
            "--jobs",
            "1",
            "--out",
            str(out),
            "--timeline-seeds",
            "0",
        ]
    )
    assert code == 0
    table = capsys.readouterr().out
    assert "shielded" in table.splitlines()[0] and "scenario5+scenario5" in table
    assert max(len(line) for line in table.splitlines()) <= 120
    document = json.loads((out / "results.json").read_text())
    assert document["config"]["shield"] == "scenario5"
    full, itself = document["results"]
    assert (full["policy"], itself["policy"]) == ("full+scenario5", "scenario5+scenario5")
    assert full["shield_decisions"] == full["steps"]
    assert 0 < full["shield_interventions"] < full["steps"]
    assert full["shield_intervention_share"] == pytest.approx(
        full["shield_interventions"] / full["steps"]
    )
    assert itself["shield_interventions"] == 0
    for key in ("task_time_s", "violation_time_s", "time_full_s", "time_stopped_s"):
        assert full[key] == itself[key]  # full under scenario 5's shield is scenario 5
    assert document["summary"]["full+scenario5"]["shield_intervention_share"]["n"] == 1
    assert "shield_interventions" in (out / "results.csv").read_text().splitlines()[0]


def test_table_without_shield_has_no_shield_column():
    from hri_env.bench.records import RunRecord

    plain = summarize([RunRecord("full", 0, {"task_time_s": 10.0})])
    assert "shielded" not in summary_table(plain)
    assert "shielded" not in summary_table(plain, wide=True)
    shielded = summarize(
        [RunRecord("full+s5", 0, {"task_time_s": 10.0, "shield_intervention_share": 0.25})]
    )
    lines = summary_table(shielded).splitlines()
    assert lines[2].split()[-1] == "25%"
    assert "x full" not in lines[0]  # full did not run (under --shield it runs shielded)
    assert "x full" in summary_table(shielded, wide=True).splitlines()[0]


def test_shield_callback_logs_the_share_of_overridden_training_steps():
    pytest.importorskip("stable_baselines3")
    from types import SimpleNamespace

    from hri_env.training.callbacks import ShieldCallback

    logged: dict[str, float] = {}
    callback = ShieldCallback()
    callback.model = SimpleNamespace(logger=SimpleNamespace(record=logged.__setitem__))
    for flags in ([True, False], [False, False], [True, True]):  # 2 envs, 3 steps
        callback.locals = {"infos": [{"shield_intervened": f} for f in flags]}
        assert callback._on_step()
    callback._on_rollout_end()
    assert logged == {"shield/intervention_share": 3 / 6}
    assert callback.steps == 0  # counted afresh each rollout


def test_model_metadata_validates_its_shield():
    from hri_env.model_file import ModelMetadata

    data = {
        "algorithm": "PPO",
        "env_id": "hri_env/X-v0",
        "observation_keys": ["distances_m"],
        "action_type": "discrete",
        "training_seed": 0,
        "timesteps": 1,
        "cell_file": "",
        "created": "2026-01-01T00:00:00+00:00",
        "hri_env_version": "0",
        "shield": {"name": "s4", "source": "s4.toml", "policy_file": "name = 's4'"},
    }
    assert ModelMetadata.from_mapping(data).shield["name"] == "s4"
    assert ModelMetadata.from_mapping(data).shield["mode"] == "min"  # before the modes
    scaled = {**data, "shield": {**data["shield"], "mode": "scale"}}
    assert ModelMetadata.from_mapping(scaled).shield["mode"] == "scale"
    with pytest.raises(ConfigError, match=r"optionally mode \(min, scale\)"):
        ModelMetadata.from_mapping({**data, "shield": {**data["shield"], "mode": "max"}})
    assert ModelMetadata.from_mapping({**data, "shield": None}).shield is None
    with pytest.raises(ConfigError, match="key 'shield': must be null or an object with name"):
        ModelMetadata.from_mapping({**data, "shield": {"name": "s4"}}, "m.zip")


@pytest.mark.parametrize(
    "argv",
    [
        ["benchmark", "--policies", "full", "--shield", "nope", "--seeds", "1"],
        ["simulate", "--shield", "nope", "--cycles", "1"],
        ["deploy", "--dry-run", "--shield", "nope", "--duration", "1"],
    ],
)
def test_an_unknown_shield_is_an_argument_error(argv, tmp_path, capsys):
    out = ["--log", str(tmp_path)] if argv[0] == "deploy" else []
    out += ["--out", str(tmp_path)] if argv[0] == "benchmark" else []
    assert main([*argv, *out]) == 2
    assert "unknown policy 'nope'" in capsys.readouterr().err
