"""Perception: the simulated RGB-D keypoint sensor and the keypoint tracker.

``camera`` models the D435 (pinhole, pose, field of view), ``sensor`` turns true
keypoints into delayed noisy detections (``KeypointFrame``), ``tracker`` filters
them into positions, velocities and uncertainties (``TrackedKeypoints``).
"""

from hri_env.perception.camera import CameraIntrinsics, PinholeCamera
from hri_env.perception.sensor import KeypointFrame, KeypointSensor, SensorConfig
from hri_env.perception.tracker import KeypointTracker, TrackedKeypoints, TrackerConfig

__all__ = [
    "CameraIntrinsics",
    "KeypointFrame",
    "KeypointSensor",
    "KeypointTracker",
    "PinholeCamera",
    "SensorConfig",
    "TrackedKeypoints",
    "TrackerConfig",
]
