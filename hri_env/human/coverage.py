"""How far the body extends beyond the tracked keypoints' spheres (docs/coverage.md).

The method sees a person as spheres: one per tracked keypoint (``HUMAN_KEYPOINTS``),
of radius h_compen. The judge sees the body model's capsules. For a body part, its
*uncovered extent* is the largest distance from a point of its capsule's surface to
the nearest sphere (0 where the spheres cover it): a policy's distance to the person
can exceed the judge's distance to that part by up to this much. It is taken on the
capsule's own surface, portions inside other parts included, because the judge
measures to the whole capsule; ``exposed_uncovered_m`` counts only the surface outside
the other parts (the skin), the bound for the body as a whole.

A part is *untracked* when the body model builds it from none of the tracked
keypoints (it stays present when every tracked keypoint is missing): no observation
says where it is. A region is untracked when all its parts are. For the method's
12 keypoints these are the pelvis, thighs and lower legs.

Surfaces are sampled (``geometry.capsule_surface_points``), so the extents converge
from below; the worst is taken over :data:`REFERENCE_POSES`.

Example:
    >>> from hri_env.keypoints import HUMAN_KEYPOINTS
    >>> untracked_regions(BodyModel(1.75), HUMAN_KEYPOINTS)
    ('pelvis', 'thigh', 'lower_leg')
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Final

import numpy as np

from hri_env.geometry import CapsuleSet, capsule_surface_points, point_capsule_distances
from hri_env.human.body import BodyModel, present_parts
from hri_env.human.skeleton import ArmPose, Pose, synthesize_skeleton
from hri_env.keypoints import COCO18_INDEX
from hri_env.type_aliases import FloatArray

_SURFACE_TOLERANCE_M: Final = 1e-9
_HALF_PI: Final = 0.5 * math.pi

REFERENCE_POSES: Final[tuple[tuple[str, Pose], ...]] = (
    ("standing", Pose()),
    (
        "reach_forward",
        Pose(
            right_arm=ArmPose(_HALF_PI, 0.0, 0.0, 0.0),
            left_arm=ArmPose(_HALF_PI, 0.0, 0.0, 0.0),
        ),
    ),
    (
        "reach_up",
        Pose(
            right_arm=ArmPose(2.6, 0.3, 0.2, -_HALF_PI), left_arm=ArmPose(2.6, 0.3, 0.2, -_HALF_PI)
        ),
    ),
    (
        "carry",
        Pose(right_arm=ArmPose(0.3, 0.0, 1.6, 0.0), left_arm=ArmPose(0.3, 0.0, 1.6, 0.0)),
    ),
    (
        "lean_in",
        Pose(
            trunk_pitch_rad=0.7,
            head_pitch_rad=0.4,
            right_arm=ArmPose(1.0, 0.1, 0.2, -_HALF_PI),
            left_arm=ArmPose(1.0, 0.1, 0.2, -_HALF_PI),
        ),
    ),
    (
        "lean_side_reach",
        Pose(
            trunk_roll_rad=0.3,
            head_yaw_rad=-0.6,
            right_arm=ArmPose(_HALF_PI, _HALF_PI, 0.0, 0.0),
        ),
    ),
)
"""Named poses the worst case is taken over: standing with the arms hanging; both arms
stretched forward; both raised overhead; forearms flexed 90 deg (carrying); the trunk
leaned 40 deg forward with the arms reaching down and forward (``lean_in``); the trunk
leaned 17 deg to the right with the right arm stretched sideways and the head turned."""


@dataclass(frozen=True)
class PartCoverage:
    """Coverage of one body part, worst over the poses.

    Attributes:
        part: Part name.
        region: Its ISO/TS 15066 region.
        uncovered_m: Largest distance of a point of its capsule's surface to the nearest
            tracked sphere (0: covered).
        exposed_uncovered_m: The same over the surface outside the other parts.
        pose: The pose of ``uncovered_m``.
        uncovered_by_pose_m: ``uncovered_m`` in each pose, by pose name.
        nearest: The tracked keypoints whose spheres are nearest to that point, nearest
            first (two).
        touched: Whether a tracked sphere reaches its surface in some pose.
        tracked: Whether the body model builds it from a tracked keypoint.
    """

    part: str
    region: str
    uncovered_m: float
    exposed_uncovered_m: float
    pose: str
    uncovered_by_pose_m: dict[str, float]
    nearest: tuple[str, ...]
    touched: bool
    tracked: bool


@dataclass(frozen=True)
class RegionCoverage:
    """Coverage of one ISO/TS 15066 region: its worst part.

    Attributes:
        region: Region name.
        part: The part of the largest ``uncovered_m``.
        uncovered_m: Largest over its parts.
        exposed_uncovered_m: Largest over its parts.
        pose: The pose of ``uncovered_m``.
        uncovered_by_pose_m: Largest over its parts in each pose, by pose name.
        nearest: The nearest tracked keypoints there (``PartCoverage.nearest``).
        touched: Whether a tracked sphere reaches some part of it in some pose.
        tracked: Whether some part of it is tracked.
    """

    region: str
    part: str
    uncovered_m: float
    exposed_uncovered_m: float
    pose: str
    uncovered_by_pose_m: dict[str, float]
    nearest: tuple[str, ...]
    touched: bool
    tracked: bool


def untracked_parts(body: BodyModel, tracked_keypoints: Sequence[str]) -> tuple[str, ...]:
    """Parts the body model builds from none of ``tracked_keypoints``, in part order.

    A part that needs a missing keypoint is absent; the parts still present with every
    tracked keypoint missing depend on none of them. The head parts fall back to the head
    keypoints present, so with only some head keypoints tracked the skull and face count
    as untracked (not so for ``HUMAN_KEYPOINTS``, which holds all five).

    Raises:
        ValueError: On a name that is not a COCO-18 keypoint.
    """
    unknown = [k for k in tracked_keypoints if k not in COCO18_INDEX]
    if unknown:
        raise ValueError(f"unknown keypoints {unknown}; expected COCO-18 names")
    keypoints = synthesize_skeleton(Pose(), body.anthropometry)
    keypoints[[COCO18_INDEX[k] for k in tracked_keypoints]] = np.nan
    present = present_parts(body.capsules(keypoints))
    return tuple(name for name, p in zip(body.names, present.tolist(), strict=True) if p)


def untracked_regions(body: BodyModel, tracked_keypoints: Sequence[str]) -> tuple[str, ...]:
    """Regions all of whose parts are untracked (:func:`untracked_parts`), in part order."""
    untracked = set(untracked_parts(body, tracked_keypoints))
    regions = dict.fromkeys(body.regions)
    return tuple(
        r
        for r in regions
        if all(n in untracked for n, nr in zip(body.names, body.regions, strict=True) if nr == r)
    )


def uncovered_extents(
    capsules: CapsuleSet,
    centres_m: FloatArray,
    radii_m: FloatArray,
    samples_per_primitive: int = 2000,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Per capsule, how far its surface reaches beyond the union of spheres.

    Args:
        capsules: P capsules (absent ones, with NaN ends, give NaN).
        centres_m: (K, 3) sphere centres.
        radii_m: (K,) sphere radii.
        samples_per_primitive: Surface points per cylinder and end sphere.

    Returns:
        (P,) largest gap of a surface point to the nearest sphere (negative: every point
        inside a sphere by at least that much); (P,) the same over the points outside the
        other capsules; (P,) the smallest gap; (P, K) each sphere's gap at the point of
        the largest gap.
    """
    centres = np.asarray(centres_m, dtype=float).reshape(-1, 3)
    radii = np.asarray(radii_m, dtype=float).reshape(-1)
    count = len(capsules)
    largest, exposed, smallest = (np.full(count, np.nan) for _ in range(3))
    at_worst = np.full((count, len(centres)), np.nan)
    present = present_parts(capsules)
    for i in np.flatnonzero(present):
        one = CapsuleSet(
            (capsules.names[i],),
            capsules.start_m[i : i + 1],
            capsules.end_m[i : i + 1],
            capsules.radius_m[i : i + 1],
        )
        points = capsule_surface_points(one, samples_per_primitive)
        gaps = np.linalg.norm(points[:, None, :] - centres[None], axis=2) - radii
        gap = gaps.min(axis=1)
        worst = int(gap.argmax())
        largest[i], smallest[i], at_worst[i] = gap[worst], gap.min(), gaps[worst]
        others = point_capsule_distances(points, capsules)
        others[:, i] = np.inf
        outside = np.fmin.reduce(others, axis=1) >= -_SURFACE_TOLERANCE_M
        exposed[i] = gap[outside].max() if outside.any() else -math.inf
    return largest, exposed, smallest, at_worst


