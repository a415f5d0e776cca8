"""Map the simulation's ground truth onto the judge's per-part inputs."""

from __future__ import annotations

import math

import numpy as np

from hri_env.robot.motion import JointState
from hri_env.safety.judge import ContactInput, JudgeInput
from hri_env.sim.ground_truth import GroundTruthSample


def judge_input(
    sample: GroundTruthSample,
    state: JointState,
    *,
    dt_s: float,
    stopping_time_s: float,
) -> JudgeInput:
    """The judge's view of one ground-truth sample.

    For each body part the sample holds its closest robot link, the distance and the
    robot's velocity at its closest point; that velocity projected on the normal from
    robot to part is the speed toward the part (the speed PFL constrains).

    Args:
        sample: The ground truth at ``state.t_s``.
        state: The executor's state at the same instant.
        dt_s: Time span the sample stands for.
        stopping_time_s: Duration of a category-2 stop from ``state``.
    """
    distance = sample.part_distance_m
    n_parts = len(distance)
    moving = state.sdot_radps > 0.0
    if moving and sample.min_distance_m != math.inf:  # moving, some part present
        toward = sample.part_robot_normal_speed_mps  # NaN for absent parts
        velocity = sample.part_robot_velocity_mps
        fastest_sq = float(np.fmax.reduce((velocity * velocity).sum(axis=1)))  # skips NaN
        max_point_speed = max(math.sqrt(fastest_sq), state.ee_speed_mps)
    else:
        toward = np.where(np.isnan(distance), np.nan, 0.0)
        max_point_speed = state.ee_speed_mps if moving else 0.0
    contacts = tuple(
        ContactInput(
            part=c.part,
            robot_normal_speed_mps=c.robot_normal_speed_mps,
            human_speed_mps=c.human_speed_mps if math.isfinite(c.human_speed_mps) else math.nan,
            region=c.region,
        )
        for c in sample.contacts
    )
    return JudgeInput(
        t_s=sample.t_s,
        dt_s=dt_s,
        distance_m=distance,
        robot_speed_toward_mps=toward,
        human_speed_mps=np.full(n_parts, np.nan),
        robot_stopping_time_s=stopping_time_s,
        robot_max_point_speed_mps=max_point_speed,
        contacts=contacts,
    )
