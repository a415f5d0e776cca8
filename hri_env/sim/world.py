"""The PyBullet world of the cell: robot, table, objects, camera mount, floor and operator.

Everything is kinematic: bodies are posed, never simulated, and the world answers
closest-point queries. Each :class:`BulletWorld` owns its own DIRECT physics
client, so several worlds live side by side in one process.

Posing is lazy: :meth:`BulletWorld.set_robot_joint_positions` and
:meth:`BulletWorld.set_human` only store the pose, and the PyBullet bodies are
moved when something reads the PyBullet state (a query, a render, ``client``).
A simulation loop that takes its ground truth from the analytic capsule
geometry (:mod:`hri_env.sim.ground_truth`) therefore pays nothing for posing.

Example:
    >>> from hri_env.cell import load_cell
    >>> with BulletWorld.from_cell(load_cell()) as world:
    ...     world.set_robot_joint_positions(np.zeros(7))
    ...     hits = world.closest_points("robot", "table", max_distance_m=0.0)
"""

from __future__ import annotations

import contextlib
import math
import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hri_env.cell.spec import CellSpec, LayoutSpec
from hri_env.geometry import CapsuleSet
from hri_env.resources import DEFAULT_URDF_PATH, URDF_DIR
from hri_env.sim.bullet import BulletClient, pybullet
from hri_env.type_aliases import FloatArray

ROBOT = "robot"
TABLE = "table"
FLOOR = "floor"
CAMERA_MOUNT = "camera_mount"
HUMAN_PREFIX = "human/"
"""Bodies: ``robot``, ``table``, ``floor``, ``camera_mount``, ``object_<i>``, ``human/<part>``."""

HUMAN_RGBA: tuple[float, float, float, float] = (0.2, 0.75, 0.35, 1.0)
FLOOR_RGBA: tuple[float, float, float, float] = (0.82, 0.82, 0.8, 1.0)
FLOOR_HALF_EXTENT_M = 4.0
"""The floor is a square slab 8 m wide centred under the table."""

_URDF_TABLE_CENTER_XY_M = (0.5, 0.0)
_URDF_TABLE_SIZE_XY_M = (1.6, 1.2)
_URDF_FLOOR_Z_M = -0.75
"""Table top centre, size and leg length as written in ``assets/urdf/table.urdf``."""
_LAYOUT_TOLERANCE_M = 1e-6
_HIDDEN_DEPTH_M = 100.0
"""Absent human parts are parked this far below the floor (and left out of queries)."""
_ALL_LINKS = -1


@dataclass(frozen=True)
class ClosestPoint:
    """One closest-point (or contact) result between two bodies.

    Attributes:
        body_a: Name of the first body.
        link_a: Link of the first body that carries ``point_a_m``.
        body_b: Name of the second body.
        link_b: Link of the second body.
        point_a_m: (3,) point on the surface of ``body_a``.
        point_b_m: (3,) point on the surface of ``body_b``.
        normal: (3,) unit vector from ``body_a`` towards ``body_b``.
        distance_m: Signed surface distance, negative when the bodies penetrate.
    """

    body_a: str
    link_a: str
    body_b: str
    link_b: str
    point_a_m: FloatArray
    point_b_m: FloatArray
    normal: FloatArray
    distance_m: float


