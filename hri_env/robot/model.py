"""Kinematic and dynamic model of the iiwa 7 R800, built with pinocchio from the URDF.

The URDF (``assets/urdf/iiwa7.urdf``) is the single definition of the robot's
geometry: the keypoint frames and the collision capsules are read from it. All
positions and velocities are in the robot base frame.

Example:
    >>> model = RobotModel()
    >>> model.keypoint_positions(np.zeros(7))[-1]  # the flange at q = 0
    array([0.   , 0.   , 1.266])
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ElementTree
from collections import Counter
from pathlib import Path

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from hri_env.geometry import CapsuleSet
from hri_env.keypoints import ROBOT_KEYPOINTS
from hri_env.resources import DEFAULT_URDF_PATH
from hri_env.robot.kinematics import ChainKinematics
from hri_env.type_aliases import FloatArray, IntArray

FLANGE_FRAME = "iiwa_flange"

FLANGE_DOWN_ROTATION: FloatArray = np.diag([-1.0, 1.0, -1.0])
"""Flange orientation with its z axis pointing to -z (a half turn about the base y axis).

It is the orientation reached with q1 = q3 = q5 = q7 = 0 and q2 - q4 + q6 = pi, so
joint 7 stays near the middle of its range for grasps in front of the robot.
"""

READY_CONFIGURATION_RAD: FloatArray = np.array([0.0, 0.4, 0.0, -1.6, 0.0, np.pi - 2.0, 0.0])
"""An elbow-up pose with the flange pointing down in front of the robot (default IK seed)."""

_GEOMETRY_TOLERANCE_M = 1e-9


_EE_INDEX = ROBOT_KEYPOINTS.index("ee")


class InverseKinematicsError(ValueError):
    """The inverse kinematics did not reach the target within tolerance."""


class RobotModel:
    """Pinocchio model of the robot: keypoints, Jacobians, effective mass, IK, capsules.

    Args:
        urdf_path: The robot URDF; defaults to ``assets/urdf/iiwa7.urdf``.

    Attributes:
        nq: Number of joints (7).
        joint_names: Names of the revolute joints, base to flange.
        lower_limits_rad, upper_limits_rad: (nq,) joint position limits.
        velocity_limits_radps: (nq,) joint speed limits.
        effort_limits_nm: (nq,) joint torque limits.
        total_mass_kg: Mass of every link, the fixed base included (23.9 kg).
        moving_mass_kg: Mass of the links that move (links 1-7).
        keypoint_names: ``keypoints.ROBOT_KEYPOINTS``; each is a frame of the model.
        link_names: The link of each collision capsule, in :meth:`collision_capsules` order.
    """

    def __init__(self, urdf_path: str | Path | None = None) -> None:
        path = Path(DEFAULT_URDF_PATH if urdf_path is None else urdf_path)
        if not path.is_file():
            raise FileNotFoundError(f"robot URDF not found: {path}")
        self.urdf_path = path
        self._model = pin.buildModelFromUrdf(str(path))
        self._data = self._model.createData()
        model = self._model
        self.nq: int = model.nq
        self.joint_names: tuple[str, ...] = tuple(model.names[1:])
        self.lower_limits_rad = _frozen(model.lowerPositionLimit)
        self.upper_limits_rad = _frozen(model.upperPositionLimit)
        self.velocity_limits_radps = _frozen(model.velocityLimit)
        self.effort_limits_nm = _frozen(model.effortLimit)
        self.total_mass_kg = float(sum(inertia.mass for inertia in model.inertias))
        self.moving_mass_kg = float(pin.computeTotalMass(model))
        self.keypoint_names: tuple[str, ...] = ROBOT_KEYPOINTS
        missing = [name for name in (*ROBOT_KEYPOINTS, FLANGE_FRAME) if not model.existFrame(name)]
        if missing:
            raise ValueError(f"{path}: missing frames {', '.join(missing)}")
        self._keypoint_ids = [model.getFrameId(name) for name in ROBOT_KEYPOINTS]
        kp_frames = [model.frames[i] for i in self._keypoint_ids]
        self._kp_joint = np.array([f.parentJoint for f in kp_frames])
        self._kp_local = np.array([f.placement.translation for f in kp_frames])
        geometry = pin.buildGeomFromUrdf(model, str(path), pin.COLLISION)
        names, joints, start, end, radius = _capsules_from_geometry(model, geometry, path)
        self.link_names: tuple[str, ...] = names
        # Start and end points in one batch: rows [0, n) are starts, [n, 2n) ends.
        self._cap_joint = np.concatenate([joints, joints])
        self._cap_radius = _frozen(radius)
        # Every point the model tracks, in one batch: capsule starts, capsule ends, keypoints.
        self._point_joint = np.concatenate([self._cap_joint, self._kp_joint])
        self._point_local = np.concatenate([start, end, self._kp_local])
        self._n_cap = len(names)
        # Caches of the latest configuration (the simulation asks for capsules, keypoints
        # and velocities at one (q, qdot) several times per frame): keyed on the bytes of q
        # (and qdot), so a caller that mutates its array in place never gets stale values.
        self._chain = ChainKinematics.from_model(model)
        self._cached_q: bytes | None = None
        self._cached_frames = np.empty((0, model.njoints, 3, 4))
        self._cached_points_q: bytes | None = None
        self._cached_points = np.empty((0, len(self._point_joint), 3))
        self._cached_fields_key: bytes | None = None
        self._cached_fields = np.empty((0, model.njoints, 3, 4))
        self._dynamics_data: pin.Data | None = None

    # ----------------------------------------------------------------- inputs

    def _check_q(self, q: ArrayLike, name: str = "q", *, batch: bool = False) -> FloatArray:
        arr = np.asarray(q, dtype=np.float64)
        if arr.shape != (self.nq,) and not (batch and arr.ndim == 2 and arr.shape[1] == self.nq):
            expected = f"({self.nq},) or (N, {self.nq})" if batch else f"({self.nq},)"
            raise ValueError(f"{name} must have shape {expected}, got {arr.shape}")
        finite = math.isfinite(sum(arr.tolist())) if arr.ndim == 1 else np.isfinite(arr).all()
        if not finite:  # NaN or inf; the sum of a list is ~4x cheaper than arr.sum() for one q
            raise ValueError(f"{name} must be finite, got {arr}")
        return arr

    def _check_vector3(self, value: ArrayLike, name: str) -> FloatArray:
        arr = np.asarray(value, dtype=np.float64)
        if arr.shape != (3,) or not np.isfinite(arr).all():
            raise ValueError(f"{name} must be 3 finite numbers, got {value!r}")
        return arr

    def _frame_id(self, frame_name: str) -> int:
        if not self._model.existFrame(frame_name):
            raise ValueError(
                f"unknown frame '{frame_name}'; robot links: {', '.join(self.link_names)}; "
                f"keypoints: {', '.join(ROBOT_KEYPOINTS)}; flange: {FLANGE_FRAME}"
            )
        return self._model.getFrameId(frame_name)

    # ------------------------------------------------------------- kinematics

    def _frames(self, q_rows: FloatArray) -> FloatArray:
        """(N, njoints, 3, 4) [R | p] of the joint frames at ``q_rows`` (N, nq), cached per q.

        The batched chain (:mod:`hri_env.robot.kinematics`) serves one configuration as its
        N = 1 case.
        """
        key = q_rows.tobytes()
        if key != self._cached_q:
            self._cached_frames = self._chain.frames(q_rows)
            self._cached_q = key
        return self._cached_frames

    def _points(self, q_rows: FloatArray) -> FloatArray:
        """(N, 2C + 9, 3) capsule starts, capsule ends and keypoints in the base frame (cached).

        One batched transform serves :meth:`collision_capsules` and
        :meth:`keypoint_positions`, which the simulation asks for at the same q.
        """
        key = q_rows.tobytes()
        if key != self._cached_points_q:
            frames = self._frames(q_rows)
            points = self._chain.transform(frames, self._point_joint, self._point_local)
            points.flags.writeable = False  # shared by every caller at this q
            self._cached_points = points
            self._cached_points_q = key
        return self._cached_points

    def _velocity_fields(self, q_rows: FloatArray, qdot_rows: FloatArray) -> FloatArray:
        """(N, njoints, 3, 4) velocity field [skew(omega) | v] of each joint frame.

        A point x moving with joint frame j has the velocity ``fields[:, j] @ (x, 1)``
        (:meth:`ChainKinematics.velocity_fields`). Cached per (q, qdot): the keypoint
        velocities and the ground truth's point velocities share one evaluation.
        """
        key = q_rows.tobytes() + qdot_rows.tobytes()
        if key != self._cached_fields_key:
            frames = self._frames(q_rows)
            self._cached_fields = self._chain.velocity_fields(frames, qdot_rows)
            self._cached_fields_key = key
        return self._cached_fields

    def keypoint_positions(self, q: ArrayLike) -> FloatArray:
        """(9, 3) positions of the robot keypoints in ``ROBOT_KEYPOINTS`` order.

        Args:
            q: (nq,) joint positions (rad), or (N, nq) for N configurations: then (N, 9, 3).
        """
        q = self._check_q(q, batch=True)
        points = self._points(q.reshape(-1, self.nq))[:, 2 * self._n_cap :]
        return points[0].copy() if q.ndim == 1 else points.copy()

    def keypoint_velocities(self, q: ArrayLike, qdot: ArrayLike) -> FloatArray:
        """(9, 3) linear velocities of the robot keypoints (m/s, base frame).

        Args:
            q: (nq,) joint positions (rad), or (N, nq): then (N, 9, 3).
            qdot: Joint velocities (rad/s), of ``q``'s shape.
        """
        q, qdot = self._check_q(q, batch=True), self._check_q(qdot, "qdot", batch=True)
        if qdot.shape != q.shape:
            raise ValueError(f"qdot must have the shape of q {q.shape}, got {qdot.shape}")
        q_rows, qdot_rows = q.reshape(-1, self.nq), qdot.reshape(-1, self.nq)
        points = self._points(q_rows)[:, 2 * self._n_cap :]
        fields = self._velocity_fields(q_rows, qdot_rows)
        velocities = self._chain.transform(fields, self._kp_joint, points)
        return velocities[0] if q.ndim == 1 else velocities

    def capsule_point_velocities(
        self, q: ArrayLike, qdot: ArrayLike, capsule_index: ArrayLike, points_m: ArrayLike
    ) -> FloatArray:
        """(N, 3) velocities of points carried by collision capsules, batched.

        Rigid-body kinematics per link: v(x) = v + omega x x, with (v, omega) the link's
        spatial velocity at the base origin (one Jacobian evaluation for all points).

        Args:
            q: Joint positions (rad).
            qdot: Joint velocities (rad/s).
            capsule_index: (N,) index into :meth:`collision_capsules` of each point's capsule.
            points_m: (N, 3) the points in the base frame at configuration ``q``.
        """
        index = np.asarray(capsule_index, dtype=np.intp)
        points = np.asarray(points_m, dtype=np.float64).reshape(1, len(index), 3)
        return self.capsule_point_velocities_many(
            self._check_q(q)[None], self._check_q(qdot, "qdot")[None], index[None], points
        )[0]

    def capsule_point_velocities_many(
        self, q: FloatArray, qdot: FloatArray, capsule_index: IntArray, points_m: FloatArray
    ) -> FloatArray:
        """:meth:`capsule_point_velocities` of M configurations, each with its own points.

        Row m is, to the last digit, ``capsule_point_velocities(q[m], qdot[m], ...)``.

        Args:
            q: (M, nq) joint positions (rad), finite (the caller's check).
            qdot: (M, nq) joint velocities (rad/s), finite.
            capsule_index: (M, N) each point's capsule.
            points_m: (M, N, 3) the points in the base frame.
        """
        fields = self._velocity_fields(
            np.ascontiguousarray(q, dtype=np.float64), np.ascontiguousarray(qdot, dtype=np.float64)
        )
        index = self._cap_joint[np.asarray(capsule_index, dtype=np.intp)]
        return self._chain.transform(fields, index, np.ascontiguousarray(points_m))

    def frame_jacobian(self, q: ArrayLike, frame_name: str) -> FloatArray:
        """(6, nq) Jacobian of a frame, LOCAL_WORLD_ALIGNED: rows v (m/s) then omega (rad/s)."""
        q = self._check_q(q)
        frame_id = self._frame_id(frame_name)
        return pin.computeFrameJacobian(
            self._model, self._data, q, frame_id, pin.LOCAL_WORLD_ALIGNED
        ).copy()

    def frame_placement(self, q: ArrayLike, frame_name: str) -> tuple[FloatArray, FloatArray]:
        """Position (3,) and rotation (3, 3) of a frame in the base frame."""
        q = self._check_q(q)
        frame_id = self._frame_id(frame_name)
        pin.forwardKinematics(self._model, self._data, q)
        placement = pin.updateFramePlacement(self._model, self._data, frame_id)
        return placement.translation.copy(), placement.rotation.copy()

    def ee_position(self, q: ArrayLike) -> FloatArray:
        """(3,) flange position."""
        return self.keypoint_positions(q)[_EE_INDEX]

    def ee_velocity(self, q: ArrayLike, qdot: ArrayLike) -> FloatArray:
        """(3,) flange linear velocity (m/s)."""
        return self.ee_linear_jacobian(q) @ self._check_q(qdot, "qdot")

    def ee_linear_jacobian(self, q: ArrayLike) -> FloatArray:
        """(3, nq) linear part of the flange Jacobian."""
        return self.frame_jacobian(q, FLANGE_FRAME)[:3]

    def point_jacobian(self, q: ArrayLike, link_name: str, point_m: ArrayLike) -> FloatArray:
        """(3, nq) linear Jacobian of a point rigidly attached to a link.

        Args:
            q: Joint positions (rad).
            link_name: The link (any frame of the model) that carries the point.
            point_m: The point's position in the base frame at configuration ``q``.
        """
        point = self._check_vector3(point_m, "point_m")
        jacobian = self.frame_jacobian(q, link_name)
        origin = pin.updateFramePlacement(self._model, self._data, self._frame_id(link_name))
        return jacobian[:3] - _skew(point - origin.translation) @ jacobian[3:]

    def point_velocity(
        self, q: ArrayLike, qdot: ArrayLike, link_name: str, point_m: ArrayLike
    ) -> FloatArray:
        """(3,) velocity of a point rigidly attached to a link, in the base frame.

        Args:
            q: Joint positions (rad).
            qdot: Joint velocities (rad/s).
            link_name: The link that carries the point (e.g. a name from ``link_names``).
            point_m: The point's position in the base frame at configuration ``q``
                (e.g. a contact point from a distance query).
        """
        qdot = self._check_q(qdot, "qdot")
        return self.point_jacobian(q, link_name, point_m) @ qdot

    def effective_mass_kg(
        self, q: ArrayLike, link_name: str, point_m: ArrayLike, direction: ArrayLike
    ) -> float:
        """Operational-space effective mass at a point along a direction.

        m_u = 1 / (u^T J_v M(q)^-1 J_v^T u), with J_v the point's linear Jacobian and
        M(q) the joint-space mass matrix (``pin.crba``).

        Args:
            q: Joint positions (rad).
            link_name: The link that carries the point.
            point_m: The point in the base frame at configuration ``q``.
            direction: The contact direction in the base frame (normalised here).

        Returns:
            The effective mass in kg; ``inf`` where the robot cannot move the point
            along ``direction`` (the fixed base, a point on the first joint's axis).
        """
        return self.effective_mass_along(
            self.point_jacobian(q, link_name, point_m), self.mass_matrix(q), direction
        )

    def mass_matrix(self, q: ArrayLike) -> FloatArray:
        """(nq, nq) joint-space mass matrix M(q) (``pin.crba``, symmetrized)."""
        mass_matrix = pin.crba(self._model, self._data, self._check_q(q))
        return np.triu(mass_matrix) + np.triu(mass_matrix, 1).T

    def effective_mass_along(
        self, jacobian: FloatArray, mass_matrix: FloatArray, direction: ArrayLike
    ) -> float:
        """:meth:`effective_mass_kg` from a point's Jacobian and M(q) already at hand.

        For several contacts at one configuration (the ground truth's), M(q) once.
        """
        u = self._check_vector3(direction, "direction")
        norm = float(np.linalg.norm(u))
        if norm < 1e-12:
            raise ValueError("direction must be a non-zero vector")
        u = u / norm
        ju = jacobian.T @ u
        inverse_mass = float(ju @ np.linalg.solve(mass_matrix, ju))
        return 1.0 / inverse_mass if inverse_mass > 1e-12 else float("inf")

    def inverse_dynamics(self, q: ArrayLike, qdot: ArrayLike, qddot: ArrayLike) -> FloatArray:
        """(nq,) joint torques (Nm) that produce ``qddot`` at (q, qdot): pinocchio's RNEA.

        tau = M(q) qddot + C(q, qdot) qdot + g(q), with gravity along -z of the base
        frame (9.81 m/s^2) and no external force. Uses its own pinocchio data, so the
        kinematic caches of the other methods are untouched.
        """
        q, qdot, qddot = (
            self._check_q(q),
            self._check_q(qdot, "qdot"),
            self._check_q(qddot, "qddot"),
        )
        if self._dynamics_data is None:
            self._dynamics_data = self._model.createData()
        return pin.rnea(self._model, self._dynamics_data, q, qdot, qddot).copy()

    # -------------------------------------------------------------------- IK

    def inverse_kinematics(
        self,
        target_position_m: ArrayLike,
        target_rotation: ArrayLike | None = None,
        q_init: ArrayLike | None = None,
        *,
        frame_name: str = FLANGE_FRAME,
        position_tolerance_m: float = 1e-4,
        rotation_tolerance_rad: float = 1e-3,
        max_iterations: int = 500,
        damping: float = 1e-2,
        posture_gain: float = 0.05,
    ) -> FloatArray:
        """Joint positions that put a frame at a target pose (damped least squares).

        Each step solves J dq = e with Tikhonov damping, adds a null-space pull toward
        ``q_init`` (so the solution stays near the seed's arm posture) and clips to the
        joint limits.

        Args:
            target_position_m: (3,) target frame position.
            target_rotation: Optional (3, 3) target orientation, e.g.
                :data:`FLANGE_DOWN_ROTATION`; position only when omitted.
            q_init: Seed configuration within the limits; :data:`READY_CONFIGURATION_RAD`
                by default.
            frame_name: The frame to place (the flange by default).
            position_tolerance_m: Converged when the position error is below this.
            rotation_tolerance_rad: Converged when the orientation error is below this.
            max_iterations: Iterations before giving up.
            damping: Damping factor lambda of the least-squares step.
            posture_gain: Null-space gain toward ``q_init`` per iteration.

        Returns:
            (nq,) joint positions within the limits.

        Raises:
            ValueError: A malformed target or seed.
            InverseKinematicsError: The target was not reached (out of reach or limits).
        """
        target = self._check_vector3(target_position_m, "target_position_m")
        rotation = None if target_rotation is None else _check_rotation(target_rotation)
        seed = READY_CONFIGURATION_RAD if q_init is None else self._check_q(q_init, "q_init")
        if np.any(seed < self.lower_limits_rad) or np.any(seed > self.upper_limits_rad):
            raise ValueError(f"q_init must be within the joint limits, got {seed}")
        if max_iterations < 1 or damping <= 0.0:
            raise ValueError("max_iterations must be >= 1 and damping > 0")
        frame_id = self._frame_id(frame_name)
        model, data = self._model, self._data
        rows = 3 if rotation is None else 6
        q = seed.copy()
        for _ in range(max_iterations):
            pin.forwardKinematics(model, data, q)
            placement = pin.updateFramePlacement(model, data, frame_id)
            error = np.empty(rows)
            error[:3] = target - placement.translation
            if rotation is not None:
                error[3:] = pin.log3(rotation @ placement.rotation.T)
            position_error = float(np.linalg.norm(error[:3]))
            rotation_error = float(np.linalg.norm(error[3:])) if rows == 6 else 0.0
            if position_error < position_tolerance_m and rotation_error < rotation_tolerance_rad:
                return q
            jacobian = pin.computeFrameJacobian(model, data, q, frame_id, pin.LOCAL_WORLD_ALIGNED)[
                :rows
            ]
            damped = jacobian @ jacobian.T + damping**2 * np.eye(rows)
            pseudo_inverse = jacobian.T @ np.linalg.inv(damped)
            null_space = np.eye(self.nq) - pseudo_inverse @ jacobian
            step = pseudo_inverse @ error + posture_gain * null_space @ (seed - q)
            largest = float(np.abs(step).max())
            if largest > 0.2:
                step *= 0.2 / largest
            q = np.clip(q + step, self.lower_limits_rad, self.upper_limits_rad)
        raise InverseKinematicsError(
            f"inverse kinematics for frame '{frame_name}' did not converge in {max_iterations} "
            f"iterations: target {np.round(target, 4).tolist()}, position error "
            f"{position_error:.4g} m (tolerance {position_tolerance_m:g}), orientation error "
            f"{rotation_error:.4g} rad (tolerance {rotation_tolerance_rad:g}); the target may be "
            "out of reach or need another seed q_init"
        )

    # ------------------------------------------------------------- geometry

    @property
    def capsule_joint_count(self) -> NDArray[np.int_]:
        """(L,) how many joints move each collision capsule (0 for the fixed base)."""
        return self._cap_joint[: self._n_cap].copy()

    def collision_capsules(self, q: ArrayLike) -> CapsuleSet:
        """The robot's collision capsules (one or more per link) in the base frame.

        Args:
            q: (nq,) joint positions (rad), or (N, nq): then the end points are (N, C, 3).
        """
        q = self._check_q(q, batch=True)
        points = self._points(q.reshape(-1, self.nq))
        count = self._n_cap
        start, end = points[:, :count], points[:, count : 2 * count]
        if q.ndim == 1:
            start, end = start[0], end[0]
        radius = self._cap_radius
        return CapsuleSet(names=self.link_names, start_m=start, end_m=end, radius_m=radius)


def _frozen(values: ArrayLike) -> FloatArray:
    arr = np.array(values, dtype=np.float64)
    arr.flags.writeable = False
    return arr


def _skew(v: FloatArray) -> FloatArray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _check_rotation(value: ArrayLike) -> FloatArray:
    rotation = np.asarray(value, dtype=np.float64)
    if rotation.shape != (3, 3) or not np.isfinite(rotation).all():
        raise ValueError(f"target_rotation must be a finite 3x3 matrix, got {value!r}")
    orthonormal = np.allclose(rotation @ rotation.T, np.eye(3), atol=1e-6)
    if not orthonormal or np.linalg.det(rotation) < 0.0:
        raise ValueError("target_rotation must be a rotation matrix (orthonormal, det +1)")
    return rotation


def _capsules_from_geometry(
    model: pin.Model, geometry: pin.GeometryModel, path: Path
) -> tuple[tuple[str, ...], NDArray[np.int_], FloatArray, FloatArray, FloatArray]:
    """Read capsules (cylinder + two end spheres, or a lone sphere) from collision elements.

    Returns:
        Link name, parent joint index, axis end points in the joint frame and radius of
        each capsule.
    """
    written = Counter(
        link.get("name", "")
        for link in ElementTree.parse(path).getroot().iter("link")
        for _ in link.iter("collision")
    )
    parsed = Counter(model.frames[obj.parentFrame].name for obj in geometry.geometryObjects)
    for link, count in written.items():
        if parsed[link] != count:
            raise ValueError(
                f"{path}: link '{link}': could not parse {count - parsed[link]} of its {count} "
                "collision elements (urdfdom knows box, cylinder, sphere, mesh; write capsules "
                "as a cylinder plus two end spheres)"
            )
    cylinders: list[tuple[str, int, FloatArray, FloatArray, float]] = []
    spheres: list[tuple[str, int, FloatArray, float]] = []
    for obj in geometry.geometryObjects:
        link = model.frames[obj.parentFrame].name
        shape = obj.geometry
        placement = obj.placement
        if type(shape).__name__ == "Cylinder":
            half = placement.rotation[:, 2] * shape.halfLength
            centre = placement.translation
            item = (link, obj.parentJoint, centre - half, centre + half, float(shape.radius))
            cylinders.append(item)
        elif type(shape).__name__ == "Sphere":
            spheres.append((link, obj.parentJoint, placement.translation, float(shape.radius)))
        else:
            raise ValueError(
                f"{path}: link '{link}': collision element {type(shape).__name__} is not "
                "supported; write capsules as a cylinder plus two end spheres"
            )
    used = [False] * len(spheres)
    capsules = []
    for link, joint, start, end, radius in cylinders:
        for point in (start, end):
            match = next(
                (
                    k
                    for k, (s_link, _, centre, s_radius) in enumerate(spheres)
                    if not used[k]
                    and s_link == link
                    and abs(s_radius - radius) < _GEOMETRY_TOLERANCE_M
                    and np.linalg.norm(centre - point) < _GEOMETRY_TOLERANCE_M
                ),
                None,
            )
            if match is None:
                raise ValueError(
                    f"{path}: link '{link}': a collision cylinder lacks an end sphere of radius "
                    f"{radius:g} at {point.tolist()}; write capsules as cylinder + two spheres"
                )
            used[match] = True
        capsules.append((link, joint, start, end, radius))
    lone = [sphere for sphere, is_used in zip(spheres, used, strict=True) if not is_used]
    capsules += [(link, joint, centre, centre, radius) for link, joint, centre, radius in lone]
    return (
        tuple(c[0] for c in capsules),
        np.array([c[1] for c in capsules], dtype=np.int_),
        np.array([c[2] for c in capsules], dtype=np.float64),
        np.array([c[3] for c in capsules], dtype=np.float64),
        np.array([c[4] for c in capsules], dtype=np.float64),
    )
