"""Detections in, what a policy may assume of the person out: the tracker and the lost sets.

The one place where keypoint frames become the observation's human side, shared by the
simulation (:class:`~hri_env.sim.cell_sim.CellSimulation`), the deploy runner
(:class:`~hri_env.hardware.runner.DeployRunner`) and the decision-latency benchmark:
:meth:`PersonEstimator.ingest` feeds the tracker each frame that arrives;
:meth:`PersonEstimator.estimate` gives, at an instant, the tracked keypoints with their
velocities (:meth:`~PersonEstimator.track`) and the worst points of the sets the lost
ones may be in, with every keypoint's age (:meth:`~PersonEstimator.bound`). With the robot's
side, :func:`~hri_env.observation.make_observation` of it is the observation.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import cast

import numpy as np

from hri_env.keypoints import HUMAN_KEYPOINT_COCO_INDEX
from hri_env.observation import Observation, StopData, WorstPoints, make_observation
from hri_env.perception.lost_keypoints import LostKeypoints
from hri_env.perception.sensor import KeypointFrame
from hri_env.perception.tracker import KeypointTracker, TrackerConfig
from hri_env.type_aliases import BoolArray, FloatArray

OBSERVED = np.array(HUMAN_KEYPOINT_COCO_INDEX)
"""The COCO-18 rows of the observation's human keypoints, in its order."""


@dataclass(frozen=True, eq=False)
class PersonEstimate:
    """What the perception says of the person at one instant.

    Attributes:
        positions_m: (12, 3) tracked keypoints in observation order, NaN where lost.
        velocities_mps: (12, 3) their velocity estimates.
        lost: The worst points of the sets the lost keypoints may be in.
        age_s: (12,) seconds since each keypoint was measured.
    """

    positions_m: FloatArray
    velocities_mps: FloatArray
    lost: WorstPoints
    age_s: FloatArray

    def observation(
        self,
        robot_positions_m: FloatArray,
        robot_velocities_mps: FloatArray,
        robot_speed_fraction: float,
        time_s: float,
        stop: StopData | None,
    ) -> Observation:
        """The observation of this estimate beside the robot's keypoints and stop data."""
        return make_observation(
            self.positions_m,
            self.velocities_mps,
            robot_positions_m,
            robot_velocities_mps,
            robot_speed_fraction,
            time_s,
            stop=stop,
            lost=self.lost,
            age_s=self.age_s,
        )


class PersonEstimator:
    """The keypoint tracker and the lost keypoints' sets, fed frame by frame.

    Args:
        lost_keypoints: The sets of the camera layout
            (:func:`~hri_env.perception.lost_keypoints.lost_keypoints_for`).
        tracker_config: The tracker's settings.
    """

    def __init__(
        self, lost_keypoints: LostKeypoints, tracker_config: TrackerConfig | None = None
    ) -> None:
        config = TrackerConfig() if tracker_config is None else tracker_config
        self.tracker = KeypointTracker(config)
        self.lost_keypoints = lost_keypoints

    def reset(self) -> None:
        """Forget the person (a new episode or session)."""
        self.tracker.reset()
        self.lost_keypoints.reset()

    def ingest(self, frame: KeypointFrame) -> None:
        """Feed one frame of detections to the tracker."""
        self.tracker.ingest(frame)

    def track(self, t_s: float) -> tuple[FloatArray, FloatArray, BoolArray]:
        """The tracked keypoints at ``t_s``, their velocities, and which are tracked."""
        positions, velocities = self.tracker.positions_at(t_s, OBSERVED)
        tracked = cast(BoolArray, np.isfinite(positions).all(axis=1))  # (12,)
        return positions, velocities, tracked

    def bound(
        self, t_s: float, positions_m: FloatArray, tracked: BoolArray, robot_keypoints_m: FloatArray
    ) -> tuple[WorstPoints, FloatArray]:
        """Note :meth:`track`'s answer at ``t_s``; the lost keypoints' worst points and ages."""
        lost = self.lost_keypoints
        lost.update(t_s, positions_m, tracked, self.tracker.last_measured_s(OBSERVED))
        return lost.worst(t_s, tracked, robot_keypoints_m), lost.age_s(t_s)

    def estimate(self, t_s: float, robot_keypoints_m: FloatArray) -> PersonEstimate:
        """:meth:`track` and :meth:`bound` at ``t_s`` against the robot's keypoints there."""
        positions, velocities, tracked = self.track(t_s)
        worst, age = self.bound(t_s, positions, tracked, robot_keypoints_m)
        return PersonEstimate(positions, velocities, worst, age)
