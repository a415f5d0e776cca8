"""Keypoint-pair threshold matrices: the protective distance between two bounding spheres.

Keypoints are points; bodies are not. Each human keypoint i gets a compensation radius h_i and
each robot keypoint j a radius r_j, so a stage distance S (S_p, S_full->reduced +
S_reduced->stop, or S_reduced->stop) becomes the pair threshold h_i + S + r_j.

Example (the method's worked example: a wrist and a robot keypoint of radius 0.15 m):
    >>> pair_thresholds_m([0.15], 0.73 + 0.60, [0.15]).round(2).tolist()
    [[1.63]]
"""

from __future__ import annotations

import math
from numbers import Real

import numpy as np
from numpy.typing import ArrayLike, NDArray


def _radii(name: str, radii_m: ArrayLike) -> NDArray[np.float64]:
    try:
        radii = np.asarray(radii_m, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a 1-D array of numbers (m), got {radii_m!r}") from None
    if radii.ndim != 1:
        raise ValueError(f"{name} must be 1-D (one radius per keypoint), got shape {radii.shape}")
    bad = ~(np.isfinite(radii) & (radii >= 0.0))
    if bad.any():
        index = int(np.flatnonzero(bad)[0])
        raise ValueError(f"{name}[{index}] must be a finite number >= 0 (m), got {radii[index]!r}")
    return radii


def pair_thresholds_m(
    human_radii_m: ArrayLike, stage_m: float, robot_radii_m: ArrayLike
) -> NDArray[np.float64]:
    """Threshold for every (human keypoint i, robot keypoint j) pair: h_i + S + r_j.

    Args:
        human_radii_m: (H,) compensation radius per human keypoint.
        stage_m: The stage distance S (a scalar).
        robot_radii_m: (R,) compensation radius per robot keypoint.

    Returns:
        (H, R) float64 matrix; a pair is inside the stage when its distance is below the entry.

    Raises:
        ValueError: On a radius array that is not 1-D, or a negative or non-finite value.
    """
    human = _radii("human_radii_m", human_radii_m)
    robot = _radii("robot_radii_m", robot_radii_m)
    stage = float(stage_m) if isinstance(stage_m, Real) else math.nan
    if not (math.isfinite(stage) and stage >= 0.0):
        raise ValueError(f"stage_m must be a finite number >= 0 (m), got {stage_m!r}")
    return (human + stage)[:, np.newaxis] + robot[np.newaxis, :]
