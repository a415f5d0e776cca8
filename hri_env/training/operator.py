"""``hri-env train-operator``: train a learned operator (worker or adversary) with SB3.

The config is a training config (``docs/training.md``) for the operator env
(``hri_env/IiwaCellOperator-v1``, ``envs.operator_env``) with two more keys, ``kind`` and
``against`` (the command line's ``--kind`` and ``--against`` win), and a ``[reward]``
table of :class:`~hri_env.envs.operator_env.RewardWeights`. The robot-side keys
``operators``, ``cost`` and ``shield`` and ``evaluation.operator`` do not apply and are
rejected. What a run writes is what ``hri-env train`` writes; the models are operator
models (metadata ``action_type = "operator"``) that ``--operator learned:PATH`` loads.

Evaluation runs the robot policy ``against`` in the robot's env with the model in
training as its operator (a :class:`~hri_env.human.learned.LearnedOperator`), through the
benchmark's episode runner, exactly as ``hri-env benchmark --operator learned:PATH``
will. The adversary's best model is the one with the highest judge's cost (violation
time plus 10 per unsafe contact); the worker's is the latest (its events are not among
the judge's metrics).
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Iterable, Mapping
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import gymnasium as gym

from hri_env import OPERATOR_ENV_ID
from hri_env.bench.runner import ENV_ID_OF, env_id_for
from hri_env.cell import load_cell
from hri_env.cell.tables import check_keys
from hri_env.config import ConfigError, Table, read_toml
from hri_env.envs.operator_env import KINDS, RewardWeights
from hri_env.human.learned import LearnedOperator, OperatorController
from hri_env.policies import Policy, load
from hri_env.robot.command import ActionKind
from hri_env.sim.cell_sim import operator_layout
from hri_env.training.config import ROOT_KEYS, TrainConfig, apply_overrides, parse_train_config
from hri_env.training.trainer import Trainer, vec_env_of

_NOT_FOR_OPERATORS = ("operators", "cost", "shield", "shield_mode")
_OPERATOR_KEYS = ("kind", "against", "reward")


@dataclass(frozen=True)
class OperatorTrainConfig:
    """A validated ``train-operator`` configuration.

    Attributes:
        train: The training settings (env id: the operator env).
        kind: ``worker`` or ``adversary``.
        against: The robot policy the operator trains against.
        reward: The reward weights.
    """

    train: TrainConfig
    kind: str
    against: str
    reward: RewardWeights

    def env_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of the operator env."""
        return {
            **self.train.env,
            "kind": self.kind,
            "against": self.against,
            "cell": self.train.cell,
            "sensor": self.train.sensor,
            "weights": asdict(self.reward),
        }

    def as_dict(self) -> dict[str, Any]:
        """Plain data (``config.json`` and the model's metadata)."""
        data = self.train.as_dict()
        for key in (*_NOT_FOR_OPERATORS, "evaluation"):
            data.pop(key, None)
        evaluation = self.train.evaluation
        data["evaluation"] = {
            "every_steps": evaluation.every_steps,
            "seeds": list(evaluation.seeds),
            "cycles": evaluation.cycles,
        }
        return {**data, "kind": self.kind, "against": self.against, "reward": asdict(self.reward)}


def load_operator_config(
    path: str | Path,
    overrides: Iterable[str] = (),
    *,
    kind: str | None = None,
    against: str | None = None,
) -> OperatorTrainConfig:
    """Read a ``train-operator`` config with ``--set`` overrides, ``--kind`` and ``--against``.

    Raises:
        ConfigError: Naming the file and key of the first invalid value.
    """
    data = read_toml(path)
    apply_overrides(data, overrides, path)
    if kind is not None:
        data["kind"] = kind
    if against is not None:
        data["against"] = against
    return parse_operator_config(data, path)


