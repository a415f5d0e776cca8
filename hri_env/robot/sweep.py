"""How far the robot's collision capsules move per radian of each joint.

Two bounds on the speed of a capsule's surface, ``|v| <= sum_j r_lj |qdot_j|``:
:func:`link_sweep_radii` holds at every configuration (the ground truth's swept
check uses it between samples); :func:`axis_distances` is the exact ``r`` at one
configuration (the stop bound tabulates it along the path).
"""

from __future__ import annotations

import numpy as np

from hri_env.robot.model import RobotModel
from hri_env.type_aliases import FloatArray

_GENERIC_Q_RAD = np.array([0.3, 0.5, -0.4, -1.0, 0.6, 0.8, -0.5])
"""A configuration without aligned axes, to find which joints move which capsule."""
_PROBE_RAD = 1e-3
_MOVED_M = 1e-9


def link_sweep_radii(robot: RobotModel) -> FloatArray:
    """(L, nq) bound on how far each robot capsule's surface moves per radian of each joint.

    A point x of a link turns about joint j's axis at |qdot_j| dist(x, axis_j) <=
    |qdot_j| |x - o_j|. For a serial chain, |x - o_j| <= sum of the (constant) distances
    between consecutive joint origins from j to the link's last moving joint m, plus
    the farthest capsule end from o_m, plus the radius. The joints that move a
    capsule are found by turning each joint a little at a generic configuration.

    Args:
        robot: The robot model; keypoints ``j1``..``j<nq>`` are the joint origins.

    Returns:
        rho with ``rho @ |delta q|`` bounding each capsule's surface path length (m/rad).
    """
    nq = robot.nq
    q = np.clip(_GENERIC_Q_RAD[:nq], robot.lower_limits_rad, robot.upper_limits_rad)
    base = robot.collision_capsules(q)
    start, end = base.start_m.copy(), base.end_m.copy()
    moved = np.zeros((len(base), nq), dtype=bool)
    for j in range(nq):
        probe = robot.collision_capsules(q + _PROBE_RAD * np.eye(nq)[j])
        shift = np.maximum(
            np.linalg.norm(probe.start_m - start, axis=1), np.linalg.norm(probe.end_m - end, axis=1)
        )
        moved[:, j] = shift > _MOVED_M
    origins = robot.keypoint_positions(q)[
        [robot.keypoint_names.index(f"j{j + 1}") for j in range(nq)]
    ]
    hops = np.linalg.norm(np.diff(origins, axis=0), axis=1)
    radii = np.zeros((len(base), nq))
    for i in range(len(base)):
        moving = np.flatnonzero(moved[i])
        if not len(moving):
            continue
        last = int(moving[-1])
        reach = max(
            np.linalg.norm(start[i] - origins[last]), np.linalg.norm(end[i] - origins[last])
        )
        reach += float(base.radius_m[i])
        for j in range(last + 1):
            radii[i, j] = hops[j:last].sum() + reach
    return radii


def axis_distances(model: RobotModel, q: FloatArray) -> FloatArray:
    """(L, nq) largest distance of each capsule's surface from each joint axis that moves it.

    Per joint, the capsule ends' speeds under a unit joint rate are their distances from
    the axis; a segment's distance from a line is convex along it (largest at an end),
    and the surface adds the radius (also for a capsule on the axis: its surface turns).
    Joints that do not move a capsule give 0.
    """
    capsules = model.collision_capsules(q)
    count = len(capsules)
    index = np.concatenate((np.arange(count), np.arange(count)))
    ends = np.concatenate((capsules.start_m, capsules.end_m))
    moved_by = model.capsule_joint_count
    result = np.zeros((count, model.nq))
    for j in range(model.nq):
        rate = np.zeros(model.nq)
        rate[j] = 1.0
        speed = np.linalg.norm(model.capsule_point_velocities(q, rate, index, ends), axis=1)
        farthest = np.maximum(speed[:count], speed[count:])
        result[:, j] = np.where(moved_by > j, farthest + capsules.radius_m, 0.0)
    return result
