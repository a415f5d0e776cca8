"""``make_operator``: an operator from the name or path the env's ``operator=`` takes."""

from __future__ import annotations

from pathlib import Path
from typing import Unpack

from hri_env.human.learned import is_learned, learned_operator
from hri_env.human.motions import is_motions, motion_operator
from hri_env.human.operator import NoOperator, Operator, OperatorLayout
from hri_env.human.replay import ReplayOperator
from hri_env.human.scripted import ScriptedOperator
from hri_env.presets import OPERATOR_NAMES, SCRIPTED_VARIANTS


def make_operator(name_or_path: str | Path, **layout: Unpack[OperatorLayout]) -> Operator:
    """An operator by variant name, or a replay of a recording file.

    Args:
        name_or_path: One of ``OPERATOR_NAMES``, ``motions:DIR`` (a folder of BVH clips,
            :mod:`hri_env.human.motions`), ``learned:PATH`` (a ``train-operator`` model,
            :mod:`hri_env.human.learned`) or the path of a recording (.npz).
        **layout: Keyword arguments of :class:`ScriptedOperator` (cell layout and
            ranges); ignored by "none" and by replays.

    Raises:
        ValueError: Neither a known name nor an existing file.
    """
    if isinstance(name_or_path, str) and name_or_path in SCRIPTED_VARIANTS:
        return ScriptedOperator(name_or_path, **layout)
    if name_or_path == "none":
        return NoOperator()
    if is_motions(name_or_path):
        return motion_operator(str(name_or_path), **layout)
    if is_learned(name_or_path):
        return learned_operator(str(name_or_path), **layout)
    path = Path(name_or_path)
    if path.is_file():
        return ReplayOperator(path)
    raise ValueError(
        f"unknown operator {str(name_or_path)!r}: expected one of {', '.join(OPERATOR_NAMES)}, "
        "motions:DIR, learned:MODEL.zip or the path of an existing recording file (.npz)"
    )
