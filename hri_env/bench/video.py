"""The worst episode of each policy, run again and written as a video.

A benchmark run is deterministic (the same seed gives the same episode, bit for bit),
so the episode worth watching is chosen from the records (:func:`worst_runs`) and run
again in a fresh env with a recorder wrapped around it (:func:`record_episode`), through
the same :func:`~hri_env.bench.episodes.run_episode` as the benchmark. Rendering costs, so
the benchmark does this only when asked (``--videos``).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING, Any, SupportsFloat, cast

import gymnasium as gym

from hri_env.bench.episodes import EpisodeRun, run_episode
from hri_env.bench.records import RunRecord
from hri_env.bench.runner import BenchmarkConfig, env_id_for, load_bench_policy, watched_pairs
from hri_env.cell import load_cell
from hri_env.sim.video import DEFAULT_SIZE, DEFAULT_STRIDE, EpisodeVideo, FrameOverlay

if TYPE_CHECKING:
    from hri_env.envs.cell_env import IiwaCellEnv

REPLAY_KEYS: tuple[str, ...] = ("task_time_s", "violation_time_s", "violations", "contacts")
"""Metrics the replayed episode must reproduce exactly."""


def badness(record: RunRecord) -> tuple[float, float]:
    """How bad a run was: (violation time in s, unsafe contacts); larger is worse."""
    metrics = record.metrics
    return float(metrics.get("violation_time_s", 0.0)), float(metrics.get("unsafe_contacts", 0))


def worst_runs(records: Iterable[RunRecord]) -> dict[str, RunRecord]:
    """Per policy (in first-seen order) its worst run.

    Worst is the most violation time, then the most unsafe contacts; on a tie the lowest
    seed.
    """
    worst: dict[str, RunRecord] = {}
    for record in records:
        best = worst.get(record.policy)
        if best is None or (badness(record), -record.seed) > (badness(best), -best.seed):
            worst[record.policy] = record
    return worst


class VideoRecorder(gym.Wrapper):
    """Offers every frame of the wrapped cell env to an :class:`EpisodeVideo`.

    The overlay shows what the env reports in ``info`` (regime, the judge's violation,
    contacts and unsafe contacts); the frame is the env's last one.
    """

    def __init__(self, env: gym.Env, video: EpisodeVideo) -> None:
        super().__init__(env)
        self.video = video

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        """Reset the env and offer its first frame."""
        obs, info = self.env.reset(**kwargs)
        self._offer(info)
        return obs, info

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """Step the env and offer the frame."""
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._offer(info)
        return obs, reward, terminated, truncated, info

    def _offer(self, info: dict[str, Any]) -> None:
        env = _cell_env(self.env)
        frame = env.last_frame
        overlay = FrameOverlay.of(
            frame,
            info["regime"],
            violation=info["violation"],
            contacts=info["contacts"],
            unsafe_contacts=info["unsafe_contacts"],
        )
        self.video.add(frame, env.human_capsules(frame), overlay)


def _cell_env(env: gym.Env) -> IiwaCellEnv:
    """The cell env under ``env``'s wrappers (what the benchmark's env ids make)."""
    return cast("IiwaCellEnv", env.unwrapped)


def record_episode(
    config: BenchmarkConfig,
    policy_arg: str,
    seed: int,
    path: str | Path,
    *,
    size: tuple[int, int] = DEFAULT_SIZE,
    stride: int = DEFAULT_STRIDE,
) -> RunRecord:
    """Run ``policy_arg`` on ``seed`` as the benchmark does and write the episode as a video.

    Args:
        config: The benchmark's config (cell, cycles, operator, sensor).
        policy_arg: The policy as given to the benchmark.
        seed: The episode's seed.
        path: The video file (``.gif`` or ``.mp4``).
        size: Frame (width, height) in pixels.
        stride: Render every ``stride``-th frame.

    Returns:
        The replayed run's record (compare it with the benchmark's: :func:`replay_differs`).
    """
    cell = load_cell(config.cell)
    policy = load_bench_policy(policy_arg, config.shield, cell)
    env_id = env_id_for(policy)
    env = gym.make(env_id, disable_env_checker=True, **config.env_kwargs())
    video = EpisodeVideo(cell, size=size, stride=stride, frame_rate_hz=_cell_env(env).frame_rate_hz)
    try:
        record, _ = run_episode(
            VideoRecorder(env, video),
            EpisodeRun(policy, seed, watched_pairs(policy_arg, cell)),
            config.cycles,
        )
        video.save(path)
    finally:
        video.close()
        env.close()
    return record


def replay_differs(original: RunRecord, replay: RunRecord) -> list[str]:
    """The :data:`REPLAY_KEYS` whose values differ between a run and its replay."""
    differ = []
    for key in REPLAY_KEYS:
        a, b = original.metrics.get(key), replay.metrics.get(key)
        if a != b and not (isinstance(a, float) and isinstance(b, float) and math.isclose(a, b)):
            differ.append(f"{key} {a} != {b}")
    return differ
