"""Train a speed-modulation policy with stable-baselines3 from a :class:`TrainConfig`.

What a run writes into its folder (``docs/training.md``):

- ``model.zip``: the final model, its metadata inside (``hri_env_metadata.json``: env,
  cell, observation keys and ``VecNormalize`` statistics, action type, the config, the
  shield with its policy file);
- ``best_model.zip``: the best evaluation so far in safety-first order;
- ``evaluations.json``: every evaluation (the judge's metrics on the held-out seeds);
- ``checkpoints/step_N.zip`` (+ ``_vecnormalize.pkl``), ``checkpoints/latest.json`` (what
  ``--resume`` continues from: steps, Lagrange multiplier) and, for SAC and DQN,
  ``checkpoints/replay_buffer.pkl`` (the newest checkpoint's);
- ``tb/``: TensorBoard logs; ``config.json``: the configuration as run.
"""

from __future__ import annotations

import contextlib
import functools
import inspect
import json
import os
import signal
import time
import warnings
from collections.abc import Callable, Iterator
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import gymnasium as gym
import stable_baselines3 as sb3
from stable_baselines3.common.callbacks import CallbackList
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecMonitor, VecNormalize

from hri_env import ENV_IDS
from hri_env.cell import load_cell
from hri_env.config import ConfigError
from hri_env.envs.wrappers import (
    ContinuingTask,
    CostShaping,
    LagrangianPenalty,
    OperatorMix,
    ShieldAction,
)
from hri_env.fileio import atomic_write
from hri_env.model_file import ModelMetadata, ObservationNormalization, save_with_metadata
from hri_env.policies import Policy
from hri_env.policies.loading import load, shield_record
from hri_env.policies.sb3 import SB3Policy
from hri_env.training.callbacks import (
    CheckpointCallback,
    EvaluationCallback,
    LagrangianCallback,
    ShieldCallback,
    WallClockLimit,
    safety_key,
)
from hri_env.training.config import NO_SHIELD, TrainConfig
from hri_env.training.sb3_vec_env import SB3VectorEnv

if TYPE_CHECKING:
    from hri_env.envs.cell_env import IiwaCellEnv
    from hri_env.envs.vector_env import IiwaCellVectorEnv

POLICY = "MultiInputPolicy"
"""The SB3 policy class: the observation is a Dict."""

REPLAY_BUFFER = "replay_buffer.pkl"
"""The off-policy replay buffer of the newest checkpoint, in ``checkpoints/``."""


@dataclass(frozen=True)
class TrainResult:
    """What a training run produced.

    Attributes:
        model_path: The final model.
        best_path: The best model by the safety-first order (None without evaluations).
        evaluations: Every evaluation, in order.
        timesteps: Environment steps trained in all (a resumed run counts the earlier ones).
        steps_per_s: Environment steps per wall-clock second of this run's ``learn``.
        learn_wall_s: Wall-clock seconds of this run's ``learn``.
        interrupted: Whether Ctrl-C ended the run: the model and a checkpoint were saved
            at that step, without a last evaluation.
    """

    model_path: Path
    best_path: Path | None
    evaluations: list[dict[str, Any]]
    timesteps: int
    steps_per_s: float
    learn_wall_s: float = float("nan")
    interrupted: bool = False


def single_torch_thread() -> None:
    """Run torch on one thread in this process.

    The networks here are small MLPs on batches of a few observations: a thread pool
    gains nothing, and on a busy machine its threads wait for each other (measured: 13
    env steps/s with torch's default 2 threads under load, most samples in
    ``Linear.forward``).
    """
    import torch

    torch.set_num_threads(1)


def build_env(
    config: TrainConfig, operator: str | None = None, *, shielded: bool = True
) -> gym.Env:
    """One training env: the operator mix, the shield and the cost handling of ``config``.

    Args:
        config: The training config.
        operator: A single operator instead of the config's mix (evaluation: no
            continuing task, no cost handling).
        shielded: Apply the config's shield (:class:`ShieldAction`); False for the
            full-speed baseline.
    """
    operators = (operator,) if operator else config.operators
    env = gym.make(config.env_id, disable_env_checker=True, **config.env_kwargs(operators[0]))
    return wrap_cell(config, env, operators, training=operator is None, shielded=shielded)


