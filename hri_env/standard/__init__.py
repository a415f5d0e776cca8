"""ISO/TS 15066 maths as pure functions over small frozen dataclasses (layer L1).

- :mod:`~hri_env.standard.ssm`: speed and separation monitoring, the protective separation
  distance S_p (static, dynamic closed form, integral form).
- :mod:`~hri_env.standard.pfl`: power and force limiting, the Annex A body model and the
  maximum relative speed of a transient contact per body region.
- :mod:`~hri_env.standard.thresholds`: keypoint-pair threshold matrices h_i + S + r_j.
"""

from hri_env.standard.pfl import (
    BODY_MODEL,
    BodyRegion,
    PflLimit,
    body_region,
    max_relative_speed,
    pfl_table,
    reduced_mass_kg,
    robot_effective_mass_kg,
    transfer_energy_j,
)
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
from hri_env.standard.thresholds import pair_thresholds_m

__all__ = [
    "BODY_MODEL",
    "BodyRegion",
    "PflLimit",
    "SeparationInputs",
    "SeparationTerms",
    "SpeedProfile",
    "StoppingModel",
    "body_region",
    "dynamic_protective_separation",
    "integral_protective_separation",
    "max_relative_speed",
    "pair_thresholds_m",
    "pfl_table",
    "protective_separation",
    "reduced_mass_kg",
    "robot_effective_mass_kg",
    "round_half_up_cm",
    "transfer_energy_j",
]
