"""The metadata of a trained model, stored inside its zip (``hri_env_metadata.json``).

:class:`ModelMetadata` says what a model was trained on (env, cell, observation keys and
normalization, action type, training config, shield); :func:`read_metadata` reads it
from a model file, or from the older side-car ``NAME.json``. Pure data and JSON: no
stable-baselines3, no torch.
"""

from __future__ import annotations

import json
import zipfile
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, replace
from datetime import UTC, datetime
from functools import cached_property
from pathlib import Path
from typing import Any, Literal, cast, overload

import numpy as np

from hri_env import ENV_IDS, REMOVED_ENV_IDS, __version__
from hri_env.config import ConfigError, Table
from hri_env.observation import observation_space
from hri_env.robot.command import SHIELD_MODES

ActionType = Literal["discrete", "continuous", "operator"]
ACTION_TYPES: tuple[str, ...] = ("discrete", "continuous", "operator")
"""``operator``: a learned operator (``hri-env train-operator``), a Box of the person's
velocity commands (``human.controlled``); the others command the robot."""
ALGORITHMS: tuple[str, ...] = ("A2C", "DDPG", "DQN", "PPO", "SAC", "TD3")
"""stable-baselines3 algorithm classes a model file may name."""

METADATA_MEMBER = "hri_env_metadata.json"
"""The zip member that holds a model's :class:`ModelMetadata`."""

ENV_ID_OF_ACTION_TYPE: dict[str, str] = {"discrete": ENV_IDS[0], "continuous": ENV_IDS[1]}
"""The env a model of each action type is assumed to have trained on when no metadata says."""


def removed_env_message(env_id: str) -> str:
    """Why a model of a removed env id does not load, and what to do.

    The removed ids are :data:`hri_env.REMOVED_ENV_IDS`.

    Example:
        >>> removed_env_message("hri_env/IiwaCell-v2").split(": ")[-1]
        'retrain it on hri_env/IiwaCell-v3 (hri-env train with env_id = "hri_env/IiwaCell-v3")'
    """
    replacement = REMOVED_ENV_IDS[env_id]
    return (
        f"the model was trained on {env_id}, which is removed (its observation took a "
        f"keypoint the tracker lost for nobody there): retrain it on {replacement} "
        f'(hri-env train with env_id = "{replacement}")'
    )


class ModelMetadataWarning(UserWarning):
    """A model's metadata was inferred (a bare SB3 zip, an rl-zoo3 folder)."""