class BulletWorld:
    """A kinematic PyBullet model of the cell with its own physics client.

    Args:
        layout: The cell geometry (``CellSpec.layout``).
        robot_urdf_path: The robot URDF (``CellSpec.robot.urdf_path``).
        urdf_dir: Folder with ``table.urdf``, ``object.urdf`` and ``camera_mount.urdf``.
        shape_tolerance_m: A human part's PyBullet body is rebuilt (about 0.3 ms) when
            the part's radius or axis length differs from the body's by more than this;
            smaller changes only move the body. Use 0 for bodies that match exactly.

    Raises:
        ValueError: If the layout's table does not match ``table.urdf`` or the tolerance
            is negative.
        FileNotFoundError: If a URDF is missing.
    """

    def __init__(
        self,
        layout: LayoutSpec,
        robot_urdf_path: str | Path = DEFAULT_URDF_PATH,
        *,
        urdf_dir: str | Path = URDF_DIR,
        shape_tolerance_m: float = 1e-3,
    ) -> None:
        if not (math.isfinite(shape_tolerance_m) and shape_tolerance_m >= 0.0):
            raise ValueError(f"shape_tolerance_m must be finite and >= 0, got {shape_tolerance_m}")
        _check_table(layout)
        urdf_dir = Path(urdf_dir)
        for path in (Path(robot_urdf_path), *(urdf_dir / n for n in _STATIC_URDFS)):
            if not path.is_file():
                raise FileNotFoundError(f"URDF not found: {path}")
        self.layout = layout
        self.shape_tolerance_m = shape_tolerance_m
        self._client: BulletClient | None = BulletClient(connection_mode=pybullet.DIRECT)
        self._client_id: int = self._client._client
        self._bodies: dict[str, int] = {}
        self._link_names: dict[int, dict[int, str]] = {}
        self._load_cell(layout, Path(robot_urdf_path), urdf_dir)
        self._human_parts: tuple[str, ...] = ()
        self._human_shapes: FloatArray = np.empty((0, 2))
        self._human_visible: NDArray[np.bool_] = np.empty(0, dtype=bool)
        self._pending_q: FloatArray | None = None
        self._pending_human: CapsuleSet | None = None
        self._q = np.zeros(len(self._joint_indices))

    @classmethod
    def from_cell(cls, cell: CellSpec, **kwargs: Any) -> BulletWorld:
        """A world for a loaded cell (its layout and robot URDF); ``kwargs`` go to the class."""
        return cls(cell.layout, cell.robot.urdf_path, **kwargs)

    # ------------------------------------------------------------------ loading

    def _load_cell(self, layout: LayoutSpec, robot_urdf: Path, urdf_dir: Path) -> None:
        client = self._raw_client
        flags = pybullet.URDF_USE_INERTIA_FROM_FILE | pybullet.URDF_USE_IMPLICIT_CYLINDER
        with tempfile.TemporaryDirectory() as folder:
            capsule_urdf = Path(folder) / robot_urdf.name
            capsule_urdf.write_text(urdf_with_capsules(robot_urdf))
            robot = client.loadURDF(str(capsule_urdf), useFixedBase=True, flags=flags)
        self._add_body(ROBOT, robot)
        self._joint_indices = [
            i
            for i in range(client.getNumJoints(robot))
            if client.getJointInfo(robot, i)[2] == pybullet.JOINT_REVOLUTE
        ]
        self.joint_names: tuple[str, ...] = tuple(
            client.getJointInfo(robot, i)[1].decode() for i in self._joint_indices
        )
        offset_xy = np.subtract(layout.table.center_xy_m, _URDF_TABLE_CENTER_XY_M)
        table = client.loadURDF(
            str(urdf_dir / "table.urdf"), [*offset_xy, 0.0], useFixedBase=True, flags=flags
        )
        self._add_body(TABLE, table)
        for i, position in enumerate(layout.objects.positions_m):
            body = client.loadURDF(
                str(urdf_dir / "object.urdf"), position, useFixedBase=True, flags=flags
            )
            self._add_body(f"object_{i}", body)
        camera = layout.camera
        mount = client.loadURDF(
            str(urdf_dir / "camera_mount.urdf"), camera.position_m, useFixedBase=True, flags=flags
        )
        self._add_body(CAMERA_MOUNT, mount)
        pan_rad, tilt_rad = _pan_tilt(camera.position_m, camera.look_at_m)
        client.resetJointState(mount, self._link_index(mount, "camera_pan_link"), pan_rad)
        client.resetJointState(mount, self._link_index(mount, "camera_link"), tilt_rad)
        half = [FLOOR_HALF_EXTENT_M, FLOOR_HALF_EXTENT_M, 0.01]
        floor = client.createMultiBody(
            baseMass=0.0,
            baseCollisionShapeIndex=client.createCollisionShape(
                pybullet.GEOM_BOX, halfExtents=half
            ),
            baseVisualShapeIndex=client.createVisualShape(
                pybullet.GEOM_BOX, halfExtents=half, rgbaColor=FLOOR_RGBA
            ),
            basePosition=[*layout.table.center_xy_m, layout.floor_z_m - half[2]],
        )
        self._add_body(FLOOR, floor)

    def _add_body(self, name: str, body: int) -> None:
        client = self._raw_client
        self._bodies[name] = body
        links = {_ALL_LINKS: client.getBodyInfo(body)[0].decode()}
        for i in range(client.getNumJoints(body)):
            links[i] = client.getJointInfo(body, i)[12].decode()
        self._link_names[body] = links

    def _link_index(self, body: int, link_name: str) -> int:
        for index, name in self._link_names[body].items():
            if name == link_name:
                return index
        raise KeyError(
            f"body {self._body_name(body)!r} has no link {link_name!r}; links: "
            + ", ".join(self._link_names[body].values())
        )

    def _body_name(self, body: int) -> str:
        return next(name for name, b in self._bodies.items() if b == body)

    # ------------------------------------------------------------------- access

    @property
    def _raw_client(self) -> BulletClient:
        if self._client is None:
            raise RuntimeError("the BulletWorld is closed")
        return self._client

    @property
    def client(self) -> BulletClient:
        """The PyBullet client, with every pending pose applied."""
        self._sync()
        return self._raw_client

    @property
    def body_names(self) -> tuple[str, ...]:
        """Names of every body in the world."""
        return tuple(self._bodies)

    def body_id(self, name: str) -> int:
        """PyBullet body id of a named body.

        Raises:
            KeyError: If there is no such body (the message lists the names).
        """
        try:
            return self._bodies[name]
        except KeyError:
            raise KeyError(f"no body {name!r}; bodies: {', '.join(self._bodies)}") from None

    def link_names(self, body_name: str) -> tuple[str, ...]:
        """Link names of a body; the first is its base link."""
        return tuple(self._link_names[self.body_id(body_name)].values())

    def link_index(self, body_name: str, link_name: str) -> int:
        """PyBullet link index (-1 for the base) of a named link of a named body."""
        return self._link_index(self.body_id(body_name), link_name)

    @property
    def human_parts(self) -> tuple[str, ...]:
        """The human body parts, in the order :meth:`set_human` expects."""
        return self._human_parts

    # ------------------------------------------------------------------ posing

    def set_robot_joint_positions(self, q: ArrayLike) -> None:
        """Pose the robot (rad, in :attr:`joint_names` order).

        Raises:
            ValueError: If ``q`` has the wrong shape or is not finite.
        """
        q = np.array(q, dtype=np.float64)
        if q.shape != self._q.shape or not np.isfinite(q).all():
            raise ValueError(f"q must be {self._q.shape[0]} finite joint positions, got {q}")
        self._pending_q = q

    @property
    def robot_joint_positions(self) -> FloatArray:
        """The robot's joint positions as last set (rad)."""
        return (self._q if self._pending_q is None else self._pending_q).copy()

    def set_human(self, capsules: CapsuleSet) -> None:
        """Pose the operator's body parts.

        The first call fixes the parts (their names and order); later calls must give
        the same names. Parts with a non-finite end point or radius are absent: they
        are hidden far below the floor and take part in no query.

        Raises:
            ValueError: If the part names differ from the first call or a present part
                has a negative radius.
        """
        if self._human_parts and capsules.names != self._human_parts:
            raise ValueError(f"human parts must be {self._human_parts}, got {capsules.names}")
        radius = np.asarray(capsules.radius_m, dtype=np.float64)
        if np.any(radius < 0.0):
            raise ValueError(f"human part radii must be >= 0, got {radius}")
        if not self._human_parts:
            self._human_parts = tuple(capsules.names)
            self._human_shapes = np.full((len(capsules), 2), np.nan)
            self._human_visible = np.ones(len(capsules), dtype=bool)
            for part in self._human_parts:
                self._bodies[HUMAN_PREFIX + part] = -1
        self._pending_human = capsules

    def human_present(self) -> NDArray[np.bool_]:
        """Which human parts are present (posed), in :attr:`human_parts` order."""
        self._sync()
        return self._human_visible.copy()

    def _sync(self) -> None:
        if self._client is None:
            raise RuntimeError("the BulletWorld is closed")
        if self._pending_q is not None:
            pybullet.resetJointStatesMultiDof(
                self._bodies[ROBOT],
                self._joint_indices,
                [[v] for v in self._pending_q.tolist()],
                physicsClientId=self._client_id,
            )
            self._q, self._pending_q = self._pending_q, None
        if self._pending_human is not None:
            self._pose_human(self._pending_human)
            self._pending_human = None

    def _pose_human(self, capsules: CapsuleSet) -> None:
        start = np.asarray(capsules.start_m, dtype=np.float64)
        end = np.asarray(capsules.end_m, dtype=np.float64)
        radius = np.asarray(capsules.radius_m, dtype=np.float64)
        present = np.isfinite(start).all(axis=1) & np.isfinite(end).all(axis=1)
        present &= np.isfinite(radius)
        axis = end - start
        length = np.sqrt((axis * axis).sum(axis=1))
        shape = np.stack([radius, length], axis=1)
        changed = ~(np.abs(shape - self._human_shapes) <= self.shape_tolerance_m).all(axis=1)
        for i in np.flatnonzero(present & changed):
            self._rebuild_part(int(i), float(radius[i]), float(length[i]))
            self._human_shapes[i] = shape[i]
        for i in np.flatnonzero(~present & self._human_visible):
            self._hide(self._bodies[HUMAN_PREFIX + self._human_parts[i]])
        self._human_visible = present
        centre = (0.5 * (start + end)).tolist()
        orientation = _z_to_direction_quaternions(axis, length).tolist()
        reset = pybullet.resetBasePositionAndOrientation
        cid = self._client_id
        for index in np.flatnonzero(present).tolist():
            body = self._bodies[HUMAN_PREFIX + self._human_parts[index]]
            reset(body, centre[index], orientation[index], physicsClientId=cid)

    def _rebuild_part(self, index: int, radius_m: float, length_m: float) -> None:
        client = self._raw_client
        name = HUMAN_PREFIX + self._human_parts[index]
        if self._bodies[name] >= 0:
            client.removeBody(self._bodies[name])
            del self._link_names[self._bodies[name]]
        collision = client.createCollisionShape(
            pybullet.GEOM_CAPSULE, radius=radius_m, height=length_m
        )
        # TinyRenderer draws a visual capsule coarsely (a zero-length one as a diamond);
        # a cylinder between two spheres, as in the robot's URDF, renders smoothly.
        half = 0.5 * length_m
        visual = client.createVisualShapeArray(
            shapeTypes=[pybullet.GEOM_SPHERE, pybullet.GEOM_SPHERE, pybullet.GEOM_CYLINDER],
            radii=[radius_m] * 3,
            lengths=[0.0, 0.0, length_m],
            visualFramePositions=[[0.0, 0.0, -half], [0.0, 0.0, half], [0.0, 0.0, 0.0]],
            rgbaColors=[HUMAN_RGBA] * 3,
        )
        body = client.createMultiBody(
            baseMass=0.0, baseCollisionShapeIndex=collision, baseVisualShapeIndex=visual
        )
        self._add_body(name, body)

    def _hide(self, body: int) -> None:
        client = self._raw_client
        down = [0.0, 0.0, self.layout.floor_z_m - _HIDDEN_DEPTH_M]
        client.resetBasePositionAndOrientation(body, down, [0.0, 0.0, 0.0, 1.0])

    # ----------------------------------------------------------------- queries

    def closest_points(
        self,
        body_a: str,
        body_b: str,
        max_distance_m: float,
        *,
        link_a: str | None = None,
        link_b: str | None = None,
    ) -> list[ClosestPoint]:
        """Closest points between two named bodies (PyBullet ``getClosestPoints``).

        Args:
            body_a: First body name (see :attr:`body_names`).
            body_b: Second body name.
            max_distance_m: Report pairs of shapes closer than this; 0 gives contacts
                only (touching or penetrating).
            link_a: Restrict to one link of ``body_a``.
            link_b: Restrict to one link of ``body_b``.

        Returns:
            One result per pair of shapes within ``max_distance_m``; empty when an
            absent human part is involved.
        """
        if not math.isfinite(max_distance_m):
            raise ValueError(f"max_distance_m must be finite, got {max_distance_m}")
        client = self.client
        a, b = self.body_id(body_a), self.body_id(body_b)
        if a < 0 or b < 0 or not (self._is_present(body_a) and self._is_present(body_b)):
            return []
        kwargs = {}
        if link_a is not None:
            kwargs["linkIndexA"] = self._link_index(a, link_a)
        if link_b is not None:
            kwargs["linkIndexB"] = self._link_index(b, link_b)
        points = client.getClosestPoints(a, b, max_distance_m, **kwargs)
        return [
            ClosestPoint(
                body_a=body_a,
                link_a=self._link_names[a][p[3]],
                body_b=body_b,
                link_b=self._link_names[b][p[4]],
                point_a_m=np.array(p[5]),
                point_b_m=np.array(p[6]),
                normal=-np.array(p[7]),
                distance_m=float(p[8]),
            )
            for p in points
        ]

    def _is_present(self, body_name: str) -> bool:
        if not body_name.startswith(HUMAN_PREFIX):
            return True
        return bool(self._human_visible[self._human_parts.index(body_name[len(HUMAN_PREFIX) :])])

    def robot_human_distances(
        self, links: Sequence[str], max_distance_m: float = 10.0
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """Surface distances between robot links and human parts, from PyBullet.

        The same quantities as :func:`hri_env.geometry.capsule_distances` with the robot
        links as the first set, computed by Bullet on the loaded capsules: one
        ``getClosestPoints`` per (link, part) pair, which is faster than one per part
        over the whole robot (its many shape-less keypoint links included).

        Args:
            links: Robot link names (rows), e.g. ``RobotModel.link_names``.
            max_distance_m: Pairs farther apart than this are left at NaN.

        Returns:
            ``(distance_m (L, P), robot_point_m (L, P, 3), human_point_m (L, P, 3),
            normal (L, P, 3))``, normal from robot to human; NaN for absent parts.
        """
        if not math.isfinite(max_distance_m):
            raise ValueError(f"max_distance_m must be finite, got {max_distance_m}")
        self._sync()
        n_links, n_parts = len(links), len(self._human_parts)
        distance = np.full((n_links, n_parts), np.nan)
        on_robot = np.full((n_links, n_parts, 3), np.nan)
        on_human = np.full((n_links, n_parts, 3), np.nan)
        normal = np.full((n_links, n_parts, 3), np.nan)
        robot = self._bodies[ROBOT]
        link_indices = [self._link_index(robot, name) for name in links]
        closest = pybullet.getClosestPoints
        cid = self._client_id
        for j in np.flatnonzero(self._human_visible).tolist():
            part = self._bodies[HUMAN_PREFIX + self._human_parts[j]]
            for i, link in enumerate(link_indices):
                hits = closest(robot, part, max_distance_m, linkIndexA=link, physicsClientId=cid)
                if hits:
                    best = min(hits, key=lambda hit: hit[8])
                    distance[i, j] = best[8]
                    on_robot[i, j], on_human[i, j], normal[i, j] = best[5], best[6], best[7]
        return distance, on_robot, on_human, -normal

    # ---------------------------------------------------------------- lifetime

    def close(self) -> None:
        """Disconnect the physics client; safe to call twice."""
        if self._client is not None:
            client, self._client = self._client, None
            client.disconnect()

    def __enter__(self) -> BulletWorld:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def __del__(self) -> None:
        if getattr(self, "_client", None) is not None:
            with contextlib.suppress(pybullet.error):
                self.close()


_STATIC_URDFS = ("table.urdf", "object.urdf", "camera_mount.urdf")


def urdf_with_capsules(path: Path) -> str:
    """The URDF text with each collision capsule written as one PyBullet ``<capsule>``.

    URDF has no capsule element, so the robot's URDF writes each capsule as a cylinder
    plus two spheres of the same radius at its ends (the form
    :class:`~hri_env.robot.model.RobotModel` reads). Bullet would treat that union as
    a cylinder, whose distances it finds only iteratively (errors of ~1e-5 m), and two
    spheres; a ``<capsule>`` gives Bullet the exact primitive the analytic ground truth
    uses. Visual elements and lone spheres are kept; relative mesh paths are made
    absolute so that the text loads from any folder.
    """
    tree = ET.parse(path)
    for mesh in tree.iter("mesh"):
        filename = mesh.get("filename", "")
        if filename and "://" not in filename and not Path(filename).is_absolute():
            mesh.set("filename", str((path.parent / filename).resolve()))
    for link in tree.iter("link"):
        collisions = link.findall("collision")
        spheres = [(c, _sphere(c)) for c in collisions if c.find("geometry/sphere") is not None]
        for collision in collisions:
            cylinder = collision.find("geometry/cylinder")
            if cylinder is None:
                continue
            radius_m = float(cylinder.get("radius", "nan"))
            length_m = float(cylinder.get("length", "nan"))
            centre, axis = _origin(collision)
            ends = [centre - 0.5 * length_m * axis, centre + 0.5 * length_m * axis]
            caps = [
                element
                for end in ends
                for element, (sphere_centre, sphere_radius) in spheres
                if abs(sphere_radius - radius_m) < _LAYOUT_TOLERANCE_M
                and np.linalg.norm(sphere_centre - end) < _LAYOUT_TOLERANCE_M
            ]
            if len(caps) != 2:
                continue
            geometry = collision.find("geometry")
            assert geometry is not None
            geometry.remove(cylinder)
            ET.SubElement(geometry, "capsule", radius=repr(radius_m), length=repr(length_m))
            for cap in caps:
                link.remove(cap)
            spheres = [(c, value) for c, value in spheres if c not in caps]
    return ET.tostring(tree.getroot(), encoding="unicode")


def _origin(element: ET.Element) -> tuple[FloatArray, FloatArray]:
    """Position and z axis of an element's ``<origin xyz rpy>`` in its link frame."""
    origin = element.find("origin")
    xyz = np.zeros(3) if origin is None else np.array(origin.get("xyz", "0 0 0").split(), float)
    roll, pitch, yaw = (
        (0.0, 0.0, 0.0) if origin is None else map(float, origin.get("rpy", "0 0 0").split())
    )
    z_axis = np.array(
        [
            math.cos(yaw) * math.sin(pitch) * math.cos(roll) + math.sin(yaw) * math.sin(roll),
            math.sin(yaw) * math.sin(pitch) * math.cos(roll) - math.cos(yaw) * math.sin(roll),
            math.cos(pitch) * math.cos(roll),
        ]
    )
    return xyz, z_axis


def _sphere(collision: ET.Element) -> tuple[FloatArray, float]:
    sphere = collision.find("geometry/sphere")
    assert sphere is not None
    return _origin(collision)[0], float(sphere.get("radius", "nan"))


def _check_table(layout: LayoutSpec) -> None:
    """``table.urdf`` has a fixed size; refuse layouts it cannot represent."""
    size_ok = np.allclose(layout.table.size_xy_m, _URDF_TABLE_SIZE_XY_M, atol=_LAYOUT_TOLERANCE_M)
    floor_ok = abs(layout.floor_z_m - _URDF_FLOOR_Z_M) <= _LAYOUT_TOLERANCE_M
    if not (size_ok and floor_ok):
        raise ValueError(
            "table.urdf models a table of size "
            f"{_URDF_TABLE_SIZE_XY_M} m with its floor at z = {_URDF_FLOOR_Z_M} m; the layout "
            f"asks for size {layout.table.size_xy_m} m and floor_z_m = {layout.floor_z_m}"
        )


def _pan_tilt(position_m: Sequence[float], look_at_m: Sequence[float]) -> tuple[float, float]:
    """Pan (about z) and tilt (about the panned y, positive down) that aim x at a point."""
    dx, dy, dz = np.subtract(look_at_m, position_m)
    return math.atan2(dy, dx), math.atan2(-dz, math.hypot(dx, dy))


def _z_to_direction_quaternions(axis: FloatArray, length: FloatArray) -> FloatArray:
    """(N, 4) xyzw quaternions turning +z onto each axis; identity for zero or bad axes."""
    with np.errstate(invalid="ignore", divide="ignore"):
        d = axis / length[:, None]
    quat = np.stack([-d[:, 1], d[:, 0], np.zeros(len(d)), 1.0 + d[:, 2]], axis=1)
    flipped = d[:, 2] < -1.0 + 1e-12
    quat[flipped] = (1.0, 0.0, 0.0, 0.0)
    norm = np.sqrt((quat * quat).sum(axis=1))
    good = np.isfinite(norm) & (norm > 0.0) & (length > 0.0)
    quat[good] /= norm[good, None]
    quat[~good] = (0.0, 0.0, 0.0, 1.0)
    return quat
