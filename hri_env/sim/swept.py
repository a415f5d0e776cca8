"""The swept bound of the ground truth: could any robot-human pair touch between samples?

A surface distance changes no faster than the two surfaces move, so over a frame
d(t) >= max(d0 - X(t), d1 - (X - X(t))) with X the largest path length both surfaces can
cover together; its minimum is (d0 + d1 - X) / 2. The robot's paths come from the links'
sweep radii times the joint travel (``robot.sweep.link_sweep_radii``), the parts' from a
speed bound and their end points' chords. The test runs on the closest pair first:
(min d0 + min d1 - max X) / 2 bounds every pair (``docs/ground-truth.md``).
"""

from __future__ import annotations

import math

import numpy as np

from hri_env.geometry import CapsuleSet
from hri_env.type_aliases import FloatArray


class SweptBound:
    """A conservative test for contact between two ground-truth samples.

    Args:
        sweep_radius_m: (L, nq) bound on each robot capsule's surface path per rad of each
            joint.
        human_speed_bound_mps: Bound on the speed of any body part.
    """

    def __init__(self, sweep_radius_m: FloatArray, human_speed_bound_mps: float) -> None:
        self.sweep_radius_m = sweep_radius_m
        self._sweep_radius_max_m = sweep_radius_m.max(axis=0)
        self.human_speed_bound_mps = human_speed_bound_mps

    def may_come_within(
        self,
        margin_m: float,
        distance_before_m: FloatArray,
        distance_after_m: FloatArray,
        closest_sum_m: float,
        q_path_rad: FloatArray,
        human_before: CapsuleSet,
        human_after: CapsuleSet,
        span_s: float,
        same_parts: bool,
    ) -> bool:
        """Whether some pair could come within ``margin_m`` during the frame.

        Args:
            margin_m: The contact margin.
            distance_before_m: (L, P) pair distances at the frame's start (NaN: absent).
            distance_after_m: (L, P) the same at its end.
            closest_sum_m: The smallest distance at the start plus that at the end.
            q_path_rad: (K + 1, nq) joint positions, the start's first.
            human_before: The body parts at the start.
            human_after: The body parts at the end.
            span_s: The frame's duration.
            same_parts: Whether the same parts are present at both ends.
        """
        steps = q_path_rad[1:] - q_path_rad[:-1]
        travel_rad = np.abs(steps, out=steps).sum(axis=0)
        speed_path_m = self.human_speed_bound_mps * span_s
        if same_parts:
            # Bounds of the largest robot and human paths (the per-link radii's column
            # maxima; the parts' largest end point shift): no per-pair work.
            robot_max_m = float(self._sweep_radius_max_m @ travel_rad)
            human_max_m = _human_path_max_m(human_before, human_after, speed_path_m)
            quick = 0.5 * (closest_sum_m - robot_max_m - human_max_m)
            if not quick <= margin_m:  # also when nobody is present (NaN)
                return False
        robot_path_m = self.sweep_radius_m @ travel_rad
        human_path_m = _human_path_bound_m(human_before, human_after, speed_path_m)
        travel = robot_path_m[:, None] + human_path_m[None, :]
        d0, d1 = distance_before_m, distance_after_m
        bound = 0.5 * (d0 + d1 - travel)
        if not same_parts:  # a part present at one end only: bound from that end
            bound = np.where(np.isnan(bound), np.fmin(d0 - travel, d1 - travel), bound)
        return bool(np.fmin.reduce(bound, axis=None) <= margin_m)


def _human_path_bound_m(before: CapsuleSet, after: CapsuleSet, speed_path_m: float) -> FloatArray:
    """(P,) bound on each part's surface path over the frame.

    The larger of the speed bound's path and the straight-line motion of the part's
    ends and radius, so that a part faster than the bound still counts its chord.
    """
    start_shift = after.start_m - before.start_m
    end_shift = after.end_m - before.end_m
    shift_sq = np.fmax((start_shift * start_shift).sum(axis=1), (end_shift * end_shift).sum(axis=1))
    chord = np.sqrt(shift_sq, out=shift_sq)
    if after.radius_m is not before.radius_m:  # the body model keeps one radius array
        chord += np.abs(after.radius_m - before.radius_m)
    return np.fmax(chord, speed_path_m, out=chord)


def _human_path_max_m(before: CapsuleSet, after: CapsuleSet, speed_path_m: float) -> float:
    """A bound on the largest of :func:`_human_path_bound_m`, without per-part arrays.

    The largest end point shift of any part plus the largest radius change: the maximum
    itself when no radius changes.
    """
    start_shift = after.start_m - before.start_m
    end_shift = after.end_m - before.end_m
    start_sq = np.fmax.reduce((start_shift * start_shift).sum(axis=1))  # NaN: all absent
    end_sq = np.fmax.reduce((end_shift * end_shift).sum(axis=1))
    shift_sq = max(start_sq, end_sq) if start_sq == start_sq else end_sq
    chord_m = math.sqrt(shift_sq) if shift_sq == shift_sq else 0.0
    if after.radius_m is not before.radius_m:  # the body model keeps one radius array
        chord_m += float(np.fmax.reduce(np.abs(after.radius_m - before.radius_m)))
    return max(chord_m, speed_path_m)
