"""``learned:PATH``: an operator driven by a model that ``hri-env train-operator`` made.

The person is a :class:`~hri_env.human.controlled.ControlledOperator`; at each robot view
it builds its observation, asks the model (its mode: deterministic) for a velocity
command and follows it until the next view. Its keypoints are then a deterministic
function of the episode's seed and the robot states shown, as for the reacting scripted
variants, so benchmark runs stay reproducible per seed.

:class:`OperatorController` runs the model (its file format is
:mod:`hri_env.model_file`'s); stable-baselines3 and torch are imported only when a
learned operator is made, so ``learned:PATH`` works wherever an operator name is
accepted and the core needs neither.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, Final, Unpack

import numpy as np

from hri_env.config import ConfigError
from hri_env.human.controlled import ACTION_SIZE, ControlledOperator, observation_shapes
from hri_env.human.operator import OperatorLayout, RobotView
from hri_env.model_file import ModelMetadata, action_type_of, import_sb3, read_metadata
from hri_env.type_aliases import FloatArray

PREFIX: Final = "learned:"

Controller = Callable[[Mapping[str, FloatArray]], FloatArray]
"""Observation dict -> action (``ACTION_SIZE`` values in [-1, 1])."""


def is_learned(name: object) -> bool:
    """Whether an operator name is a ``learned:PATH`` specification."""
    return isinstance(name, str) and name.startswith(PREFIX)


def model_path(spec: str) -> Path:
    """The model file of a ``learned:PATH`` specification.

    Raises:
        ValueError: Not a ``learned:`` name, or no such file.
    """
    if not is_learned(spec):
        raise ValueError(f"not a learned operator: {spec!r} (expected learned:PATH)")
    path = Path(spec[len(PREFIX) :])
    if not path.is_file():
        raise ValueError(f"learned operator: no model file {path} (made by hri-env train-operator)")
    return path


class LearnedOperator(ControlledOperator):
    """A controlled person whose commands come from ``controller`` at every robot view.

    Args:
        controller: Observation -> action.
        name: The operator's name (``learned:PATH``).
        **layout: The cell layout (``ControlledOperator``'s arguments).
    """

    def __init__(
        self, controller: Controller, name: str = "learned", **layout: Unpack[OperatorLayout]
    ) -> None:
        super().__init__(name=name, **layout)
        self.controller = controller

    def observe_robot(self, view: RobotView) -> None:
        """See the robot, then command the motion until the next view."""
        super().observe_robot(view)
        self.set_command(np.asarray(self.controller(self.observation()), dtype=float))


def learned_operator(spec: str, **layout: Unpack[OperatorLayout]) -> LearnedOperator:
    """The learned operator of a ``learned:PATH`` specification placed in a layout.

    Raises:
        ValueError: No such file.
        ConfigError: The file is not an operator model.
        ImportError: stable-baselines3 is not installed (the ``[rl]`` extra).
    """
    return LearnedOperator(OperatorController.load(model_path(spec)), name=spec, **layout)


class OperatorController:
    """A learned operator's model as a function: observation dict -> action (deterministic).

    Observations are normalized as in training; a non-finite observation or action gives
    the zero action (the person keeps still).

    Args:
        model: A stable-baselines3 model with the operator's action space.
        metadata: Its metadata (``action_type`` ``operator``).
    """

    def __init__(self, model: Any, metadata: ModelMetadata) -> None:
        self.model = model
        self.metadata = metadata
        space = model.action_space
        self._low, self._high = space.low.astype(float), space.high.astype(float)
        spaces = model.observation_space.spaces
        self._dtypes = {k: spaces[k].dtype for k in metadata.observation_keys}

    @classmethod
    def load(cls, path: str | Path) -> OperatorController:
        """Load a ``train-operator`` model zip.

        Raises:
            ConfigError: Missing file, no metadata, not an operator model, or observation
                keys that are not the operator observation's.
        """
        metadata = read_metadata(path)
        if metadata is None or metadata.action_type != "operator":
            found = "no hri_env metadata" if metadata is None else metadata.action_type
            raise ConfigError(
                path, "action_type", f"not a learned operator (train-operator); found {found}"
            )
        known = observation_shapes()
        if any(k not in known for k in metadata.observation_keys):
            raise ConfigError(
                path,
                "observation_keys",
                f"must be a non-empty subset of {', '.join(known)}; "
                f"got {list(metadata.observation_keys)}",
            )
        model = getattr(import_sb3(), metadata.algorithm).load(path, device="cpu")
        shape = getattr(model.action_space, "shape", None)
        if action_type_of(model.action_space) != "operator" or shape != (ACTION_SIZE,):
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
        action, _ = self.model.policy.predict(inputs, deterministic=True)
        action = np.asarray(action, dtype=float)
        if not np.isfinite(action).all():
            return np.zeros(ACTION_SIZE)
        return np.clip(action, self._low, self._high)
