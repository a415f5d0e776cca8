"""Training throughput: env steps per second of PPO over SB3's and the native vector envs.

Usage: .venv/bin/python benchmarks/train_throughput.py [--steps N] [--repeats R]
    [--config configs/ppo_discrete.toml] [--native 2,16]

PPO through ``hri-env train``'s ``Trainer`` over 1 in-process env (``dummy``), 2
subprocess envs (``subproc``) and the native vector env with each N of ``--native``
cells, the rollout 512 steps in all (n_steps = 512 / n_envs), no evaluation or
checkpoint in the timed ``learn``. Interleaved repeats in this process; prints medians
and ratios to the bare env stepped with random actions in this process (the baseline).
docs/performance.md has the figures.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import gymnasium as gym
from tqdm import tqdm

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


def ppo(config_path: Path, steps: int, n_envs: int, vec_env: str) -> float:
    overrides = [
        f"n_envs={n_envs}",
        f"vec_env={vec_env}",
        f"hyperparameters.n_steps={512 // n_envs}",
        "hyperparameters.batch_size=128",
        "checkpoint_every_steps=0",
        "evaluation.every_steps=0",
        "evaluation.seeds=[1]",
        "evaluation.cycles=1",
    ]
    config = load_train_config(config_path, overrides)
    with tempfile.TemporaryDirectory() as out:
        return Trainer(config, Path(out), progress=False).run(steps).steps_per_s


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--steps", type=int, default=2048)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--config", type=Path, default=CONFIG)
    parser.add_argument("--native", default="2,16", help="cell counts of the native vector env")
    args = parser.parse_args()
    variants = {"PPO, 1 env": (1, "dummy"), "PPO, 2 subproc envs": (2, "subproc")}
    for n in (int(n) for n in args.native.split(",") if n):
        variants[f"PPO, native {n} cells"] = (n, "native")
    rates: dict[str, list[float]] = {"bare env": [], **{name: [] for name in variants}}
    for _ in tqdm(range(args.repeats), desc="repeats", file=sys.stderr):
        rates["bare env"].append(bare_env(args.steps))
        for name, (n_envs, vec_env) in variants.items():
            rates[name].append(ppo(args.config, args.steps, n_envs, vec_env))
    base = statistics.median(rates["bare env"])
    for name, values in rates.items():
        median = statistics.median(values)
        runs = [round(v) for v in values]
        print(f"{name:26s} {median:7.0f} steps/s  x{median / base:.2f}  {runs}")


if __name__ == "__main__":
    main()
