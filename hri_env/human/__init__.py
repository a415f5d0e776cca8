"""The person in the cell: body model, skeleton synthesis and operators.

- :mod:`~hri_env.human.anthropometry`: segment lengths, radii and masses from stature.
- :mod:`~hri_env.human.skeleton`: a compact :class:`Pose` -> COCO-18 keypoints, arm IK.
- :mod:`~hri_env.human.body`: COCO-18 keypoints -> body-part capsules with ISO/TS 15066
  regions and masses.
- :mod:`~hri_env.human.operator`: the :class:`Operator` protocol, :class:`NoOperator`,
  :class:`HumanState`.
- :mod:`~hri_env.human.scripted`: the scripted operator (schedule, motion primitives,
  one visit planner per variant).
- :mod:`~hri_env.human.controlled`, :mod:`~hri_env.human.learned`: a person moved by
  velocity commands, and the learned operator that commands it from a model.
- :mod:`~hri_env.human.factory`: :func:`make_operator`, an operator by name or path.
- :mod:`~hri_env.human.replay`: the recording format, :class:`KeypointRecorder`,
  :class:`ReplayOperator`.
- :mod:`~hri_env.human.motion_import`: motion capture (BVH) -> COCO-18 keypoints in the cell.
- :mod:`~hri_env.human.motions`: ``motions:DIR``, recorded clips as a randomized
  :class:`MotionOperator`.
"""

from hri_env.human.anthropometry import Anthropometry
from hri_env.human.body import (
    KEYPOINT_PARTS,
    PART_NAMES,
    PART_REGIONS,
    BodyModel,
    grasp_points,
    present_parts,
)
from hri_env.human.factory import make_operator
from hri_env.human.motions import MotionOperator
from hri_env.human.operator import HumanState, NoOperator, Operator
from hri_env.human.replay import (
    FORMAT_VERSION,
    KeypointRecorder,
    Recording,
    ReplayOperator,
    load_recording,
    save_recording,
)
from hri_env.human.scripted import SCRIPTED_VARIANTS, ScriptedOperator, Visit
from hri_env.human.skeleton import ArmPose, Pose, solve_arm, synthesize_skeleton
from hri_env.presets import OPERATOR_NAMES

__all__ = [
    "FORMAT_VERSION",
    "KEYPOINT_PARTS",
    "OPERATOR_NAMES",
    "PART_NAMES",
    "PART_REGIONS",
    "SCRIPTED_VARIANTS",
    "Anthropometry",
    "ArmPose",
    "BodyModel",
    "HumanState",
    "KeypointRecorder",
    "MotionOperator",
    "NoOperator",
    "Operator",
    "Pose",
    "Recording",
    "ReplayOperator",
    "ScriptedOperator",
    "Visit",
    "grasp_points",
    "load_recording",
    "make_operator",
    "present_parts",
    "save_recording",
    "solve_arm",
    "synthesize_skeleton",
]
