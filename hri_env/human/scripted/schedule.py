"""The motion schedule of a scripted person: minimum-jerk segments from t = 0.

A segment interpolates the whole pose vector (``skeleton.Pose``) from one pose to the
next with a minimum-jerk profile s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 (zero velocity
and acceleration at both ends), so a pose at any time is a closed-form evaluation. Each
segment is given the shortest duration at which its sampled keypoint speeds and
accelerations respect the :class:`Limits` of its kind (walking, turning, reaching), with
a 1 % margin.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass
from typing import Final

import numpy as np

from hri_env.human.anthropometry import Anthropometry
from hri_env.human.gait import ANKLES, LEG_POINTS, Gait, plan_gait
from hri_env.human.skeleton import FOOT_SPREAD, STRIDE, YAW, Side, synthesize_skeleton
from hri_env.keypoints import COCO18_INDEX
from hri_env.type_aliases import FloatArray

SAMPLES: Final = 32
"""Samples of a segment's unit-time path at which speeds and accelerations are checked."""
_MARGIN: Final = 1.01
TAU: Final = np.linspace(0.0, 1.0, SAMPLES + 1)
MIN_JERK: Final = TAU**3 * (10.0 + TAU * (-15.0 + 6.0 * TAU))
"""The minimum-jerk profile at :data:`TAU`."""
_ARM_POINTS: Final = np.array(
    [COCO18_INDEX[n] for n in ("r_elbow", "r_wrist", "l_elbow", "l_wrist")]
)
_BODY_POINTS: Final = np.setdiff1d(np.arange(18), np.concatenate([_ARM_POINTS, LEG_POINTS]))
"""Trunk, head and hips: the points held to the body speed (a swinging foot is faster)."""


def min_jerk(tau: float) -> float:
    """The minimum-jerk profile s(tau) at one progress ``tau`` in [0, 1]."""
    return tau * tau * tau * (10.0 + tau * (-15.0 + 6.0 * tau))


@dataclass(frozen=True)
class Limits:
    """Speed and acceleration caps of one segment, for trunk/head/legs and for the arms."""

    body_speed_mps: float
    body_accel_mps2: float
    arm_speed_mps: float
    arm_accel_mps2: float


@dataclass(frozen=True)
class Segment:
    """One motion segment: a hold or a minimum-jerk move (with steps when it walks)."""

    t0_s: float
    duration_s: float
    start: FloatArray
    delta: FloatArray | None
    """Pose change over the segment; None for a hold."""
    gait: Gait | None = None
    """The steps of a walk or a turn; None when the feet stay (holds, reaches, leans)."""


@dataclass(frozen=True)
class Visit:
    """One visit of the cell, as planned.

    Attributes:
        variant: The scripted variant.
        start_s: The operator leaves the standby spot.
        dwell_start_s: Reached the dwell pose (hand at the target, or fully leaned in).
        dwell_end_s: Starts retracting.
        end_s: Back at the standby spot, facing the cell.
        arm: The reaching arm, or None.
        target_m: (3,) grasp target of the hand during the dwell; None when the visit
            has none or it was out of reach (the arm then stretches toward it).
        object_index: Index of the object reached (``replace_object``, ``handover_early``),
            or None.
        reacted_s: When a reacting variant saw what it waited for and began its move
            (None: an open-loop variant, or it gave up waiting).
    """

    variant: str
    start_s: float
    dwell_start_s: float
    dwell_end_s: float
    end_s: float
    arm: Side | None
    target_m: FloatArray | None
    object_index: int | None
    reacted_s: float | None = None


class Schedule:
    """Contiguous motion segments from t = 0, extended at the end."""

    def __init__(self, body: Anthropometry, floor_z_m: float, pose: FloatArray) -> None:
        self.body = body
        self.floor_z_m = floor_z_m
        self.pose = pose.copy()
        self.end_s = 0.0
        self.segments: list[Segment] = []
        self.starts: list[float] = []

    def _append(
        self, duration_s: float, target: FloatArray | None, gait: Gait | None = None
    ) -> None:
        delta = None if target is None else target - self.pose
        self.segments.append(Segment(self.end_s, duration_s, self.pose, delta, gait))
        self.starts.append(self.end_s)
        self.end_s += duration_s
        if target is not None:
            self.pose = target.copy()

    def hold(self, duration_s: float) -> None:
        """Keep the current pose."""
        if duration_s > 0.0:
            self._append(duration_s, None)

    def cut_last_hold(self, t_s: float) -> None:
        """End the last segment, a hold, at ``t_s`` (within it) instead of later."""
        last = self.segments[-1]
        if last.delta is not None or not last.t0_s <= t_s <= self.end_s:
            raise RuntimeError("only a running hold can be cut short")
        self.segments[-1] = Segment(last.t0_s, t_s - last.t0_s, last.start, None)
        self.end_s = t_s

    def move(self, target: FloatArray, limits: Limits, min_duration_s: float) -> None:
        """Minimum-jerk motion to ``target``, as fast as the limits allow (stepping if it walks)."""
        if np.array_equal(target, self.pose):
            return
        gait = self.gait_to(target)
        self._append(max(min_duration_s, self.duration_s(target, limits, gait)), target, gait)

    def gait_to(self, target: FloatArray) -> Gait | None:
        """The steps of a move to ``target``, or None when the feet stay where they are."""
        poses = self.pose + np.outer(TAU, target - self.pose)
        ankles = synthesize_skeleton(poses, self.body, self.floor_z_m)[:, list(ANKLES)]
        stance = 0.5 * math.hypot(self.pose[FOOT_SPREAD], self.pose[STRIDE])
        return plan_gait(ankles, self.body, stance)

    def path(self, target: FloatArray, gait: Gait | None = None) -> FloatArray:
        """(33, 18, 3) keypoints of a move to ``target`` at evenly spaced times."""
        poses = self.pose + np.outer(MIN_JERK, target - self.pose)
        keypoints = synthesize_skeleton(poses, self.body, self.floor_z_m)
        if gait is not None:
            keypoints = gait.apply_many(keypoints, MIN_JERK, poses[:, YAW])
        return keypoints

    def duration_s(self, target: FloatArray, limits: Limits, gait: Gait | None = None) -> float:
        """Shortest duration of a minimum-jerk move to ``target`` within the limits.

        The keypoint path (steps included) does not depend on the duration T, so
        speeds scale as 1/T and accelerations as 1/T^2 of those sampled over unit time.
        """
        keypoints = self.path(target, gait)
        speed = np.linalg.norm(np.diff(keypoints, axis=0), axis=-1) * SAMPLES
        accel = np.linalg.norm(np.diff(keypoints, 2, axis=0), axis=-1) * SAMPLES**2
        return _MARGIN * max(
            speed[:, _BODY_POINTS].max() / limits.body_speed_mps,
            speed[:, _ARM_POINTS].max() / limits.arm_speed_mps,
            math.sqrt(accel[:, _BODY_POINTS].max() / limits.body_accel_mps2),
            math.sqrt(accel[:, _ARM_POINTS].max() / limits.arm_accel_mps2),
        )

    def pose_at(self, t_s: float) -> tuple[int, float, FloatArray]:
        """Index of the segment holding ``t_s``, its progress there and the pose vector."""
        i = bisect.bisect_right(self.starts, t_s) - 1
        segment = self.segments[i]
        if segment.delta is None:
            return i, 0.0, segment.start
        s = min_jerk(min((t_s - segment.t0_s) / segment.duration_s, 1.0))
        return i, s, segment.start + segment.delta * s
