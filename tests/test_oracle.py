"""The ground-truth oracle: zero violation by construction, faster than the slow baseline."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest

from hri_env.bench.episodes import EpisodeRun, run_episode
from hri_env.bench.oracle import (
    DEPLOY_REFUSAL,
    ExtrapolatedOperator,
    GroundTruthOracle,
)
from hri_env.bench.runner import BenchmarkConfig, run_benchmark
from hri_env.cli import main
from hri_env.robot.command import Regime
from hri_env.robot.stop_data import StaleStopDataWarning

EVERY_PAIR = np.ones((12, 9), dtype=bool)


@pytest.fixture(scope="module")
def lean_over():
    """One cycle of lean_over, seed 0: full, reduced and the two oracles."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", StaleStopDataWarning)
        config = BenchmarkConfig(
            policies=("full", "reduced", "oracle", "oracle_present"),
            seeds=(0,),
            cycles=1,
            operator="lean_over",
            jobs=1,
        )
        outcome = run_benchmark(config, progress=False)
    assert not outcome.failures
    return {record.policy: record for record in outcome.records}


def test_the_oracle_runs_without_violation_faster_than_reduced(lean_over):
    oracle, full, reduced = lean_over["oracle"], lean_over["full"], lean_over["reduced"]
    assert full.metrics["violation_time_s"] > 0.0  # full speed violates here: a real test
    assert oracle.completed and oracle.metrics["cycles"] == 1
    assert oracle.metrics["violation_time_s"] == 0.0 and oracle.metrics["violations"] == 0
    assert oracle.metrics["unsafe_contacts"] == 0
    t = oracle.metrics["task_time_s"]
    assert full.metrics["task_time_s"] <= t < reduced.metrics["task_time_s"]
    assert 0 < oracle.metrics["oracle_below_full"] < oracle.metrics["oracle_decisions"]
    assert oracle.metrics["oracle_escapes"] >= oracle.metrics["oracle_decisions"]


def test_the_oracle_never_lets_the_env_s_judge_see_a_violation():
    env = gym.make(
        "hri_env/IiwaCellContinuous-v3", cycles=1, operator="reach_into_path", sensor="perfect"
    )
    oracle = GroundTruthOracle(overrides=(1.0,))  # a grid of full speed alone: full or stop
    oracle.bind(env)
    obs, _ = env.reset(seed=3)
    violated = unsafe = stops = 0
    done = False
    while not done:
        command = oracle.act(obs)
        stops += command == 0.0
        obs, _, terminated, truncated, info = env.step(np.array([command], np.float32))
        violated += info["violation"]
        unsafe += info["unsafe_contacts"]
        done = terminated or truncated
    env.close()
    assert terminated and violated == 0 and unsafe == 0
    assert stops > 0  # it had to stop, and the stop kept it safe


def test_a_snapshot_runs_on_without_touching_the_env():
    env = gym.make("hri_env/IiwaCellContinuous-v3", cycles=1, operator="lean_over").unwrapped
    env.reset(seed=0)
    for _ in range(30):
        env.step(np.array([1.0], np.float32))
    before = (env.sim.last.t_s, env.sim.executor.state.s_rad, env.frame_judge.metrics.as_dict())
    escape = env.snapshot()
    sim, judge = escape.sim, escape.judge
    for _ in range(10):
        judge.judge(sim.step(Regime.FULL), "full")
    assert sim.last.t_s > before[0]
    assert (env.sim.last.t_s, env.sim.executor.state.s_rad) == before[:2]
    assert env.frame_judge.metrics.as_dict() == before[2]
    assert sim.model is env.sim.model and sim.stop_bound is env.sim.stop_bound  # shared
    # the copy goes on exactly as the env would: the same frames from the same state
    for _ in range(10):
        env.step(np.array([1.0], np.float32))
    assert env.sim.last.t_s == sim.last.t_s
    np.testing.assert_array_equal(env.sim.last.robot.q_rad, sim.last.robot.q_rad)


