"""Train one config with several seeds, each into its own folder: in turn, or on Ray.

``hri-env train CONFIG --seeds 0-4 [--backend ray [--address ADDR]]`` writes
``OUT/seed_<N>/`` per seed, each a whole :class:`~hri_env.training.trainer.Trainer` run
(model, best model, evaluations, checkpoints, TensorBoard logs) of the config with
``seed = N``. On Ray every seed is one task of one CPU, so a machine or a cluster trains
as many seeds side by side as it has CPUs; a seed that fails leaves the others running.
"""

from __future__ import annotations

import os
import sys
import traceback
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from tqdm import tqdm

from hri_env.training.config import TrainConfig
from hri_env.training.trainer import Trainer, TrainResult

BACKENDS: tuple[str, ...] = ("process", "ray")
"""Where the seeds train: one after another in this process, or side by side on Ray."""


@dataclass(frozen=True)
class SeedRun:
    """What one seed's training gave.

    Attributes:
        seed: The training seed.
        out: Its run folder.
        result: The training result; None when it failed.
        error: The formatted traceback of a failure, else None.
    """

    seed: int
    out: Path
    result: TrainResult | None = None
    error: str | None = None


def seed_folder(out: Path, seed: int) -> Path:
    """The run folder of ``seed`` under ``out``."""
    return Path(out) / f"seed_{seed}"


def train_seed(
    config: TrainConfig, seed: int, out: Path, timesteps: int | None, resume: bool
) -> SeedRun:
    """Train ``config`` with ``seed`` into ``seed_folder(out, seed)``; a failure is returned."""
    folder = seed_folder(out, seed)
    try:
        trainer = Trainer(replace(config, seed=seed), folder, progress=False)
        return SeedRun(seed, folder, result=trainer.run(timesteps, resume=resume))
    except Exception:
        return SeedRun(seed, folder, error=traceback.format_exc())


def train_seeds(
    config: TrainConfig,
    seeds: Sequence[int],
    out: Path,
    *,
    timesteps: int | None = None,
    resume: bool = False,
    backend: str = "process",
    address: str | None = None,
    progress: bool = True,
) -> list[SeedRun]:
    """Train every seed of ``seeds``; the runs in the order of ``seeds``.

    In this process, a seed that Ctrl-C interrupted (saved at that step) is the last.

    Args:
        config: The training config (its own ``seed`` is replaced).
        seeds: Distinct training seeds.
        out: The folder of the seed folders.
        timesteps: Steps per seed (the config's when None).
        resume: Continue each seed from its latest checkpoint.
        backend: One of :data:`BACKENDS`.
        address: With ``ray``: a running cluster (None: a local Ray on 127.0.0.1 with one
            CPU per seed, at most this machine's).
        progress: A tqdm bar over seeds on stderr.

    Raises:
        ValueError: For an unknown backend or repeated seeds.
        ImportError: For ``ray`` without the ``[ray]`` extra.
    """
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend '{backend}'; choose one of {', '.join(BACKENDS)}")
    if not seeds or len(set(seeds)) != len(seeds):
        raise ValueError(f"seeds must be a non-empty list of distinct integers, got {seeds}")
    bar = tqdm(total=len(seeds), desc="train", unit="seed", file=sys.stderr, disable=not progress)
    runs: dict[int, SeedRun] = {}

    def done(run: SeedRun) -> None:
        runs[run.seed] = run
        bar.set_postfix_str(f"seed {run.seed}{' FAILED' if run.error else ''}")
        bar.update()

    try:
        if backend == "process":
            for seed in seeds:
                run = train_seed(config, seed, out, timesteps, resume)
                done(run)
                if run.result is not None and run.result.interrupted:
                    break  # Ctrl-C: the seeds after it are not started
        else:
            _train_on_ray(config, seeds, out, timesteps, resume, address, done)
    finally:
        bar.close()
    return [runs[seed] for seed in seeds if seed in runs]


def _train_on_ray(
    config: TrainConfig,
    seeds: Sequence[int],
    out: Path,
    timesteps: int | None,
    resume: bool,
    address: str | None,
    done: Any,
) -> None:
    from hri_env.bench.ray_backend import ray_session

    num_cpus = None if address else min(len(seeds), os.cpu_count() or 1)
    with ray_session(address, num_cpus) as ray:
        task = ray.remote(num_cpus=1)(train_seed)
        pending = {
            task.remote(config, seed, Path(out).resolve(), timesteps, resume): seed
            for seed in seeds
        }
        while pending:
            (ref,), _ = ray.wait(list(pending), num_returns=1)
            seed = pending.pop(ref)
            try:
                done(ray.get(ref))
            except ray.exceptions.RayError as exc:
                done(SeedRun(seed, seed_folder(out, seed), error=f"Ray task failed: {exc}"))
