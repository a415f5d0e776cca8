"""Kinematic skeleton: a compact pose description -> COCO-18 keypoints, and arm IK.

Frames: the *yaw frame* turns the base frame about z by the heading (x forward,
y left, z up); the *trunk frame* adds the forward lean (pitch about y) and the
sideways lean (roll about x, positive to the right) about the hip midpoint; the
*head frame* adds the head's yaw (positive to the left) and pitch (positive looks
down) about a pivot at chin height.

An arm is described in the trunk frame with, for the outward lateral axis s
(-y for the right arm, +y for the left), the forward axis f and up u:

- upper arm direction d_u = sin(e) cos(a) f + sin(e) sin(a) s - cos(e) u, with the
  elevation e (0: hanging, pi/2: horizontal) and the azimuth a of the plane it is
  raised in (0: forward, pi/2: sideways);
- forearm direction d_f = cos(b) d_u + sin(b) (cos(w) e_e + sin(w) e_a), with the
  elbow flexion b (0: straight), the swivel w of the bending plane about the upper
  arm, e_e = d d_u / d e and e_a = -sin(a) f + cos(a) s. The two axes are smooth
  everywhere, so interpolating these angles gives smooth motion.

Legs are straight; the ankles stand on the floor, ``foot_spread_m`` wider than the
hips and ``stride_m`` apart front to back, and the pelvis height follows from the leg
length. All lengths come from :class:`Anthropometry`.
"""

from __future__ import annotations

import functools
import math
from dataclasses import astuple, dataclass, field
from typing import Any, Final, Literal

import numpy as np

from hri_env.human.anthropometry import (
    EAR_OFFSET_FRACTION,
    EYE_OFFSET_FRACTION,
    NOSE_OFFSET_FRACTION,
    Anthropometry,
)
from hri_env.keypoints import COCO18, COCO18_INDEX
from hri_env.type_aliases import FloatArray

Side = Literal["right", "left"]
Vec = tuple[Any, Any, Any]
"""Three coordinates, each a float (one pose) or a numpy array (one value per pose)."""

POSE_SIZE: Final = 17
"""Length of a pose vector (``Pose.as_vector``)."""

# Indices into a pose vector.
PELVIS_X, PELVIS_Y, YAW, PITCH, ROLL, HEAD_YAW, HEAD_PITCH = range(7)
ARM_SLICE: Final[dict[Side, slice]] = {"right": slice(7, 11), "left": slice(11, 15)}
FOOT_SPREAD, STRIDE = 15, 16
_ANGLES: Final = slice(2, 15)
"""Every angle of a pose vector (heading, trunk, head, arms)."""

SHOULDER_INDEX: Final[dict[Side, int]] = {
    "right": COCO18_INDEX["r_shoulder"],
    "left": COCO18_INDEX["l_shoulder"],
}
_OUTWARD: Final[dict[Side, float]] = {"right": -1.0, "left": 1.0}
"""Sign of the trunk y axis that points outward, per arm."""
HEAD_OFFSETS: Final = (
    NOSE_OFFSET_FRACTION,
    (EYE_OFFSET_FRACTION[0], -EYE_OFFSET_FRACTION[1], EYE_OFFSET_FRACTION[2]),
    EYE_OFFSET_FRACTION,
    (EAR_OFFSET_FRACTION[0], -EAR_OFFSET_FRACTION[1], EAR_OFFSET_FRACTION[2]),
    EAR_OFFSET_FRACTION,
)
"""Nose, right eye, left eye, right ear, left ear in the head frame, as fractions of H."""


@dataclass(frozen=True)
class ArmPose:
    """Angles of one arm in the trunk frame (see the module docstring).

    Attributes:
        elevation_rad: 0 hanging down, pi/2 horizontal.
        azimuth_rad: Plane of elevation: 0 forward, pi/2 sideways (outward).
        elbow_flexion_rad: 0 straight.
        elbow_swivel_rad: Bending plane about the upper arm; with the default azimuth,
            -pi/2 bends the forearm forward.
    """

    elevation_rad: float = 0.12
    azimuth_rad: float = math.pi / 2
    elbow_flexion_rad: float = 0.15
    elbow_swivel_rad: float = -math.pi / 2


