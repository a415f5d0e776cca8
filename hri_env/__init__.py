"""hri_env: evaluate, train and deploy speed-modulation policies for a collaborative robot cell.

Importing the package registers the Gymnasium environments; their ids are in
:data:`ENV_IDS`. The environment modules are imported only by ``gym.make``.
"""

import gymnasium as gym

__version__ = "0.1.0"

_ENVS: dict[str, str] = {
    "IiwaCell-v3": "hri_env.envs.cell_env:IiwaCellEnv",
    "IiwaCellContinuous-v3": "hri_env.envs.cell_env:IiwaCellContinuousEnv",
}
"""Env name -> entry point; bump vN on any change that can change results."""

_VECTOR_ENVS: dict[str, str] = {
    "IiwaCell-v3": "hri_env.envs.vector_env:IiwaCellVectorEnv",
    "IiwaCellContinuous-v3": "hri_env.envs.vector_env:IiwaCellContinuousVectorEnv",
}
"""Env name -> its native vector env (``gym.make_vec``'s ``"vector_entry_point"`` mode)."""

ENV_IDS: tuple[str, ...] = tuple(f"hri_env/{name}" for name in _ENVS)
"""The robot's envs, discrete then continuous."""

REMOVED_ENV_IDS: dict[str, str] = {
    "hri_env/IiwaCell-v2": ENV_IDS[0],
    "hri_env/IiwaCellContinuous-v2": ENV_IDS[1],
}
"""Env ids no longer registered -> the env that replaces each (version 2: a keypoint the
tracker lost was nobody). A model or training config that names one is an error that
says to retrain on the replacement."""

OPERATOR_ENV_ID = "hri_env/IiwaCellOperator-v1"
"""The env in which the person is the agent (``hri-env train-operator``); not in
``ENV_IDS``, which lists the robot's envs."""

for _name, _entry_point in _ENVS.items():
    if f"hri_env/{_name}" not in gym.registry:
        gym.register(
            id=f"hri_env/{_name}",
            entry_point=_entry_point,
            vector_entry_point=_VECTOR_ENVS[_name],
        )
if OPERATOR_ENV_ID not in gym.registry:
    gym.register(id=OPERATOR_ENV_ID, entry_point="hri_env.envs.operator_env:IiwaOperatorEnv")

__all__ = ["ENV_IDS", "OPERATOR_ENV_ID", "REMOVED_ENV_IDS", "__version__"]
