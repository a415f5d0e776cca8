"""The benchmark's per-step flags and worst-episode videos, on real episodes."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from PIL import Image

import hri_env  # noqa: F401 (registers the envs)
from hri_env.bench.episodes import EpisodeRun, run_episode
from hri_env.bench.records import RunRecord
from hri_env.bench.runner import DISCRETE_ENV_ID, BenchmarkConfig, watched_pairs
from hri_env.bench.video import record_episode, replay_differs, worst_runs
from hri_env.cell import load_cell
from hri_env.policies import load


class InfoLog(gym.Wrapper):
    """Keeps every step's info, as the env gave it."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.infos: list[dict[str, Any]] = []

    def step(self, action):
        result = self.env.step(action)
        self.infos.append(result[-1])
        return result


@pytest.fixture(scope="module")
def full_episode():
    """One cycle of the full-speed baseline on seed 0 (it violates: it never slows down)."""
    cell = load_cell()
    env = InfoLog(gym.make(DISCRETE_ENV_ID, disable_env_checker=True, cycles=1))
    policy = load("full", cell)
    watched = watched_pairs("full", cell)
    whole = run_episode(env, EpisodeRun(policy, 0, watched), 1, timeline_points=100_000)
    infos = env.infos
    env.infos = []
    thinned = run_episode(env, EpisodeRun(policy, 0, watched), 1, timeline_points=40)
    env.close()
    return whole, thinned, infos


def test_timeline_flags_are_the_env_info_of_every_step(full_episode):
    (record, timeline), _, infos = full_episode
    assert len(timeline) == len(infos) == record.steps
    violation = np.array([i["violation"] for i in infos])
    assert violation.any() and not violation.all()
    assert np.array_equal(timeline.violation, violation)
    assert np.array_equal(timeline.contacts, [i["contacts"] for i in infos])
    assert np.array_equal(timeline.unsafe_contacts, [i["unsafe_contacts"] for i in infos])
    # a violated step has a violated sample, so each span holds one violation event or more
    # (two events can fall in one span when a step has a clear sample between them)
    assert 1 <= len(timeline.violation_spans_s()) <= record.metrics["violations"]


def test_a_thinned_timeline_keeps_the_violation_spans(full_episode):
    (_, timeline), (_, thinned), _ = full_episode
    assert len(thinned) < len(timeline) / 3
    assert np.allclose(thinned.violation_spans_s(), timeline.violation_spans_s())
    kept = np.searchsorted(timeline.time_s, thinned.time_s)
    assert np.array_equal(timeline.time_s[kept], thinned.time_s)
    assert np.array_equal(timeline.violation[kept], thinned.violation)


def run(policy: str, seed: int, violation_time_s: float, unsafe: int) -> RunRecord:
    return RunRecord(
        policy, seed, {"violation_time_s": violation_time_s, "unsafe_contacts": unsafe}
    )


def test_worst_runs_by_violation_time_then_unsafe_contacts_then_lowest_seed():
    records = [
        run("full", 0, 1.0, 0),
        run("full", 1, 2.5, 0),
        run("full", 2, 2.5, 0),
        run("scenario4", 0, 0.0, 1),
        run("scenario4", 1, 0.0, 3),
        run("scenario4", 2, 0.2, 0),
        run("scenario5", 0, 0.0, 0),
        run("scenario5", 1, 0.0, 0),
    ]
    worst = worst_runs(records)
    assert list(worst) == ["full", "scenario4", "scenario5"]
    assert [worst[p].seed for p in worst] == [1, 2, 0]
    worst = worst_runs([r for r in records if r.seed != 2])
    assert worst["scenario4"].seed == 1  # no violation time: the unsafe contacts decide


def test_the_replayed_worst_episode_is_the_benchmarked_one(full_episode, tmp_path):
    (record, _), _, _ = full_episode
    config = BenchmarkConfig(policies=("full",), seeds=(0,), cycles=1)
    path = tmp_path / "worst_full.gif"
    replay = record_episode(config, "full", 0, path, size=(64, 48), stride=15)
    assert replay_differs(record, replay) == []
    assert replay.metrics == record.metrics
    with Image.open(path) as image:
        assert image.size == (64, 48)
        assert image.n_frames == -(-(record.steps + 1) // 15)
    other = RunRecord("full", 0, {**record.metrics, "violations": 99})
    assert replay_differs(other, replay) == [f"violations 99 != {record.metrics['violations']}"]
