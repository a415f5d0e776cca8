"""Training callbacks: the Lagrange multiplier, evaluation with the benchmark's runner, checkpoints.

Each is a stable-baselines3 ``BaseCallback``; this module imports stable-baselines3, so
only :mod:`hri_env.training.trainer` imports it (inside ``hri-env train``).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from hri_env.bench.episodes import EpisodeRun, run_episode
from hri_env.envs.wrappers import dual_ascent
from hri_env.fileio import atomic_write
from hri_env.policies.base import Policy
from hri_env.policies.constant import ConstantPolicy
from hri_env.robot.command import Regime


class LagrangianCallback(BaseCallback):
    """Dual ascent on the multiplier of :class:`~hri_env.envs.wrappers.LagrangianPenalty`.

    Sums ``info["cost"]`` per env over each episode; at the end of each rollout in which
    episodes finished, ``lambda <- max(0, lambda + lr * (mean episode cost - budget))``
    and the new value goes to every env (``env_method("set_multiplier")``).

    Args:
        budget: The cost per episode to steer toward.
        lr: Dual ascent step.
        multiplier: The starting value.
    """

    def __init__(self, budget: float, lr: float, multiplier: float = 0.0) -> None:
        super().__init__()
        self.budget = budget
        self.lr = lr
        self.multiplier = multiplier
        self._running: np.ndarray | None = None
        self._finished: list[float] = []

    def _on_training_start(self) -> None:
        self._running = np.zeros(self.training_env.num_envs)
        self.training_env.env_method("set_multiplier", self.multiplier)

    def _on_step(self) -> bool:
        assert self._running is not None
        for i, (info, done) in enumerate(
            zip(self.locals["infos"], self.locals["dones"], strict=True)
        ):
            self._running[i] += float(info.get("cost", 0.0))
            if done:
                self._finished.append(float(self._running[i]))
                self._running[i] = 0.0
        return True

    def _on_rollout_end(self) -> None:
        if not self._finished:
            return
        episode_cost = float(np.mean(self._finished))
        self.multiplier = dual_ascent(self.multiplier, episode_cost, self.budget, self.lr)
        self._finished.clear()
        self.training_env.env_method("set_multiplier", self.multiplier)
        self.logger.record("cost/episode_cost", episode_cost)
        self.logger.record("cost/multiplier", self.multiplier)


class ShieldCallback(BaseCallback):
    """Logs the share of training steps whose action the shield overrode, per rollout.

    Reads ``info["shield_intervened"]``
    (:class:`~hri_env.envs.wrappers.ShieldAction`) as ``shield/intervention_share``.
    """

    def __init__(self) -> None:
        super().__init__()
        self.steps = 0
        self.interventions = 0

    def _on_step(self) -> bool:
        for info in self.locals["infos"]:
            self.steps += 1
            self.interventions += bool(info.get("shield_intervened", False))
        return True

    def _on_rollout_end(self) -> None:
        if self.steps:
            self.logger.record("shield/intervention_share", self.interventions / self.steps)
        self.steps = self.interventions = 0


def safety_key(summary: dict[str, float]) -> tuple[float, float, float]:
    """Safety-first order of evaluations: fewest unsafe contacts, least violation, fastest.

    Example:
        >>> runs = [
        ...     {"unsafe_contacts": 0, "violation_time_s": 2.0, "task_time_over_full": 1.1},
        ...     {"unsafe_contacts": 1, "violation_time_s": 0.0, "task_time_over_full": 1.0},
        ...     {"unsafe_contacts": 0, "violation_time_s": 0.5, "task_time_over_full": 1.9},
        ... ]
        >>> [runs.index(r) for r in sorted(runs, key=safety_key)]
        [2, 0, 1]
    """
    return (
        summary["unsafe_contacts"],
        summary["violation_time_s"],
        summary["task_time_over_full"],
    )


SHIELD_SHARE = "shield_intervention_share"
"""The evaluation's (and the benchmark's) share of decisions the shield overrode."""


def evaluate(
    env: Any, policy: Policy, seeds: tuple[int, ...], cycles: int, full_time_s: dict[int, float]
) -> dict[str, float]:
    """Run ``policy`` on each seed with the benchmark's episode runner; the judge's means.

    Under a shield (:class:`~hri_env.envs.wrappers.ShieldAction` around ``env``, or a
    shielded policy) the mean ``shield_intervention_share`` too.

    Args:
        env: The evaluation env (of the policy's action kind).
        policy: The policy.
        seeds: Held-out seeds.
        cycles: Task cycles the env was built with.
        full_time_s: Per seed, the full-speed task time (for ``task_time_over_full``).
    """
    watched = np.ones((12, 9), dtype=bool)
    rows = []
    shielded = []
    for seed in seeds:
        record, _ = run_episode(env, EpisodeRun(policy, seed, watched), cycles, timeline_points=10)
        m = record.metrics
        rows.append(
            (
                m["task_time_s"],
                m["task_time_s"] / full_time_s[seed],
                m["violation_time_s"],
                m["unsafe_contacts"],
                m["cost"],
                float(record.completed),
            )
        )
        if SHIELD_SHARE in m:
            shielded.append(m[SHIELD_SHARE])
    means = np.mean(np.array(rows, dtype=np.float64), axis=0)
    keys = (
        "task_time_s",
        "task_time_over_full",
        "violation_time_s",
        "unsafe_contacts",
        "cost",
        "completed",
    )
    summary = dict(zip(keys, (float(v) for v in means), strict=True))
    if shielded:
        summary[SHIELD_SHARE] = float(np.mean(shielded))
    return summary


def full_speed_times(env: Any, seeds: tuple[int, ...], cycles: int) -> dict[int, float]:
    """The full-speed task time of each seed in ``env`` (the ``x full`` baseline)."""
    full = ConstantPolicy(Regime.FULL, name="full")
    watched = np.ones((12, 9), dtype=bool)
    records = {
        seed: run_episode(env, EpisodeRun(full, seed, watched), cycles, timeline_points=10)[0]
        for seed in seeds
    }
    return {seed: record.metrics["task_time_s"] for seed, record in records.items()}


class EvaluationCallback(BaseCallback):
    """Every N steps: evaluate on held-out seeds, log, and keep the best model safety-first.

    Args:
        every_steps: Steps between evaluations (0: only :meth:`evaluate_now` calls).
        make_env: Builds the evaluation env.
        make_full_env: Builds the env of the full-speed baseline (the discrete env).
        make_policy: Turns the model in training into a :class:`Policy`.
        seeds: Held-out seeds.
        cycles: Task cycles of an evaluation episode.
        save_best: Called with the new best evaluation to save the model.
        history_path: ``evaluations.json``, rewritten after each evaluation.
        history: Earlier evaluations (a resumed run).
        best_key: Orders evaluations, the smallest best (default :func:`safety_key`).
        final_steps: The step at which learning ends: from there on the trainer's last
            evaluation (after the last update) is the one, none is made inside learn.
    """

    def __init__(
        self,
        every_steps: int,
        make_env: Callable[[], Any],
        make_full_env: Callable[[], Any],
        make_policy: Callable[[], Policy],
        seeds: tuple[int, ...],
        cycles: int,
        save_best: Callable[[dict[str, float]], object],
        history_path: Path,
        history: list[dict[str, Any]] | None = None,
        best_key: Callable[[dict[str, Any]], tuple[float, ...]] = safety_key,
        final_steps: int | None = None,
    ) -> None:
        super().__init__()
        self.every_steps = every_steps
        self.final_steps = final_steps
        self._best_key = best_key
        self._make_env = make_env
        self._make_full_env = make_full_env
        self._make_policy = make_policy
        self.seeds = seeds
        self.cycles = cycles
        self._save_best = save_best
        self.history_path = history_path
        self.history = list(history or [])
        best = [h for h in self.history if h.get("best")]
        self.best: dict[str, Any] | None = best[-1] if best else None
        self._env: Any = None
        self._full: dict[int, float] = {}
        self._last = self.history[-1]["timesteps"] if self.history else 0

    def _on_step(self) -> bool:
        due = self.every_steps and self.num_timesteps - self._last >= self.every_steps
        if due and (self.final_steps is None or self.num_timesteps < self.final_steps):
            self.evaluate_now()
        return True

    def judged(self, timesteps: int) -> bool:
        """Whether the latest evaluation was at ``timesteps``."""
        return bool(self.history) and self.history[-1]["timesteps"] == timesteps

    def evaluate_now(self) -> dict[str, Any]:
        """Evaluate the current model, record it, save it when it is the best so far."""
        if self._env is None:
            self._env = self._make_env()
            full_env = self._make_full_env()
            try:
                self._full = full_speed_times(full_env, self.seeds, self.cycles)
            finally:
                full_env.close()
        self._last = self.num_timesteps
        summary: dict[str, Any] = {
            "timesteps": int(self.num_timesteps),
            **evaluate(self._env, self._make_policy(), self.seeds, self.cycles, self._full),
        }
        is_best = self.best is None or self._best_key(summary) < self._best_key(self.best)
        summary["best"] = is_best
        if is_best:
            self.best = summary
            self._save_best(summary)
        self.history.append(summary)
        for key in ("task_time_over_full", "violation_time_s", "unsafe_contacts", "cost"):
            self.logger.record(f"eval/{key}", summary[key])
        if SHIELD_SHARE in summary:
            self.logger.record(f"eval/{SHIELD_SHARE}", summary[SHIELD_SHARE])
        atomic_write(self.history_path, json.dumps(self.history, indent=2) + "\n")
        return summary

    def _on_training_end(self) -> None:
        if self._env is not None:
            self._env.close()
            self._env = None


class CheckpointCallback(BaseCallback):
    """Every N steps, save a checkpoint through ``save(timesteps)``."""

    def __init__(self, every_steps: int, save: Callable[[int], None]) -> None:
        super().__init__()
        self.every_steps = every_steps
        self._save = save
        self._last = 0

    def _on_training_start(self) -> None:
        self._last = self.num_timesteps

    def _on_step(self) -> bool:
        if self.every_steps and self.num_timesteps - self._last >= self.every_steps:
            self._last = self.num_timesteps
            self._save(self.num_timesteps)
        return True


class WallClockLimit(BaseCallback):
    """Stop learning once ``limit_s`` wall-clock seconds have passed since training began.

    SB3 ends ``learn`` when a callback's step returns False; the trainer then evaluates and
    saves as after a full run (a time budget on a shared machine, not a step count).
    """

    def __init__(self, limit_s: float) -> None:
        super().__init__()
        self.limit_s = limit_s
        self._start = 0.0
        self.stopped = False

    def _on_training_start(self) -> None:
        self._start = time.perf_counter()

    def _on_step(self) -> bool:
        self.stopped = time.perf_counter() - self._start >= self.limit_s
        return not self.stopped
