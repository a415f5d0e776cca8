"""Body dimensions and masses as fractions of stature.

Segment lengths and mass fractions are the Winter / Drillis-Contini values of
FACTS.md section 4. Radii are the half-thickness of each body part at a
stature of 1.75 m, rounded from ANSUR II mean circumferences c (Gordon et al.
2014, "2012 Anthropometric Survey of U.S. Army Personnel", male/female pooled)
through r = c / (2 pi), and scale linearly with stature like the lengths:

===========  ============================  ========
part         measure                       r (m)
===========  ============================  ========
skull        head circumference ~0.57 m    0.10 (covers nose, eyes and ears)
face         front of the head             0.07
neck         neck circumference ~0.37 m    0.06
shoulders    deltoid thickness             0.06
chest        chest circumference ~0.97 m   0.15
abdomen      waist circumference ~0.88 m   0.14
pelvis       hip depth                     0.12
upper arm    biceps circumference ~0.31 m  0.05
forearm      forearm circumference ~0.27   0.04
hand         hand breadth ~0.085 m         0.04
thigh        thigh circumference ~0.55 m   0.08
lower leg    calf circumference ~0.37 m    0.05
===========  ============================  ========

The trunk radii describe a round capsule of the trunk's depth (about 0.25-0.30 m),
so they over-cover its front and back slightly less than its breadth.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Final

REFERENCE_HEIGHT_M: Final = 1.75
"""Stature at which the radii below are stated."""

# Segment lengths as fractions of stature H (FACTS.md section 4).
UPPER_ARM_FRACTION: Final = 0.186
FOREARM_FRACTION: Final = 0.146
HAND_FRACTION: Final = 0.108
SHOULDER_WIDTH_FRACTION: Final = 0.259
HIP_WIDTH_FRACTION: Final = 0.191
HEAD_HEIGHT_FRACTION: Final = 0.130
SHOULDER_HEIGHT_FRACTION: Final = 0.818
CHIN_HEIGHT_FRACTION: Final = 0.870
HIP_HEIGHT_FRACTION: Final = 0.530
KNEE_HEIGHT_FRACTION: Final = 0.285
ANKLE_HEIGHT_FRACTION: Final = 0.039
"""Lateral malleolus height (Winter, Biomechanics and Motor Control of Human Movement, fig. 4.1)."""

# Head landmarks in the head frame (x forward, y left, z up) relative to the
# head pivot at chin height, as fractions of H: eye height 0.936 H (Drillis-Contini),
# interpupillary distance ~0.063 m, head breadth ~0.155 m, nose tip ~0.105 m in
# front of the ear canal.
NOSE_OFFSET_FRACTION: Final = (0.060, 0.0, 0.040)
EYE_OFFSET_FRACTION: Final = (0.046, 0.018, 0.066)
EAR_OFFSET_FRACTION: Final = (0.0, 0.044, 0.060)

# Mass fractions of body mass (FACTS.md section 4). The trunk (0.497) splits as
# Winter's thorax 0.216 (shoulder girdle 0.036 + chest 0.180), abdomen 0.139 and
# pelvis 0.142; head and neck (0.081) split into skull 0.055, face 0.018, neck 0.008;
# each foot (0.0145) is carried by its lower leg, so the parts sum to 1.
HEAD_MASS_FRACTION: Final = 0.081
TRUNK_MASS_FRACTION: Final = 0.497
UPPER_ARM_MASS_FRACTION: Final = 0.028
FOREARM_MASS_FRACTION: Final = 0.016
HAND_MASS_FRACTION: Final = 0.006
THIGH_MASS_FRACTION: Final = 0.100
SHANK_MASS_FRACTION: Final = 0.0465
FOOT_MASS_FRACTION: Final = 0.0145

PART_RADIUS_AT_REFERENCE_M: Final[dict[str, float]] = {
    "skull": 0.10,
    "face": 0.07,
    "neck": 0.06,
    "shoulders": 0.06,
    "chest": 0.15,
    "abdomen": 0.14,
    "pelvis": 0.12,
    "upper_arm": 0.05,
    "forearm": 0.04,
    "hand": 0.04,
    "thigh": 0.08,
    "lower_leg": 0.05,
}
"""Radius per body-part kind at stature 1.75 m (sources in the module docstring)."""

PART_MASS_FRACTION: Final[dict[str, float]] = {
    "skull": 0.055,
    "face": 0.018,
    "neck": 0.008,
    "shoulders": 0.036,
    "chest": 0.180,
    "abdomen": 0.139,
    "pelvis": 0.142,
    "upper_arm": UPPER_ARM_MASS_FRACTION,
    "forearm": FOREARM_MASS_FRACTION,
    "hand": HAND_MASS_FRACTION,
    "thigh": THIGH_MASS_FRACTION,
    "lower_leg": SHANK_MASS_FRACTION + FOOT_MASS_FRACTION,
}
"""Mass fraction per body-part kind (one side for limbs)."""

DEFAULT_BMI_KG_M2: Final = 24.5
"""Body-mass index used when no body mass is given (75 kg at 1.75 m)."""

MIN_HEIGHT_M: Final = 1.0
MAX_HEIGHT_M: Final = 2.3

# Speed limits of human motion, shared by every operator that moves a person.
MAX_WALKING_SPEED_MPS: Final = 1.6
"""Human walking speed of ISO 13855 (FACTS.md section 1): the upper bound for walking."""
MAX_HAND_SPEED_MPS: Final = 2.0
"""Arm-reach speed of ISO 13855: the upper bound for the hands."""
MAX_ARM_ACCEL_MPS2: Final = 50.0
"""Upper end of the 20-50 m/s^2 arm accelerations of human motion models (FACTS.md 4)."""


@dataclass(frozen=True)
class Anthropometry:
    """Segment lengths, radii and masses of one person, scaled from stature.

    Args:
        height_m: Stature, within [1.0, 2.3] m.
        mass_kg: Body mass; None uses a body-mass index of 24.5 kg/m^2.

    Raises:
        ValueError: A value outside its range.
    """

    height_m: float
    mass_kg: float | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.height_m) and MIN_HEIGHT_M <= self.height_m <= MAX_HEIGHT_M):
            raise ValueError(
                f"height_m must be within [{MIN_HEIGHT_M}, {MAX_HEIGHT_M}] m, got {self.height_m}"
            )
        if self.mass_kg is not None and not (math.isfinite(self.mass_kg) and self.mass_kg > 0):
            raise ValueError(f"mass_kg must be a positive finite number, got {self.mass_kg}")

    @property
    def scale(self) -> float:
        """Stature relative to the 1.75 m reference."""
        return self.height_m / REFERENCE_HEIGHT_M

    @property
    def body_mass_kg(self) -> float:
        """Body mass (given, or from the default body-mass index)."""
        if self.mass_kg is not None:
            return self.mass_kg
        return DEFAULT_BMI_KG_M2 * self.height_m**2

    @property
    def upper_arm_m(self) -> float:
        """Shoulder to elbow."""
        return UPPER_ARM_FRACTION * self.height_m

    @property
    def forearm_m(self) -> float:
        """Elbow to wrist."""
        return FOREARM_FRACTION * self.height_m

    @property
    def hand_m(self) -> float:
        """Wrist to fingertip."""
        return HAND_FRACTION * self.height_m

    @property
    def shoulder_width_m(self) -> float:
        """Between the two shoulder keypoints."""
        return SHOULDER_WIDTH_FRACTION * self.height_m

    @property
    def hip_width_m(self) -> float:
        """Between the two hip keypoints."""
        return HIP_WIDTH_FRACTION * self.height_m

    @property
    def head_height_m(self) -> float:
        """Chin to vertex."""
        return HEAD_HEIGHT_FRACTION * self.height_m

    @property
    def shoulder_height_m(self) -> float:
        """Shoulder (and COCO neck keypoint) above the floor, standing."""
        return SHOULDER_HEIGHT_FRACTION * self.height_m

    @property
    def chin_height_m(self) -> float:
        """Chin above the floor, standing."""
        return CHIN_HEIGHT_FRACTION * self.height_m

    @property
    def hip_height_m(self) -> float:
        """Hip joint above the floor, standing."""
        return HIP_HEIGHT_FRACTION * self.height_m

    @property
    def knee_height_m(self) -> float:
        """Knee joint above the floor, standing."""
        return KNEE_HEIGHT_FRACTION * self.height_m

    @property
    def ankle_height_m(self) -> float:
        """Ankle keypoint above the floor."""
        return ANKLE_HEIGHT_FRACTION * self.height_m

    @property
    def trunk_m(self) -> float:
        """Hip midpoint to neck keypoint, standing upright."""
        return self.shoulder_height_m - self.hip_height_m

    @property
    def thigh_m(self) -> float:
        """Hip to knee."""
        return self.hip_height_m - self.knee_height_m

    @property
    def shank_m(self) -> float:
        """Knee to ankle."""
        return self.knee_height_m - self.ankle_height_m

    @property
    def grasp_offset_m(self) -> float:
        """Wrist to the grasp point (the middle of the hand), along the forearm."""
        return 0.5 * self.hand_m

    def radius_m(self, kind: str) -> float:
        """Radius of a body-part kind (a key of ``PART_RADIUS_AT_REFERENCE_M``)."""
        return PART_RADIUS_AT_REFERENCE_M[kind] * self.scale

    def mass_kg_of(self, kind: str) -> float:
        """Mass of one body part of the given kind."""
        return PART_MASS_FRACTION[kind] * self.body_mass_kg
