"""Adapter that runs a trained stable-baselines3 model as a :class:`~hri_env.policies.Policy`.

A trained model is one file: ``NAME.zip`` as ``model.save`` writes it, with its metadata
(:class:`ModelMetadata`: env, cell, observation keys and normalization, action type,
training config) as one more member, ``hri_env_metadata.json``. Also loaded:

- the older layout, a side-car ``NAME.json`` beside the zip;
- a bare ``model.save`` zip: the metadata is inferred from the model (a
  :class:`ModelMetadataWarning` says so);
- an rl-zoo3 run folder (its model zip, and its ``vecnormalize.pkl`` for the observation
  normalization), likewise inferred.

stable-baselines3 (and torch) are imported only when a model is loaded or saved, so the
core package works without the ``[rl]`` extra.
"""

from __future__ import annotations

import json
import math
import pickle
import warnings
import zipfile
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, replace
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, Literal

import numpy as np

from hri_env import ENV_IDS, __version__
from hri_env.config import ConfigError, Table
from hri_env.fileio import atomic_path
from hri_env.human.controlled import ACTION_SIZE, observation_shapes
from hri_env.observation import Observation, observation_space, observation_values
from hri_env.policies.sb3_forward import FlatInput, NumpyActor
from hri_env.policies.shield import SHIELD_MODES
from hri_env.robot.command import ActionKind, Regime, SpeedCommand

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
        # VecNormalize's divisor, computed once (the same operations, so the same bits).
        std = {k: np.sqrt(v + self.epsilon) for k, v in self.var.items()}
        object.__setattr__(self, "_std", std)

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

        Raises:
            ConfigError: Naming ``path`` and the key of the first missing or invalid value.
        """
        if not isinstance(data, dict):
            raise ConfigError(path, "<file>", "must be a JSON object")
        table = Table(data, path)
        keys = tuple(table.strings("observation_keys"))
        operator = data.get("action_type") == "operator"
        known = tuple(observation_shapes() if operator else observation_space().keys())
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
    if type(action_space).__name__ == "Box" and shape == (ACTION_SIZE,):
        return "operator"
    return None


def save_with_metadata(model: Any, path: str | Path, metadata: ModelMetadata) -> Path:
    """Save a stable-baselines3 model with its metadata inside the zip (atomically).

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
    with atomic_path(zip_path) as temp:
        with temp.open("wb") as f:
            model.save(f)
        with zipfile.ZipFile(temp, "a") as archive:
            archive.writestr(METADATA_MEMBER, metadata.to_json())
    return zip_path


def _zip_data(path: Path) -> dict[str, Any]:
    """The ``data`` member of an SB3 zip (its constructor arguments and spaces, JSON)."""
    with zipfile.ZipFile(path) as archive:
        return json.loads(archive.read("data"))


def infer_algorithm(path: Path) -> str:
    """The SB3 class of a bare model zip, from its policy class and saved attributes.

    PPO and A2C share their policy class; a zip with PPO's ``clip_range`` is PPO, else A2C
    (either loads the network the same). DDPG uses TD3's policies and is read as TD3.
    """
    data = _zip_data(path)
    module = str(data.get("policy_class", {}).get("__module__", ""))
    for name in ("dqn", "sac", "td3"):
        if f".{name}." in module:
            return name.upper()
    return "PPO" if "clip_range" in data else "A2C"


def find_rl_zoo_model(folder: Path) -> tuple[Path, Path | None]:
    """The model zip and ``vecnormalize.pkl`` of an rl-zoo3 run folder.

    rl-zoo3 writes ``<run>/<env>.zip`` (the final model), ``<run>/best_model.zip`` and
    ``<run>/<env>/vecnormalize.pkl``; the final model is preferred.

    Raises:
        ConfigError: If the folder holds no model zip.
    """
    zips = sorted(folder.glob("*.zip"))
    final = [z for z in zips if z.stem not in ("best_model",) and not z.stem.startswith("rl_model")]
    chosen = final or [z for z in zips if z.stem == "best_model"] or zips
    if not chosen:
        raise ConfigError(folder, "<file>", "no model .zip in this folder (an rl-zoo3 run folder)")
    return chosen[0], find_vecnormalize(chosen[0])


def find_vecnormalize(zip_path: Path) -> Path | None:
    """rl-zoo3's ``vecnormalize.pkl`` for a model: beside it or in a sub-folder beside it."""
    candidates = [
        zip_path.parent / "vecnormalize.pkl",
        *sorted(zip_path.parent.glob("*/vecnormalize.pkl")),
    ]
    return next((c for c in candidates if c.is_file()), None)


def _read_vecnormalize(path: Path) -> ObservationNormalization | None:
    """The observation statistics of a pickled ``VecNormalize`` (needs stable-baselines3)."""
    _import_sb3()
    try:
        with path.open("rb") as f:
            vec_normalize = pickle.load(f)  # a file the user asked to load, as SB3 does
    except (OSError, pickle.UnpicklingError, EOFError) as exc:
        raise ConfigError(path, "<file>", f"cannot read VecNormalize statistics: {exc}") from None
    return ObservationNormalization.from_vec_normalize(vec_normalize)


