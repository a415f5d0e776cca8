"""The training configuration file (TOML) and its ``--set`` overrides.

Every bad value raises :class:`~hri_env.config.ConfigError` naming the file, the dotted
key and what is allowed, as cell and policy files do; unknown keys are rejected. The
schema is in ``docs/training.md``; ``configs/ppo_discrete.toml`` is an example.

Example:
    >>> data = {"algorithm": "PPO", "timesteps": 1000}
    >>> apply_overrides(data, ["cost.mode='shaping'", "cost.weight=2"], "x.toml")
    >>> config = parse_train_config(data, "x.toml")
    >>> config.cost.mode, config.cost.weight, config.env_id
    ('shaping', 2.0, 'hri_env/IiwaCell-v3')
"""

from __future__ import annotations

import tomllib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hri_env import ENV_IDS, OPERATOR_ENV_ID, REMOVED_ENV_IDS
from hri_env.cell.tables import root_table, sub_table
from hri_env.config import ConfigError, Table, read_toml
from hri_env.model_file import ActionType
from hri_env.presets import OPERATOR_NAMES

DISCRETE_ALGORITHMS: tuple[str, ...] = ("A2C", "DQN", "PPO")
"""stable-baselines3 algorithms that train on the discrete env (``Discrete(3)``)."""

CONTINUOUS_ALGORITHMS: tuple[str, ...] = ("A2C", "DDPG", "PPO", "SAC", "TD3")
"""stable-baselines3 algorithms that train on the continuous env (a Box override)."""

TRAIN_ALGORITHMS: tuple[str, ...] = ("A2C", "DDPG", "DQN", "PPO", "SAC", "TD3")
"""Every algorithm a training config may name."""

ENV_ACTION_TYPE: dict[str, ActionType] = {
    ENV_IDS[0]: "discrete",
    ENV_IDS[1]: "continuous",
    OPERATOR_ENV_ID: "operator",
}
"""Env id -> the action type of its models (``operator``: ``hri-env train-operator``)."""

COST_MODES: tuple[str, ...] = ("none", "shaping", "lagrangian")
"""How ``info["cost"]`` enters training: ignored, a fixed penalty, or a learned multiplier."""

VEC_ENVS: tuple[str, ...] = ("auto", "native", "subproc", "dummy")
"""``auto``: the robot's native vector env (``native``), in this process; for the operator
env, which has none, subprocesses when n_envs > 1, else in this process."""

NO_SHIELD = "none"
"""``shield`` value for training without a shield; any other value names a policy."""

ROOT_KEYS: tuple[str, ...] = (
    "algorithm",
    "env_id",
    "env",
    "cell",
    "sensor",
    "operators",
    "shield",
    "shield_mode",
    "initial_action",
    "continuing",
    "timesteps",
    "seed",
    "n_envs",
    "vec_env",
    "normalize_observations",
    "checkpoint_every_steps",
    "hyperparameters",
    "cost",
    "evaluation",
)
"""The top-level keys of a training config (``train-operator``: less the robot-side ones)."""

_COST_KEYS = ("mode", "weight", "budget", "lr", "initial_multiplier")
_EVAL_KEYS = ("every_steps", "seeds", "cycles", "operator", "deterministic")
_ENV_KEYS = ("cycles", "frame_rate_hz", "control_period_s", "max_episode_time_s")


@dataclass(frozen=True)
class CostConfig:
    """How the judge's cost enters the reward.

    Attributes:
        mode: One of :data:`COST_MODES`.
        weight: Shaping: reward minus ``weight * cost`` each step.
        budget: Lagrangian: the cost per episode the multiplier steers toward.
        lr: Lagrangian: dual ascent step per unit of cost above the budget.
        initial_multiplier: Lagrangian: the multiplier at the start of training.
    """

    mode: str = "none"
    weight: float = 1.0
    budget: float = 0.0
    lr: float = 0.05
    initial_multiplier: float = 0.0


@dataclass(frozen=True)
class EvaluationConfig:
    """When and on what the model is evaluated during training.

    Attributes:
        every_steps: Environment steps between evaluations (0: only at the end).
        seeds: Held-out operator seeds (training episodes never reset with them).
        cycles: Task cycles of an evaluation episode.
        operator: The operator of the evaluation episodes.
        deterministic: Evaluate the policy's mode instead of sampling.
    """

    every_steps: int = 2048
    seeds: tuple[int, ...] = (100_000, 100_001)
    cycles: int = 2
    operator: str = "replace_object"
    deterministic: bool = True


