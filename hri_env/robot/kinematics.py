"""Forward kinematics of a serial chain of revolute joints over many configurations at once.

The batched core evaluates N cells' robots in one call: configurations come as (N, nq)
arrays and every result has that leading cell axis. The loops over the cells and joints
are compiled (numba), so one configuration (N = 1, the single env, the deploy loop) costs
about what pinocchio's own call does and a thousand cost a few microseconds each; cell i
of a batch is, to the last digit, the batch of one. pinocchio stays the reference (the
tests compare the two to 1e-12 on random configurations) and the loader: the chain is
read from a pinocchio model.

Example:
    >>> from hri_env.resources import DEFAULT_URDF_PATH
    >>> chain = ChainKinematics.from_model(pin.buildModelFromUrdf(str(DEFAULT_URDF_PATH)))
    >>> chain.placements(np.zeros((1, 7)))[0, -1, :3, 3]  # joint 7 frame, q = 0, cell 0
    array([0.   , 0.   , 1.231])
"""

from __future__ import annotations

import math

import numba
import numpy as np
import pinocchio as pin

from hri_env.type_aliases import FloatArray, IntArray

_AXES = {"JointModelRX": (1.0, 0.0, 0.0), "JointModelRY": (0.0, 1.0, 0.0)}
_AXES["JointModelRZ"] = (0.0, 0.0, 1.0)

_jit = numba.njit(cache=True, nogil=True)


def _skew_matrix(axis: FloatArray) -> FloatArray:
    x, y, z = axis
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


@_jit
def _placements(
    q_rad: FloatArray,
    rotation: FloatArray,
    rotation_k: FloatArray,
    rotation_k2: FloatArray,
    translation: FloatArray,
    out: FloatArray,
) -> None:
    """Fill ``out`` (N, nq + 1, 3, 4) with [R | p] of the base and each joint frame."""
    joints = q_rad.shape[1]
    for cell in range(len(q_rad)):
        world = out[cell]
        world[0] = 0.0
        world[0, 0, 0] = world[0, 1, 1] = world[0, 2, 2] = 1.0
        for j in range(joints):
            sin, one_minus_cos = math.sin(q_rad[cell, j]), 1.0 - math.cos(q_rad[cell, j])
            parent, child = world[j], world[j + 1]
            for a in range(3):
                # Rodrigues: M R(q) = M + sin q (M K) + (1 - cos q) (M K^2)
                local_0 = rotation[j, 0, a] + sin * rotation_k[j, 0, a]
                local_1 = rotation[j, 1, a] + sin * rotation_k[j, 1, a]
                local_2 = rotation[j, 2, a] + sin * rotation_k[j, 2, a]
                local_0 += one_minus_cos * rotation_k2[j, 0, a]
                local_1 += one_minus_cos * rotation_k2[j, 1, a]
                local_2 += one_minus_cos * rotation_k2[j, 2, a]
                for r in range(3):
                    child[r, a] = (
                        parent[r, 0] * local_0 + parent[r, 1] * local_1 + parent[r, 2] * local_2
                    )
            for r in range(3):
                child[r, 3] = (
                    parent[r, 0] * translation[j, 0]
                    + parent[r, 1] * translation[j, 1]
                    + parent[r, 2] * translation[j, 2]
                ) + parent[r, 3]


@_jit
def _velocity_fields(
    placements: FloatArray, axes: FloatArray, qdot_radps: FloatArray, out: FloatArray
) -> None:
    """Fill ``out`` (N, nq + 1, 3, 4) with each frame's [skew(omega) | v] (v at the origin)."""
    joints = qdot_radps.shape[1]
    for cell in range(len(qdot_radps)):
        fields = out[cell]
        fields[0] = 0.0
        wx = wy = wz = vx = vy = vz = 0.0
        for j in range(joints):
            frame, axis, rate = placements[cell, j + 1], axes[j], qdot_radps[cell, j]
            ax = frame[0, 0] * axis[0] + frame[0, 1] * axis[1] + frame[0, 2] * axis[2]
            ay = frame[1, 0] * axis[0] + frame[1, 1] * axis[1] + frame[1, 2] * axis[2]
            az = frame[2, 0] * axis[0] + frame[2, 1] * axis[1] + frame[2, 2] * axis[2]
            px, py, pz = frame[0, 3], frame[1, 3], frame[2, 3]
            wx += rate * ax
            wy += rate * ay
            wz += rate * az
            vx += rate * (py * az - pz * ay)  # the joint's twist: p x a
            vy += rate * (pz * ax - px * az)
            vz += rate * (px * ay - py * ax)
            field = fields[j + 1]
            field[0, 0], field[0, 1], field[0, 2], field[0, 3] = 0.0, -wz, wy, vx
            field[1, 0], field[1, 1], field[1, 2], field[1, 3] = wz, 0.0, -wx, vy
            field[2, 0], field[2, 1], field[2, 2], field[2, 3] = -wy, wx, 0.0, vz