def wrap_cell(
    config: TrainConfig,
    env: gym.Env,
    operators: tuple[str, ...],
    *,
    training: bool = True,
    shielded: bool = True,
) -> gym.Env:
    """``env`` (built with ``operators[0]``) in the wrappers of ``config``.

    Args:
        config: The training config.
        env: A cell env, bare (a cell of the native vector env) or made.
        operators: The operators its episodes draw from (:class:`OperatorMix`).
        training: Add the continuing task and the cost handling.
        shielded: Apply the config's shield.
    """
    if len(operators) > 1:
        env = OperatorMix(lambda _: env, operators)
    if training and config.continuing:
        env = ContinuingTask(env)
    if shielded and config.shield != NO_SHIELD:
        cell = cast("IiwaCellEnv", env.unwrapped).cell
        env = ShieldAction(env, load(config.shield, cell), mode=config.shield_mode)
    if training and config.cost.mode == "shaping":
        env = CostShaping(env, config.cost.weight)
    elif training and config.cost.mode == "lagrangian":
        env = LagrangianPenalty(env, config.cost.initial_multiplier)
    return env


def build_vec_env(config: TrainConfig) -> Any:
    """``n_envs`` training envs under a ``VecMonitor``, as ``config.vec_env`` asks.

    ``auto`` and ``native``: the cells of one native vector env, in this process, each
    in the wrappers of :func:`wrap_cell` (what ``DummyVecEnv`` of :func:`build_env`'s
    envs gives, number for number); ``subproc`` and ``dummy``: SB3's vectorized envs.
    """
    if config.vec_env in ("auto", "native"):
        vector = gym.make_vec(
            config.env_id,
            num_envs=config.n_envs,
            vectorization_mode="vector_entry_point",
            wrap=functools.partial(_wrapped_cell, config),
            autoreset_mode="SameStep",
            **config.env_kwargs(config.operators[0]),
        )
        return VecMonitor(SB3VectorEnv(cast("IiwaCellVectorEnv", vector)))
    return vec_env_of([functools.partial(build_env, config) for _ in range(config.n_envs)], config)


def _wrapped_cell(config: TrainConfig, cell: gym.Env) -> gym.Env:
    return wrap_cell(config, cell, config.operators)


def vec_env_of(factories: list[Callable[[], gym.Env]], config: TrainConfig) -> Any:
    """The envs of ``factories`` under a ``VecMonitor``: in subprocesses as the config asks.

    ``subproc``, or ``auto`` with more than one env: subprocesses; else in this process.
    Subprocess workers ignore SIGINT: Ctrl-C reaches the whole process group, and the
    trainer, not each worker, decides what an interrupt does (it saves the model).
    """
    subproc = config.vec_env == "subproc" or (config.vec_env == "auto" and len(factories) > 1)
    if not subproc:
        return VecMonitor(DummyVecEnv(factories))
    return VecMonitor(
        SubprocVecEnv([functools.partial(_without_sigint, factory) for factory in factories])
    )


