"""The benchmark through the vector env: the same records and timelines as one env at a time."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from hri_env.bench.episodes import EpisodeRun, run_episodes
from hri_env.bench.runner import BenchmarkConfig, run_benchmark, task_chunks
from hri_env.cli import main
from hri_env.observation import Observation
from hri_env.policies import load
from hri_env.policies.base import Policy
from hri_env.robot.command import ActionKind, Regime, SpeedCommand

SHIPPED = Path(__file__).parents[1] / "policies" / "ppo_shielded.zip"
EVERY_PAIR = np.ones((12, 9), dtype=bool)


def timeline_fields(timeline) -> dict:
    return {field.name: getattr(timeline, field.name) for field in dataclasses.fields(timeline)}


def assert_same_runs(one, batched) -> None:
    """Records equal but their wall times; timelines equal array for array."""
    assert not one.failures and not batched.failures
    assert [dataclasses.replace(r, wall_time_s=0.0) for r in one.records] == [
        dataclasses.replace(r, wall_time_s=0.0) for r in batched.records
    ]
    assert len(one.timelines) == len(batched.timelines)
    for a, b in zip(one.timelines, batched.timelines, strict=True):
        for (name, x), y in zip(
            timeline_fields(a).items(), timeline_fields(b).values(), strict=True
        ):
            if isinstance(x, np.ndarray):
                np.testing.assert_array_equal(x, y, err_msg=name)
            else:
                assert x == y, name


@pytest.mark.parametrize(
    ("policies", "shield", "operator", "sensor"),
    [
        (("full", "scenario4", "ssm_dynamic"), "none", "lean_over", "nominal"),
        (("scenario5",), "ssm_dynamic", "walk_past", "dropout_50"),
        ((str(SHIPPED),), "none", "replace_object", "nominal"),
        (("oracle_present",), "none", "reach_into_path", "perfect"),
    ],
)
def test_batched_runs_give_the_records_and_timelines_of_single_runs(
    policies, shield, operator, sensor
):
    if policies[0].endswith(".zip"):
        pytest.importorskip("stable_baselines3")
    config = BenchmarkConfig(
        policies=policies,
        seeds=(0, 1, 2),
        cycles=1,
        operator=operator,
        sensor=sensor,
        shield=shield,
        timeline_points=50,
    )
    one = run_benchmark(config, progress=False)
    batched = run_benchmark(dataclasses.replace(config, num_envs=3), progress=False)
    assert_same_runs(one, batched)
    assert {r.steps for r in one.records} != {0}


def test_batched_runs_share_workers_and_chunks_across_processes():
    config = BenchmarkConfig(
        policies=("scenario4", "ssm_dynamic"), seeds=(3, 4, 5), cycles=1, timeline_points=40
    )
    one = run_benchmark(config, progress=False)
    batched = run_benchmark(dataclasses.replace(config, num_envs=2, jobs=2), progress=False)
    assert_same_runs(one, batched)


def test_task_chunks_keep_a_policys_seeds_together_and_share_them_among_jobs():
    config = BenchmarkConfig(policies=("full", "scenario4"), seeds=(0, 1, 2), num_envs=4)
    tasks = [(p, s) for s in config.seeds for p in config.policies]
    in_policy_order = [(p, s) for p in config.policies for s in config.seeds]
    assert task_chunks(config, tasks) == [in_policy_order[:4], in_policy_order[4:]]
    shared = dataclasses.replace(config, jobs=2)
    assert task_chunks(shared, tasks) == [in_policy_order[:3], in_policy_order[3:]]
    wide = dataclasses.replace(config, num_envs=8)
    assert task_chunks(wide, tasks) == [in_policy_order]
    single = dataclasses.replace(config, num_envs=1)
    assert task_chunks(single, tasks) == [[task] for task in tasks]


class FailsOnSeed(Policy):
    """Full speed, but raises on its tenth decision in the episode of ``seed``, and in
    its reset for ``reset_seed``."""

    name = "fails_on_seed"
    action_kind = ActionKind.DISCRETE

    def __init__(self, seed: int, reset_seed: int | None = None) -> None:
        self.failing_seed = seed
        self.failing_reset = reset_seed
        self.seed: int | None = None
        self.decisions = 0

    def reset(self, seed: int | None = None) -> None:
        if seed is not None and seed == self.failing_reset:
            raise RuntimeError("reset broke")
        self.seed, self.decisions = seed, 0

    def act(self, observation: Observation) -> SpeedCommand:
        self.decisions += 1
        if self.seed == self.failing_seed and self.decisions == 10:
            raise RuntimeError("policy broke")
        return Regime.FULL


def test_a_policy_that_raises_fails_its_own_run_only():
    envs = gym.make_vec(
        "hri_env/IiwaCell-v3",
        num_envs=4,
        vectorization_mode="vector_entry_point",
        autoreset_mode="Disabled",
        cycles=1,
        sensor="perfect",
    )
    policy = FailsOnSeed(seed=1, reset_seed=3)
    runs = [EpisodeRun(policy, seed, EVERY_PAIR) for seed in (0, 1, 2, 3)]
    done: list[int] = []
    outcomes = run_episodes(envs, runs, cycles=1, on_done=lambda k, _: done.append(k))
    envs.close()
    assert isinstance(outcomes[1], RuntimeError) and "policy broke" in str(outcomes[1])
    assert isinstance(outcomes[3], RuntimeError) and "reset broke" in str(outcomes[3])
    assert done[:2] == [3, 1] and sorted(done) == [0, 1, 2, 3]
    records = [outcome[0] for k, outcome in enumerate(outcomes) if k in (0, 2)]
    assert all(record.completed and record.steps > 10 for record in records)
    assert [record.seed for record in records] == [0, 2]
    assert policy.seed is None  # each cell ran its own copy


def test_run_episodes_needs_one_disabled_autoreset_cell_per_run():
    envs = gym.make_vec(
        "hri_env/IiwaCell-v3", num_envs=2, vectorization_mode="vector_entry_point", cycles=1
    )
    runs = [EpisodeRun(load("full", None), seed, EVERY_PAIR) for seed in (0, 1)]
    with pytest.raises(ValueError, match="2 cells with disabled autoreset, got 2 cells in mode"):
        run_episodes(envs, runs, cycles=1)
    envs.close()


def test_the_cli_takes_num_envs_and_records_it(tmp_path):
    out = tmp_path / "run"
    args = ["benchmark", "--policies", "scenario4", "--seeds", "2", "--cycles", "1", "--jobs", "1"]
    assert main([*args, "--num-envs", "2", "--out", str(out)]) == 0
    document = json.loads((out / "results.json").read_text())
    assert document["config"]["num_envs"] == 2
    with pytest.raises(SystemExit) as exit_info:
        main([*args, "--num-envs", "0", "--out", str(out)])
    assert exit_info.value.code == 2