def test_a_snapshot_leaves_the_envs_lost_keypoints_alone():
    # Found 2026-12-24: the snapshot shared the lost keypoints (their measurements are
    # state), so its simulated frames wrote the future into the env's sets.
    env = gym.make("hri_env/IiwaCellContinuous-v3", cycles=1, operator="lean_over").unwrapped
    env.reset(seed=0)
    for _ in range(200):  # the person is in view and partly tracked by now
        env.step(np.array([1.0], np.float32))
    lost = env.sim.lost_keypoints
    before = (lost._last_s.copy(), lost._measured_s.copy(), lost._person_seen_s)
    escape = env.snapshot()
    sim, judge = escape.sim, escape.judge
    for _ in range(20):
        judge.judge(sim.step(Regime.FULL), "full")
    assert sim.lost_keypoints is not lost and sim.lost_keypoints.view is lost.view
    np.testing.assert_array_equal(lost._last_s, before[0])
    np.testing.assert_array_equal(lost._measured_s, before[1])
    assert lost._person_seen_s == before[2]
    assert np.isfinite(sim.lost_keypoints._last_s).sum() > np.isfinite(before[0]).sum()
    # and the env's next observation is the one a never-snapshotted env gives
    twin = gym.make("hri_env/IiwaCellContinuous-v3", cycles=1, operator="lean_over").unwrapped
    twin.reset(seed=0)
    for _ in range(200):
        twin.step(np.array([1.0], np.float32))
    obs, *_ = env.step(np.array([1.0], np.float32))
    expected, *_ = twin.step(np.array([1.0], np.float32))
    for key, value in expected.items():
        np.testing.assert_array_equal(obs[key], value, err_msg=key)


def test_the_extrapolated_operator_goes_on_at_its_velocity():
    pose = np.arange(54, dtype=float).reshape(18, 3)
    velocity = np.full((18, 3), 0.5)
    person = ExtrapolatedOperator(pose, velocity, 2.0, "x (extrapolated)", 1.7)
    np.testing.assert_array_equal(person.keypoints_at(2.0), pose)
    np.testing.assert_allclose(person.keypoints_at(3.5), pose + 0.75)
    assert person.height_m == 1.7 and person.name == "x (extrapolated)"


def test_an_unbound_oracle_and_a_bad_grid_say_so():
    with pytest.raises(RuntimeError, match="bind"):
        GroundTruthOracle().act({})
    with pytest.raises(ValueError, match=r"in \(0, 1\]"):
        GroundTruthOracle(overrides=(1.0, 0.0))


def test_run_episode_binds_the_oracle_to_its_env():
    env = gym.make("hri_env/IiwaCellContinuous-v3", cycles=1, operator="none", sensor="perfect")
    oracle = GroundTruthOracle(foresight=False)
    record, _ = run_episode(env, EpisodeRun(oracle, 0, EVERY_PAIR), 1)
    env.close()
    assert record.policy == "oracle_present" and record.completed
    assert record.metrics["oracle_below_full"] == 0  # nobody there: full speed throughout


def test_deploy_refuses_the_oracle(capsys, tmp_path):
    status = main(["deploy", "--policy", "oracle", "--dry-run", "--log", str(tmp_path / "log")])
    assert status == 2
    assert DEPLOY_REFUSAL in capsys.readouterr().err
    assert not (tmp_path / "log").exists()


@pytest.mark.parametrize("operator", ["reach_into_path", "lean_over", "handover_early"])
def test_a_copied_reacting_operator_leaves_the_original_alone(operator):
    # Its open wait resumes through closures over the episode; shared by a plain deep
    # copy, they planned the original's schedule from the copy's robot (and crashed).
    def make():
        env = gym.make("hri_env/IiwaCellContinuous-v3", cycles=2, operator=operator)
        env.reset(seed=1)
        return env.unwrapped

    env, twin = make(), make()
    full = np.array([1.0], np.float32)
    for _ in range(150):  # the person has planned a wait for the robot (from 8.5-11.5 s)
        env.step(full)
        twin.step(full)
    assert env.sim.operator._episode.wait is not None
    escape = env.snapshot()
    sim, judge = escape.sim, escape.judge
    for k in range(240):  # the copy's robot stops and goes, the person reacts to that
        judge.judge(sim.step(Regime.STOP if (k // 30) % 2 else Regime.FULL), "stop")
    for _ in range(240):
        env.step(full)
        twin.step(full)
        np.testing.assert_array_equal(env.sim.last.true_keypoints_m, twin.sim.last.true_keypoints_m)