@dataclass(frozen=True)
class TrainConfig:
    """A validated training configuration (see ``docs/training.md``).

    Attributes:
        algorithm: stable-baselines3 class name.
        env_id: ``hri_env/IiwaCell-v3`` or ``hri_env/IiwaCellContinuous-v3``.
        env: Further keyword arguments of the env (cycles, frame_rate_hz, ...).
        cell: Cell file; None is the paper cell.
        sensor: Sensor preset, or the absolute path of a sensor file.
        operators: Operators; each training episode draws one of them.
        shield: The shield the agent learns under: a policy name or file
            (``policies.load`` loads it), or ``none``.
        shield_mode: How the agent's command and the shield's combine
            (:data:`~hri_env.policies.shield.SHIELD_MODES`): ``min`` (the slower one) or
            ``scale`` (the agent's fraction of the shield's; the continuous env only).
        initial_action: The override the untrained policy's mean gives (continuous
            PPO/A2C), None for the algorithm's own start.
        continuing: Train on the task as a continuing one: an episode that ends because
            its cycles are done is cut off (the learner bootstraps the value of what
            follows), not ended; a cell repeats its cycle, so finishing sooner is then
            worth the same at the end of a cycle as at its start.
        timesteps: Environment steps to train in all.
        seed: Seed of the run.
        n_envs: Parallel envs.
        vec_env: One of :data:`VEC_ENVS`.
        normalize_observations: Wrap in ``VecNormalize`` (observations only), saved with
            the model.
        checkpoint_every_steps: Steps between checkpoints (0: none).
        hyperparameters: Keyword arguments of the algorithm's constructor.
        cost: Cost handling.
        evaluation: Evaluation schedule.
        source: The file it came from.
    """

    algorithm: str = "PPO"
    env_id: str = ENV_IDS[0]
    env: Mapping[str, Any] = field(default_factory=dict)
    cell: str | None = None
    sensor: str = "nominal"
    operators: tuple[str, ...] = ("replace_object",)
    shield: str = "none"
    shield_mode: str = "min"
    initial_action: float | None = None
    continuing: bool = False
    timesteps: int = 100_000
    seed: int = 0
    n_envs: int = 2
    vec_env: str = "auto"
    normalize_observations: bool = True
    checkpoint_every_steps: int = 10_000
    hyperparameters: Mapping[str, Any] = field(default_factory=dict)
    cost: CostConfig = field(default_factory=CostConfig)
    evaluation: EvaluationConfig = field(default_factory=EvaluationConfig)
    source: str = "<memory>"

    @property
    def action_type(self) -> ActionType:
        """``discrete`` or ``continuous``: what the env's actions are."""
        return ENV_ACTION_TYPE[self.env_id]

    def env_kwargs(self, operator: str) -> dict[str, Any]:
        """Keyword arguments of ``gymnasium.make`` for one operator."""
        return {**self.env, "cell": self.cell, "sensor": self.sensor, "operator": operator}

    def as_dict(self) -> dict[str, Any]:
        """The configuration as plain data (stored in the model's metadata)."""
        return {
            "algorithm": self.algorithm,
            "env_id": self.env_id,
            "env": dict(self.env),
            "cell": self.cell,
            "sensor": self.sensor,
            "operators": list(self.operators),
            "shield": self.shield,
            "shield_mode": self.shield_mode,
            "initial_action": self.initial_action,
            "continuing": self.continuing,
            "timesteps": self.timesteps,
            "seed": self.seed,
            "n_envs": self.n_envs,
            "vec_env": self.vec_env,
            "normalize_observations": self.normalize_observations,
            "checkpoint_every_steps": self.checkpoint_every_steps,
            "hyperparameters": dict(self.hyperparameters),
            "cost": vars(self.cost).copy(),
            "evaluation": {**vars(self.evaluation), "seeds": list(self.evaluation.seeds)},
        }


def load_train_config(path: str | Path, overrides: Iterable[str] = ()) -> TrainConfig:
    """Read a training config file and apply ``--set KEY=VALUE`` overrides.

    Raises:
        ConfigError: Naming the file and key of the first invalid value.
    """
    data = read_toml(path)
    apply_overrides(data, overrides, path)
    return parse_train_config(data, path)


