"""The native vector env as a stable-baselines3 ``VecEnv``: ``PPO(..., env=adapter)``.

SB3 resets a finished env inside the step that ended it, so :class:`SB3VectorEnv`
drives the vector env in Gymnasium's same-step autoreset mode and turns its results into
SB3's: a list of per-cell infos, the last observation of a finished episode in
``info["terminal_observation"]``, ``info["TimeLimit.truncated"]`` for a truncation, and
the new episode's first info in ``reset_infos``. The result is what
``DummyVecEnv`` of the single envs gives (tests: cell by cell, to the last digit).

Example:
    >>> from hri_env.envs.vector_env import IiwaCellVectorEnv
    >>> venv = SB3VectorEnv(IiwaCellVectorEnv(2, autoreset_mode="SameStep", cycles=1))
    >>> venv.seed(0)
    [0, 1]
    >>> obs = venv.reset()
    >>> obs["distances_m"].shape
    (2, 108)
    >>> venv.close()
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any, cast

import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.env_util import is_wrapped
from stable_baselines3.common.vec_env import VecEnv
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvStepReturn

from hri_env.envs.vector_env import IiwaCellVectorEnv


def cell_info(infos: dict[str, Any], cell: int) -> dict[str, Any]:
    """Cell ``cell``'s info from a vector env's ``infos`` (arrays with ``_key`` masks)."""
    info: dict[str, Any] = {}
    for key, value in infos.items():
        if key.startswith("_"):
            continue
        mask = infos.get(f"_{key}")
        if mask is not None and not mask[cell]:
            continue
        if isinstance(value, dict):
            info[key] = cell_info(value, cell)
        else:
            item = value[cell]
            info[key] = item.item() if isinstance(item, np.generic) else item
    return info


class SB3VectorEnv(VecEnv):
    """An :class:`~hri_env.envs.vector_env.IiwaCellVectorEnv` behind SB3's ``VecEnv``.

    Args:
        envs: The vector env, in same-step autoreset mode (``autoreset_mode="SameStep"``).

    Raises:
        ValueError: On a vector env in another autoreset mode.
    """

    def __init__(self, envs: IiwaCellVectorEnv) -> None:
        if envs.autoreset_mode is not AutoresetMode.SAME_STEP:
            raise ValueError(
                "SB3 resets a finished env in the step that ended it: build the vector env "
                f"with autoreset_mode='SameStep', not {envs.autoreset_mode.value!r}"
            )
        self.envs = envs
        self.render_mode = envs.render_mode
        super().__init__(envs.num_envs, envs.single_observation_space, envs.single_action_space)
        self._actions: np.ndarray | None = None

    def reset(self) -> dict[str, np.ndarray]:
        """Reset every cell with the seeds of :meth:`seed` and the options of ``set_options``.

        Raises:
            ValueError: On options that differ between cells (the vector env takes one set).
        """
        options = self._options[0]
        if any(other != options for other in self._options[1:]):
            raise ValueError("the cells of one vector env take the same reset options")
        seeds = None if all(seed is None for seed in self._seeds) else self._seeds
        obs, _ = self.envs.reset(seed=seeds, options=options or None)
        self.reset_infos = [dict(cast("dict[str, Any]", info)) for info in self.envs.cell_infos]
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        """Keep ``actions`` for :meth:`step_wait`."""
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        """Step every cell; SB3's observations, rewards, dones and infos."""
        if self._actions is None:
            raise RuntimeError("step_async must be called before step_wait")
        actions, self._actions = self._actions, None
        obs, rewards, terminated, truncated, infos = self.envs.step(actions)
        dones = terminated | truncated
        cell_infos: list[dict[str, Any]] = []
        for i in range(self.num_envs):
            # Same-step autoreset steps every cell: its own info is the step's (the
            # ending step's, for a cell that reset), not rebuilt from the stacked arrays.
            info = dict(cast("dict[str, Any]", self.envs.cell_infos[i]))
            if dones[i]:
                self.reset_infos[i] = cell_info(infos, i)
                info["terminal_observation"] = infos["final_obs"][i]
            info["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
            cell_infos.append(info)
        return obs, rewards.astype(np.float32), dones, cell_infos

    def close(self) -> None:
        """Close the vector env."""
        self.envs.close()

    def get_images(self) -> Sequence[np.ndarray | None]:
        """Each cell's RGB image (``render_mode="rgb_array"``)."""
        return list(self.envs.call("render"))

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """Attribute ``attr_name`` of the selected cells (in their wrappers, outermost first)."""
        return [self.envs.fronts[i].get_wrapper_attr(attr_name) for i in self._indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set attribute ``attr_name`` of the selected cells (their outermost wrappers)."""
        for i in self._indices(indices):
            setattr(self.envs.fronts[i], attr_name, value)

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **kwargs: Any
    ) -> list[Any]:
        """Call method ``method_name`` of the selected cells (found as :meth:`get_attr`)."""
        return [
            self.envs.fronts[i].get_wrapper_attr(method_name)(*method_args, **kwargs)
            for i in self._indices(indices)
        ]

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        """Whether each selected cell is wrapped in ``wrapper_class``."""
        return [is_wrapped(self.envs.fronts[i], wrapper_class) for i in self._indices(indices)]

    def _indices(self, indices: VecEnvIndices) -> Iterable[int]:
        if indices is None:
            return range(self.num_envs)
        if isinstance(indices, int):
            return [indices]
        return indices
