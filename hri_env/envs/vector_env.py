"""The native vector envs of the cell: N cells stepped together, one action row each.

``gym.make_vec("hri_env/IiwaCell-v3", num_envs=N, vectorization_mode="vector_entry_point")``
returns :class:`IiwaCellVectorEnv` (``IiwaCellContinuous-v3``:
:class:`IiwaCellContinuousVectorEnv`). Cell i is the single env of the same id: with
``reset(seed=s)`` it is seeded with s + i (as Gymnasium's vector envs do) and runs the
episode the single env runs with seed s + i, to the last digit. The cells share the
simulation's read-only parts (robot model, task, stop bound, floor view), so a cell costs
its per-episode state only. A step runs in stages over the cells: each cell's executor
(``IiwaCellEnv.move``), the robot's kinematics at every cell's frame end in one batch
(:func:`~hri_env.sim.cell_sim.robot_at`), the rest of every cell's frame with all their
ground truths' pair distances in one call (``cell_env.sense_envs``), every cell's
judgement with the SSM and PFL of all their samples in one batch
(``judging.judge_frames``), every cell's stop data and observation in one call
(``CellSimulation.observe``), then each cell's info (``IiwaCellEnv.finish_step``).

Autoreset follows Gymnasium's ``autoreset_mode`` (``metadata["autoreset_mode"]``):
next-step (the default: the step after a cell's episode ended resets it and returns the
first observation, reward 0), same-step (the ending step returns the new episode's first
observation, the last one in ``infos["final_obs"]`` and its info in
``infos["final_info"]``) or disabled (a cell whose episode ended is not stepped until
``reset(options={"reset_mask": mask})`` resets it: its row keeps its last observation
and flags, reward 0, no infos; so a batch of episodes runs to its longest one).
``infos`` holds each single-env key as an array over the cells with its mask ``_key``.

Bad actions: an array of another shape, or of floats for the discrete env, is a
ValueError naming the expected one; an action that is no command (out of range, NaN)
stops its cell only (the executor's fail-safe stop, as a sensor fault does), which
``infos["invalid_action"]`` says, and ``infos["invalid_actions"]`` counts per episode.

Example:
    >>> import gymnasium as gym
    >>> import numpy as np
    >>> import hri_env
    >>> envs = gym.make_vec("hri_env/IiwaCell-v3", num_envs=3, cycles=1, sensor="perfect",
    ...                     vectorization_mode="vector_entry_point")
    >>> obs, infos = envs.reset(seed=0)
    >>> obs["distances_m"].shape  # a row per cell
    (3, 108)
    >>> obs, reward, terminated, truncated, infos = envs.step(np.array([2, 7, 1]))
    >>> infos["invalid_action"].tolist(), infos["regime"].tolist()
    ([False, True, False], ['full', 'stop', 'reduced'])
    >>> envs.close()
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from copy import deepcopy
from typing import Any, cast

import gymnasium as gym
import numpy as np
from gymnasium.spaces import Discrete
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space, concatenate, create_empty_array

from hri_env.envs.cell_env import IiwaCellContinuousEnv, IiwaCellEnv, sense_envs
from hri_env.envs.judging import judge_frames
from hri_env.envs.wrappers import OperatorMix, StepHooks, StepResult
from hri_env.observation import Observation, closest_pairs, observation_row
from hri_env.robot.command import SpeedCommand, regime_name, stop_action
from hri_env.sim.cell_sim import robot_at
from hri_env.type_aliases import BoolArray, FloatArray

VectorStepResult = tuple[dict[str, Any], FloatArray, BoolArray, BoolArray, dict[str, Any]]
"""Observations, rewards, terminations, truncations and infos of every cell."""


def stack_infos(num_envs: int, entries: list[tuple[int, dict[str, Any]]]) -> dict[str, Any]:
    """The vector infos of per-cell ``(cell, info)`` entries, key by key.

    What Gymnasium's ``VectorEnv._add_info`` of each entry in turn gives: each key an
    (N, ...) array (numbers, bools and numpy scalars typed as the first cell's value;
    arrays stacked; anything else, and ``final_obs``, an object array), a dict a nested
    dict, and ``_key`` the mask of the cells that have it.
    """
    grouped: dict[str, list[tuple[int, Any]]] = {}
    for cell, info in entries:
        for key, value in info.items():
            grouped.setdefault(key, []).append((cell, value))
    infos: dict[str, Any] = {}
    for key, items in grouped.items():
        cells = [cell for cell, _ in items]
        values = [value for _, value in items]
        first = values[0]
        array: Any
        if key != "final_obs" and isinstance(first, dict):
            array = stack_infos(num_envs, items)
        elif key != "final_obs" and (
            type(first) in (int, float, bool) or isinstance(first, np.number)
        ):
            array = np.zeros(num_envs, dtype=type(first))
            array[cells] = values
        elif key != "final_obs" and isinstance(first, np.ndarray):
            array = np.zeros((num_envs, *first.shape), dtype=first.dtype)
            array[cells] = np.stack(values)
        else:
            array = np.full(num_envs, None, dtype=object)
            for cell, value in items:
                array[cell] = value
        mask = np.zeros(num_envs, dtype=np.bool_)
        mask[cells] = True
        infos[key], infos[f"_{key}"] = array, mask
    return infos


def step_hooks(front: gym.Env, cell: IiwaCellEnv) -> list[StepHooks]:
    """The step hooks of the layers from ``front`` in to ``cell``, outermost first.

    Raises:
        ValueError: On a layer that is neither a :class:`StepHooks` nor an
            :class:`OperatorMix` (whose step is its inner env's).
    """
    hooks: list[StepHooks] = []
    layer = front
    while layer is not cell:
        if isinstance(layer, StepHooks):
            hooks.append(layer)
        elif not isinstance(layer, OperatorMix):
            raise ValueError(
                f"a vector env cell's wrapper must be a StepHooks wrapper or an OperatorMix, "
                f"got {type(layer).__name__}"
            )
        layer = layer.env
    return hooks


class IiwaCellVectorEnv(VectorEnv):
    """N cells of :class:`~hri_env.envs.cell_env.IiwaCellEnv`, actions ``(N,)`` integers.

    Args:
        num_envs: Number of cells N (>= 1).
        wrap: Wraps each cell in the single env's training wrappers (e.g.
            ``lambda cell: ShieldAction(cell, shield)``): every layer a
            :class:`~hri_env.envs.wrappers.StepHooks` or an
            :class:`~hri_env.envs.wrappers.OperatorMix` around the cell; cell i is then
            the wrapped single env (its resets go through the wrappers, its staged step
            between their hooks). None: the bare cells.
        autoreset_mode: An :class:`~gymnasium.vector.AutoresetMode` or its value
            (``"NextStep"``, ``"SameStep"``, ``"Disabled"``).
        copy: Return copies of the observations (else arrays that the next step
            overwrites, as Gymnasium's ``SyncVectorEnv(copy=False)``).
        **env_kwargs: The single env's arguments (``cycles``, ``operator``, ``sensor``, ...),
            the same for every cell.

    Raises:
        ValueError: On a bad ``num_envs`` or ``autoreset_mode``, a wrapper layer of
            another kind, or the single env's errors.
    """

    env_class: type[IiwaCellEnv] = IiwaCellEnv
    """The single env each cell is."""

    def __init__(
        self,
        num_envs: int = 1,
        *,
        wrap: Callable[[IiwaCellEnv], gym.Env] | None = None,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        copy: bool = True,
        **env_kwargs: Any,
    ) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        try:
            self.autoreset_mode = AutoresetMode(autoreset_mode)
        except ValueError:
            modes = ", ".join(repr(mode.value) for mode in AutoresetMode)
            message = f"autoreset_mode must be one of {modes}, got {autoreset_mode!r}"
            raise ValueError(message) from None
        first = self.env_class(**env_kwargs)
        parts = first.sim.parts
        self.envs: list[IiwaCellEnv] = [first] + [
            self.env_class(**env_kwargs, parts=parts) for _ in range(num_envs - 1)
        ]
        self.fronts: list[gym.Env] = [cell if wrap is None else wrap(cell) for cell in self.envs]
        """Each cell as its user steps it: the cell, or its wrappers around it."""
        self._hooks = [
            step_hooks(front, cell) for front, cell in zip(self.fronts, self.envs, strict=True)
        ]
        self.num_envs = num_envs
        self.single_observation_space = self.fronts[0].observation_space
        self.single_action_space = self.fronts[0].action_space
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.metadata = {**first.metadata, "autoreset_mode": self.autoreset_mode}
        self.render_mode = first.render_mode
        self._observations = cast(
            "dict[str, Any]", create_empty_array(self.single_observation_space, num_envs)
        )
        self._cell_obs: list[Observation] = [{} for _ in range(num_envs)]
        self._rewards = np.zeros(num_envs)
        self._terminations = np.zeros(num_envs, dtype=np.bool_)
        self._truncations = np.zeros(num_envs, dtype=np.bool_)
        self._autoreset = np.zeros(num_envs, dtype=np.bool_)
        self._invalid_actions = np.zeros(num_envs, dtype=np.int64)
        self._stop_action = stop_action(first.action_kind)
        self.cell_infos: list[dict[str, Any] | None] = [None] * num_envs
        """Each cell's info of the last step as its single env gave it (before an
        autoreset), or of its reset; None for a cell the last step did not step."""
        self._started = False
        self.copy = copy

    # ------------------------------------------------------------------ episodes

    def reset(
        self,
        *,
        seed: int | Sequence[int | None] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[dict[str, Any], dict[str, Any]]:
        """Reset every cell, or those of ``options["reset_mask"]``.

        Args:
            seed: None, an int s (cell i gets s + i) or one seed (or None) per cell.
            options: The single env's reset options (``operator``), given to each reset
                cell, and ``reset_mask``: an (N,) bool array of the cells to reset.

        Raises:
            ValueError: On a seed list of another length or a bad ``reset_mask``.
        """
        seeds = self._seeds(seed)
        options = dict(options or {})
        mask = self._reset_mask(options.pop("reset_mask", None))
        entries: list[tuple[int, dict[str, Any]]] = []
        for i in np.flatnonzero(mask).tolist():
            self._cell_obs[i], info = self.fronts[i].reset(seed=seeds[i], options=options)
            self.cell_infos[i] = info = self._fresh(i, info)
            entries.append((i, info))
        infos = stack_infos(self.num_envs, entries)
        self._terminations[mask] = self._truncations[mask] = self._autoreset[mask] = False
        self._started = True
        return self._batched_observations(), infos

    def step(self, actions: Any) -> VectorStepResult:
        """Step every cell with its row of ``actions``; see the module docstring.

        Raises:
            RuntimeError: Before :meth:`reset`.
            ValueError: On an action array of another shape or kind (the expected one named).
        """
        if not self._started:
            raise RuntimeError("reset() must be called before step()")
        parked = self.autoreset_mode is AutoresetMode.DISABLED
        entries: list[tuple[int, dict[str, Any]]] = []
        stepping = np.flatnonzero(~self._autoreset).tolist()
        commands, invalid = self._commands(actions, stepping)
        moved = [self.envs[i].move(commands[i]) for i in stepping]
        robots = robot_at(self.envs[0].sim.model, [states[-1] for states in moved]) if moved else []
        frames = sense_envs([self.envs[i] for i in stepping], moved, robots)
        judgements = judge_frames(
            [self.envs[i].frame_judge for i in stepping],
            frames,
            [regime_name(commands[i]) for i in stepping],
        )
        batch = self.envs[0].sim.observe(frames) if frames else {}
        advanced = {
            i: (frame, observation_row(batch, row), closest, judgement)
            for row, (i, frame, closest, judgement) in enumerate(
                zip(
                    stepping,
                    frames,
                    closest_pairs(batch) if frames else [],
                    judgements,
                    strict=True,
                )
            )
        }
        renewed: list[int] = []
        for i, front in enumerate(self.fronts):
            self.cell_infos[i] = None
            if self._autoreset[i] and parked:
                self._rewards[i] = 0.0
                continue
            if self._autoreset[i]:
                self._cell_obs[i], info = front.reset()
                renewed.append(i)
                self.cell_infos[i] = info = self._fresh(i, info)
                self._rewards[i] = 0.0
                self._terminations[i] = self._truncations[i] = False
            else:
                self._invalid_actions[i] += invalid[i]
                result: StepResult = self.envs[i].finish_step(commands[i], *advanced[i])
                result[4]["invalid_action"] = bool(invalid[i])
                result[4]["invalid_actions"] = int(self._invalid_actions[i])
                for hook in reversed(self._hooks[i]):
                    result = hook.after_step(result)
                obs, reward, terminated, truncated, info = result
                self._cell_obs[i], self._rewards[i] = obs, float(reward)
                self._terminations[i], self._truncations[i] = terminated, truncated
                self.cell_infos[i] = info
                if self.autoreset_mode is AutoresetMode.SAME_STEP and (terminated or truncated):
                    entries.append((i, {"final_obs": obs, "final_info": info}))
                    self._cell_obs[i], info = front.reset()
                    renewed.append(i)
                    info = self._fresh(i, info)
            entries.append((i, info))
        infos = stack_infos(self.num_envs, entries)
        self._autoreset = self._terminations | self._truncations
        if self.autoreset_mode is AutoresetMode.SAME_STEP:
            self._autoreset[:] = False
        return (
            self._stepped_observations(stepping, batch, advanced, renewed),
            self._rewards.copy(),
            self._terminations.copy(),
            self._truncations.copy(),
            infos,
        )

    def _stepped_observations(
        self,
        stepping: list[int],
        batch: dict[str, Any],
        advanced: dict[int, tuple[Any, Observation, Any, Any]],
        renewed: list[int],
    ) -> dict[str, Any]:
        """The observations after a step, the stepped cells' rows copied from ``batch``.

        A stepped cell's observation is its row of ``batch``, a cell reset in the step
        (``renewed``) has its reset's, a parked cell keeps its row. Where a cell's wrappers
        changed its observation, every row comes from its cell
        (:meth:`_batched_observations`).
        """
        fresh = set(renewed)
        kept = [(row, i) for row, i in enumerate(stepping) if i not in fresh]
        keys = self._observations.keys()
        if (
            batch.keys() != keys
            or any(self._cell_obs[i] is not advanced[i][1] for _, i in kept)
            or any(self._cell_obs[i].keys() != keys for i in renewed)
        ):
            return self._batched_observations()
        rows, cells = [row for row, _ in kept], [i for _, i in kept]
        whole = len(rows) == len(stepping)
        for key, values in batch.items():
            self._observations[key][cells] = values if whole else values[rows]
        for i in renewed:
            for key, value in self._cell_obs[i].items():
                self._observations[key][i] = value
        return deepcopy(self._observations) if self.copy else self._observations

    def _batched_observations(self) -> dict[str, Any]:
        """The cells' observations stacked (copied unless ``copy`` is off)."""
        self._observations = cast(
            "dict[str, Any]",
            concatenate(self.single_observation_space, self._cell_obs, self._observations),
        )
        return deepcopy(self._observations) if self.copy else self._observations

    def _fresh(self, cell: int, info: dict[str, Any]) -> dict[str, Any]:
        """A reset cell's info, its invalid-action count restarted."""
        self._invalid_actions[cell] = 0
        return {**info, "invalid_action": False, "invalid_actions": 0}

    def _seeds(self, seed: int | Sequence[int | None] | None) -> list[int | None]:
        if seed is None:
            return [None] * self.num_envs
        if isinstance(seed, int | np.integer):
            return [int(seed) + i for i in range(self.num_envs)]
        seeds = list(seed)
        if len(seeds) != self.num_envs:
            raise ValueError(f"seed must be one per cell ({self.num_envs}), got {len(seeds)}")
        return seeds

    def _reset_mask(self, mask: Any) -> BoolArray:
        if mask is None:
            return np.ones(self.num_envs, dtype=np.bool_)
        if (
            not isinstance(mask, np.ndarray)
            or mask.shape != (self.num_envs,)
            or mask.dtype != np.bool_
        ):
            raise ValueError(
                f"options['reset_mask'] must be a ({self.num_envs},) bool array, got {mask!r}"
            )
        if not self._started and not mask.all():
            raise ValueError("the first reset must reset every cell (no reset_mask)")
        return mask

    # ------------------------------------------------------------------- actions

    def _commands(
        self, actions: Any, stepping: list[int]
    ) -> tuple[dict[int, SpeedCommand], BoolArray]:
        """The stepping cells' commands, and which actions were no command.

        An action that is no command is the stop action instead; the cell's wrappers
        then make the command of what reaches the cell (their ``before_step``).
        """
        array = np.asarray(actions)
        shape = self.action_space.shape
        integral = isinstance(self.single_action_space, Discrete)
        kind_ok = array.dtype.kind in "iu" if integral else array.dtype.kind == "f"
        if array.shape != shape or not kind_ok:
            expected = "integers" if integral else "floats"
            raise ValueError(
                f"actions must be an array of shape {shape} of {expected} (one row per cell), "
                f"got shape {array.shape} dtype {array.dtype}"
            )
        commands: dict[int, SpeedCommand] = {}
        invalid = np.zeros(self.num_envs, dtype=np.bool_)
        for i in stepping:
            cell, action = self.envs[i], array[i]
            try:
                cell.command_of(action)
            except ValueError:
                action = self._stop_action
                invalid[i] = True
            for hook in self._hooks[i]:
                action = hook.before_step(action)
            commands[i] = cell.command_of(action)
        return commands, invalid

    # ------------------------------------------------------------- cell access

    def get_attr(self, name: str) -> tuple[Any, ...]:
        """Each cell's attribute ``name`` (of its single env)."""
        return tuple(getattr(env, name) for env in self.envs)

    def set_attr(self, name: str, values: Any | Sequence[Any]) -> None:
        """Set each cell's attribute ``name``: one value for all, or a sequence of N."""
        if not isinstance(values, list | tuple):
            values = [values] * self.num_envs
        if len(values) != self.num_envs:
            raise ValueError(f"values must be one per cell ({self.num_envs}), got {len(values)}")
        for env, value in zip(self.envs, values, strict=True):
            setattr(env, name, value)

    def call(self, name: str, *args: Any, **kwargs: Any) -> tuple[Any, ...]:
        """Call each cell's method ``name`` (or read its attribute); the results."""
        results = []
        for env in self.envs:
            member = getattr(env, name)
            results.append(member(*args, **kwargs) if callable(member) else member)
        return tuple(results)

    def render(self) -> tuple[np.ndarray, ...] | None:
        """Each cell's RGB image (``render_mode="rgb_array"``), else None."""
        if self.render_mode != "rgb_array":
            return None
        return tuple(image for image in self.call("render") if image is not None)

    def close_extras(self, **kwargs: Any) -> None:
        """Close every cell."""
        for env in self.envs:
            env.close()


class IiwaCellContinuousVectorEnv(IiwaCellVectorEnv):
    """N cells of :class:`~hri_env.envs.cell_env.IiwaCellContinuousEnv`: actions ``(N, 1)``."""

    env_class = IiwaCellContinuousEnv


__all__ = ["IiwaCellContinuousVectorEnv", "IiwaCellVectorEnv"]
