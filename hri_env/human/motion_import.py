"""Recorded motion capture (BVH) -> COCO-18 keypoints placed in the cell.

The clips of ``shared/motions`` (human-robot-animations, Vicon, 100 Hz) hold an
upper-body skeleton of 12 joints: hip (root), torso, neck, head, and per side
collar, upper_arm, forearm, hand. The import has three steps:

1. **Read** (:func:`read_clip`): pybvh parses the file; the forward kinematics is
   ours, because these files do not follow the BVH rotation convention (see
   ``EULER_CONVENTIONS``). Positions are converted to metres and to a z-up frame
   (a cyclic permutation of the axes, so no mirror), and a clip whose left/right
   labels contradict its geometry is mirrored (see :func:`read_clip`). Every
   tracked point's speed is checked per frame against a human limit
   (:func:`repair_glitches`): short glitches are interpolated over, a clip with
   faster motion that is no glitch is refused (:class:`ImplausibleMotionError`).
2. **Retarget** (:func:`retarget`): the clip gives *directions* (trunk, shoulder
   line, upper arms, forearms, neck) and the pelvis trajectory; the body model
   gives the *lengths* for the chosen stature (``Anthropometry``). So the shoulder
   width and arm lengths are exactly those of the body model, and the motion keeps
   its timing, leaning and reaching. Hips, knees, ankles (the clips have no legs)
   and nose, eyes, ears (the clips have one head joint) are synthesized: see
   ``SYNTHESIZED``.
3. **Place** (:func:`place`): turn the clip about the vertical so its mean heading
   faces the table from the chosen side, put it on the floor, and shift it so the
   pelvis, at its closest approach to the table, stands where the scripted
   operator works (belly 2 cm clear of the edge), plus an optional offset.

Nothing is fitted to a clip: every constant is a body-model fraction or a rule
stated here, and the per-clip quantities (stature, standing pelvis height,
heading, closest approach) are statistics of the clip itself.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Final

import numpy as np
import pybvh

from hri_env.human.anthropometry import (
    FOREARM_FRACTION,
    MAX_HEIGHT_M,
    MIN_HEIGHT_M,
    UPPER_ARM_FRACTION,
    Anthropometry,
)
from hri_env.human.replay import Recording
from hri_env.human.skeleton import HEAD_OFFSETS
from hri_env.keypoints import COCO18, COCO18_INDEX
from hri_env.type_aliases import FloatArray

EULER_CONVENTIONS: Final = ("zxy-extrinsic", "channels")
"""How a joint's three rotation values become a rotation matrix.

- ``"zxy-extrinsic"`` (default): the three values, in file column order, are the
  z, x and y angles (degrees) of an *extrinsic* z-x-y rotation, R = Ry Rx Rz.
  The exporter of human-robot-animations writes this (scipy ``as_euler('zxy')``),
  for the root too, although its CHANNELS line says ``Zrotation Yrotation
  Xrotation``. Checked against the Vicon joint positions the clips were made from.
- ``"channels"``: the BVH standard, intrinsic rotations in the order of the
  joint's CHANNELS line (Blender, CMU and most other exporters).
