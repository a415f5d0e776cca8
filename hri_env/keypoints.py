"""Canonical keypoint names shared by every layer.

Human keypoints follow OpenPose COCO-18. The observation and the rule
policies use the 12 keypoints the method uses (COCO indices 0-7 and 14-17);
the operator and body model use all 18.
"""

from typing import Final

COCO18: Final[tuple[str, ...]] = (
    "nose",
    "neck",
    "r_shoulder",
    "r_elbow",
    "r_wrist",
    "l_shoulder",
    "l_elbow",
    "l_wrist",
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
"""All 18 OpenPose COCO keypoints, in COCO index order."""

COCO18_INDEX: Final[dict[str, int]] = {name: i for i, name in enumerate(COCO18)}

COCO18_LIMBS: Final[tuple[tuple[int, int], ...]] = (
    (1, 2),
    (1, 5),
    (2, 3),
    (3, 4),
    (5, 6),
    (6, 7),
    (1, 8),
    (8, 9),
    (9, 10),
    (1, 11),
    (11, 12),
    (12, 13),
    (1, 0),
    (0, 14),
    (14, 16),
    (0, 15),
    (15, 17),
)
"""OpenPose COCO-18 limb connections as index pairs."""

HUMAN_KEYPOINTS: Final[tuple[str, ...]] = (
    "nose",
    "neck",
    "r_shoulder",
    "r_elbow",
    "r_wrist",
    "l_shoulder",
    "l_elbow",
    "l_wrist",
    "r_eye",
    "l_eye",
    "r_ear",
    "l_ear",
)
"""The 12 human keypoints the method observes (COCO indices 0-7 and 14-17)."""

HUMAN_KEYPOINT_COCO_INDEX: Final[tuple[int, ...]] = tuple(COCO18_INDEX[n] for n in HUMAN_KEYPOINTS)
"""For each observed human keypoint, its COCO-18 index."""

HEAD_KEYPOINTS: Final[tuple[str, ...]] = ("nose", "r_eye", "l_eye", "r_ear", "l_ear")

ROBOT_KEYPOINTS: Final[tuple[str, ...]] = (
    "base",
    "j1",
    "j2",
    "j3",
    "j4",
    "j5",
    "j6",
    "j7",
    "ee",
)
"""Robot keypoints: the base, the seven joint origins and the end effector (flange)."""
