"""Adapter that runs a trained stable-baselines3 model as a :class:`~hri_env.policies.Policy`.

The model file and its metadata are :mod:`hri_env.model_file`'s; stable-baselines3 (and
torch) are imported only when a model is loaded, so the core package works without the
``[rl]`` extra.
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from hri_env.config import ConfigError
from hri_env.model_file import (
    METADATA_MEMBER,
    ModelMetadata,
    ModelMetadataWarning,
    action_type_of,
    find_rl_zoo_model,
    find_vecnormalize,
    import_sb3,
    infer_algorithm,
    infer_metadata,
    metadata_path,
    read_metadata,
    read_vecnormalize,
)
from hri_env.observation import Observation, observation_values
from hri_env.policies.sb3_forward import FlatInput, NumpyActor
from hri_env.robot.command import ActionKind, Regime, SpeedCommand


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
        sb3 = import_sb3()
        algorithm_name = infer_algorithm(zip_path) if metadata is None else metadata.algorithm
        model = getattr(sb3, algorithm_name).load(zip_path, device="cpu")
        if metadata is None:
            normalization = read_vecnormalize(vecnormalize) if vecnormalize else None
            metadata = infer_metadata(model, zip_path, normalization)
            found = f" and {vecnormalize.name}" if vecnormalize else ""
            warnings.warn(
                f"{zip_path}: no hri_env metadata (a bare model.save zip or an rl-zoo3 run); "
                f"inferred {metadata.algorithm}, {metadata.action_type} actions, env "
                f"{metadata.env_id}, observation keys from the model{found}; the cell it "
                "trained on is unknown. Save with hri_env.model_file.save_with_metadata "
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
        found = action_type_of(self.model.action_space)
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
