"""Robot keypoint compensation radii derived from the collision geometry (FACTS.md section 1).

The method gives every robot keypoint a bounding-sphere radius: assign every point
of the robot body to its nearest keypoint; a keypoint's radius is the largest
distance among the points assigned to it. Here a link's points are deterministic,
quasi-uniform samples of the surface of its collision capsules (golden-angle spirals
on the cylinders, Fibonacci spheres on the end caps); samples inside another capsule
of the same link are not on its surface and are dropped (the farthest point of a
keypoint's region always lies on the surface).

Nearest keypoint, in the link frames: :func:`derive_compensation_radii` assigns each
point of a link to the nearest of the keypoints rigidly attached to that link (a
joint origin lies on its joint axis, so it is fixed in both links it joins; the
flange keypoint is fixed in links 6 and 7 too). The result does not depend on the
configuration, and the balls it defines cover the body at every configuration. At
q = 0, where the arm is stretched and no link comes near a keypoint of another, it
equals the plain nearest-keypoint assignment of :func:`nearest_keypoint_radii`.
Folding the arm brings links near other links' keypoints, so the plain assignment
changes with q (some radii grow, see docs/compensation-radii.md) although those
points stay covered by their own link's keypoints.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hri_env.geometry import (
    CapsuleSet,
    capsule_distances,
    capsule_surface_points,
)
from hri_env.keypoints import ROBOT_KEYPOINTS
from hri_env.type_aliases import FloatArray

if TYPE_CHECKING:
    from hri_env.robot.model import RobotModel


DEFAULT_SAMPLES_PER_PRIMITIVE = 2000
DEFAULT_CONFIGURATION_COUNT = 64
DEFAULT_SEED = 15066
_MAX_DRAWS_PER_CONFIGURATION = 100


def attached_keypoints(model: RobotModel, trials: int = 4) -> dict[str, tuple[str, ...]]:
    """The keypoints rigidly attached to each link (fixed in its frame for every q).

    Args:
        model: The robot model.
        trials: Seeded random configurations compared with q = 0.

    Returns:
        Link name -> keypoint names, in ``ROBOT_KEYPOINTS`` order.
    """
    rng = np.random.default_rng(DEFAULT_SEED)
    qs = [np.zeros(model.nq)]
    qs += list(rng.uniform(model.lower_limits_rad, model.upper_limits_rad, (trials, model.nq)))
    attached = {}
    for link in dict.fromkeys(model.link_names):
        local = []
        for q in qs:
            position, rotation = model.frame_placement(q, link)
            local.append((model.keypoint_positions(q) - position) @ rotation)
        fixed = np.ptp(np.array(local), axis=0).max(axis=1) < 1e-9
        attached[link] = tuple(name for name, f in zip(ROBOT_KEYPOINTS, fixed, strict=True) if f)
    return attached


def derive_compensation_radii(
    model: RobotModel, samples_per_primitive: int = DEFAULT_SAMPLES_PER_PRIMITIVE
) -> dict[str, float]:
    """Compensation radius per robot keypoint, assigned in the link frames.

    Args:
        model: The robot model (its collision capsules and keypoint frames).
        samples_per_primitive: Surface points per collision primitive.

    Returns:
        Keypoint name -> radius (m), in ``ROBOT_KEYPOINTS`` order; 0.0 for a keypoint
        that is nearest to no surface point.
    """
    q = np.zeros(model.nq)
    capsules = model.collision_capsules(q)
    keypoints = model.keypoint_positions(q)
    names = np.array(capsules.names)
    radius = np.zeros(len(ROBOT_KEYPOINTS))
    for link, candidates in attached_keypoints(model).items():
        if not candidates:
            raise ValueError(f"link '{link}' carries no robot keypoint")
        mine = names == link
        own = CapsuleSet(
            names=tuple(names[mine]),
            start_m=capsules.start_m[mine],
            end_m=capsules.end_m[mine],
            radius_m=capsules.radius_m[mine],
        )
        index = np.array([ROBOT_KEYPOINTS.index(name) for name in candidates])
        points = capsule_surface_points(own, samples_per_primitive)
        _assign_to_nearest(points, keypoints[index], radius, index)
    return dict(zip(ROBOT_KEYPOINTS, radius.tolist(), strict=True))


def nearest_keypoint_radii(
    model: RobotModel,
    q: ArrayLike,
    samples_per_primitive: int = DEFAULT_SAMPLES_PER_PRIMITIVE,
) -> dict[str, float]:
    """The plain method at one configuration: every body point to its nearest keypoint.

    Args:
        model: The robot model.
        q: Joint positions (rad).
        samples_per_primitive: Surface points per collision primitive.

    Returns:
        Keypoint name -> radius (m), in ``ROBOT_KEYPOINTS`` order.
    """
    points = capsule_surface_points(model.collision_capsules(q), samples_per_primitive)
    radius = np.zeros(len(ROBOT_KEYPOINTS))
    _assign_to_nearest(points, model.keypoint_positions(q), radius, np.arange(len(radius)))
    return dict(zip(ROBOT_KEYPOINTS, radius.tolist(), strict=True))


def sample_configurations(
    model: RobotModel, count: int = DEFAULT_CONFIGURATION_COUNT, seed: int = DEFAULT_SEED
) -> FloatArray:
    """Seeded random configurations within the limits and free of self-collision.

    A configuration is free of self-collision when no two links that are apart at
    q = 0 overlap (neighbouring links always overlap at their joint, and so do
    links 5 and 7 across the short link 6).

    Args:
        model: The robot model.
        count: Number of configurations.
        seed: Seed of the random generator.

    Returns:
        (count, nq) joint positions.
    """
    if count < 0:
        raise ValueError(f"count must be >= 0, got {count}")
    rng = np.random.default_rng(seed)
    zero = model.collision_capsules(np.zeros(model.nq))
    checked = capsule_distances(zero, zero)[0] > 0.0
    found: list[FloatArray] = []
    for _ in range(_MAX_DRAWS_PER_CONFIGURATION * count):
        if len(found) == count:
            break
        q = rng.uniform(model.lower_limits_rad, model.upper_limits_rad)
        capsules = model.collision_capsules(q)
        if np.all(capsule_distances(capsules, capsules)[0][checked] > 0.0):
            found.append(q)
    if len(found) < count:
        raise RuntimeError(f"found {len(found)} of {count} collision-free configurations")
    return np.array(found).reshape(count, model.nq)


def _assign_to_nearest(
    points: FloatArray, keypoints: FloatArray, radius: FloatArray, index: NDArray[np.int_]
) -> None:
    """Raise ``radius[index[k]]`` to the farthest point whose nearest keypoint is k."""
    distance = np.linalg.norm(points[:, None, :] - keypoints[None, :, :], axis=2)
    nearest = distance.argmin(axis=1)
    np.maximum.at(radius, index[nearest], distance[np.arange(len(points)), nearest])
