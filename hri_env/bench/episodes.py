"""Run a policy's episodes to their end and keep each one's record and timeline.

One episode runs in a single env (:func:`run_episode`); a batch of them runs in the
cells of one native vector env (:func:`run_episodes`), each cell with its own copy of
its policy. Cell i of the vector env is the single env with the same seed, so a run
gives the same record (but its wall time) and timeline in either.
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, cast

import numpy as np
from numpy.typing import NDArray

from hri_env.bench.oracle import GroundTruthOracle
from hri_env.bench.records import RunRecord, Timeline
from hri_env.observation import Observation, closest_pair, pair_matrix
from hri_env.policies import Policy
from hri_env.policies.shield import ShieldedPolicy
from hri_env.robot.command import Regime, encode_action, stop_action

if TYPE_CHECKING:
    import gymnasium as gym

    from hri_env.envs.cell_env import IiwaCellEnv
    from hri_env.envs.vector_env import IiwaCellVectorEnv

DEFAULT_TIMELINE_POINTS = 1000
"""About how many steps a timeline keeps."""

STEP_INFO_KEYS: tuple[str, ...] = (
    "violation",
    "contacts",
    "unsafe_contacts",
    "head_contacts",
    "clamp_contacts",
    "robot_caused_unsafe_contacts",
    "binding_pair",
    "binding_separation_m",
    "binding_required_separation_m",
)
"""The judge's per-step ``info`` entries a timeline traces beside the distances."""

EPISODE_INFO_KEYS: tuple[str, ...] = ("episode_metrics", "episode")
"""Keys under which the env's final ``info`` may hold the judge's episode metrics."""


@dataclass(frozen=True)
class EpisodeRun:
    """One episode to run: a policy (reset here) on a seed.

    Attributes:
        policy: The policy; :func:`run_episodes` runs a copy of it.
        seed: Episode seed.
        watched: (12, 9) mask of the pairs whose closest distance the timeline traces.
        label: The name the run is recorded under (None: the policy's).
    """

    policy: Policy
    seed: int
    watched: NDArray[np.bool_]
    label: str | None = None


def decimate(
    regime: NDArray,
    distances: Sequence[NDArray[np.float64]],
    max_points: int,
    *,
    violation: NDArray[np.bool_] | None = None,
    contact: NDArray[np.bool_] | None = None,
) -> NDArray[np.intp]:
    """Indices of the steps a timeline keeps: about ``max_points`` of ``len(regime)``.

    Keeps evenly spaced steps, each block's minimum of every series in ``distances`` (so
    closest approaches survive), both sides of every regime change and of every change
    of ``violation``, and every step where ``contact`` is true (these two can add to
    ``max_points``).
    """
    n = len(regime)
    if n <= max_points:
        return np.arange(n)
    stride = math.ceil(n * (1 + len(distances)) / max_points)
    blocks = math.ceil(n / stride)
    keep = [np.arange(0, n, stride), np.array([n - 1])]
    for series in distances:
        padded = np.full(blocks * stride, np.inf)
        padded[:n] = np.where(np.isnan(series), np.inf, series)
        keep.append(np.argmin(padded.reshape(blocks, stride), axis=1) + np.arange(blocks) * stride)
    for flags in (regime, violation):
        if flags is not None:
            change = np.flatnonzero(np.diff(np.asarray(flags, dtype=np.int8)) != 0)
            keep += [change, change + 1]
    if contact is not None:
        keep.append(np.flatnonzero(contact))
    return np.unique(np.concatenate(keep))


