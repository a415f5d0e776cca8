"""Gymnasium environments of the cell (registered by :mod:`hri_env` as ``hri_env/...``)."""

from hri_env.envs.cell_env import IiwaCellContinuousEnv, IiwaCellEnv

__all__ = ["IiwaCellContinuousEnv", "IiwaCellEnv"]