@_jit
def _transform(frames: FloatArray, joint: IntArray, local: FloatArray, out: FloatArray) -> None:
    """Fill ``out`` (N, P, 3) with ``frames[cell, joint[c, k]] @ (local[c, k], 1)``.

    ``joint`` and ``local`` have one row per cell, or one row (c = 0) that every cell shares.
    """
    shared_points, shared_joints = len(local) == 1, len(joint) == 1
    for cell in range(len(frames)):
        points = local[0] if shared_points else local[cell]
        joints = joint[0] if shared_joints else joint[cell]
        for k in range(joints.shape[0]):
            m = frames[cell, joints[k]]
            x, y, z = points[k, 0], points[k, 1], points[k, 2]
            for r in range(3):
                out[cell, k, r] = (m[r, 0] * x + m[r, 1] * y + m[r, 2] * z) + m[r, 3]


class ChainKinematics:
    """A serial chain: joint i turns about ``axes[i]`` after the fixed ``joint_placements[i]``.

    Args:
        joint_placements: (nq, 4, 4) each joint's frame in its parent's at q = 0.
        axes: (nq, 3) unit rotation axes in the joint frames.
    """

    def __init__(self, joint_placements: FloatArray, axes: FloatArray) -> None:
        self.joint_placements = np.array(joint_placements, dtype=np.float64)
        self.axes = np.array(axes, dtype=np.float64)
        rotation = np.ascontiguousarray(self.joint_placements[:, :3, :3])
        skew = np.stack([_skew_matrix(axis) for axis in self.axes])
        self._rotation = rotation
        self._rotation_k = rotation @ skew
        self._rotation_k2 = rotation @ skew @ skew
        self._translation = np.ascontiguousarray(self.joint_placements[:, :3, 3])

    @classmethod
    def from_model(cls, model: pin.Model) -> ChainKinematics:
        """The chain of a pinocchio model whose joints are revolute and each the next's parent.

        Raises:
            ValueError: On a joint that is not revolute or a model that is not one chain.
        """
        placements, axes = [], []
        for index in range(1, model.njoints):
            joint = model.joints[index]
            kind = joint.shortname()
            if model.parents[index] != index - 1 or joint.nq != 1:
                name = model.names[index]
                raise ValueError(f"joint {name!r}: not a serial chain of 1-dof joints")
            if kind in _AXES:
                axis = np.array(_AXES[kind])
            elif kind == "JointModelRevoluteUnaligned":
                axis = np.array(joint.extract().axis, dtype=np.float64)
            else:
                raise ValueError(f"joint {model.names[index]!r}: {kind} is not revolute")
            placements.append(model.jointPlacements[index].homogeneous)
            axes.append(axis / np.linalg.norm(axis))
        return cls(np.array(placements), np.array(axes))

    @property
    def nq(self) -> int:
        """Number of joints."""
        return len(self.axes)

    def frames(self, q_rad: FloatArray) -> FloatArray:
        """(N, nq + 1, 3, 4) [R | p] of the base (row 0) and each joint frame, base frame.

        Args:
            q_rad: (N, nq) joint positions, C-contiguous float64.
        """
        out = np.empty((len(q_rad), self.nq + 1, 3, 4))
        _placements(
            q_rad, self._rotation, self._rotation_k, self._rotation_k2, self._translation, out
        )
        return out

    def placements(self, q_rad: FloatArray) -> FloatArray:
        """(N, nq + 1, 4, 4) homogeneous placements of the base (row 0) and each joint frame.

        Args:
            q_rad: (N, nq) joint positions.
        """
        frames = self.frames(np.ascontiguousarray(q_rad, dtype=np.float64))
        out = np.zeros((*frames.shape[:2], 4, 4))
        out[:, :, :3] = frames
        out[:, :, 3, 3] = 1.0
        return out

    def velocity_fields(self, frames: FloatArray, qdot_radps: FloatArray) -> FloatArray:
        """(N, nq + 1, 3, 4) each frame's velocity field [skew(omega) | v] (row 0: the base).

        A point x carried by frame j moves at ``fields[:, j] @ (x, 1)``: v + omega x x, with
        (v, omega) the frame's spatial velocity at the base origin, the sum over the joints
        up to j of qdot times the joint's twist (omega_k = a_k, v_k = p_k x a_k).

        Args:
            frames: (N, nq + 1, 3, 4) from :meth:`frames`.
            qdot_radps: (N, nq) joint velocities, C-contiguous float64.
        """
        out = np.empty_like(frames)
        _velocity_fields(frames, self.axes, qdot_radps, out)
        return out

    @staticmethod
    def transform(frames: FloatArray, joint: IntArray, local_m: FloatArray) -> FloatArray:
        """(N, P, 3) points carried by frames: ``frames[:, joint[k]] @ (local_m[k], 1)``.

        Args:
            frames: (N, F, 3, 4) placements (:meth:`frames`) or velocity fields
                (:meth:`velocity_fields`: then the points' velocities).
            joint: (P,) each point's frame, or (N, P) per cell.
            local_m: (P, 3) each point in its frame, or (N, P, 3) per cell (for fields:
                the points in the base frame).
        """
        points = joint.shape[-1]
        out = np.empty((len(frames), points, 3))
        _transform(frames, joint.reshape(-1, points), local_m.reshape(-1, points, 3), out)
        return out