class EpisodeTrace:
    """What one episode records step by step, and the record and timeline it makes.

    Args:
        run: The episode.
        cycles: The cycles the env was asked for (a run is complete when it did them all).
        timeline_points: About how many steps the timeline keeps.
    """

    def __init__(self, run: EpisodeRun, cycles: int, timeline_points: int) -> None:
        self.run = run
        self.cycles = cycles
        self.timeline_points = timeline_points
        self.start = time.perf_counter()
        self.distances: list[NDArray[np.float32]] = []
        self.visible: list[NDArray[np.bool_]] = []
        self.time_s: list[float] = []
        self.regime: list[Regime] = []
        self.observed: list[float] = []
        self.true_sep: list[float] = []
        self.speed: list[float] = []
        self.flags: dict[str, list] = {key: [] for key in STEP_INFO_KEYS}

    def observe(self, obs: Observation) -> None:
        """Keep the observation the policy decides the next step on."""
        self.distances.append(pair_matrix(obs["distances_m"]).astype(np.float32))
        self.visible.append(np.array(obs["visible"], dtype=bool))

    def stepped(self, info: Mapping[str, Any]) -> None:
        """Keep a step's info."""
        self.time_s.append(info["time_s"])
        self.regime.append(Regime.parse(info["regime"]))
        self.observed.append(info["min_observed_pair_distance_m"])
        self.true_sep.append(info["min_true_separation_m"])
        self.speed.append(info["speed_fraction"])
        for key, values in self.flags.items():
            values.append(info[key])

    def finish(
        self, policy: Policy, info: Mapping[str, Any], terminated: bool, truncated: bool
    ) -> tuple[RunRecord, Timeline]:
        """The run's record and timeline, from its last info and how it ended.

        Raises:
            KeyError: If the final info lacks the episode metrics.
        """
        wall_time_s = time.perf_counter() - self.start
        metrics = episode_metrics(info)
        if isinstance(policy, ShieldedPolicy):
            metrics.update(policy.counts())
        if isinstance(policy, GroundTruthOracle):
            metrics.update(policy.counts_dict())
        completed = bool(terminated and not truncated and metrics.get("cycles", 0) >= self.cycles)
        name = policy.name if self.run.label is None else self.run.label
        record = RunRecord(name, self.run.seed, metrics, completed, len(self.time_s), wall_time_s)
        return record, self._timeline(name)

    def _timeline(self, name: str) -> Timeline:
        distances, visible = np.array(self.distances), np.array(self.visible)
        closest, human, robot = closest_pair(distances, visible, self.run.watched)
        closest[~np.isfinite(closest)] = np.nan
        regimes = np.array(self.regime, dtype=np.int8)
        observed_m = np.array(self.observed, dtype=np.float64)
        observed_m[~np.isfinite(observed_m)] = np.nan
        true_m = np.array(self.true_sep, dtype=np.float64)
        flags = self.flags
        violation = np.array(flags["violation"], dtype=bool)
        counts = {
            key: np.array(flags[key], dtype=np.int16)
            for key in ("contacts", "unsafe_contacts", "head_contacts", "clamp_contacts")
        }
        robot_caused = np.array(flags["robot_caused_unsafe_contacts"], dtype=np.int16)
        binding_m = np.array(flags["binding_separation_m"], dtype=np.float64)
        required_m = np.array(flags["binding_required_separation_m"], dtype=np.float64)
        keep = decimate(
            regimes,
            [closest, true_m, binding_m - required_m],
            self.timeline_points,
            violation=violation,
            contact=counts["contacts"] > 0,
        )
        pairs = flags["binding_pair"]
        return Timeline(
            policy=name,
            seed=self.run.seed,
            time_s=np.array(self.time_s, dtype=np.float64)[keep],
            regime=regimes[keep],
            distance_m=closest[keep],
            human_index=human.astype(np.int8)[keep],
            robot_index=robot.astype(np.int8)[keep],
            observed_min_m=observed_m[keep],
            true_separation_m=true_m[keep],
            speed_fraction=np.array(self.speed, dtype=np.float64)[keep],
            violation=violation[keep],
            contacts=counts["contacts"][keep],
            unsafe_contacts=counts["unsafe_contacts"][keep],
            binding_pair=[pairs[k] for k in keep],
            binding_separation_m=binding_m[keep],
            binding_required_m=required_m[keep],
            head_contacts=counts["head_contacts"][keep],
            clamp_contacts=counts["clamp_contacts"][keep],
            robot_caused_contacts=robot_caused[keep],
        )


def episode_metrics(info: Mapping[str, Any]) -> dict[str, Any]:
    """The judge's episode metrics in an env's final ``info``.

    Raises:
        KeyError: If there are none (under any of :data:`EPISODE_INFO_KEYS`).
    """
    for key in EPISODE_INFO_KEYS:
        if key in info:
            return dict(info[key])
    raise KeyError(
        f"the env's final info has no episode metrics (looked for {', '.join(EPISODE_INFO_KEYS)})"
    )


