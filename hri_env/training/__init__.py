"""Training speed-modulation policies with stable-baselines3 (layer L6, beside ``bench``).

:mod:`~hri_env.training.config` (the TOML config) needs no stable-baselines3;
:mod:`~hri_env.training.trainer` and :mod:`~hri_env.training.callbacks` import it, so
only ``hri-env train`` loads them. ``docs/training.md`` describes both.
"""
