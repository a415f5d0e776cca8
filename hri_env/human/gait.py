"""Stepping: the feet of a walking or turning person are planted in turn, not glided.

The skeleton puts the ankles under the hips wherever the pelvis is (``skeleton.py``:
straight legs, a fixed stance). A :class:`Gait` replaces the legs of one move
(a walk or a turn, a minimum-jerk interpolation of the pose with progress s in
[0, 1]) by steps:

- the move is split into N phases, phase j covering s in [j/N, (j+1)/N]; in phase j
  one foot swings (right first, then alternating) while the other stays planted
  exactly where it landed;
- the swinging foot lands where the glided ankle would be at s = min(1, (j + 1) / (N - 1)),
  so the first and the last step are half steps and both feet end at the move's end
  stance; it travels on a minimum-jerk profile of the phase, lifted by
  ``lift 16 u^2 (1 - u)^2`` (u: progress through the phase);
- a planted foot can only be as far from under the hip as a leg of length L reaches
  when the hips are lowered: the pelvis (and all above it) sinks by
  ``drop = 0.04 H / 1.75 m``, eased in over the first phase and out over the last
  (smoothstep), and N is the smallest number of phases that keeps every planted foot
  within reach; the knee then follows from the hip and the ankle (two-link, bending
  forward).

Speeds: the body above the knees moves as before plus the small vertical sway; a
swinging foot moves up to ~2 x 1.875 times the pelvis speed (it covers two phases'
progress in one), as feet do in walking.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Final

import numpy as np

from hri_env.geometry import FloatArray
from hri_env.human.anthropometry import REFERENCE_HEIGHT_M, Anthropometry
from hri_env.keypoints import COCO18_INDEX

ANKLES: Final = (COCO18_INDEX["r_ankle"], COCO18_INDEX["l_ankle"])
KNEES: Final = (COCO18_INDEX["r_knee"], COCO18_INDEX["l_knee"])
HIPS: Final = (COCO18_INDEX["r_hip"], COCO18_INDEX["l_hip"])
LEG_POINTS: Final = np.array([*KNEES, *ANKLES])
"""Keypoints a gait places itself (knees, ankles); the others only sink with the pelvis."""
_UPPER_ROWS: Final = np.setdiff1d(np.arange(len(COCO18_INDEX)), LEG_POINTS)
_LEGS: Final = np.array([ANKLES, KNEES, HIPS], dtype=np.int64)
"""(3, 2): the ankle, knee and hip rows of the right and the left leg (the kernel's)."""

DROP_FRACTION: Final = 0.04 / REFERENCE_HEIGHT_M
"""Pelvis drop while walking, per metre of stature (4 cm at 1.75 m)."""
LIFT_FRACTION: Final = 0.05 / REFERENCE_HEIGHT_M
"""Peak lift of a swinging ankle, per metre of stature."""
_REACH_MARGIN: Final = 0.95
_MIN_TRAVEL_M: Final = 1e-4


@dataclass(frozen=True)
class Gait:
    """The steps of one move (see the module docstring).

    Attributes:
        phases: N, the number of phases (one foot swings in each).
        starts: (N, 2, 3) position of each foot (right, left) at the start of each phase.
        landings: (N, 3) where the swinging foot of each phase lands.
        drop_m: Pelvis drop in the middle phases.
        lift_m: Peak lift of a swinging ankle.
        thigh_m: Hip-to-knee length.
        shank_m: Knee-to-ankle length.
    """

    phases: int
    starts: FloatArray
    landings: FloatArray
    drop_m: float
    lift_m: float
    thigh_m: float
    shank_m: float
    _sizes: FloatArray = field(init=False, repr=False, compare=False)
    """drop, lift, thigh and shank as the kernel's array."""

    def __post_init__(self) -> None:
        for name in ("starts", "landings"):
            object.__setattr__(self, name, np.ascontiguousarray(getattr(self, name), float))
        sizes = [self.drop_m, self.lift_m, self.thigh_m, self.shank_m]
        object.__setattr__(self, "_sizes", np.array(sizes, dtype=np.float64))

    def apply(self, keypoints_m: FloatArray, s: float, yaw_rad: float) -> FloatArray:
        """The glided skeleton's keypoints at progress ``s`` with the steps put in.

        Args:
            keypoints_m: (18, 3) keypoints of the skeleton at ``s`` (not changed).
            s: Progress of the move in [0, 1].
            yaw_rad: Heading at ``s`` (the knees bend toward it).

        Returns:
            New (18, 3) keypoints.
        """
        return self.apply_many(keypoints_m[None], np.array([s]), np.array([yaw_rad]))[0]

    def apply_many(self, keypoints_m: FloatArray, s: FloatArray, yaw_rad: FloatArray) -> FloatArray:
        """:meth:`apply` of K skeletons of this move in one call: (K, 18, 3) keypoints.

        Args:
            keypoints_m: (K, 18, 3) keypoints of the skeleton at each ``s`` (not changed).
            s: (K,) progress values in [0, 1].
            yaw_rad: (K,) headings.
        """
        from hri_env.human.gait_kernel import apply  # numba: never loaded by a parser

        keypoints = np.ascontiguousarray(keypoints_m, dtype=np.float64)
        out = np.empty_like(keypoints)
        apply(
            self.starts,
            self.landings,
            self._sizes,
            _LEGS,
            _UPPER_ROWS,
            keypoints,
            np.ascontiguousarray(s, dtype=np.float64),
            np.ascontiguousarray(yaw_rad, dtype=np.float64),
            out,
        )
        return out


def plan_gait(glided_ankles_m: FloatArray, body: Anthropometry, stance_m: float) -> Gait | None:
    """The steps of a move whose glided ankles follow ``glided_ankles_m``.

    Args:
        glided_ankles_m: (S, 2, 3) ankles (right, left) of the skeleton at S >= 2 evenly
            spaced progress values s = 0 ... 1.
        body: Dimensions of the person.
        stance_m: Horizontal distance from a hip to its ankle in the stance (half the
            foot spread, for a stance without stride).

    Returns:
        The gait, or None when the feet barely move (a pure lean or reach).
    """
    ankles = np.asarray(glided_ankles_m, dtype=float)
    travel = np.linalg.norm(np.diff(ankles, axis=0), axis=-1).sum(axis=0).max()
    if travel < _MIN_TRAVEL_M:
        return None
    leg = body.thigh_m + body.shank_m
    drop = DROP_FRACTION * body.height_m
    hip_over_ankle = math.sqrt(max(leg * leg - stance_m * stance_m, 0.0))
    reach = _REACH_MARGIN * math.sqrt(max(hip_over_ankle**2 - (hip_over_ankle - drop) ** 2, 0.0))
    phases = max(2, math.ceil(travel / reach))
    progress = np.linspace(0.0, 1.0, len(ankles))

    def glided(s: float) -> FloatArray:
        return np.stack(
            [np.array([np.interp(s, progress, ankles[:, f, k]) for k in range(3)]) for f in (0, 1)]
        )

    feet = glided(0.0)
    starts = np.empty((phases, 2, 3))
    landings = np.empty((phases, 3))
    for j in range(phases):
        starts[j] = feet
        landing = glided(min(1.0, (j + 1) / (phases - 1)))[j % 2]
        landings[j] = landing
        feet = feet.copy()
        feet[j % 2] = landing
    return Gait(
        phases, starts, landings, drop, LIFT_FRACTION * body.height_m, body.thigh_m, body.shank_m
    )
