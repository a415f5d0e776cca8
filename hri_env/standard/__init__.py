"""ISO/TS 15066 maths as pure functions over small frozen dataclasses (layer L1).

- :mod:`~hri_env.standard.ssm`: speed and separation monitoring, the protective separation
  distance S_p (static, dynamic closed form, integral form).
"""

from hri_env.standard.ssm import (
    SeparationInputs,
    SeparationTerms,
    SpeedProfile,
    StoppingModel,
    dynamic_protective_separation,
    integral_protective_separation,
    protective_separation,
    round_half_up_cm,
)

__all__ = [
    "SeparationInputs",
    "SeparationTerms",
    "SpeedProfile",
    "StoppingModel",
    "dynamic_protective_separation",
    "integral_protective_separation",
    "protective_separation",
    "round_half_up_cm",
]
