"""Training throughput: env steps per second of PPO with 1 and 2 envs, and the bare env.

Usage: .venv/bin/python benchmarks/train_throughput.py [--steps N] [--repeats R]

Interleaved repeats in this process; prints medians and ratios to the bare env stepped
with random actions in this process (the baseline). docs/performance.md has the figures.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import gymnasium as gym

import hri_env  # registers the envs
from hri_env.training.config import load_train_config
from hri_env.training.trainer import Trainer

CONFIG = Path(__file__).parent.parent / "configs" / "ppo_discrete.toml"


def bare_env(steps: int) -> float:
    env = gym.make(hri_env.ENV_IDS[0], cycles=2, disable_env_checker=True)
    env.reset(seed=0)
    env.action_space.seed(0)
    start = time.perf_counter()
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            env.reset()
    rate = steps / (time.perf_counter() - start)
    env.close()
    return rate


def ppo(steps: int, n_envs: int) -> float:
    overrides = [
        f"n_envs={n_envs}",
        f"vec_env={'subproc' if n_envs > 1 else 'dummy'}",
        f"hyperparameters.n_steps={512 // n_envs}",
        "hyperparameters.batch_size=128",
        "checkpoint_every_steps=0",
        "evaluation.every_steps=0",
        "evaluation.seeds=[1]",
        "evaluation.cycles=1",
    ]
    config = load_train_config(CONFIG, overrides)
    with tempfile.TemporaryDirectory() as out:
        return Trainer(config, Path(out), progress=False).run(steps).steps_per_s


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--steps", type=int, default=2048)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    rates: dict[str, list[float]] = {"bare env": [], "PPO, 1 env": [], "PPO, 2 subproc envs": []}
    for _ in range(args.repeats):
        rates["bare env"].append(bare_env(args.steps))
        rates["PPO, 1 env"].append(ppo(args.steps, 1))
        rates["PPO, 2 subproc envs"].append(ppo(args.steps, 2))
    base = statistics.median(rates["bare env"])
    for name, values in rates.items():
        median = statistics.median(values)
        runs = [round(v) for v in values]
        print(f"{name:22s} {median:7.0f} steps/s  x{median / base:.2f}  {runs}")


if __name__ == "__main__":
    main()