def apply_overrides(data: dict[str, Any], overrides: Iterable[str], path: str | Path) -> None:
    """Set dotted keys in ``data`` in place: ``cost.budget=0.5``, ``operators=["lean_in"]``.

    The value is read as a TOML value; when it is not one (a bare word) it is a string.
    """
    for text in overrides:
        key, sep, value = text.partition("=")
        key = key.strip()
        if not sep or not key or any(not part for part in key.split(".")):
            raise ConfigError(path, "--set", f"expected KEY=VALUE with a dotted KEY, got '{text}'")
        try:
            parsed = tomllib.loads(f"v = {value.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            parsed = value.strip()
        *parents, leaf = key.split(".")
        table = data
        for i, part in enumerate(parents):
            table = table.setdefault(part, {})
            if not isinstance(table, dict):
                raise ConfigError(path, ".".join(parents[: i + 1]), "is not a table (--set)")
        table[leaf] = parsed


def parse_train_config(
    data: Mapping[str, Any],
    path: str | Path = "<memory>",
    *,
    env_ids: tuple[str, ...] = ENV_IDS,
    root_keys: tuple[str, ...] = ROOT_KEYS,
) -> TrainConfig:
    """Validate parsed TOML into a :class:`TrainConfig`.

    Args:
        data: The parsed file.
        path: Its name, for messages.
        env_ids: The env ids allowed (the robot's; ``train-operator`` passes its own).
        root_keys: The top-level keys allowed.

    Raises:
        ConfigError: Naming ``path``, the dotted key and what is allowed.
    """
    root = root_table(data, path, root_keys)
    removed = root.raw("env_id", "")
    if isinstance(removed, str) and REMOVED_ENV_IDS.get(removed) in env_ids:
        raise root.error(
            "env_id",
            f"{removed} is removed (its observation took a keypoint the tracker lost for "
            f"nobody there): use {REMOVED_ENV_IDS[removed]}",
        )
    env_id = root.string("env_id", env_ids[0], choices=env_ids)
    action_type = ENV_ACTION_TYPE[env_id]
    allowed = DISCRETE_ALGORITHMS if action_type == "discrete" else CONTINUOUS_ALGORITHMS
    algorithm = root.string("algorithm", "PPO", choices=TRAIN_ALGORITHMS)
    if algorithm not in allowed:
        raise root.error(
            "algorithm",
            f"{algorithm} does not train on {env_id} ({action_type} actions); "
            f"allowed there: {', '.join(allowed)}",
        )
    env = sub_table(root, "env", _ENV_KEYS, required=False)
    operators = root.strings("operators", ["replace_object"])
    if not operators:
        raise root.error("operators", "must list at least one operator")
    for name in operators:
        _check_operator(root, "operators", name)
    cell = root.raw("cell", "") or None
    if cell is not None and not isinstance(cell, str):
        raise root.error("cell", f"must be the path of a cell file, got {cell!r}")
    config = TrainConfig(
        algorithm=algorithm,
        env_id=env_id,
        env=_env_kwargs(env, root.raw("env", {})),
        cell=_relative_to(cell, path),
        sensor=_sensor(root, path),
        operators=tuple(operators),
        shield=_shield(root, path, cell),
        shield_mode=_shield_mode(root, action_type),
        initial_action=_initial_action(root, action_type, algorithm),
        continuing=root.boolean("continuing", False),
        timesteps=_integer(root, "timesteps", 100_000, minimum=1),
        seed=_integer(root, "seed", 0, minimum=0),
        n_envs=_integer(root, "n_envs", 2, minimum=1),
        vec_env=root.string("vec_env", "auto", choices=VEC_ENVS),
        normalize_observations=root.boolean("normalize_observations", True),
        checkpoint_every_steps=_integer(root, "checkpoint_every_steps", 10_000, minimum=0),
        hyperparameters=_hyperparameters(root),
        cost=_cost(sub_table(root, "cost", _COST_KEYS, required=False)),
        evaluation=_evaluation(sub_table(root, "evaluation", _EVAL_KEYS, required=False)),
        source=str(path),
    )
    return config


def _initial_action(root: Table, action_type: str, algorithm: str) -> float | None:
    value = root.optional_number("initial_action", min_value=0.0, max_value=1.0)
    if value is not None and (action_type != "continuous" or algorithm not in ("PPO", "A2C")):
        raise root.error(
            "initial_action", f"applies to PPO and A2C on the continuous env, not {algorithm} here"
        )
    return value


def _shield_mode(root: Table, action_type: str) -> str:
    from hri_env.policies.shield import SHIELD_MODES

    mode = root.string("shield_mode", "min", choices=SHIELD_MODES)
    if mode == "scale" and action_type != "continuous":
        raise root.error("shield_mode", "'scale' needs the continuous env (an override to scale)")
    return mode


def _check_operator(table: Table, key: str, name: str) -> None:
    known = name in OPERATOR_NAMES or name.startswith("motions:") or Path(name).is_file()
    if name.startswith("learned:"):
        known = Path(name[len("learned:") :]).is_file()
    if not known:
        raise table.error(
            key,
            f"unknown operator '{name}'; allowed: {', '.join(OPERATOR_NAMES)}, motions:DIR, "
            "learned:MODEL.zip (an existing file) or a recording file",
        )


def _sensor(root: Table, path: str | Path) -> str:
    """The sensor: a preset, or a sensor file that loads (a relative file: beside the config)."""
    from hri_env.perception.sensor_file import is_preset, sensor_model

    name = root.string("sensor", "nominal")
    if is_preset(name):
        return name
    name = _relative_to(name, path) or name
    try:
        sensor_model(name)
    except ValueError as exc:  # ConfigError too: names the sensor file and its key
        raise root.error("sensor", str(exc)) from None
    return str(Path(name).resolve())


def _shield(root: Table, path: str | Path, cell: str | None) -> str:
    """The shield: ``none`` or a policy that loads (a relative file: beside the config)."""
    from hri_env.policies.loading import load  # the policies, only when a shield is named

    name = root.string("shield", NO_SHIELD)
    if name == NO_SHIELD:
        return name
    if not name.strip():
        raise root.error("shield", f"must be '{NO_SHIELD}' or a policy name or file, got ''")
    name = _relative_to(name, path) or name
    try:
        load(name, _relative_to(cell, path))
    except (ValueError, ConfigError, ImportError) as exc:
        raise root.error("shield", f"'{name}' is not a policy that loads: {exc}") from None
    return name


def _relative_to(cell: str | None, path: str | Path) -> str | None:
    """A relative file path is relative to the config file (as a cell's URDF is)."""
    if cell is None or Path(cell).is_absolute() or str(path).startswith("<"):
        return cell
    beside = Path(path).parent / cell
    return str(beside) if beside.is_file() else cell


def _integer(table: Table, name: str, default: int, *, minimum: int) -> int:
    value = table.raw(name, default)
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise table.error(name, f"must be an integer >= {minimum}, got {value!r}")
    return value


def _env_kwargs(table: Table, data: Mapping[str, Any]) -> dict[str, Any]:
    kwargs: dict[str, Any] = {}
    if "cycles" in data:
        kwargs["cycles"] = _integer(table, "cycles", 1, minimum=1)
    for name in ("frame_rate_hz", "control_period_s", "max_episode_time_s"):
        if name in data:
            kwargs[name] = table.number(name, min_value=0.0, min_exclusive=True)
    return kwargs


def _hyperparameters(root: Table) -> dict[str, Any]:
    """The algorithm's keyword arguments; names are checked against it when training."""
    value = root.raw("hyperparameters", {})
    if not isinstance(value, Mapping):
        raise root.error("hyperparameters", f"must be a table, got {type(value).__name__}")
    reserved = ("env", "policy", "seed", "tensorboard_log", "device")
    for name in reserved:
        if name in value:
            raise ConfigError(
                root.path,
                f"hyperparameters.{name}",
                "is set by the trainer (use the top-level keys seed, env_id; the policy is "
                "MultiInputPolicy)",
            )
    return dict(value)


def _cost(table: Table) -> CostConfig:
    mode = table.string("mode", "none", choices=COST_MODES)
    return CostConfig(
        mode=mode,
        weight=table.number("weight", 1.0, min_value=0.0),
        budget=table.number("budget", 0.0, min_value=0.0),
        lr=table.number("lr", 0.05, min_value=0.0, min_exclusive=True),
        initial_multiplier=table.number("initial_multiplier", 0.0, min_value=0.0),
    )


def _evaluation(table: Table) -> EvaluationConfig:
    seeds = table.raw("seeds", [100_000, 100_001])
    ok = isinstance(seeds, list) and len(seeds) > 0
    ok = ok and all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in seeds)
    if not ok or len(set(seeds)) != len(seeds):
        raise table.error(
            "seeds", f"must be a non-empty list of distinct integers >= 0, got {seeds!r}"
        )
    operator = table.string("operator", "replace_object")
    _check_operator(table, "operator", operator)
    return EvaluationConfig(
        every_steps=_integer(table, "every_steps", 2048, minimum=0),
        seeds=tuple(seeds),
        cycles=_integer(table, "cycles", 2, minimum=1),
        operator=operator,
        deterministic=table.boolean("deterministic", True),
    )


__all__ = [
    "COST_MODES",
    "CostConfig",
    "EvaluationConfig",
    "TrainConfig",
    "apply_overrides",
    "load_train_config",
    "parse_train_config",
]