def run_episode(
    env: gym.Env,
    run: EpisodeRun,
    cycles: int,
    timeline_points: int = DEFAULT_TIMELINE_POINTS,
) -> tuple[RunRecord, Timeline]:
    """Run one episode of ``run.policy`` itself in ``env`` to its end.

    Args:
        env: An env of the policy's action kind (reset here with the run's seed).
        run: The episode.
        cycles: The cycles the env was asked for.
        timeline_points: About how many steps the timeline keeps.

    Raises:
        KeyError: If the env's final info lacks the episode metrics.
        TypeError: If the policy's command does not fit the env.
    """
    policy = run.policy
    kind = cast("IiwaCellEnv", env.unwrapped).action_kind
    if isinstance(policy, GroundTruthOracle):
        policy.bind(env)
    trace = EpisodeTrace(run, cycles, timeline_points)
    policy.reset(run.seed)
    obs, info = env.reset(seed=run.seed)
    terminated = truncated = False
    while not (terminated or truncated):
        trace.observe(obs)
        obs, _, terminated, truncated, info = env.step(encode_action(kind, policy.act(obs)))
        trace.stepped(info)
    return trace.finish(policy, info, terminated, truncated)


RunOutcome = tuple[RunRecord, Timeline] | BaseException
"""A batched run's record and timeline, or the exception its policy raised."""


def run_episodes(
    envs: IiwaCellVectorEnv,
    runs: Sequence[EpisodeRun],
    cycles: int,
    timeline_points: int = DEFAULT_TIMELINE_POINTS,
    on_done: Callable[[int, RunOutcome], None] | None = None,
) -> list[RunOutcome]:
    """Run the episodes of ``runs`` together, run k in cell k of ``envs``, to their ends.

    Each cell runs a deep copy of its run's policy, reset with its seed; a cell whose
    episode ended waits (the vector env's disabled autoreset) until the longest is done.
    A policy that raises (in its reset or a decision) fails its own run only: its cell is
    stopped from then on.

    Args:
        envs: A vector env of ``len(runs)`` cells in ``autoreset_mode="Disabled"``, of
            the policies' action kind.
        runs: The episodes.
        cycles: The cycles the env was asked for.
        timeline_points: About how many steps each timeline keeps.
        on_done: Called with each run's index and outcome as it ends.

    Raises:
        ValueError: On a vector env of another size or autoreset mode.
    """
    from gymnasium.vector import AutoresetMode

    if envs.num_envs != len(runs) or envs.autoreset_mode is not AutoresetMode.DISABLED:
        raise ValueError(
            f"run_episodes needs a vector env of {len(runs)} cells with disabled autoreset, "
            f"got {envs.num_envs} cells in mode {envs.autoreset_mode.value!r}"
        )
    kind = envs.envs[0].action_kind
    policies = [copy.deepcopy(run.policy) for run in runs]
    for policy, cell in zip(policies, envs.envs, strict=True):
        if isinstance(policy, GroundTruthOracle):
            policy.bind(cell)
    traces = [EpisodeTrace(run, cycles, timeline_points) for run in runs]
    outcomes: list[RunOutcome | None] = [None] * len(runs)

    def fail(k: int, error: BaseException) -> None:
        outcomes[k] = error
        if on_done is not None:
            on_done(k, error)

    for k, (policy, run) in enumerate(zip(policies, runs, strict=True)):
        try:
            policy.reset(run.seed)
        except Exception as error:
            fail(k, error)
    obs, _ = envs.reset(seed=[run.seed for run in runs])
    stop = stop_action(kind)
    actions = np.array([stop] * len(runs))
    while any(outcome is None for outcome in outcomes):
        for k, (policy, trace) in enumerate(zip(policies, traces, strict=True)):
            if outcomes[k] is not None:
                continue
            row = {key: value[k] for key, value in obs.items()}
            trace.observe(row)
            try:
                actions[k] = encode_action(kind, policy.act(row))
            except Exception as error:
                actions[k] = stop
                fail(k, error)
        obs, _, terminated, truncated, _ = envs.step(actions)
        for k, info in enumerate(envs.cell_infos):
            if info is None or outcomes[k] is not None:
                continue
            traces[k].stepped(info)
            if terminated[k] or truncated[k]:
                outcome = traces[k].finish(policies[k], info, terminated[k], truncated[k])
                outcomes[k] = outcome
                if on_done is not None:
                    on_done(k, outcome)
    return cast("list[RunOutcome]", outcomes)


__all__ = [
    "DEFAULT_TIMELINE_POINTS",
    "STEP_INFO_KEYS",
    "EpisodeRun",
    "EpisodeTrace",
    "decimate",
    "episode_metrics",
    "run_episode",
    "run_episodes",
]
