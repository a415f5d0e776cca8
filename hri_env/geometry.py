"""Capsule geometry shared by the robot's collision model, the human body model,
the sensor's occlusion test and the ground-truth distance queries.

A sphere is a capsule whose two end points coincide. Everything is batched over
capsules with numpy so that per-frame queries stay in the tens of microseconds.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class CapsuleSet:
    """N capsules in one frame (the robot base frame unless stated otherwise).

    Attributes:
        names: One name per capsule (a robot link or a human body part).
        start_m: (N, 3) first end point of each capsule's axis segment.
        end_m: (N, 3) second end point (equal to ``start_m`` for a sphere).
        radius_m: (N,) capsule radii.
    """

    names: tuple[str, ...]
    start_m: FloatArray
    end_m: FloatArray
    radius_m: FloatArray

    def __len__(self) -> int:
        return len(self.names)