@dataclass(frozen=True)
class ObservationNormalization:
    """``VecNormalize``'s observation statistics: ``clip((x - mean) / sqrt(var + eps))``.

    Attributes:
        mean: Per normalized observation key, the running mean.
        var: Per normalized key, the running variance.
        clip_obs: Normalized values are clipped to ``[-clip_obs, clip_obs]``.
        epsilon: Added to the variance.

    Example:
        >>> norm = ObservationNormalization({"a": [1.0]}, {"a": [4.0]}, clip_obs=1.0, epsilon=0.0)
        >>> norm.apply({"a": np.array([2.0]), "b": np.array([7.0])})
        {'a': array([0.5]), 'b': array([7.])}
        >>> norm.apply({"a": np.array([9.0])})["a"]  # (9 - 1) / 2 = 4, clipped
        array([1.])
    """

    mean: Mapping[str, Any]
    var: Mapping[str, Any]
    clip_obs: float = 10.0
    epsilon: float = 1e-8

    def __post_init__(self) -> None:
        object.__setattr__(
            self, "mean", {k: np.asarray(v, np.float64) for k, v in self.mean.items()}
        )
        object.__setattr__(self, "var", {k: np.asarray(v, np.float64) for k, v in self.var.items()})
        if set(self.mean) != set(self.var):
            raise ValueError("mean and var must have the same keys")

    @cached_property
    def _std(self) -> dict[str, np.ndarray]:
        # VecNormalize's divisor, computed once (the same operations, so the same bits).
        return {k: np.sqrt(v + self.epsilon) for k, v in self.var.items()}

    @classmethod
    def from_vec_normalize(cls, vec_normalize: Any) -> ObservationNormalization | None:
        """The statistics of a ``VecNormalize`` (None when it does not normalize observations)."""
        if not vec_normalize.norm_obs:
            return None
        rms = vec_normalize.obs_rms
        keys = vec_normalize.norm_obs_keys if isinstance(rms, dict) else None
        if keys is None:
            raise ValueError("only Dict observations are supported (the cell env's)")
        return cls(
            mean={k: rms[k].mean for k in keys},
            var={k: rms[k].var for k in keys},
            clip_obs=float(vec_normalize.clip_obs),
            epsilon=float(vec_normalize.epsilon),
        )

    def apply(self, observation: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """The observation with its normalized keys normalized (the others as they are)."""
        out = dict(observation)
        for key, mean in self.mean.items():
            if key in out:
                scaled = (out[key] - mean) / self._std[key]
                out[key] = np.minimum(np.maximum(scaled, -self.clip_obs), self.clip_obs)
        return out

    def mean_std(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Per normalized key: the mean and the divisor ``sqrt(var + epsilon)``."""
        return {key: (mean, self._std[key]) for key, mean in self.mean.items()}

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {
            "mean": {k: v.tolist() for k, v in self.mean.items()},
            "var": {k: v.tolist() for k, v in self.var.items()},
            "clip_obs": self.clip_obs,
            "epsilon": self.epsilon,
        }

    @classmethod
    def from_table(cls, table: Table) -> ObservationNormalization:
        """Validate the JSON form."""
        mean, var = table.raw("mean"), table.raw("var")
        if not isinstance(mean, dict) or not isinstance(var, dict) or set(mean) != set(var):
            raise table.error("mean", "mean and var must be objects with the same keys")
        return cls(
            mean=mean,
            var=var,
            clip_obs=table.number("clip_obs", min_value=0.0, min_exclusive=True),
            epsilon=table.number("epsilon", min_value=0.0),
        )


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
        cell_file: The cell file the env was built from ("" when unknown).
        created: ISO 8601 time of saving (UTC); filled in when omitted.
        hri_env_version: Package version that trained it; filled in when omitted.
        normalization: The observation normalization the model expects, or None.
        training_config: The training configuration (``hri-env train``), or None.
        shield: The shield the model trained under, or None: ``name`` (the shield
            policy's), ``source`` (the policy name or path it was loaded from) and
            ``policy_file`` (the policy file's text, so that it can be rebuilt; null for
            a trained model as shield). ``policies.load`` wraps the model in it.
        source: Where the metadata came from: ``zip``, ``sidecar`` or ``inferred``
            (not stored).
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
    normalization: ObservationNormalization | None = None
    training_config: Mapping[str, Any] | None = None
    shield: Mapping[str, Any] | None = None
    source: str = field(default="zip", compare=False)

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready form (what the zip member holds)."""
        data = asdict(self)
        del data["source"]
        data["observation_keys"] = list(self.observation_keys)
        data["normalization"] = self.normalization.as_dict() if self.normalization else None
        data["training_config"] = dict(self.training_config) if self.training_config else None
        data["shield"] = dict(self.shield) if self.shield else None
        return data

    def to_json(self) -> str:
        """The metadata as a JSON document."""
        return json.dumps(self.as_dict(), indent=2) + "\n"

    @classmethod
    def from_mapping(cls, data: Any, path: str | Path = "<memory>") -> ModelMetadata:
        """Validate parsed JSON.

        The observation keys of a robot policy must be the env's; those of a learned
        operator (``action_type`` ``operator``) are checked where the operator loads it
        (:mod:`hri_env.human.learned`), which knows that observation. An ``env_id`` of
        :data:`hri_env.REMOVED_ENV_IDS` is invalid (:func:`removed_env_message`).

        Raises:
            ConfigError: Naming ``path`` and the key of the first missing or invalid value.
        """
        if not isinstance(data, dict):
            raise ConfigError(path, "<file>", "must be a JSON object")
        table = Table(data, path)
        env_id = table.string("env_id")
        if env_id in REMOVED_ENV_IDS:
            raise table.error("env_id", removed_env_message(env_id))
        keys = tuple(table.strings("observation_keys"))
        operator = data.get("action_type") == "operator"
        known = tuple(observation_space().keys())
        unknown = [] if operator else [k for k in keys if k not in known]
        if not keys or unknown:
            raise table.error(
                "observation_keys",
                f"must be a non-empty subset of {', '.join(known)}; got {list(keys)}"
                if not operator
                else "must be a non-empty list of the operator observation's keys",
            )
        metadata = cls(
            algorithm=table.string("algorithm", choices=ALGORITHMS),
            env_id=env_id,
            observation_keys=keys,
            # string() checked it is one of ACTION_TYPES, the values of ActionType
            action_type=cast(ActionType, table.string("action_type", choices=ACTION_TYPES)),
            training_seed=_integer(table, "training_seed", optional=True),
            timesteps=_integer(table, "timesteps"),
            cell_file=table.string("cell_file"),
            created=table.string("created"),
            hri_env_version=table.string("hri_env_version"),
            normalization=_normalization(table),
            training_config=_training_config(table),
            shield=_shield(table),
        )
        table.reject_unknown()
        return metadata


_ABSENT = object()


def _normalization(table: Table) -> ObservationNormalization | None:
    if table.raw("normalization", _ABSENT) in (None, _ABSENT):
        return None
    return ObservationNormalization.from_table(table.table("normalization"))


def _training_config(table: Table) -> dict[str, Any] | None:
    value = table.raw("training_config", _ABSENT)
    if value in (None, _ABSENT):
        return None
    if not isinstance(value, dict):
        raise table.error("training_config", f"must be an object or null, got {value!r}")
    return value


def _shield(table: Table) -> dict[str, Any] | None:
    value = table.raw("shield", _ABSENT)
    if value in (None, _ABSENT):
        return None
    keys = {"name", "source", "policy_file"}
    ok = isinstance(value, dict) and set(value) in (keys, keys | {"mode"})
    ok = ok and isinstance(value["name"], str) and isinstance(value["source"], str)
    ok = ok and value.get("mode", "min") in SHIELD_MODES
    if not ok or not isinstance(value["policy_file"], str | None):
        raise table.error(
            "shield",
            "must be null or an object with name and source (strings), policy_file "
            f"(the policy file's text, or null) and optionally mode ({', '.join(SHIELD_MODES)}), "
            f"got {value!r}",
        )
    return {"mode": "min", **value}  # models from before the modes: min


@overload
def _integer(table: Table, name: str) -> int: ...
@overload
def _integer(table: Table, name: str, *, optional: bool) -> int | None: ...
def _integer(table: Table, name: str, *, optional: bool = False) -> int | None:
    value = table.raw(name, _ABSENT if optional else None)
    if optional and (value is None or value is _ABSENT):
        return None
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise table.error(name, f"must be an integer >= 0, got {value!r}")
    return value


def metadata_path(model_path: str | Path) -> Path:
    """The side-car metadata file of a model (the older layout): ``NAME.zip`` -> ``NAME.json``."""
    return Path(model_path).with_suffix(".json")


def read_metadata(model_path: str | Path) -> ModelMetadata | None:
    """The metadata stored with a model: its zip member, else the side-car JSON, else None.

    Raises:
        ConfigError: If the model file is missing or not a zip, or the metadata is not
            valid JSON or holds an invalid value (naming the file and key).
    """
    path = Path(model_path)
    if not path.is_file():
        raise ConfigError(path, "<file>", "model file not found")
    try:
        with zipfile.ZipFile(path) as archive:
            text = (
                archive.read(METADATA_MEMBER).decode("utf-8")
                if METADATA_MEMBER in archive.namelist()
                else None
            )
    except zipfile.BadZipFile:
        raise ConfigError(
            path, "<file>", "not a stable-baselines3 model (not a zip file)"
        ) from None
    source, where = "zip", Path(f"{path}:{METADATA_MEMBER}")
    if text is None:
        where = metadata_path(path)
        if not where.is_file():
            return None
        source, text = "sidecar", where.read_text(encoding="utf-8")
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ConfigError(where, "<file>", f"invalid JSON: {exc}") from None
    metadata = ModelMetadata.from_mapping(data, where)
    return replace(metadata, source=source)