@dataclass(frozen=True)
class Pose:
    """Compact description of a standing person.

    Attributes:
        pelvis_xy_m: Hip midpoint over the floor (x, y) in the base frame.
        yaw_rad: Heading: the direction the pelvis faces, from the x axis.
        trunk_pitch_rad: Forward lean of the trunk about the hips.
        trunk_roll_rad: Sideways lean, positive to the right.
        head_yaw_rad: Head turned left (positive) relative to the trunk.
        head_pitch_rad: Head tilted down (positive) relative to the trunk.
        right_arm: Right arm angles.
        left_arm: Left arm angles.
        foot_spread_m: Ankles this much wider apart than the hips, in total.
        stride_m: Right ankle this far ahead of the left one.
    """

    pelvis_xy_m: tuple[float, float] = (0.0, 0.0)
    yaw_rad: float = 0.0
    trunk_pitch_rad: float = 0.0
    trunk_roll_rad: float = 0.0
    head_yaw_rad: float = 0.0
    head_pitch_rad: float = 0.0
    right_arm: ArmPose = field(default_factory=ArmPose)
    left_arm: ArmPose = field(default_factory=ArmPose)
    foot_spread_m: float = 0.05
    stride_m: float = 0.0

    def __post_init__(self) -> None:
        if not np.isfinite(self.as_vector()).all():
            raise ValueError(f"every pose value must be finite, got {self}")

    def as_vector(self) -> FloatArray:
        """The pose as a (17,) vector (index constants in this module)."""
        return np.array(
            [
                *self.pelvis_xy_m,
                self.yaw_rad,
                self.trunk_pitch_rad,
                self.trunk_roll_rad,
                self.head_yaw_rad,
                self.head_pitch_rad,
                *astuple(self.right_arm),
                *astuple(self.left_arm),
                self.foot_spread_m,
                self.stride_m,
            ],
            dtype=float,
        )


def _arm_axes(ce: Any, se: Any, ca: Any, sa: Any, outward: float) -> tuple[Vec, Vec, Vec]:
    """Upper-arm direction d_u and the bending axes e_e, e_a in the trunk frame."""
    d_u = (se * ca, outward * se * sa, -ce)
    e_e = (ce * ca, outward * ce * sa, se)
    e_a = (-sa, outward * ca, 0.0 * sa)
    return d_u, e_e, e_a


@dataclass(frozen=True, eq=False)
class _Dimensions:
    """The lengths the skeleton needs, read once per stature.

    Attributes:
        lengths: Half hip and shoulder widths, ankle height, the knee's place along the
            hip-to-ankle line (thigh / leg), the leg's length squared, the trunk, the neck
            keypoint to the head pivot, upper arm and forearm (``skeleton_kernel``'s order).
        head_m: (5, 3) the nose, eyes and ears in the head frame.
    """

    lengths: FloatArray
    head_m: FloatArray


@functools.lru_cache(maxsize=64)
def _dimensions(body: Anthropometry) -> _Dimensions:
    leg = body.thigh_m + body.shank_m
    lengths = [
        0.5 * body.hip_width_m,
        0.5 * body.shoulder_width_m,
        body.ankle_height_m,
        body.thigh_m / leg,
        leg * leg,
        body.trunk_m,
        body.chin_height_m - body.shoulder_height_m,
        body.upper_arm_m,
        body.forearm_m,
    ]
    head = [(body.height_m * x, body.height_m * y, body.height_m * z) for x, y, z in HEAD_OFFSETS]
    return _Dimensions(np.array(lengths), np.array(head))


def synthesize_skeleton(
    pose: Pose | FloatArray, body: Anthropometry, floor_z_m: float = 0.0
) -> FloatArray:
    """COCO-18 keypoints of a person in a pose.

    One pose is evaluated on Python floats (fast); a batch runs the same expressions
    on numpy arrays.

    Args:
        pose: A :class:`Pose` or (..., 17) pose vectors.
        body: Dimensions of the person.
        floor_z_m: Height of the floor in the base frame.

    Returns:
        (..., 18, 3) keypoints in the base frame, COCO-18 order.

    Raises:
        ValueError: The last axis does not hold 17 values.
    """
    p = pose.as_vector() if isinstance(pose, Pose) else np.asarray(pose, dtype=float)
    if p.shape[-1:] != (POSE_SIZE,):
        raise ValueError(
            f"pose vectors must hold {POSE_SIZE} values on the last axis, got {p.shape}"
        )
    from hri_env.human.skeleton_kernel import skeleton  # numba: never loaded by a parser

    d = _dimensions(body)
    if p.ndim == 1:  # Python's cosines and sines for one pose, numpy's for a batch
        angles = p[_ANGLES].tolist()
        c = np.array([[math.cos(a) for a in angles]])
        s = np.array([[math.sin(a) for a in angles]])
    else:
        angles = p[..., _ANGLES].reshape(-1, p[..., _ANGLES].shape[-1])
        c, s = np.cos(angles), np.sin(angles)
    poses = np.ascontiguousarray(p.reshape(-1, POSE_SIZE))
    out = np.empty((len(poses), len(COCO18), 3))
    skeleton(poses, c, s, d.lengths, d.head_m, float(floor_z_m), out)
    return out.reshape((*p.shape[:-1], len(COCO18), 3))


