"""Map the simulation's ground truth onto the judge's per-part inputs."""

from __future__ import annotations

import math

import numpy as np

from hri_env.robot.model import RobotModel
from hri_env.robot.motion import JointState
from hri_env.safety.judge import ContactInput, JudgeInput
from hri_env.sim.ground_truth import GroundTruthSample


def judge_input(
    sample: GroundTruthSample,
    state: JointState,
    model: RobotModel,
    *,
    dt_s: float,
    stopping_time_s: float,
) -> JudgeInput:
    """The judge's view of one ground-truth sample.

    For each body part the closest robot link is found; the robot's velocity at its
    closest point, projected on the normal from robot to part, is the speed toward
    the part (the speed PFL constrains).

    Args:
        sample: The ground truth at ``state.t_s``.
        state: The executor's state at the same instant.
        model: The robot model (batched point velocities).
        dt_s: Time span the sample stands for.
        stopping_time_s: Duration of a category-2 stop from ``state``.
    """
    pairs = sample.pairs
    distances = pairs.distance_m
    n_parts = distances.shape[1]
    present = np.isfinite(distances).all(axis=0)
    closest_link = np.argmin(np.where(np.isfinite(distances), distances, np.inf), axis=0)
    columns = np.arange(n_parts)
    distance = np.where(present, distances[closest_link, columns], np.nan)
    points = pairs.robot_point_m[closest_link, columns]
    normal = pairs.normal[closest_link, columns]
    moving = state.sdot_radps > 0.0
    if moving and present.any():
        safe_points = np.where(present[:, None], points, 0.0)
        velocity = model.capsule_point_velocities(
            state.q_rad, state.qdot_radps, closest_link, safe_points
        )
        toward = np.einsum("pk,pk->p", velocity, np.nan_to_num(normal))
        max_point_speed = max(float(np.sqrt((velocity**2).sum(axis=1)).max()), state.ee_speed_mps)
    else:
        toward = np.zeros(n_parts)
        max_point_speed = state.ee_speed_mps if moving else 0.0
    toward = np.where(present, toward, np.nan)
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