"""

BVH_UNITS_M: Final[dict[str, float]] = {"mm": 1e-3, "cm": 1e-2, "m": 1.0}
"""Metres per unit of the BVH offsets and root positions."""

UP_AXES: Final = ("x", "y", "z")

DEFAULT_JOINTS: Final[dict[str, str]] = {
    "pelvis": "hip",
    "neck": "neck",
    "head": "head",
    "r_shoulder": "right_upper_arm",
    "r_elbow": "right_forearm",
    "r_wrist": "right_hand",
    "l_shoulder": "left_upper_arm",
    "l_elbow": "left_forearm",
    "l_wrist": "left_hand",
}
"""Role -> BVH joint name. ``neck`` is the base of the neck (the clips' collar
point), ``head`` the head joint; a BVH joint sits at the start of its bone."""

SYNTHESIZED: Final[tuple[str, ...]] = (
    "nose",
    "r_hip",
    "r_knee",
    "r_ankle",
    "l_hip",
    "l_knee",
    "l_ankle",
    "r_eye",
    "l_eye",
    "r_ear",
    "l_ear",
)
"""COCO-18 keypoints the import makes up from the body model (not in the clips)."""

SYNTHESIZED_MASK: Final = np.array([name in SYNTHESIZED for name in COCO18])

STANDING_QUANTILE: Final = 0.9
"""The pelvis height the clip exceeds in only 10 % of its frames counts as standing."""

FOOT_SPREAD_M: Final = 0.05
"""Ankles this much wider apart than the hips, in total (the skeleton's default)."""

MIRROR_BELOW: Final = -0.1
"""Mirror a clip only on clear evidence: a :func:`handedness_score` below this.
Near zero (arms mostly stretched) the labels are kept."""

_UP: Final = np.array([0.0, 0.0, 1.0])
_AXIS_INDEX: Final = {"x": 0, "y": 1, "z": 2}


@dataclass(frozen=True)
class MocapClip:
    """A clip's joints in a z-up frame, metres, before retargeting.

    Attributes:
        name: Where it came from (file name).
        frame_time_s: Time between frames.
        positions_m: Role -> (T, 3) joint positions (roles of ``DEFAULT_JOINTS``).
        rest_m: Role -> (3,) joint positions in the rest pose (all rotations zero).
        pelvis_rotation: (T, 3, 3) world rotation of the pelvis joint, relative to rest.
        mirrored: Whether the input was mirrored to make its labels match its geometry.
        repair: What :func:`repair_glitches` changed in ``positions_m`` (None: not checked).
    """

    name: str
    frame_time_s: float
    positions_m: Mapping[str, FloatArray]
    rest_m: Mapping[str, FloatArray]
    pelvis_rotation: FloatArray
    mirrored: bool
    repair: RepairReport | None = field(default=None, compare=False)

    @property
    def frames(self) -> int:
        """Number of frames."""
        return len(self.pelvis_rotation)

    @property
    def duration_s(self) -> float:
        """Time from the first to the last frame."""
        return (self.frames - 1) * self.frame_time_s

    def segment_lengths_m(self) -> dict[str, float]:
        """Rest-pose lengths: shoulder width, and upper arm and forearm (mean of sides)."""
        r = self.rest_m

        def dist(a: str, b: str) -> float:
            return float(np.linalg.norm(r[a] - r[b]))

        return {
            "shoulder_width": dist("r_shoulder", "l_shoulder"),
            "upper_arm": 0.5 * (dist("r_shoulder", "r_elbow") + dist("l_shoulder", "l_elbow")),
            "forearm": 0.5 * (dist("r_elbow", "r_wrist") + dist("l_elbow", "l_wrist")),
        }

    @property
    def stature_m(self) -> float:
        """The performer's stature estimated from the arm segments (body-model fractions)."""
        s = self.segment_lengths_m()
        return (s["upper_arm"] + s["forearm"]) / (UPPER_ARM_FRACTION + FOREARM_FRACTION)


def _axis_rotation(axis: str, angle_rad: FloatArray) -> FloatArray:
    """(T, 3, 3) rotations about a coordinate axis."""
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    out = np.zeros((*np.shape(angle_rad), 3, 3))
    i = _AXIS_INDEX[axis.lower()]
    j, k = (i + 1) % 3, (i + 2) % 3
    out[..., i, i] = 1.0
    out[..., j, j] = c
    out[..., k, k] = c
    out[..., j, k] = -s
    out[..., k, j] = s
    return out


def euler_matrices(angles_deg: FloatArray, axes: str, convention: str) -> FloatArray:
    """(T, 3, 3) rotation matrices of one joint's rotation channels.

    Args:
        angles_deg: (T, 3) values in file column order.
        axes: The joint's CHANNELS axes in that order, e.g. ``"ZXY"``.
        convention: One of ``EULER_CONVENTIONS``.

    Raises:
        ValueError: An unknown convention or axes.
    """
    a = np.radians(np.asarray(angles_deg, dtype=float))
    if convention == "channels":
        if len(axes) != 3 or any(c.lower() not in _AXIS_INDEX for c in axes):
            raise ValueError(f"rotation channels must name three axes, got {axes!r}")
        r0, r1, r2 = (_axis_rotation(axes[i], a[:, i]) for i in range(3))
        return r0 @ r1 @ r2
    if convention == "zxy-extrinsic":
        rz, rx, ry = (_axis_rotation(c, a[:, i]) for i, c in enumerate("zxy"))
        return ry @ rx @ rz
    raise ValueError(
        f"unknown rotation convention {convention!r}: "
        f"expected one of {', '.join(EULER_CONVENTIONS)}"
    )


def _to_z_up(up_axis: str) -> FloatArray:
    """The proper rotation (a cyclic axis permutation) taking ``up_axis`` to z."""
    if up_axis not in UP_AXES:
        raise ValueError(f"up axis must be one of {', '.join(UP_AXES)}, got {up_axis!r}")
    u = _AXIS_INDEX[up_axis]
    m = np.zeros((3, 3))
    for k in range(3):  # new axis k is old axis (u + 1 + k) mod 3
        m[k, (u + 1 + k) % 3] = 1.0
    return m


def _horizontal_unit(v: FloatArray) -> FloatArray:
    h = np.array(v, dtype=float)
    h[..., 2] = 0.0
    n = np.linalg.norm(h, axis=-1, keepdims=True)
    return h / np.where(n > 1e-9, n, 1.0)


def _unit(v: FloatArray) -> FloatArray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.where(n > 1e-12, n, 1.0)


def handedness_score(positions_m: Mapping[str, FloatArray]) -> float:
    """Mean alignment of the elbows' hinge axes with the labelled right, in [-1, 1].

    An elbow bends one way only: the forearm flexes to the front of the upper arm,
    so upper arm x forearm points to the person's right, for both arms, in a
    right-handed frame. A negative mean (over both arms and every frame) means
    the labels contradict the geometry: a mirrored clip. Of the 21 clips of
    ``shared/motions``, 20 score +0.16 to +0.88; PickPlaceCloseHuman/3 scores
    -0.01 (its arms are mostly stretched: no evidence either way).
    The head joint is no guide: in these clips it sits 3-19 cm behind the neck joint.
    """
    p = positions_m
    right = _horizontal_unit(p["r_shoulder"] - p["l_shoulder"])
    scores = []
    for side in ("r", "l"):
        upper = _unit(p[f"{side}_elbow"] - p[f"{side}_shoulder"])
        forearm = _unit(p[f"{side}_wrist"] - p[f"{side}_elbow"])
        scores.append(np.sum(_unit(np.cross(upper, forearm)) * right, axis=1))
    return float(np.mean(scores))


ARM_POINT_SPEED_MAX_MPS: Final = 4.0
"""Fastest plausible elbow or wrist, per frame.

Peak wrist speeds of fast, targeted human reaching are about 3-4 m/s (the
fastest clips of ``shared/motions`` that are not in doubt peak at 3.3 m/s);
ISO 13855's 2.0 m/s (``anthropometry.MAX_HAND_SPEED_MPS``) is a design speed
for a hand's approach, not a peak. 4.0 m/s is also the bound on any body part
that the ground truth's contact detection assumes
(``hri_env.sim.ground_truth.DEFAULT_HUMAN_SPEED_BOUND_MPS``), so a clip within
it keeps that assumption true. The faster runs in ``shared/motions`` reach 5-12 m/s."""

BODY_POINT_SPEED_MAX_MPS: Final = 2.5
"""Fastest plausible pelvis, neck, head or shoulder, per frame.

People change from walking to running at about 2.0 m/s (the walk-run transition
speed of gait studies, e.g. Hreljac 1993) and the ISO 13855 walking speed is
1.6 m/s; a person at a workbench does not run. The 0.5 m/s on top covers the
head and shoulders moving with the trunk's turning and bending (at most 1.9 m/s
in ``shared/motions``)."""

ARM_POINTS: Final = frozenset({"r_elbow", "r_wrist", "l_elbow", "l_wrist"})
"""Points held to ``ARM_POINT_SPEED_MAX_MPS``; the others to ``BODY_POINT_SPEED_MAX_MPS``."""

MAX_GLITCH_S: Final = 0.1
"""Longest run of frames a point may be off by and still be repaired (10 frames at 100 Hz)."""


def point_speed_limit_mps(point: str) -> float:
    """The human speed limit of a tracked point (a role of ``DEFAULT_JOINTS``)."""
    return ARM_POINT_SPEED_MAX_MPS if point in ARM_POINTS else BODY_POINT_SPEED_MAX_MPS


class ImplausibleMotionError(ValueError):
    """A tracked point moves faster than a person can, and not as a short glitch."""


@dataclass(frozen=True)
class Repair:
    """One glitch interpolated over.

    Attributes:
        point: The tracked point (a role of ``DEFAULT_JOINTS``).
        first_frame: First frame replaced.
        last_frame: Last frame replaced (inclusive).
        speed_mps: The point's fastest step over the glitch, before the repair.
    """

    point: str
    first_frame: int
    last_frame: int
    speed_mps: float

    @property
    def frames(self) -> int:
        """Number of frames replaced."""
        return self.last_frame - self.first_frame + 1


@dataclass(frozen=True)
class RepairReport:
    """What :func:`repair_glitches` did to a clip.

    Attributes:
        frames: Frames in the clip.
        frame_time_s: Time between frames.
        repairs: Every glitch repaired, in point then frame order.
        max_speed_before_mps: Fastest step of any point before the repair, and
        max_speed_before_point: the point making it.
        max_speed_after_mps: Fastest step of any point after the repair, and
        max_speed_after_point: the point making it.
    """

    frames: int
    frame_time_s: float
    repairs: tuple[Repair, ...]
    max_speed_before_mps: float
    max_speed_before_point: str
    max_speed_after_mps: float
    max_speed_after_point: str

    @property
    def frames_repaired(self) -> int:
        """Frames in which at least one point was replaced."""
        touched = {f for r in self.repairs for f in range(r.first_frame, r.last_frame + 1)}
        return len(touched)

    @property
    def points_repaired(self) -> tuple[str, ...]:
        """The points with a repair, sorted."""
        return tuple(sorted({r.point for r in self.repairs}))

    def summary(self) -> str:
        """One line: what was repaired and the fastest step before and after."""
        what = (
            f"{len(self.repairs)} glitch(es) repaired in {self.frames_repaired} of "
            f"{self.frames} frames ({', '.join(self.points_repaired)})"
            if self.repairs
            else f"no glitch: 0 of {self.frames} frames repaired"
        )
        return (
            f"{what}; fastest point {self.max_speed_before_mps:.2f} m/s "
            f"({self.max_speed_before_point}) before, {self.max_speed_after_mps:.2f} m/s "
            f"({self.max_speed_after_point}) after"
        )

    def as_dict(self) -> dict[str, object]:
        """A JSON-ready form (times in seconds from the first frame)."""
        dt = self.frame_time_s
        return {
            "summary": self.summary(),
            "frames_repaired": self.frames_repaired,
            "points_repaired": list(self.points_repaired),
            "max_speed_before_mps": self.max_speed_before_mps,
            "max_speed_before_point": self.max_speed_before_point,
            "max_speed_after_mps": self.max_speed_after_mps,
            "max_speed_after_point": self.max_speed_after_point,
            "glitches": [
                {
                    "point": r.point,
                    "start_s": r.first_frame * dt,
                    "end_s": r.last_frame * dt,
                    "frames": r.frames,
                    "speed_mps": r.speed_mps,
                }
                for r in self.repairs
            ],
        }


def _step_speeds(p: FloatArray, frame_time_s: float) -> FloatArray:
    return np.linalg.norm(np.diff(p, axis=0), axis=1) / frame_time_s


def _fastest(speeds: Mapping[str, FloatArray]) -> tuple[float, str]:
    point = max(speeds, key=lambda k: float(speeds[k].max(initial=0.0)))
    return float(speeds[point].max(initial=0.0)), point


def repair_glitches(
    positions_m: Mapping[str, FloatArray], frame_time_s: float, *, source: str = "clip"
) -> tuple[dict[str, FloatArray], RepairReport]:
    """Tracked points with their marker glitches interpolated over, and what was done.

    A step (frame to frame) faster than the point's limit (:func:`point_speed_limit_mps`)
    is suspect. Suspect steps of one point at most ``MAX_GLITCH_S`` apart form one
    run; the frames between the run's first and last suspect step are a glitch when
    there are at most ``MAX_GLITCH_S`` of them and the point, crossing them in a
    straight line from the good frame before to the good frame after, stays within
    its limit: it jumped away and came back. Those frames are replaced by that linear
    interpolation (linear, not cubic: it cannot overshoot, so the repaired steps are
    never faster than the two good frames' distance over their time). Pure: the
    input is not changed.

    Args:
        positions_m: Point -> (T, 3) positions (roles of ``DEFAULT_JOINTS``).
        frame_time_s: Time between frames.
        source: Names the clip in error messages.

    Returns:
        The repaired positions (new arrays) and the report.

    Raises:
        ImplausibleMotionError: A run that is no glitch: longer than ``MAX_GLITCH_S``,
            or one the point does not come back from (a fast motion, a jump, or a
            glitch at the clip's start or end, with no good frame on one side).
            The message names the point, the time span and the speed.

    >>> x = np.zeros((6, 3))
    >>> x[:, 0] = np.arange(6) * 0.01  # 1 m/s along x, 100 Hz
    >>> x[3, 2] = 0.2  # frame 3 jumps 20 cm up and back: 20 m/s
    >>> fixed, report = repair_glitches({"r_wrist": x}, 0.01)
    >>> fixed["r_wrist"][3].round(6).tolist()
    [0.03, 0.0, 0.0]
    >>> [(r.point, r.first_frame, r.last_frame) for r in report.repairs]
    [('r_wrist', 3, 3)]
    >>> round(report.max_speed_before_mps, 1), round(report.max_speed_after_mps, 1)
    (20.0, 1.0)
    """
    max_frames = max(1, math.floor(MAX_GLITCH_S / frame_time_s + 1e-9))
    out = {point: np.array(p, dtype=float) for point, p in positions_m.items()}
    before = {point: _step_speeds(p, frame_time_s) for point, p in out.items()}
    repairs: list[Repair] = []
    failures: list[tuple[float, str]] = []
    for point, p in out.items():
        limit = point_speed_limit_mps(point)
        speed = before[point]
        suspect = np.flatnonzero(speed > limit)
        if not len(suspect):
            continue
        for run in np.split(suspect, np.flatnonzero(np.diff(suspect) > max_frames) + 1):
            a, b = int(run[0]), int(run[-1]) + 1  # the good frames either side
            fastest = float(speed[a:b].max())
            chord = float(np.linalg.norm(p[b] - p[a])) / ((b - a) * frame_time_s)
            if b - a - 1 > max_frames:
                reason = (
                    f"over the limit for {(b - a) * frame_time_s:.2f} s, "
                    f"longer than a {MAX_GLITCH_S:.2f} s glitch"
                )
            elif chord > limit:
                edge = ""
                if a < max_frames or b > len(p) - 1 - max_frames:
                    edge = ", and a glitch this close to the clip's ends may have no good side"
                reason = (
                    "a fast motion or a jump, not a glitch that comes back (the good frames "
                    f"either side are {chord * (b - a) * frame_time_s:.2f} m apart: "
                    f"{chord:.1f} m/s){edge}"
                )
            else:
                w = np.arange(1, b - a)[:, None] / (b - a)
                p[a + 1 : b] = (1.0 - w) * p[a] + w * p[b]
                repairs.append(Repair(point, a + 1, b - 1, fastest))
                continue
            failures.append(
                (
                    a * frame_time_s,
                    f"{point} at {a * frame_time_s:.2f}-{b * frame_time_s:.2f} s reaches "
                    f"{fastest:.1f} m/s (human limit {limit:.1f} m/s): {reason}",
                )
            )
    if failures:
        failures.sort(key=lambda f: f[0])  # by time, then in the order of the points
        more = f" (and {len(failures) - 1} more)" if len(failures) > 1 else ""
        raise ImplausibleMotionError(
            f"{source}: implausible motion, cannot repair: {failures[0][1]}{more}"
        )
    after = {point: _step_speeds(p, frame_time_s) for point, p in out.items()}
    frames = len(next(iter(out.values()))) if out else 0
    report = RepairReport(frames, frame_time_s, tuple(repairs), *_fastest(before), *_fastest(after))
    return out, report


def read_clip(
    path: str | Path,
    *,
    convention: str = "zxy-extrinsic",
    unit: str = "mm",
    up_axis: str = "y",
    joints: Mapping[str, str] = DEFAULT_JOINTS,
    mirror: bool | None = None,
    repair: bool = True,
) -> MocapClip:
    """Read a BVH clip: forward kinematics, metres, z up, glitches repaired, labels made consistent.

    Args:
        path: The BVH file.
        convention: One of ``EULER_CONVENTIONS``.
        unit: A key of ``BVH_UNITS_M``.
        up_axis: The file's vertical axis.
        joints: Role -> BVH joint name (every role of ``DEFAULT_JOINTS``).
        mirror: Mirror the clip (swap the geometry's sides); None decides from
            :func:`handedness_score` (mirror when it is below ``MIRROR_BELOW``).
        repair: Check every tracked point's speed and repair short glitches
            (:func:`repair_glitches`; the report is ``MocapClip.repair``).

    Raises:
        ImplausibleMotionError: With ``repair``, motion faster than a person's that
            is no short glitch (a ``ValueError``).
        ValueError: Not a readable BVH file, a missing joint, unknown options, or
            non-finite values.
    """
    path = Path(path)
    if unit not in BVH_UNITS_M:
        raise ValueError(f"unit must be one of {', '.join(BVH_UNITS_M)}, got {unit!r}")
    to_up = _to_z_up(up_axis)
    if not path.is_file():
        raise ValueError(f"{path}: file not found")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            bvh = pybvh.read_bvh_file(path, world_up=f"+{up_axis}")
    except (ValueError, IndexError, OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: not a readable BVH file: {exc}") from None
    if bvh.frame_count < 2 or not (bvh.frame_time > 0 and math.isfinite(bvh.frame_time)):
        raise ValueError(f"{path}: needs at least 2 frames and a positive frame time")
    angles = np.degrees(np.asarray(bvh.joint_angles, dtype=float))
    root_pos = np.asarray(bvh.root_pos, dtype=float)
    if not (np.isfinite(angles).all() and np.isfinite(root_pos).all()):
        raise ValueError(f"{path}: the motion holds non-finite values")
    names = list(bvh.joint_names)
    missing = [name for name in joints.values() if name not in names]
    if missing:
        raise ValueError(
            f"{path}: joints {', '.join(missing)} not in the skeleton ({', '.join(names)})"
        )
    nodes = {node.name: node for node in bvh.nodes if node.name in names}
    scale = BVH_UNITS_M[unit]
    world_rot: dict[str, FloatArray] = {}
    world_pos: dict[str, FloatArray] = {}
    rest_pos: dict[str, FloatArray] = {}
    for j, name in enumerate(names):
        node = nodes[name]
        local = euler_matrices(angles[:, j], "".join(node.rot_channels), convention)
        offset = np.asarray(node.offset, dtype=float) * scale
        parent = node.parent.name if node.parent is not None else None
        if parent is None:
            world_pos[name] = root_pos * scale
            world_rot[name] = local
            rest_pos[name] = offset
        else:
            world_pos[name] = world_pos[parent] + np.einsum("tij,j->ti", world_rot[parent], offset)
            world_rot[name] = world_rot[parent] @ local
            rest_pos[name] = rest_pos[parent] + offset
    positions = {role: world_pos[name] @ to_up.T for role, name in joints.items()}
    rest = {role: to_up @ rest_pos[name] for role, name in joints.items()}
    pelvis_rot = to_up @ world_rot[joints["pelvis"]] @ to_up.T
    report = None
    if repair:
        positions, report = repair_glitches(positions, float(bvh.frame_time), source=str(path))
    if mirror is None:
        mirror = handedness_score(positions) < MIRROR_BELOW
    if mirror:
        m = np.diag([1.0, -1.0, 1.0])
        positions = {role: p @ m for role, p in positions.items()}
        rest = {role: m @ p for role, p in rest.items()}
        pelvis_rot = m @ pelvis_rot @ m
    return MocapClip(
        path.name, float(bvh.frame_time), positions, rest, pelvis_rot, bool(mirror), report
    )


def _min_rotation_apply(a: FloatArray, b: FloatArray, v: FloatArray) -> FloatArray:
    """Apply, per frame, the smallest rotation taking unit a to unit b, to vector v.

    Rodrigues with k = a x b, c = a . b: v' = v c + (k x v) + k (k . v) / (1 + c).
    """
    k = np.cross(a, b)
    c = np.sum(a * b, axis=-1, keepdims=True)
    kv = np.sum(k * v, axis=-1, keepdims=True)
    return v * c + np.cross(k, v) + k * kv / np.maximum(1.0 + c, 1e-9)


def _knees(
    hip: FloatArray, ankle: FloatArray, forward: FloatArray, body: Anthropometry
) -> tuple[FloatArray, FloatArray]:
    """Knee positions bending forward, and the ankles pulled in where out of reach."""
    thigh, shank = body.thigh_m, body.shank_m
    d_vec = ankle - hip
    d = np.linalg.norm(d_vec, axis=1, keepdims=True)
    d_reach = np.minimum(d, thigh + shank - 1e-9)
    axis = d_vec / d
    ankle = hip + axis * d_reach
    along = (thigh**2 - shank**2 + d_reach**2) / (2.0 * d_reach)
    out = np.sqrt(np.maximum(thigh**2 - along**2, 0.0))
    bend = _unit(forward - axis * np.sum(forward * axis, axis=1, keepdims=True))
    return hip + axis * along + bend * out, ankle


def retarget(clip: MocapClip, height_m: float) -> FloatArray:
    """COCO-18 keypoints of the clip for a person of ``height_m``, in a clip frame.

    The clip frame: z up, the floor at z = 0, and horizontally the clip's own
    coordinates scaled by ``height_m / clip.stature_m`` (so a taller person
    covers proportionally more ground).

    Returns:
        (T, 18, 3) keypoints.

    Raises:
        ValueError: A stature outside [1.0, 2.3] m.
    """
    if not (math.isfinite(height_m) and MIN_HEIGHT_M <= height_m <= MAX_HEIGHT_M):
        raise ValueError(f"height_m must be within [{MIN_HEIGHT_M}, {MAX_HEIGHT_M}] m")
    body = Anthropometry(height_m)
    p, rest = clip.positions_m, clip.rest_m
    n = clip.frames
    s = height_m / clip.stature_m
    pelvis = p["pelvis"] * s
    standing = float(np.quantile(pelvis[:, 2], STANDING_QUANTILE))
    hip_mid = pelvis.copy()
    leg = body.thigh_m + body.shank_m
    stand_z = body.ankle_height_m + math.sqrt(leg**2 - (0.5 * FOOT_SPREAD_M) ** 2)
    hip_mid[:, 2] = stand_z + np.minimum(pelvis[:, 2] - standing, 0.0)

    def rotated_up(a: str, b: str) -> FloatArray:
        rest_dir = np.broadcast_to(_unit(rest[b] - rest[a]), (n, 3))
        return _unit(_min_rotation_apply(rest_dir, _unit(p[b] - p[a]), np.tile(_UP, (n, 1))))

    trunk_up = rotated_up("pelvis", "neck")
    head_up = rotated_up("neck", "head")
    left = p["l_shoulder"] - p["r_shoulder"]
    left_dir = _unit(left)
    neck = hip_mid + body.trunk_m * trunk_up
    half = 0.5 * body.shoulder_width_m
    kp = np.empty((n, len(COCO18), 3))
    i = COCO18_INDEX
    kp[:, i["neck"]] = neck
    for side, sign in (("r", -1.0), ("l", 1.0)):
        shoulder = neck + sign * half * left_dir
        elbow = shoulder + body.upper_arm_m * _unit(p[f"{side}_elbow"] - p[f"{side}_shoulder"])
        wrist = elbow + body.forearm_m * _unit(p[f"{side}_wrist"] - p[f"{side}_elbow"])
        kp[:, i[f"{side}_shoulder"]] = shoulder
        kp[:, i[f"{side}_elbow"]] = elbow
        kp[:, i[f"{side}_wrist"]] = wrist

    rest_left = _horizontal_unit(rest["l_shoulder"] - rest["r_shoulder"])
    pelvis_left = _horizontal_unit(np.einsum("tij,j->ti", clip.pelvis_rotation, rest_left))
    pelvis_forward = np.cross(pelvis_left, _UP)
    for side, sign in (("r", -1.0), ("l", 1.0)):
        hip = hip_mid + sign * 0.5 * body.hip_width_m * pelvis_left
        ankle = hip + sign * 0.5 * FOOT_SPREAD_M * pelvis_left
        ankle[:, 2] = body.ankle_height_m
        knee, ankle = _knees(hip, ankle, pelvis_forward, body)
        kp[:, i[f"{side}_hip"]] = hip
        kp[:, i[f"{side}_knee"]] = knee
        kp[:, i[f"{side}_ankle"]] = ankle

    head_left = _unit(left - head_up * np.sum(left * head_up, axis=1, keepdims=True))
    head_forward = np.cross(head_left, head_up)
    pivot = neck + (body.chin_height_m - body.shoulder_height_m) * trunk_up
    for name, (a, b, e) in zip(
        ("nose", "r_eye", "l_eye", "r_ear", "l_ear"), HEAD_OFFSETS, strict=True
    ):
        kp[:, i[name]] = pivot + height_m * (a * head_forward + b * head_left + e * head_up)
    return kp


def heading_rad(keypoints_m: FloatArray) -> float:
    """Circular mean of the hips' facing direction (left hip - right hip, turned -90 deg)."""
    left = keypoints_m[:, COCO18_INDEX["l_hip"]] - keypoints_m[:, COCO18_INDEX["r_hip"]]
    angles = np.arctan2(left[:, 1], left[:, 0]) - 0.5 * math.pi
    return float(np.arctan2(np.sin(angles).mean(), np.cos(angles).mean()))


SIDES: Final = ("+x", "-x", "+y", "-y")


@dataclass(frozen=True)
class Placement:
    """Where a clip goes in the cell.

    Attributes:
        side: Table edge the person works at (``SIDES``).
        edge_m: Coordinate of that edge (x for ±x, y for ±y).
        floor_z_m: Height of the floor.
        offset_xy_m: Shift added after placing, in the base frame.
        yaw_rad: Extra turn about the vertical, after facing the table.
        standoff_m: Pelvis distance from the edge at the clip's closest approach;
            None for the scripted operator's (chest radius + 2 cm).
    """

    side: str = "+x"
    edge_m: float = 1.3
    floor_z_m: float = -0.75
    offset_xy_m: tuple[float, float] = (0.0, 0.0)
    yaw_rad: float = 0.0
    standoff_m: float | None = None

    def __post_init__(self) -> None:
        if self.side not in SIDES:
            raise ValueError(f"side must be one of {', '.join(SIDES)}, got {self.side!r}")
        values = (self.edge_m, self.floor_z_m, *self.offset_xy_m, self.yaw_rad)
        if len(self.offset_xy_m) != 2 or not all(math.isfinite(v) for v in values):
            raise ValueError("placement values must be finite (offset: two numbers)")


def place(keypoints_m: FloatArray, height_m: float, placement: Placement) -> FloatArray:
    """Keypoints of :func:`retarget` placed in the cell (base frame).

    The clip is turned about the vertical so its mean heading (:func:`heading_rad`)
    faces the table from ``placement.side`` (toward the table's inside), then by
    ``yaw_rad``; it stands on the floor; along the edge its median pelvis lies on
    the base's axis (y = 0 for an x edge), and across it the pelvis at its closest
    approach is ``standoff_m`` outside the edge; then ``offset_xy_m`` is added.
    """
    sign = 1.0 if placement.side[0] == "+" else -1.0
    axis = 0 if placement.side[1] == "x" else 1
    outward = np.zeros(2)
    outward[axis] = sign
    facing = math.atan2(-outward[1], -outward[0])
    turn = facing - heading_rad(keypoints_m) + placement.yaw_rad
    c, s = math.cos(turn), math.sin(turn)
    xy = keypoints_m[..., :2] @ np.array([[c, s], [-s, c]])
    pelvis = 0.5 * (xy[:, COCO18_INDEX["r_hip"]] + xy[:, COCO18_INDEX["l_hip"]])
    standoff = placement.standoff_m
    if standoff is None:
        standoff = Anthropometry(height_m).radius_m("chest") + 0.02
    across = pelvis @ outward
    along_axis = np.array([-outward[1], outward[0]])
    shift = outward * ((placement.edge_m * sign + standoff) - across.min())
    shift = shift - along_axis * float(np.median(pelvis @ along_axis))
    out = np.empty_like(keypoints_m)
    out[..., :2] = xy + shift + np.asarray(placement.offset_xy_m)
    out[..., 2] = keypoints_m[..., 2] + placement.floor_z_m
    return out


def mirror_keypoints(keypoints_m: FloatArray) -> FloatArray:
    """The mirror image of a person: sides swapped, reflected across the clip's y = 0 plane."""
    swap = [COCO18_INDEX[_swap_side(name)] for name in COCO18]
    out = keypoints_m[:, swap].copy()
    out[..., 1] *= -1.0
    return out


def _swap_side(name: str) -> str:
    if name.startswith("r_"):
        return "l_" + name[2:]
    if name.startswith("l_"):
        return "r_" + name[2:]
    return name


def import_clip(
    clip: MocapClip, height_m: float | None, placement: Placement, source: str = ""
) -> Recording:
    """A clip retargeted to ``height_m`` and placed: a recording of the replay format.

    Args:
        clip: From :func:`read_clip`.
        height_m: Stature; None keeps the performer's (``clip.stature_m``, clipped
            to the valid range).
        placement: Where it goes.
        source: Free text stored in the recording.
    """
    height = (
        float(np.clip(clip.stature_m, MIN_HEIGHT_M, MAX_HEIGHT_M)) if height_m is None else height_m
    )
    keypoints = place(retarget(clip, height), height, placement)
    t = np.arange(clip.frames, dtype=np.float64) * clip.frame_time_s
    return Recording(
        t,
        keypoints,
        np.ones(keypoints.shape[:2]),
        source=source or clip.name,
        height_m=height,
        synthesized=SYNTHESIZED_MASK.copy(),
    )


HAND_SPEED_P99_MAX_MPS: Final = 3.0
"""Fast human reaching peaks at about 2-3 m/s; ISO 13855 designs for 2.0 m/s."""

HAND_SPEED_MAX_MPS: Final = 5.0
"""Faster than this between two frames is a tracking glitch, not a hand."""

LENGTH_TOLERANCE: Final = 0.05
"""Relative tolerance of the shoulder width and arm lengths against the body model."""

EYE_HEIGHT_RANGE: Final = (0.88, 0.96)
"""Standing eye height as a fraction of stature (Drillis-Contini: 0.936)."""


@dataclass(frozen=True)
class Check:
    """One plausibility check of an imported clip.

    Attributes:
        name: What is checked.
        value: The measured value.
        low: Smallest plausible value.
        high: Largest plausible value.
        unit: Unit of the three numbers.
    """

    name: str
    value: float
    low: float
    high: float
    unit: str

    @property
    def ok(self) -> bool:
        """Whether the value lies within [low, high]."""
        return self.low <= self.value <= self.high


def wrist_speeds_mps(t_s: FloatArray, keypoints_m: FloatArray) -> FloatArray:
    """(T - 1, 2) speeds of the right and left wrists between consecutive samples."""
    idx = [COCO18_INDEX["r_wrist"], COCO18_INDEX["l_wrist"]]
    step = np.linalg.norm(np.diff(keypoints_m[:, idx], axis=0), axis=2)
    return step / np.diff(t_s)[:, None]


def plausibility(
    t_s: FloatArray, keypoints_m: FloatArray, height_m: float, floor_z_m: float
) -> list[Check]:
    """Checks a user can trust: body dimensions for the stature, head height, hand speeds.

    Lengths are medians over the clip; the standing eye height is the 95th
    percentile of the eyes' height above the floor (the person stands upright at
    least now and then); hand speeds are over both wrists.
    """
    kp = keypoints_m
    i = COCO18_INDEX
    body = Anthropometry(height_m)

    def length(a: str, b: str) -> float:
        return float(np.median(np.linalg.norm(kp[:, i[a]] - kp[:, i[b]], axis=1)))

    def around(name: str, value: float, nominal: float) -> Check:
        return Check(
            name, value, nominal * (1 - LENGTH_TOLERANCE), nominal * (1 + LENGTH_TOLERANCE), "m"
        )

    eyes = 0.5 * (kp[:, i["r_eye"], 2] + kp[:, i["l_eye"], 2]) - floor_z_m
    speeds = wrist_speeds_mps(t_s, kp)
    low_eye, high_eye = EYE_HEIGHT_RANGE
    return [
        around("shoulder width", length("r_shoulder", "l_shoulder"), body.shoulder_width_m),
        around("upper arm (right)", length("r_shoulder", "r_elbow"), body.upper_arm_m),
        around("upper arm (left)", length("l_shoulder", "l_elbow"), body.upper_arm_m),
        around("forearm (right)", length("r_elbow", "r_wrist"), body.forearm_m),
        around("forearm (left)", length("l_elbow", "l_wrist"), body.forearm_m),
        Check(
            "standing eye height",
            float(np.quantile(eyes, 0.95)),
            low_eye * height_m,
            high_eye * height_m,
            "m",
        ),
        Check(
            "hand speed, 99th percentile",
            float(np.quantile(speeds, 0.99)),
            0.0,
            HAND_SPEED_P99_MAX_MPS,
            "m/s",
        ),
        Check("hand speed, maximum", float(speeds.max()), 0.0, HAND_SPEED_MAX_MPS, "m/s"),
    ]


__all__ = [
    "ARM_POINT_SPEED_MAX_MPS",
    "BODY_POINT_SPEED_MAX_MPS",
    "BVH_UNITS_M",
    "DEFAULT_JOINTS",
    "EULER_CONVENTIONS",
    "MAX_GLITCH_S",
    "SIDES",
    "SYNTHESIZED",
    "Check",
    "ImplausibleMotionError",
    "MocapClip",
    "Placement",
    "Repair",
    "RepairReport",
    "euler_matrices",
    "handedness_score",
    "heading_rad",
    "import_clip",
    "mirror_keypoints",
    "place",
    "plausibility",
    "point_speed_limit_mps",
    "read_clip",
    "repair_glitches",
    "retarget",
    "wrist_speeds_mps",
]