def trunk_rotation(pose: FloatArray) -> FloatArray:
    """(3, 3) rotation of the trunk frame (columns: forward, left, up) of one pose vector."""
    from hri_env.human.skeleton_kernel import trunk_axes  # numba: never loaded by a parser

    angles = np.asarray(pose, dtype=float)[YAW:HEAD_YAW]
    (cy, cp, cr), (sy, sp, sr) = np.cos(angles).tolist(), np.sin(angles).tolist()
    forward, left, up = trunk_axes(cy, sy, cp, sp, cr, sr)
    return np.array([forward, left, up]).T


def head_pivot(pose: FloatArray, body: Anthropometry, floor_z_m: float = 0.0) -> FloatArray:
    """Point the head turns about (chin height on the trunk axis), of one pose vector."""
    neck = synthesize_skeleton(pose, body, floor_z_m)[COCO18_INDEX["neck"]]
    return neck + (body.chin_height_m - body.shoulder_height_m) * trunk_rotation(pose)[:, 2]


@dataclass(frozen=True)
class ArmSolution:
    """Result of :func:`solve_arm`.

    Attributes:
        angles: (4,) elevation, azimuth, flexion and swivel (an ``ArmPose`` as a vector).
        reached: Whether the grasp point is at the target (False: stretched toward it).
    """

    angles: FloatArray
    reached: bool


def solve_arm(
    pose: FloatArray,
    side: Side,
    target_m: FloatArray,
    body: Anthropometry,
    floor_z_m: float = 0.0,
    *,
    max_extension: float = 0.999,
) -> ArmSolution:
    """Arm angles that put the grasp point (middle of the hand) at a target.

    The elbow swings outward and down, the natural posture for reaching. The
    azimuth and swivel are unwrapped to lie within pi of the arm's angles in
    ``pose``, so that interpolating from there takes the short way round.

    Args:
        pose: (17,) pose vector; everything but this arm is kept.
        side: "right" or "left".
        target_m: (3,) grasp target in the base frame.
        body: Dimensions of the person.
        floor_z_m: Height of the floor.
        max_extension: Largest shoulder-to-grasp distance, as a fraction of the arm.

    Returns:
        The angles, and whether the target was within reach (if not, the arm points
        at it, stretched to ``max_extension``).
    """
    pose = np.asarray(pose, dtype=float)
    shoulder = synthesize_skeleton(pose, body, floor_z_m)[SHOULDER_INDEX[side]]
    trunk = trunk_rotation(pose)
    upper, lower = body.upper_arm_m, body.forearm_m + body.grasp_offset_m
    reach = trunk.T @ (np.asarray(target_m, dtype=float) - shoulder)
    distance = float(np.linalg.norm(reach))
    longest = max_extension * (upper + lower)
    shortest = abs(upper - lower) + 1e-3
    reached = shortest <= distance <= longest
    axis = reach / distance if distance > 1e-9 else np.array([1.0, 0.0, 0.0])
    distance = min(max(distance, shortest), longest)

    out = _OUTWARD[side]
    outward = np.array([0.0, out, 0.0])
    preferred = 0.8 * outward - 0.6 * trunk[2]
    normal = preferred - (preferred @ axis) * axis
    if np.linalg.norm(normal) < 1e-6:
        normal = np.cross(axis, outward)
    normal /= np.linalg.norm(normal)
    cos_shoulder = (upper**2 + distance**2 - lower**2) / (2 * upper * distance)
    d_u = cos_shoulder * axis + math.sqrt(max(1.0 - cos_shoulder**2, 0.0)) * normal
    d_f = distance * axis - upper * d_u
    d_f /= np.linalg.norm(d_f)

    elevation = math.acos(min(max(-d_u[2], -1.0), 1.0))
    azimuth = math.atan2(out * d_u[1], d_u[0])
    _, e_e, e_a = _arm_axes(
        math.cos(elevation), math.sin(elevation), math.cos(azimuth), math.sin(azimuth), out
    )
    flexion = math.acos(min(max(float(d_u @ d_f), -1.0), 1.0))
    swivel = math.atan2(float(d_f @ np.array(e_a)), float(d_f @ np.array(e_e)))
    angles = np.array([elevation, azimuth, flexion, swivel])
    ref = pose[ARM_SLICE[side]]
    wrap = [1, 3]
    angles[wrap] = ref[wrap] + (angles[wrap] - ref[wrap] + math.pi) % (2 * math.pi) - math.pi
    return ArmSolution(angles, reached)