def parse_operator_config(
    data: Mapping[str, Any], path: str | Path = "<memory>"
) -> OperatorTrainConfig:
    """Validate parsed TOML into an :class:`OperatorTrainConfig`.

    Raises:
        ConfigError: Naming ``path``, the dotted key and what is allowed.
    """
    data = dict(data)
    for key in _NOT_FOR_OPERATORS:
        if key in data:
            raise ConfigError(path, key, "is a robot training key; train-operator does not use it")
    evaluation = data.get("evaluation")
    if isinstance(evaluation, Mapping) and "operator" in evaluation:
        raise ConfigError(
            path, "evaluation.operator", "the evaluation's operator is the model in training"
        )
    root = Table(data, path)
    kind = root.string("kind", choices=KINDS) if "kind" in data else None
    if kind is None:
        raise root.error("kind", f"missing: give --kind {' or '.join(KINDS)}")
    against = data.get("against")
    if not isinstance(against, str) or not against:
        raise root.error("against", "missing: give --against POLICY (e.g. scenario5)")
    reward = _reward(root)
    if data.get("vec_env") == "native":
        raise ConfigError(
            path, "vec_env", "the operator env has no native vector env: use auto, subproc or dummy"
        )
    rest = {k: v for k, v in data.items() if k not in _OPERATOR_KEYS}
    rest.setdefault("env_id", OPERATOR_ENV_ID)
    keys = tuple(k for k in ROOT_KEYS if k not in _NOT_FOR_OPERATORS)
    train = parse_train_config(rest, path, env_ids=(OPERATOR_ENV_ID,), root_keys=keys)
    return OperatorTrainConfig(train=train, kind=kind, against=against, reward=reward)


def _reward(root: Table) -> RewardWeights:
    names = [f.name for f in fields(RewardWeights)]
    table = root.table("reward", required=False)
    check_keys(root.raw("reward", {}), root.path, table.prefix, names)
    defaults = RewardWeights()
    values = {n: table.number(n, getattr(defaults, n), min_value=0.0) for n in names}
    return RewardWeights(**values)


def make_operator_env(config: OperatorTrainConfig) -> gym.Env:
    """One operator env of ``config``."""
    return gym.make(OPERATOR_ENV_ID, disable_env_checker=True, **config.env_kwargs())


def adversary_key(summary: dict[str, Any]) -> tuple[float, ...]:
    """Adversary evaluations, best first: the highest judge's cost.

    Example:
        >>> runs = [{"cost": 1.0}, {"cost": 12.0}, {"cost": 3.5}]
        >>> [runs.index(r) for r in sorted(runs, key=adversary_key)]
        [1, 2, 0]
    """
    return (-summary["cost"],)


def latest_key(summary: dict[str, Any]) -> tuple[float, ...]:
    """Worker evaluations, best first: the latest."""
    return (-summary["timesteps"],)


class OperatorTrainer(Trainer):
    """A :class:`Trainer` whose agent is the operator (module docstring).

    Args:
        config: The operator training config.
        out: The run's folder.
        progress: Show SB3's progress bar.
        verbose: SB3's verbosity.
    """

    def __init__(
        self, config: OperatorTrainConfig, out: Path, *, progress: bool = True, verbose: int = 0
    ) -> None:
        super().__init__(config.train, out, progress=progress, verbose=verbose)
        self.operator_config = config
        self._operator: LearnedOperator | None = None
        self._robot_policy: Policy | None = None

    def _build_vec_env(self) -> Any:
        factories: list[Callable[[], gym.Env]] = [
            functools.partial(make_operator_env, self.operator_config)
            for _ in range(self.config.n_envs)
        ]
        return vec_env_of(factories, self.config)

    def _best_key(self, summary: dict[str, Any]) -> tuple[float, ...]:
        return (
            adversary_key(summary)
            if self.operator_config.kind == "adversary"
            else latest_key(summary)
        )

    def _controller(self) -> OperatorController:
        return OperatorController(self.model, self.metadata())

    def _eval_env(self, env_id: str | None = None, *, shielded: bool = True) -> gym.Env:
        """A robot env whose operator is the model in training.

        ``shielded`` is the robot trainer's: the robot policy here is fixed, with
        whatever shield its own file names.
        """
        cell = load_cell(self.cell_file)
        if self._robot_policy is None:
            self._robot_policy = load(self.operator_config.against, cell)
        if env_id is None:
            env_id = env_id_for(self._robot_policy)
        if self._operator is None:
            layout = operator_layout(cell)
            self._operator = LearnedOperator(self._controller(), name="learned", **layout)
        train = self.config
        kwargs = {**train.env, "cycles": train.evaluation.cycles}
        env = gym.make(
            env_id,
            disable_env_checker=True,
            cell=self.cell_file,
            sensor=train.sensor,
            operator="none",
            **kwargs,
        )
        env.reset(seed=0, options={"operator": self._operator})  # kept by the seeded resets
        return env

    def _full_speed_env(self) -> gym.Env:
        return self._eval_env(ENV_ID_OF[ActionKind.DISCRETE])

    def _eval_policy(self) -> Policy:
        """The robot policy; the evaluation operator now follows the current model."""
        assert self._operator is not None and self._robot_policy is not None
        self._operator.controller = self._controller()
        return self._robot_policy

    def _config_data(self) -> dict[str, Any]:
        return self.operator_config.as_dict()