def infer_metadata(
    model: Any, zip_path: Path, normalization: ObservationNormalization | None
) -> ModelMetadata:
    """Metadata of a model without any: what its spaces and saved attributes tell."""
    action_type = _action_type(model.action_space)
    if action_type is None:
        raise ConfigError(
            zip_path,
            "<file>",
            f"the model's action space {model.action_space} is neither Discrete(3) nor a "
            "Box of shape (1,): not a speed-modulation policy of this env",
        )
    keys = tuple(getattr(model.observation_space, "spaces", {}))
    known = tuple(observation_space().keys())
    if not keys or any(k not in known for k in keys):
        raise ConfigError(
            zip_path,
            "<file>",
            f"the model's observation space {model.observation_space} is not a Dict of the "
            f"env's keys ({', '.join(known)})",
        )
    seed = getattr(model, "seed", None)
    return ModelMetadata(
        algorithm=type(model).__name__ if type(model).__name__ in ALGORITHMS else "PPO",
        env_id=ENV_ID_OF_ACTION_TYPE[action_type],
        observation_keys=keys,
        action_type=action_type,
        training_seed=seed if isinstance(seed, int) else None,
        timesteps=int(getattr(model, "num_timesteps", 0)),
        cell_file="",
        normalization=normalization,
        source="inferred",
    )