def body_coverage(
    body: BodyModel,
    tracked_keypoints: Sequence[str],
    radii_m: Sequence[float] | FloatArray,
    poses: Sequence[tuple[str, Pose]] = REFERENCE_POSES,
    samples_per_primitive: int = 2000,
) -> tuple[tuple[PartCoverage, ...], tuple[RegionCoverage, ...]]:
    """Coverage of every part and region by the tracked keypoints' spheres.

    Args:
        body: The body model (its height sets the skeleton and the part radii).
        tracked_keypoints: Names of the tracked COCO-18 keypoints.
        radii_m: Their sphere radii (h_compen), in the same order.
        poses: Named poses; the worst over them is reported.
        samples_per_primitive: Surface points per cylinder and end sphere.

    Returns:
        Per part (in part order) and per region (in order of first part).

    Raises:
        ValueError: On unknown keypoints, mismatched radii, or no or duplicate pose names.
    """
    names = tuple(tracked_keypoints)
    radii = np.asarray(radii_m, dtype=float)
    if radii.shape != (len(names),) or not np.isfinite(radii).all() or (radii < 0).any():
        raise ValueError(
            f"radii_m must hold one finite radius >= 0 per tracked keypoint ({len(names)}), "
            f"got {radii_m!r}"
        )
    pose_names = [name for name, _ in poses]
    if not pose_names or len(set(pose_names)) != len(pose_names):
        raise ValueError(f"poses must be non-empty and uniquely named, got {pose_names}")
    untracked = set(untracked_parts(body, names))
    index = [COCO18_INDEX[k] for k in names]
    count = len(body.names)
    worst = np.full(count, -math.inf)
    worst_exposed = np.full(count, -math.inf)
    touched = np.zeros(count, dtype=bool)
    worst_pose = [""] * count
    nearest: list[tuple[str, ...]] = [()] * count
    by_pose: list[dict[str, float]] = [{} for _ in range(count)]
    for pose_name, pose in poses:
        keypoints = synthesize_skeleton(pose, body.anthropometry)
        largest, exposed, smallest, at_worst = uncovered_extents(
            body.capsules(keypoints), keypoints[index], radii, samples_per_primitive
        )
        worst_exposed = np.fmax(worst_exposed, exposed)
        touched |= smallest <= 0.0
        for i, value in enumerate(largest.tolist()):
            by_pose[i][pose_name] = max(value, 0.0)
        for i in np.flatnonzero(largest > worst).tolist():
            worst[i] = largest[i]
            worst_pose[i] = pose_name
            nearest[i] = tuple(names[k] for k in np.argsort(at_worst[i], kind="stable")[:2])
    parts = tuple(
        PartCoverage(
            part=name,
            region=region,
            uncovered_m=max(float(worst[i]), 0.0),
            exposed_uncovered_m=max(float(worst_exposed[i]), 0.0),
            pose=worst_pose[i],
            uncovered_by_pose_m=by_pose[i],
            nearest=nearest[i],
            touched=bool(touched[i]),
            tracked=name not in untracked,
        )
        for i, (name, region) in enumerate(zip(body.names, body.regions, strict=True))
    )
    return parts, _regions(parts)


def _regions(parts: Sequence[PartCoverage]) -> tuple[RegionCoverage, ...]:
    by_region: dict[str, list[PartCoverage]] = {}
    for part in parts:
        by_region.setdefault(part.region, []).append(part)
    regions = []
    for region, members in by_region.items():
        top = max(members, key=lambda p: p.uncovered_m)
        regions.append(
            RegionCoverage(
                region=region,
                part=top.part,
                uncovered_m=top.uncovered_m,
                exposed_uncovered_m=max(p.exposed_uncovered_m for p in members),
                pose=top.pose,
                uncovered_by_pose_m={
                    pose: max(p.uncovered_by_pose_m[pose] for p in members)
                    for pose in top.uncovered_by_pose_m
                },
                nearest=top.nearest,
                touched=any(p.touched for p in members),
                tracked=any(p.tracked for p in members),
            )
        )
    return tuple(regions)