def _without_sigint(factory: Callable[[], gym.Env]) -> gym.Env:
    """Build the env of a subprocess worker, which from now on ignores SIGINT."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    return factory()


def stop_workers(vec_env: Any) -> None:
    """End the subprocess envs that Ctrl-C may have left mid-step, without waiting on them.

    An interrupt inside ``step_wait`` leaves some results unread; ``SubprocVecEnv.close``
    would then wait for a result from every worker and hang on one that had sent it
    already. The workers ignore SIGINT, so they are terminated (training envs hold no
    resource beyond their process).
    """
    envs = vec_env.unwrapped
    if not isinstance(envs, SubprocVecEnv) or envs.closed:
        return
    for process in envs.processes:
        process.terminate()
    for process in envs.processes:
        process.join(timeout=10)
    for remote in envs.remotes:
        remote.close()
    envs.closed = True


@contextlib.contextmanager
def sigint_ignored() -> Iterator[None]:
    """Ignore SIGINT for the block (main thread): a second Ctrl-C cannot cut a save short."""
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def normalized_keys(observation_space: gym.spaces.Dict) -> list[str]:
    """The observation keys ``VecNormalize`` normalizes: the Box ones (not ``visible``)."""
    return [k for k, space in observation_space.spaces.items() if isinstance(space, gym.spaces.Box)]


def check_hyperparameters(config: TrainConfig) -> None:
    """Fail on a hyperparameter the algorithm does not take, listing those it does.

    Raises:
        ConfigError: Naming the config file and ``hyperparameters.<name>``.
    """
    parameters = inspect.signature(getattr(sb3, config.algorithm).__init__).parameters
    allowed = [p for p in parameters if p not in ("self", "policy", "env", "_init_setup_model")]
    for name in config.hyperparameters:
        if name not in allowed:
            raise ConfigError(
                config.source,
                f"hyperparameters.{name}",
                f"not a parameter of {config.algorithm}; allowed: {', '.join(allowed)}",
            )


class Trainer:
    """One training run into ``out`` (see the module docstring for the files).

    Args:
        config: The training config.
        out: The run's folder.
        progress: Show SB3's progress bar.
        verbose: SB3's verbosity.
    """

    def __init__(
        self, config: TrainConfig, out: Path, *, progress: bool = True, verbose: int = 0
    ) -> None:
        check_hyperparameters(config)
        self.config = config
        self.out = Path(out)
        self.progress = progress
        self.verbose = verbose
        self.cell_file = str(load_cell(config.cell).path)
        self.checkpoints = self.out / "checkpoints"
        self.model: Any = None
        self.vec_env: Any = None
        self.lagrangian: LagrangianCallback | None = None
        self.shield = (
            None
            if config.shield == NO_SHIELD
            else {**shield_record(config.shield, self.cell_file), "mode": config.shield_mode}
        )

    # ----------------------------------------------------------------- saving

    def metadata(self) -> ModelMetadata:
        """The metadata of the model as it is now."""
        vec_env = self.model.get_vec_normalize_env()
        normalization = (
            ObservationNormalization.from_vec_normalize(vec_env) if vec_env is not None else None
        )
        return ModelMetadata(
            algorithm=self.config.algorithm,
            env_id=self.config.env_id,
            observation_keys=tuple(self.model.observation_space.spaces),
            action_type=self.config.action_type,
            training_seed=self.config.seed,
            timesteps=int(self.model.num_timesteps),
            cell_file=self.cell_file,
            normalization=normalization,
            training_config=self._config_data(),
            shield=self.shield,
        )

    def _config_data(self) -> dict[str, Any]:
        """The configuration as plain data (``config.json``, the model's metadata)."""
        return self.config.as_dict()

    def save(self, path: Path) -> Path:
        """Save the model with its metadata."""
        return save_with_metadata(self.model, path, self.metadata())

    def _checkpoint(self, timesteps: int) -> None:
        name = f"step_{timesteps}"
        self.save(self.checkpoints / f"{name}.zip")
        vec_env = self.model.get_vec_normalize_env()
        if vec_env is not None:
            vec_env.save(str(self.checkpoints / f"{name}_vecnormalize.pkl"))
        state = {
            "timesteps": timesteps,
            "model": f"{name}.zip",
            "vecnormalize": f"{name}_vecnormalize.pkl" if vec_env is not None else None,
            "multiplier": self.lagrangian.multiplier if self.lagrangian else None,
            "replay_buffer": self._save_replay_buffer(),
        }
        atomic_write(self.checkpoints / "latest.json", json.dumps(state, indent=2) + "\n")

    def _save_replay_buffer(self) -> str | None:
        """An off-policy model's replay buffer, one file overwritten by each checkpoint.

        One copy only: a buffer of 100 000 transitions of the observation is ~0.4 GB.
        Written beside and then renamed, so a checkpoint killed mid-write keeps the last one.
        """
        if getattr(self.model, "replay_buffer", None) is None:
            return None
        partial = self.checkpoints / f"{REPLAY_BUFFER}.partial.pkl"
        self.model.save_replay_buffer(partial)
        os.replace(partial, self.checkpoints / REPLAY_BUFFER)
        return REPLAY_BUFFER

    # --------------------------------------------------------------- building

    def _new_model(self, vec_env: Any) -> Any:
        algorithm = getattr(sb3, self.config.algorithm)
        model = algorithm(
            POLICY,
            vec_env,
            seed=self.config.seed,
            tensorboard_log=str(self.out / "tb"),
            device="cpu",
            verbose=self.verbose,
            **self.config.hyperparameters,
        )
        if self.config.initial_action is not None:
            import torch

            with torch.no_grad():  # the mean action is action_net(features): start at the bias
                model.policy.action_net.bias.fill_(self.config.initial_action)
        return model

    def _resumed_model(self, vec_env: Any) -> tuple[Any, Any, dict[str, Any]]:
        state = json.loads((self.checkpoints / "latest.json").read_text(encoding="utf-8"))
        if state["vecnormalize"]:
            vec_env = VecNormalize.load(str(self.checkpoints / state["vecnormalize"]), vec_env)
        algorithm = getattr(sb3, self.config.algorithm)
        model = algorithm.load(
            self.checkpoints / state["model"],
            env=vec_env,
            device="cpu",
            tensorboard_log=str(self.out / "tb"),
        )
        if state.get("replay_buffer"):
            model.load_replay_buffer(self.checkpoints / state["replay_buffer"])
        return model, vec_env, state

    def _build_vec_env(self) -> Any:
        """The training envs (``build_vec_env`` of the config)."""
        return build_vec_env(self.config)

    def _best_key(self, summary: dict[str, Any]) -> tuple[float, ...]:
        """The order in which evaluations are better (smaller first): safety first."""
        return safety_key(summary)

    def _eval_env(self, env_id: str | None = None, *, shielded: bool = True) -> gym.Env:
        """The evaluation env (of ``env_id``, the config's when None), under the shield."""
        evaluation = self.config.evaluation
        config = replace(
            self.config,
            env_id=env_id or self.config.env_id,
            env={**self.config.env, "cycles": evaluation.cycles},
        )
        return build_env(config, operator=evaluation.operator, shielded=shielded)

    def _full_speed_env(self) -> gym.Env:
        """The full-speed baseline's env: the discrete one, unshielded, as in the benchmark."""
        return self._eval_env(ENV_IDS[0], shielded=False)

    def _eval_policy(self) -> Policy:
        return SB3Policy.from_model(
            self.model,
            self.metadata(),
            name="evaluation",
            deterministic=self.config.evaluation.deterministic,
        )

    # ---------------------------------------------------------------- running

    def run(
        self,
        timesteps: int | None = None,
        *,
        resume: bool = False,
        max_learn_s: float | None = None,
    ) -> TrainResult:
        """Train to ``timesteps`` in all (the config's when None) and save the models.

        Args:
            timesteps: Steps in all.
            resume: Continue from the latest checkpoint.
            max_learn_s: Stop learning after this many wall-clock seconds (then evaluate
                and save as usual); None: no limit.

        Raises:
            FileNotFoundError: On ``resume`` without a checkpoint (at once, nothing written).
        """
        total = self.config.timesteps if timesteps is None else timesteps
        if resume and not (self.checkpoints / "latest.json").is_file():
            # Said before anything is built or written: a run saves its first checkpoint
            # after checkpoint_every_steps.
            raise FileNotFoundError(
                f"--resume: no checkpoint in {self.checkpoints} (a run saves one every "
                f"{self.config.checkpoint_every_steps} steps); nothing was written"
            )
        self.out.mkdir(parents=True, exist_ok=True)
        single_torch_thread()
        atomic_write(self.out / "config.json", json.dumps(self._config_data(), indent=2) + "\n")
        vec_env = self._build_vec_env()
        state: dict[str, Any] = {}
        history: list[dict[str, Any]] = []
        try:
            if resume:
                self.model, vec_env, state = self._resumed_model(vec_env)
                history = self._history_until(int(state["timesteps"]))
            else:
                if self.config.normalize_observations:
                    vec_env = VecNormalize(
                        vec_env,
                        norm_obs=True,
                        norm_reward=False,
                        norm_obs_keys=normalized_keys(vec_env.observation_space),
                    )
                self.model = self._new_model(vec_env)
            self.vec_env = vec_env
            return self._learn(total, resume, state, history, max_learn_s)
        finally:
            vec_env.close()

    def _history_until(self, timesteps: int) -> list[dict[str, Any]]:
        """The evaluations of ``evaluations.json`` up to the resumed checkpoint's step.

        Later ones judged a model the resumed run trains again (a run killed between an
        evaluation and its next checkpoint): they are dropped, so steps stay unique.
        """
        path = self.out / "evaluations.json"
        if not path.is_file():
            return []
        history = json.loads(path.read_text(encoding="utf-8"))
        kept = [entry for entry in history if entry["timesteps"] <= timesteps]
        if len(kept) < len(history):
            dropped = [entry["timesteps"] for entry in history if entry["timesteps"] > timesteps]
            warnings.warn(
                f"{path}: the evaluations at steps {dropped} came after the checkpoint at "
                f"{timesteps} and are dropped (the resumed run trains those steps again)",
                stacklevel=3,
            )
        return kept

    def _learn(
        self,
        total: int,
        resume: bool,
        state: dict[str, Any],
        history: list[dict[str, Any]],
        max_learn_s: float | None = None,
    ) -> TrainResult:
        callbacks: list[Any] = []
        if max_learn_s is not None:
            callbacks.append(WallClockLimit(max_learn_s))
        cost = self.config.cost
        if cost.mode == "lagrangian":
            multiplier = state.get("multiplier")
            self.lagrangian = LagrangianCallback(
                cost.budget,
                cost.lr,
                cost.initial_multiplier if multiplier is None else multiplier,
            )
            callbacks.append(self.lagrangian)
        if self.config.shield != NO_SHIELD:
            callbacks.append(ShieldCallback())
        best_path = self.out / "best_model.zip"
        evaluation = EvaluationCallback(
            self.config.evaluation.every_steps,
            self._eval_env,
            self._full_speed_env,
            self._eval_policy,
            self.config.evaluation.seeds,
            self.config.evaluation.cycles,
            lambda _summary: self.save(best_path),
            self.out / "evaluations.json",
            history,
            best_key=self._best_key,
            final_steps=total,
        )
        callbacks.append(evaluation)
        callbacks.append(CheckpointCallback(self.config.checkpoint_every_steps, self._checkpoint))
        remaining = max(0, total - int(self.model.num_timesteps))
        start = time.perf_counter()
        learned_from = int(self.model.num_timesteps)
        interrupted = False
        try:
            self.model.learn(
                total_timesteps=remaining,
                callback=CallbackList(callbacks),
                progress_bar=self.progress,
                reset_num_timesteps=not resume,
                tb_log_name="run",
            )
            # The last evaluation, unless one judged this very model at this step
            # (inside learn() an evaluation runs before its rollout's update).
            if not evaluation.judged(self.model.num_timesteps):
                evaluation.evaluate_now()
            self.model.logger.dump(int(self.model.num_timesteps))  # into TensorBoard
        except KeyboardInterrupt:
            interrupted = True
            stop_workers(self.vec_env)
        wall_s = time.perf_counter() - start
        steps = int(self.model.num_timesteps) - learned_from
        evaluation._on_training_end()
        with sigint_ignored():
            if interrupted:
                self._checkpoint(int(self.model.num_timesteps))  # --resume goes on from here
            model_path = self.save(self.out / "model.zip")
        return TrainResult(
            model_path=model_path,
            best_path=best_path if best_path.is_file() else None,
            evaluations=evaluation.history,
            timesteps=int(self.model.num_timesteps),
            steps_per_s=steps / wall_s if wall_s > 0 else float("nan"),
            learn_wall_s=wall_s,
            interrupted=interrupted,
        )
