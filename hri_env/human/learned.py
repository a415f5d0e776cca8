"""``learned:PATH``: an operator driven by a model that ``hri-env train-operator`` made.

The person is a :class:`~hri_env.human.controlled.ControlledOperator`; at each robot view
it builds its observation, asks the model (its mode: deterministic) for a velocity
command and follows it until the next view. Its keypoints are then a deterministic
function of the episode's seed and the robot states shown, as for the reacting scripted
variants, so benchmark runs stay reproducible per seed.

The model file is loaded by ``hri_env.policies.sb3.OperatorController``; this module
imports it (and stable-baselines3, torch) only when a learned operator is made: the one
place where the human layer reaches above itself, so that ``learned:PATH`` works
wherever an operator name is accepted.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Final

import numpy as np

from hri_env.human.controlled import ControlledOperator
from hri_env.human.operator import RobotView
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

    def __init__(self, controller: Controller, name: str = "learned", **layout: object) -> None:
        super().__init__(name=name, **layout)  # type: ignore[arg-type]
        self.controller = controller

    def observe_robot(self, view: RobotView) -> None:
        """See the robot, then command the motion until the next view."""
        super().observe_robot(view)
        self.set_command(np.asarray(self.controller(self.observation()), dtype=float))


def learned_operator(spec: str, **layout: object) -> LearnedOperator:
    """The learned operator of a ``learned:PATH`` specification placed in a layout.

    Raises:
        ValueError: No such file.
        ConfigError: The file is not an operator model.
        ImportError: stable-baselines3 is not installed (the ``[rl]`` extra).
    """
    path = model_path(spec)
    from hri_env.policies.sb3 import OperatorController  # the model format lives there

    return LearnedOperator(OperatorController.load(path), name=spec, **layout)
