"""Adapter that runs a trained stable-baselines3 model as a :class:`~hri_env.policies.Policy`.

A trained model is two files side by side: ``NAME.zip`` (what ``model.save`` writes) and
``NAME.json``, its metadata (:class:`ModelMetadata`). stable-baselines3 (and torch) are
imported only when a model is loaded or saved, so the core package works without the
``[rl]`` extra.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, Literal

import numpy as np

from hri_env import __version__
from hri_env.config import ConfigError, Table
from hri_env.fileio import atomic_write
from hri_env.observation import Observation, observation_space
from hri_env.robot.command import ActionKind, Regime, SpeedCommand

ActionType = Literal["discrete", "continuous"]
ACTION_TYPES: tuple[str, ...] = ("discrete", "continuous")
ALGORITHMS: tuple[str, ...] = ("A2C", "DDPG", "DQN", "PPO", "SAC", "TD3")
"""stable-baselines3 algorithm classes a model file may name."""


@dataclass(frozen=True)
class ModelMetadata:
    """What a trained model was trained on, stored as JSON beside the model.

    Attributes:
        algorithm: stable-baselines3 class name, one of :data:`ALGORITHMS`.
        env_id: Gymnasium id of the training env (``hri_env/Name-vN``).
        observation_keys: Keys of the observation dict the model reads.
        action_type: "discrete" (``Discrete(3)``: a :class:`Regime` index) or
            "continuous" (a speed override in [0, 1]).
        training_seed: Seed of the training run (None if unseeded).
        timesteps: Environment steps trained.
        cell_file: The cell file the env was built from.
        created: ISO 8601 time of saving (UTC); filled in when omitted.
        hri_env_version: Package version that trained it; filled in when omitted.
    """

    algorithm: str
    env_id: str
    observation_keys: tuple[str, ...]
    action_type: ActionType
    training_seed: int | None
    timesteps: int
    cell_file: str
    created: str = field(default_factory=lambda: datetime.now(UTC).isoformat(timespec="seconds"))
    hri_env_version: str = __version__

    def to_json(self) -> str:
        """The metadata as a JSON document."""
        data = asdict(self)
        data["observation_keys"] = list(self.observation_keys)
        return json.dumps(data, indent=2) + "\n"

    @classmethod
    def from_mapping(cls, data: Any, path: str | Path = "<memory>") -> ModelMetadata:
        """Validate parsed JSON.

        Raises:
            ConfigError: Naming ``path`` and the key of the first missing or invalid value.
        """
        if not isinstance(data, dict):
            raise ConfigError(path, "<file>", "must be a JSON object")
        table = Table(data, path)
        keys = tuple(table.strings("observation_keys"))
        known = tuple(observation_space().keys())
        unknown = [k for k in keys if k not in known]
        if not keys or unknown:
            raise table.error(
                "observation_keys",
                f"must be a non-empty subset of {', '.join(known)}; got {list(keys)}",
            )
        metadata = cls(
            algorithm=table.string("algorithm", choices=ALGORITHMS),
            env_id=table.string("env_id"),
            observation_keys=keys,
            action_type=table.string("action_type", choices=ACTION_TYPES),  # type: ignore[arg-type]
            training_seed=_integer(table, "training_seed", optional=True),
            timesteps=_integer(table, "timesteps"),  # type: ignore[arg-type]
            cell_file=table.string("cell_file"),
            created=table.string("created"),
            hri_env_version=table.string("hri_env_version"),
        )
        table.reject_unknown()
        return metadata


_ABSENT = object()


def _integer(table: Table, name: str, *, optional: bool = False) -> int | None:
    value = table.raw(name, _ABSENT if optional else None)
    if optional and (value is None or value is _ABSENT):
        return None
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise table.error(name, f"must be an integer >= 0, got {value!r}")
    return value


def metadata_path(model_path: str | Path) -> Path:
    """The metadata file of a model: ``NAME.zip`` -> ``NAME.json``."""
    return Path(model_path).with_suffix(".json")


def read_metadata(model_path: str | Path) -> ModelMetadata:
    """Read and validate the metadata beside ``model_path``.

    Raises:
        ConfigError: If the file is missing, is not JSON, or holds an invalid value.
    """
    path = metadata_path(model_path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(
            path, "<file>", f"metadata of model {Path(model_path).name} not found"
        ) from None
    except json.JSONDecodeError as exc:
        raise ConfigError(path, "<file>", f"invalid JSON: {exc}") from None
    return ModelMetadata.from_mapping(data, path)


def _import_sb3() -> Any:
    try:
        import stable_baselines3
    except ImportError as exc:
        raise ImportError(
            "trained models need stable-baselines3: install the [rl] extra "
            "(pip install 'hri_env[rl]')"
        ) from exc
    return stable_baselines3


def _action_type(action_space: Any) -> ActionType | None:
    """The action type a Gymnasium action space encodes, or None if unsupported."""
    shape = getattr(action_space, "shape", None)
    if getattr(action_space, "n", None) == len(Regime) and shape == ():
        return "discrete"
    if type(action_space).__name__ == "Box" and shape == (1,):
        return "continuous"
    return None


def save_with_metadata(model: Any, path: str | Path, metadata: ModelMetadata) -> Path:
    """Save a stable-baselines3 model and its metadata side by side.

    Args:
        model: A stable-baselines3 algorithm instance.
        path: Where to write the model; ``.zip`` is appended when missing.
        metadata: What the model was trained on; must match the model's action space.

    Returns:
        The path of the saved ``.zip``.

    Raises:
        ValueError: If the metadata's algorithm or action type disagrees with ``model``.
    """
    zip_path = Path(path)
    if zip_path.suffix != ".zip":
        zip_path = zip_path.with_name(zip_path.name + ".zip")
    if type(model).__name__ != metadata.algorithm:
        raise ValueError(
            f"metadata.algorithm is {metadata.algorithm!r} but the model is a "
            f"{type(model).__name__}"
        )
    found = _action_type(model.action_space)
    if found != metadata.action_type:
        raise ValueError(
            f"metadata.action_type is {metadata.action_type!r} but the model's action space "
            f"{model.action_space} is {found or 'unsupported'}"
        )
    model.save(zip_path)
    target = metadata_path(zip_path)
    atomic_write(target, metadata.to_json())
    return zip_path


class SB3Policy:
    """A trained stable-baselines3 model behind the :class:`~hri_env.policies.Policy` protocol.

    Discrete models (``Discrete(3)``) return a :class:`Regime`; continuous models return a
    speed override clipped to [0, 1]. Fail safe: an observation with a non-finite value,
    or a non-finite action, gives a stop (``Regime.STOP`` or ``0.0``).

    Args:
        model_path: The model's ``.zip``; its metadata ``.json`` must lie beside it.
        deterministic: Use the policy's mode instead of sampling.
        name: Identifier; defaults to the model file's stem.

    Raises:
        ImportError: If stable-baselines3 is not installed (the ``[rl]`` extra).
        ConfigError: If the metadata is missing, invalid, or disagrees with the model.
    """

    def __init__(
        self, model_path: str | Path, deterministic: bool = True, name: str | None = None
    ) -> None:
        self.model_path = Path(model_path)
        self.metadata = read_metadata(self.model_path)
        if not self.model_path.is_file():
            raise ConfigError(self.model_path, "<file>", "model file not found")
        sb3 = _import_sb3()
        algorithm = getattr(sb3, self.metadata.algorithm)
        self.model = algorithm.load(self.model_path, device="cpu")
        self._check_model()
        self.deterministic = deterministic
        self.name = name if name is not None else self.model_path.stem
        self.action_kind = ActionKind(self.metadata.action_type)
        self._discrete = self.action_kind is ActionKind.DISCRETE
        # act() calls the network directly: model.predict() walks every module to set eval
        # mode and re-validates the observation each call (about 2/3 of its ~450 us).
        import torch

        self._no_grad = torch.no_grad
        self._as_tensor = torch.as_tensor
        self._network = self.model.policy
        self._network.set_training_mode(False)
        spaces = self.model.observation_space.spaces
        self._shapes = {k: spaces[k].shape for k in self.metadata.observation_keys}

    def _check_model(self) -> None:
        meta_file = metadata_path(self.model_path)
        found = _action_type(self.model.action_space)
        if found != self.metadata.action_type:
            raise ConfigError(
                meta_file,
                "action_type",
                f"says {self.metadata.action_type} but the model's action space is "
                f"{self.model.action_space}",
            )
        model_keys = set(getattr(self.model.observation_space, "spaces", {}))
        if model_keys != set(self.metadata.observation_keys):
            raise ConfigError(
                meta_file,
                "observation_keys",
                f"{sorted(self.metadata.observation_keys)} do not match the model's "
                f"observation space keys {sorted(model_keys)}",
            )

    def reset(self, seed: int | None = None) -> None:
        """Seed the model's random generators (only matters when not deterministic).

        stable-baselines3 seeds Python's, numpy's and torch's global generators.
        """
        if seed is not None:
            self.model.set_random_seed(seed)

    def act(self, observation: Observation) -> SpeedCommand:
        """Run the model on the observation keys it was trained on.

        Gives the action ``model.predict`` gives, without DQN's epsilon-greedy exploration.

        Raises:
            ValueError: If the observation lacks one of the model's keys or has a wrong shape.
        """
        inputs = {}
        for key, shape in self._shapes.items():
            if key not in observation:
                raise ValueError(f"observation lacks key {key!r} that model {self.name} needs")
            value = np.asarray(observation[key])
            if value.shape != shape:
                raise ValueError(f"observation {key} must have shape {shape}, got {value.shape}")
            inputs[key] = value
        stop: SpeedCommand = Regime.STOP if self._discrete else 0.0
        if not all(np.isfinite(v).all() for v in inputs.values()):
            return stop
        with self._no_grad():
            batch = {k: self._as_tensor(v[None]) for k, v in inputs.items()}
            action = float(self._network._predict(batch, deterministic=self.deterministic)[0])
        if not np.isfinite(action):
            return stop
        if self._discrete:
            return Regime.parse(int(action))
        return min(max(self._rescale(action), 0.0), 1.0)

    def _rescale(self, action: float) -> float:
        """What ``model.predict`` does to a Box action: unsquash from [-1, 1], or clip."""
        low = float(self.model.action_space.low[0])
        high = float(self.model.action_space.high[0])
        if self._network.squash_output:
            return low + 0.5 * (action + 1.0) * (high - low)
        return min(max(action, low), high)

    def __repr__(self) -> str:
        return f"SB3Policy({str(self.model_path)!r}, deterministic={self.deterministic})"