class SB3Policy:
    """A trained stable-baselines3 model behind the :class:`~hri_env.policies.Policy` protocol.

    Discrete models (``Discrete(3)``) return a :class:`Regime`; continuous models return a
    speed override clipped to [0, 1]. Observations are normalized as in training (the
    metadata's ``normalization``). Fail safe: an observation with a non-finite value, or a
    non-finite action, gives a stop (``Regime.STOP`` or ``0.0``).

    Args:
        model_path: The model's ``.zip`` or an rl-zoo3 run folder.
        deterministic: Use the policy's mode instead of sampling.
        name: Identifier; defaults to the model file's stem (the folder's name for a folder).

    Raises:
        ImportError: If stable-baselines3 is not installed (the ``[rl]`` extra).
        ConfigError: If the model file is missing (the message names it), or the metadata
            is invalid or disagrees with the model.
    """

    def __init__(
        self, model_path: str | Path, deterministic: bool = True, name: str | None = None
    ) -> None:
        path = Path(model_path)
        vecnormalize: Path | None = None
        if path.is_dir():
            zip_path, vecnormalize = find_rl_zoo_model(path)
            default_name = path.name
        else:
            zip_path, default_name = path, path.stem
            if path.suffix == ".zip" and path.is_file():
                vecnormalize = find_vecnormalize(path)
        self.model_path = zip_path
        metadata = read_metadata(zip_path)
        sb3 = _import_sb3()
        algorithm_name = infer_algorithm(zip_path) if metadata is None else metadata.algorithm
        model = getattr(sb3, algorithm_name).load(zip_path, device="cpu")
        if metadata is None:
            normalization = _read_vecnormalize(vecnormalize) if vecnormalize else None
            metadata = infer_metadata(model, zip_path, normalization)
            found = f" and {vecnormalize.name}" if vecnormalize else ""
            warnings.warn(
                f"{zip_path}: no hri_env metadata (a bare model.save zip or an rl-zoo3 run); "
                f"inferred {metadata.algorithm}, {metadata.action_type} actions, env "
                f"{metadata.env_id}, observation keys from the model{found}; the cell it "
                "trained on is unknown. Save with hri_env.policies.sb3.save_with_metadata "
                "or hri-env train to keep them",
                ModelMetadataWarning,
                stacklevel=2,
            )
        self._setup(model, metadata, deterministic, name if name is not None else default_name)

    @classmethod
    def from_model(
        cls, model: Any, metadata: ModelMetadata, name: str, deterministic: bool = True
    ) -> SB3Policy:
        """A policy of a model in memory (evaluation during training)."""
        policy = cls.__new__(cls)
        policy.model_path = Path(f"<{name}>")
        policy._setup(model, metadata, deterministic, name)
        return policy

    def _setup(self, model: Any, metadata: ModelMetadata, deterministic: bool, name: str) -> None:
        if metadata.action_type == "operator":
            raise ConfigError(
                self.model_path,
                "action_type",
                "is a learned operator (hri-env train-operator), not a robot policy: give it "
                f"as --operator learned:{self.model_path}",
            )
        self.model = model
        self.metadata = metadata
        self._check_model()
        self.deterministic = deterministic
        self.name = name
        self.action_kind = ActionKind(self.metadata.action_type)
        self._discrete = self.action_kind is ActionKind.DISCRETE
        self._normalization = metadata.normalization
        # act() calls the network directly: model.predict() walks every module to set eval
        # mode and re-validates the observation each call (about 2/3 of its ~450 us).
        import torch

        torch.set_num_threads(1)  # batch-1 forwards: a thread pool only adds waiting
        self._no_grad = torch.no_grad
        self._as_tensor = torch.as_tensor
        self._network = self.model.policy
        self._network.set_training_mode(False)
        self._numpy = NumpyActor.of(self._network) if deterministic else None
        """The same action without torch (PPO and A2C MLPs), else None: the torch path."""
        spaces = self.model.observation_space.spaces
        self._shapes = {k: spaces[k].shape for k in self.metadata.observation_keys}
        self._dtypes = {k: spaces[k].dtype for k in self.metadata.observation_keys}
        self._flat: FlatInput | None = None
        """The numpy actor's input in one pass (normalized), else None."""
        if self._numpy is not None:
            norm = self._normalization
            self._flat = FlatInput(
                self._numpy.keys,
                self._shapes,
                {} if norm is None else norm.mean_std(),
                norm.clip_obs if norm is not None else math.inf,
            )

    def _check_model(self) -> None:
        meta_file = (
            metadata_path(self.model_path)
            if self.metadata.source == "sidecar"
            else Path(f"{self.model_path}:{METADATA_MEMBER}")
        )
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

        stable-baselines3 seeds Python's, numpy's and torch's global generators (and the
        model's env, if it has one), so a deterministic policy leaves them alone.
        """
        if seed is not None and not self.deterministic:
            self.model.set_random_seed(seed)

    def act(self, observation: Observation) -> SpeedCommand:
        """Run the model on the observation keys it was trained on.

        Gives the action ``model.predict`` gives on the ``VecNormalize``-d observation,
        without DQN's epsilon-greedy exploration.

        Raises:
            ValueError: If the observation lacks one of the model's keys or has a wrong shape.
        """
        stop: SpeedCommand = Regime.STOP if self._discrete else 0.0
        if self._flat is not None and self._numpy is not None:
            x = self._flat(observation, self.name)
            if x is None:
                return stop
            action = self._numpy.forward(x)
        else:
            inputs = observation_values(observation, self._shapes, f"model {self.name}")
            if not all(np.isfinite(v).all() for v in inputs.values()):
                return stop
            if self._normalization is not None:
                inputs = self._normalization.apply(inputs)
                inputs = {k: v.astype(self._dtypes[k], copy=False) for k, v in inputs.items()}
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

    @property
    def observation_keys(self) -> frozenset[str]:
        """The keys the model reads (its metadata's)."""
        return frozenset(self.metadata.observation_keys)

    def __repr__(self) -> str:
        return f"SB3Policy({str(self.model_path)!r}, deterministic={self.deterministic})"


class OperatorController:
    """A learned operator's model as a function: observation dict -> action (deterministic).

    Observations are normalized as in training; a non-finite observation or action gives
    the zero action (the person keeps still).

    Args:
        model: A stable-baselines3 model with the operator's action space.
        metadata: Its metadata (``action_type`` ``operator``).
    """

    def __init__(self, model: Any, metadata: ModelMetadata) -> None:
        import torch

        self.model = model
        self.metadata = metadata
        self._no_grad = torch.no_grad
        self._as_tensor = torch.as_tensor
        self._network = model.policy
        self._network.set_training_mode(False)
        space = model.action_space
        self._low, self._high = space.low.astype(float), space.high.astype(float)
        spaces = model.observation_space.spaces
        self._dtypes = {k: spaces[k].dtype for k in metadata.observation_keys}

    @classmethod
    def load(cls, path: str | Path) -> OperatorController:
        """Load a ``train-operator`` model zip.

        Raises:
            ConfigError: Missing file, no metadata, or not an operator model.
        """
        metadata = read_metadata(path)
        if metadata is None or metadata.action_type != "operator":
            found = "no hri_env metadata" if metadata is None else metadata.action_type
            raise ConfigError(
                path, "action_type", f"not a learned operator (train-operator); found {found}"
            )
        model = getattr(_import_sb3(), metadata.algorithm).load(path, device="cpu")
        if _action_type(model.action_space) != "operator":
            raise ConfigError(path, "action_type", f"model action space {model.action_space}")
        return cls(model, metadata)

    def __call__(self, observation: Mapping[str, np.ndarray]) -> np.ndarray:
        """The action for one observation (the model's mode, clipped to its Box)."""
        inputs = {k: np.asarray(observation[k]) for k in self.metadata.observation_keys}
        if not all(np.isfinite(v).all() for v in inputs.values()):
            return np.zeros(ACTION_SIZE)
        if self.metadata.normalization is not None:
            inputs = self.metadata.normalization.apply(inputs)
        inputs = {k: v.astype(self._dtypes[k], copy=False) for k, v in inputs.items()}
        with self._no_grad():
            batch = {k: self._as_tensor(v[None]) for k, v in inputs.items()}
            action = self._network._predict(batch, deterministic=True)[0].numpy()
        action = np.asarray(action, dtype=float)
        if not np.isfinite(action).all():
            return np.zeros(ACTION_SIZE)
        return np.clip(action, self._low, self._high)
