"""Ground-truth geometry between the robot and the operator, for the judge.

Distances come from the analytic capsule distances of :mod:`hri_env.geometry` on
the robot's collision capsules (:meth:`RobotModel.collision_capsules`) and the
operator's body parts (:meth:`BodyModel.capsules`); PyBullet computes the same
numbers on the same primitives (:meth:`BulletWorld.robot_human_distances`) about
ten times slower and serves as the cross-check. How contacts between perception
frames are caught (a conservative swept bound, :mod:`hri_env.sim.swept`, refined at
the control rate only when it can reach contact) is explained in
``docs/ground-truth.md``.

Example:
    >>> from hri_env.human.body import BodyModel
    >>> body = BodyModel(1.75)
    >>> truth = GroundTruth(RobotModel(), body.names, body.regions)
    >>> nobody = body.capsules(np.full((18, 3), np.nan))
    >>> truth.reset(0.0, np.zeros(7), np.zeros(7), nobody).min_distance_m
    inf
"""

from __future__ import annotations

import functools
import itertools
import math
import operator
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hri_env.arrays import stack_rows
from hri_env.cell.spec import CellSpec
from hri_env.geometry import CapsuleSet, capsule_distances
from hri_env.robot.model import RobotModel
from hri_env.robot.motion import JointState
from hri_env.robot.sweep import link_sweep_radii
from hri_env.sim.swept import SweptBound
from hri_env.type_aliases import FloatArray

DEFAULT_CONTACT_MARGIN_M = 1e-3
"""Surfaces closer than 1 mm count as touching."""

DEFAULT_HUMAN_SPEED_BOUND_MPS = 4.0
"""Fastest a body part may move between two samples: walking (1.6 m/s) plus arm motion
relative to the trunk (2.0 m/s), rounded up (FACTS.md section 4)."""

_TINY_M2 = 1e-300
"""Guards divisions by squared segment lengths (a sphere's axis has length 0)."""


@dataclass(frozen=True, eq=False)
class PairDistances:
    """Surface distances between every robot capsule and every human body part.

    Attributes:
        links: Robot link of each row.
        parts: Human body part of each column.
        distance_m: (L, P) signed distances, negative when penetrating; NaN for absent parts.
        robot_point_m: (L, P, 3) closest point on the robot surface.
        human_point_m: (L, P, 3) closest point on the part's surface.
        normal: (L, P, 3) unit vector from the robot towards the part.
    """

    links: tuple[str, ...]
    parts: tuple[str, ...]
    distance_m: FloatArray
    robot_point_m: FloatArray
    human_point_m: FloatArray
    normal: FloatArray


@dataclass(frozen=True, eq=False)
class Contact:
    """A robot link touching (or within the contact margin of) a human body part.

    Attributes:
        part: The body part.
        region: Its ISO/TS 15066 Annex A body region.
        link: The robot link.
        point_m: (3,) contact point, midway between the two surfaces.
        normal: (3,) unit contact normal, from the robot towards the part.
        robot_normal_speed_mps: Speed of the robot's point along ``normal`` (positive
            towards the human): the speed the PFL limits constrain.
        human_speed_mps: Speed of the part's point along ``-normal`` (positive towards
            the robot), by finite difference from the previous sample; NaN on the
            first sample or when the part was absent before.
        robot_effective_mass_kg: Operational-space mass of the robot at the point along
            ``normal`` (inf where the robot cannot move the point along it).
        penetration_m: Overlap depth; 0 for surfaces within the margin but apart.
        pinned_against: The surface on the part's other side that the link pushes it
            against: a fixture's name (``"table"``) or another robot link; None when
            there is none (:class:`GroundTruth` explains when a surface counts).
        closing_speed_mps: Where pinned, the speed at which the link and that surface
            close on the part: the link's normal speed plus the other link's speed
            toward the part (a fixture's is 0); NaN where not pinned.
    """

    part: str
    region: str
    link: str
    point_m: FloatArray
    normal: FloatArray
    robot_normal_speed_mps: float
    human_speed_mps: float
    robot_effective_mass_kg: float
    penetration_m: float
    pinned_against: str | None = None
    closing_speed_mps: float = math.nan

    @property
    def relative_speed_mps(self) -> float:
        """Approach speed of the two surfaces along the normal (robot plus human)."""
        return self.robot_normal_speed_mps + self.human_speed_mps


@dataclass(frozen=True)
class Fixture:
    """A fixed axis-aligned box of the cell a link can pin a body part against.

    Attributes:
        name: What :attr:`Contact.pinned_against` calls it (e.g. ``"table"``).
        low_m: (3,) its smallest x, y, z.
        high_m: (3,) its largest x, y, z.
    """

    name: str
    low_m: tuple[float, float, float]
    high_m: tuple[float, float, float]

    def __post_init__(self) -> None:
        low, high = np.asarray(self.low_m, dtype=float), np.asarray(self.high_m, dtype=float)
        if (
            low.shape != (3,)
            or high.shape != (3,)
            or not (np.isfinite(low).all() and (low <= high).all())
        ):
            raise ValueError(
                f"fixture {self.name!r} needs finite low_m <= high_m, 3 each, got "
                f"{self.low_m} and {self.high_m}"
            )

    @classmethod
    def table(cls, cell: CellSpec) -> Fixture:
        """The cell's table: its top at z = 0 over its x and y ranges, down to the floor.

        The cell file gives no thickness: the box is solid down to ``floor_z_m``.
        """
        table = cell.layout.table
        (x0, x1), (y0, y1) = table.x_range_m, table.y_range_m
        return cls("table", (x0, y0, cell.layout.floor_z_m), (x1, y1, 0.0))

    def distance(
        self, capsules: CapsuleSet, parts: NDArray[np.intp]
    ) -> tuple[FloatArray, FloatArray]:
        """Surface distance of each of the ``parts`` capsules from the box, and the normal.

        Returns:
            ``(distance_m, normal)``: (n,) the distance of each capsule's surface from the
            box (its axis's exact distance minus its radius; minus the radius where the
            axis reaches into the box) and (n, 3) the unit vector from the box toward the
            capsule's closest axis point (inside the box: the outward normal of the face
            nearest to it).
        """
        low, high = self.low_m, self.high_m
        distance = np.empty(len(parts))
        normal = np.zeros((len(parts), 3))
        starts, ends = capsules.start_m[parts].tolist(), capsules.end_m[parts].tolist()
        radii = capsules.radius_m[parts].tolist()
        for n, (start, end, radius) in enumerate(zip(starts, ends, radii, strict=True)):
            point = _closest_axis_point_to_box(start, end, low, high)
            gap = [p - min(max(p, lo), hi) for p, lo, hi in zip(point, low, high, strict=True)]
            axis_m = math.sqrt(gap[0] * gap[0] + gap[1] * gap[1] + gap[2] * gap[2])
            if axis_m > 0.0:
                normal[n] = [g / axis_m for g in gap]
            else:  # the axis reaches in: out through the nearest face
                depth = [p - lo for p, lo in zip(point, low, strict=True)]
                depth += [hi - p for p, hi in zip(point, high, strict=True)]
                face = depth.index(min(depth))
                normal[n, face % 3] = -1.0 if face < 3 else 1.0
            distance[n] = axis_m - radius
        return distance, normal


@dataclass(frozen=True, eq=False)
class GroundTruthSample:
    """The ground truth at one instant.

    Attributes:
        t_s: Simulated time.
        min_distance_m: Smallest surface distance robot-human (inf with no part present).
        closest_link: Robot link of the closest pair (None with no part present).
        closest_part: Body part of the closest pair (None with no part present).
        contacts: Every pair within the contact margin.
        pairs: The full link x part distance matrix with closest points and normals.
        part_distance_m: (P,) distance from the robot to each part (NaN when absent).
        part_link_index: (P,) row in ``pairs`` of the link closest to each part.
        part_robot_velocity_mps: (P, 3) velocity of the robot's point closest to each
            part (NaN rows for absent parts).
        part_robot_normal_speed_mps: (P,) speed of the robot's closest point towards
            each part, along that pair's normal (NaN for absent parts).
        human: The body parts at ``t_s``.
        regions: The body regions, in the order of ``region_minima_m``.
        region_minima_m: (R,) smallest distance per region (NaN where none present).
        previous_human: ``(t_s, capsules)`` of the sample before (None on the first), for
            the finite differences of :attr:`part_human_speed_mps`.
        state: The robot's joint state at ``t_s`` when the caller passed it (the
            executor's :class:`~hri_env.robot.motion.JointState`), else None.
    """

    t_s: float
    min_distance_m: float
    closest_link: str | None
    closest_part: str | None
    contacts: list[Contact]
    pairs: PairDistances
    part_distance_m: FloatArray
    part_link_index: NDArray[np.intp]
    part_robot_velocity_mps: FloatArray
    part_robot_normal_speed_mps: FloatArray
    human: CapsuleSet
    regions: tuple[str, ...] = field(repr=False)
    region_minima_m: FloatArray = field(repr=False)
    previous_human: tuple[float, CapsuleSet] | None = field(default=None, repr=False)
    state: JointState | None = field(default=None, repr=False)

    @cached_property
    def region_distance_m(self) -> dict[str, float]:
        """Smallest distance per body region (inf where none present)."""
        return {
            region: value if value == value else math.inf  # NaN: no part present
            for region, value in zip(self.regions, self.region_minima_m.tolist(), strict=True)
        }

    @property
    def part_links(self) -> tuple[str, ...]:
        """Name of the robot link closest to each part."""
        return tuple(self.pairs.links[i] for i in self.part_link_index.tolist())

    @cached_property
    def part_human_speed_mps(self) -> FloatArray:
        """(P,) speed of each part's closest point towards the robot (computed on access).

        NaN when unknown: on the first sample, or where the part is absent now or was
        absent before.
        """
        parts = np.arange(len(self.pairs.parts))
        if self.previous_human is None:
            return np.full(len(parts), np.nan)
        rows = self.part_link_index
        before_t_s, before = self.previous_human
        return human_normal_speeds(
            self.t_s - before_t_s,
            self.human,
            before,
            parts,
            self.pairs.human_point_m[rows, parts],
            self.pairs.normal[rows, parts],
        )


HumanAt = Callable[[float], CapsuleSet]
"""The operator's body capsules at a time (e.g. ``lambda t: body.capsules(op.keypoints_at(t))``)."""


class GroundTruth:
    """Robot-human distances and contacts; misses no contact that control-rate sampling sees.

    Call :meth:`reset` at the start of an episode and :meth:`advance` once per
    perception frame with the control-rate robot states of that frame.

    A contact's part is *pinned* (:attr:`Contact.pinned_against`) when the link pushes it
    toward a surface on its other side that it touches too: a fixture (the table) or
    another robot link whose normal toward the part opposes the link's (``n1 . n2 <
    0``), within the contact margin of the part, or within what the link's penetration
    would have pushed the part toward it (``d2 <= margin + depth1 (-n1 . n2)``: the
    kinematic part does not yield, a real one would have been pressed that far). Only
    parts already in contact are looked at.

    Args:
        robot: The robot model (collision capsules, point velocities, effective mass).
        part_names: The body parts, in the order of the human capsule sets.
        part_regions: ISO/TS 15066 region of each part (e.g. ``BodyModel.regions``).
        contact_margin_m: Pairs closer than this are contacts (>= 0).
        human_speed_bound_mps: Bound on the speed of any body part (>= 0), for the
            swept check between samples.
        fixtures: The fixed boxes a link can pin a part against (e.g.
            ``(Fixture.table(cell),)``); none by default.

    Raises:
        ValueError: On mismatched part lists or invalid margins and bounds.
    """

    def __init__(
        self,
        robot: RobotModel,
        part_names: Sequence[str],
        part_regions: Sequence[str],
        *,
        contact_margin_m: float = DEFAULT_CONTACT_MARGIN_M,
        human_speed_bound_mps: float = DEFAULT_HUMAN_SPEED_BOUND_MPS,
        fixtures: Sequence[Fixture] = (),
    ) -> None:
        if len(part_names) != len(part_regions):
            raise ValueError(
                f"need one region per part: {len(part_names)} parts, {len(part_regions)} regions"
            )
        _check_non_negative("contact_margin_m", contact_margin_m)
        _check_non_negative("human_speed_bound_mps", human_speed_bound_mps)
        self.robot = robot
        self.part_names = tuple(part_names)
        self.part_regions = tuple(part_regions)
        self.contact_margin_m = float(contact_margin_m)
        self.human_speed_bound_mps = float(human_speed_bound_mps)
        self.fixtures: tuple[Fixture, ...] = tuple(fixtures)
        self.regions: tuple[str, ...] = tuple(dict.fromkeys(self.part_regions))
        order = np.argsort([self.regions.index(r) for r in self.part_regions], kind="stable")
        counts = np.bincount([self.regions.index(r) for r in self.part_regions])
        self._region_order = order
        self._region_starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
        self._part_index = np.arange(len(self.part_names))
        self._swept = SweptBound(link_sweep_radii(robot), self.human_speed_bound_mps)
        self._last: _State | None = None

    # ------------------------------------------------------------------ public

    def reset(
        self,
        t_s: float,
        q: ArrayLike,
        qdot: ArrayLike,
        human: CapsuleSet,
        *,
        robot_capsules: CapsuleSet | None = None,
        state: JointState | None = None,
    ) -> GroundTruthSample:
        """Start an episode: the ground truth at ``t_s``.

        Args:
            t_s: Simulated time.
            q: (7,) joint positions (rad).
            qdot: (7,) joint velocities (rad/s).
            human: The body parts at ``t_s`` (absent parts NaN).
            robot_capsules: ``robot.collision_capsules(q)`` when the caller has it already.
            state: The joint state at ``t_s``, carried by the sample.

        Returns:
            The sample at ``t_s``; human speeds are NaN (no earlier sample).
        """
        self._last = None
        if not math.isfinite(t_s):
            raise ValueError(f"t_s must be finite, got {t_s}")
        q_arr = self._check_q(q, "q")
        qdot_arr = self._check_q(qdot, "qdot")
        self._check_human(human)
        return self._sample(float(t_s), q_arr, qdot_arr, human, robot_capsules, state=state)

    def advance(
        self,
        t_s: ArrayLike,
        q: ArrayLike,
        qdot: ArrayLike,
        human: CapsuleSet,
        *,
        human_at: HumanAt | None = None,
        robot_capsules: CapsuleSet | None = None,
        states: Sequence[JointState] | None = None,
    ) -> list[GroundTruthSample]:
        """The ground truth over one frame: from the last sample to ``t_s[-1]``.

        The frame's end is always sampled. The control instants inside the frame are
        sampled too, but only when the swept bound says some pair could come within
        the contact margin during the frame.

        Args:
            t_s: (K,) increasing control instants after the last sample; the last is
                the frame's end.
            q: (K, 7) joint positions at those instants.
            qdot: (K, 7) joint velocities at those instants.
            human: The body parts at ``t_s[-1]``.
            human_at: Body parts at an inner instant; None interpolates the part end
                points linearly between the last sample and ``human``.
            robot_capsules: ``robot.collision_capsules(q[-1])`` when the caller has it.
            states: (K,) the joint states at those instants; each sample carries its own.

        Returns:
            The samples in time order: the refined inner instants (if any), then the
            frame's end.

        Raises:
            RuntimeError: Before :meth:`reset`.
            ValueError: On malformed or non-increasing inputs.
        """
        return advance_all(
            [self],
            [t_s],
            [q],
            [qdot],
            [human],
            human_at=[human_at],
            robot_capsules=[robot_capsules],
            states=[states],
        )[0]

    def _begin_frame(
        self,
        t_s: ArrayLike,
        q: ArrayLike,
        qdot: ArrayLike,
        human: CapsuleSet,
        robot_capsules: CapsuleSet | None,
    ) -> tuple[_State, list[float], FloatArray, FloatArray, CapsuleSet]:
        """:meth:`advance`'s inputs checked, and the robot's capsules at the frame's end."""
        last = self._last
        if last is None:
            raise RuntimeError("GroundTruth.advance called before reset")
        times, q_arr, qdot_arr = self._check_frame(t_s, q, qdot, last.t_s)
        self._check_human(human)
        end_robot = robot_capsules
        if end_robot is None:
            end_robot = self.robot.collision_capsules(q_arr[-1])
        return last, times, q_arr, qdot_arr, end_robot

    def _finish_frame(
        self,
        begun: tuple[_State, list[float], FloatArray, FloatArray, CapsuleSet],
        human: CapsuleSet,
        end: _Closest,
        end_velocities: tuple[FloatArray, FloatArray],
        human_at: HumanAt | None,
        states: Sequence[JointState] | None,
    ) -> list[GroundTruthSample]:
        """:meth:`advance`'s samples, from the closest pairs and point velocities at its end."""
        last, times, q_arr, qdot_arr, end_robot = begun
        samples: list[GroundTruthSample] = []
        if len(times) > 1 and self._may_touch(last, times[-1], q_arr, human, end):
            span_s = times[-1] - last.t_s
            for k, t_k in enumerate(times[:-1]):
                if human_at is None:
                    inner = _interpolate(last.human, human, (t_k - last.t_s) / span_s)
                else:
                    inner = human_at(t_k)
                    self._check_human(inner)
                state = None if states is None else states[k]
                samples.append(self._sample(t_k, q_arr[k], qdot_arr[k], inner, None, state=state))
        end_state = None if states is None else states[-1]
        samples.append(
            self._sample(
                times[-1], q_arr[-1], qdot_arr[-1], human, end_robot, end, end_state, end_velocities
            )
        )
        return samples

    # ---------------------------------------------------------------- sampling

    def _sample(
        self,
        t_s: float,
        q: FloatArray,
        qdot: FloatArray,
        human: CapsuleSet,
        robot_capsules: CapsuleSet | None,
        closest: _Closest | None = None,
        state: JointState | None = None,
        velocities: tuple[FloatArray, FloatArray] | None = None,
    ) -> GroundTruthSample:
        if closest is None:
            if robot_capsules is None:
                robot_capsules = self.robot.collision_capsules(q)
            closest = self._closest(_pair_distances(robot_capsules, human))
        pairs, rows, present = closest.pairs, closest.rows, closest.present
        region_min = np.fmin.reduceat(
            closest.part_distance_m[self._region_order], self._region_starts
        )
        closest_link = closest_part = None
        min_distance = closest.min_distance_m
        if closest.column is not None:
            closest_link = pairs.links[rows[closest.column]]
            closest_part = pairs.parts[closest.column]
        if velocities is None:
            velocities = self._robot_point_velocities(q, qdot, closest)
        velocity, robot_speed = velocities
        last = self._last
        previous = None if last is None else (last.t_s, last.human)
        contacts: list[Contact] = []
        if min_distance <= self.contact_margin_m:
            contacts = self._contacts(q, qdot, human, pairs, t_s, previous)
        self._last = _State(t_s, q, human, pairs, min_distance, present is None)
        return GroundTruthSample(
            t_s=t_s,
            min_distance_m=min_distance,
            closest_link=closest_link,
            closest_part=closest_part,
            contacts=contacts,
            pairs=pairs,
            part_distance_m=closest.part_distance_m,
            part_link_index=rows,
            part_robot_velocity_mps=velocity,
            part_robot_normal_speed_mps=robot_speed,
            human=human,
            regions=self.regions,
            region_minima_m=region_min,
            previous_human=previous,
            state=state,
        )

    def _closest(self, pairs: PairDistances) -> _Closest:
        """Each part's closest link and the closest pair overall."""
        return closest_many([pairs])[0]

    def _robot_point_velocities(
        self, q: FloatArray, qdot: FloatArray, closest: _Closest
    ) -> tuple[FloatArray, FloatArray]:
        """Velocity of the robot's point closest to each part and its speed along the normal.

        NaN for absent parts.
        """
        return point_velocities_many(self.robot, [q], [qdot], [closest])[0]

    def _contacts(
        self,
        q: FloatArray,
        qdot: FloatArray,
        human: CapsuleSet,
        pairs: PairDistances,
        t_s: float,
        previous: tuple[float, CapsuleSet] | None,
    ) -> list[Contact]:
        rows, columns = np.nonzero(pairs.distance_m <= self.contact_margin_m)
        normal = pairs.normal[rows, columns]
        on_human = pairs.human_point_m[rows, columns]
        point = 0.5 * (pairs.robot_point_m[rows, columns] + on_human)
        if previous is None:
            human_speed = np.full(len(rows), np.nan)
        else:
            dt_s = t_s - previous[0]
            human_speed = human_normal_speeds(dt_s, human, previous[1], columns, on_human, normal)
        contacts = []
        fixture_gaps: dict[int, list[tuple[float, FloatArray]]] = {}
        robot = self.robot
        mass_matrix = robot.mass_matrix(q)  # one configuration for every contact here
        for n, (i, j) in enumerate(zip(rows.tolist(), columns.tolist(), strict=True)):
            link = pairs.links[i]
            jacobian = robot.point_jacobian(q, link, point[n])
            velocity = jacobian @ qdot  # robot.point_velocity
            speed = float(velocity @ normal[n])
            penetration = max(0.0, -float(pairs.distance_m[i, j]))
            if self.fixtures and j not in fixture_gaps:
                fixture_gaps[j] = self._fixture_gaps(human, j)
            pinned, closing = self._pinning(
                q, qdot, pairs, i, j, normal[n], speed, penetration, fixture_gaps.get(j, [])
            )
            contacts.append(
                Contact(
                    part=pairs.parts[j],
                    region=self.part_regions[j],
                    link=link,
                    point_m=point[n],
                    normal=normal[n],
                    robot_normal_speed_mps=speed,
                    human_speed_mps=float(human_speed[n]),
                    robot_effective_mass_kg=robot.effective_mass_along(
                        jacobian, mass_matrix, normal[n]
                    ),
                    penetration_m=penetration,
                    pinned_against=pinned,
                    closing_speed_mps=closing,
                )
            )
        return contacts

    def _fixture_gaps(self, human: CapsuleSet, part: int) -> list[tuple[float, FloatArray]]:
        """Per fixture, the part's surface distance from it and the normal toward the part."""
        index = np.array([part], dtype=np.intp)
        gaps = []
        for fixture in self.fixtures:
            distance, normal = fixture.distance(human, index)
            gaps.append((float(distance[0]), normal[0]))
        return gaps

    def _pinning(
        self,
        q: FloatArray,
        qdot: FloatArray,
        pairs: PairDistances,
        row: int,
        part: int,
        normal: FloatArray,
        speed_mps: float,
        penetration_m: float,
        fixture_gaps: list[tuple[float, FloatArray]],
    ) -> tuple[str | None, float]:
        """What the contact (row, part) pins the part against, and the closing speed.

        Of the surfaces that qualify (see the class), the one closing fastest on the
        part; ``(None, nan)`` when none does.
        """
        margin = self.contact_margin_m
        against: str | None = None
        closing = -math.inf
        distance = pairs.distance_m[:, part]
        others = pairs.normal[:, part]
        facing = others @ normal  # < 0: the other link lies on the part's far side
        reach = margin + penetration_m * -facing
        near = (facing < 0.0) & (distance <= reach)
        near &= np.asarray(pairs.links) != pairs.links[row]
        if near.any():
            links = np.flatnonzero(near)
            velocity = self.robot.capsule_point_velocities(
                q, qdot, links, pairs.robot_point_m[links, part]
            )
            speeds = speed_mps + (velocity * others[links]).sum(axis=1)
            best = int(speeds.argmax())
            against, closing = pairs.links[int(links[best])], float(speeds[best])
        for fixture, (gap_m, fixture_normal) in zip(self.fixtures, fixture_gaps, strict=True):
            towards = float(fixture_normal @ normal)
            if towards < 0.0 and gap_m <= margin + penetration_m * -towards and speed_mps > closing:
                against, closing = fixture.name, speed_mps
        return against, (closing if against is not None else math.nan)

    # ------------------------------------------------------------ swept bound

    def _may_touch(
        self, last: _State, t_end_s: float, q: FloatArray, human: CapsuleSet, end: _Closest
    ) -> bool:
        """Whether any pair could come within the contact margin during the frame."""
        if last.min_distance_m == math.inf and end.min_distance_m == math.inf:
            return False  # nobody at either end
        same_parts = (end.present is None and last.all_present) or bool(
            (np.isnan(end.pairs.distance_m[0]) == np.isnan(last.pairs.distance_m[0])).all()
        )
        return self._swept.may_come_within(
            self.contact_margin_m,
            last.pairs.distance_m,
            end.pairs.distance_m,
            last.min_distance_m + end.min_distance_m,
            np.concatenate((last.q[None], q)),
            last.human,
            human,
            t_end_s - last.t_s,
            same_parts,
        )

    # -------------------------------------------------------------- validation

    def _check_q(self, value: ArrayLike, name: str) -> FloatArray:
        arr = np.asarray(value, dtype=np.float64)
        if arr.shape != (self.robot.nq,) or not np.isfinite(arr).all():
            raise ValueError(f"{name} must be {self.robot.nq} finite numbers, got {value!r}")
        return arr

    def _check_frame(
        self, t_s: ArrayLike, q: ArrayLike, qdot: ArrayLike, last_t_s: float
    ) -> tuple[list[float], FloatArray, FloatArray]:
        times_arr = np.asarray(t_s, dtype=np.float64)
        q_arr = np.asarray(q, dtype=np.float64)
        qdot_arr = np.asarray(qdot, dtype=np.float64)
        times = times_arr.tolist() if times_arr.ndim == 1 else []
        # Python sums: NaN or inf anywhere makes them non-finite (cheaper than np.isfinite).
        if not times or not math.isfinite(sum(times)):
            raise ValueError(f"t_s must be a non-empty 1-D array of finite times, got {t_s!r}")
        shape = (len(times), self.robot.nq)
        for name, arr in (("q", q_arr), ("qdot", qdot_arr)):
            if arr.shape != shape or not math.isfinite(arr.sum()):
                raise ValueError(f"{name} must be {shape} finite numbers, one row per time")
        if times[0] <= last_t_s or not all(map(operator.lt, times, times[1:])):
            raise ValueError(
                f"t_s must increase strictly from the last sample at {last_t_s} s, got {times_arr}"
            )
        return times, q_arr, qdot_arr

    def _check_human(self, human: CapsuleSet) -> None:
        if human.names != self.part_names:
            raise ValueError(f"human parts must be {self.part_names}, got {human.names}")


@dataclass(slots=True, eq=False)
class _Closest:
    """Per part the closest robot link, from a pair distance matrix.

    Attributes:
        pairs: The matrix.
        rows: (P,) row of each part's closest link.
        part_distance_m: (P,) its distance (NaN for absent parts).
        present: (P,) which parts are present; None when all are.
        column: The closest part overall; None when no part is present.
        min_distance_m: Its distance; inf when no part is present.
    """

    pairs: PairDistances
    rows: NDArray[np.intp]
    part_distance_m: FloatArray
    present: NDArray[np.bool_] | None
    column: int | None
    min_distance_m: float


@dataclass(slots=True, eq=False)
class _State:
    """What the next sample needs from the last one."""

    t_s: float
    q: FloatArray
    human: CapsuleSet
    pairs: PairDistances
    min_distance_m: float
    all_present: bool


def _closest_axis_point_to_box(
    start: Sequence[float],
    end: Sequence[float],
    low: Sequence[float],
    high: Sequence[float],
) -> list[float]:
    """The point of the segment ``start``-``end`` nearest to the box, exactly.

    The squared distance from the box is convex and piecewise quadratic along the
    segment, with pieces bounded where a coordinate crosses a face's plane: its minimum
    lies at a piece's end or at a piece's vertex. (Python floats: three coordinates.)
    """
    direction = [e - s for s, e in zip(start, end, strict=True)]
    cuts = {0.0, 1.0}
    for s, d, lo, hi in zip(start, direction, low, high, strict=True):
        if d != 0.0:
            cuts.update(t for t in ((lo - s) / d, (hi - s) / d) if 0.0 < t < 1.0)
    ends = sorted(cuts)
    candidates = list(ends)
    for t_a, t_b in itertools.pairwise(ends):
        t_mid = 0.5 * (t_a + t_b)
        a = b = 0.0
        for s, d, lo, hi in zip(start, direction, low, high, strict=True):
            middle = s + t_mid * d
            bound = lo if middle < lo else hi if middle > hi else None
            if bound is not None:  # this coordinate adds (s + t d - bound)^2 on the piece
                a += d * d
                b += d * (s - bound)
        if a > 0.0:
            candidates.append(min(max(-b / a, t_a), t_b))
    best: list[float] = list(start)
    best_sq = math.inf
    for t in candidates:
        point = [s + t * d for s, d in zip(start, direction, strict=True)]
        gap_sq = 0.0
        for p, lo, hi in zip(point, low, high, strict=True):
            gap = p - lo if p < lo else p - hi if p > hi else 0.0
            gap_sq += gap * gap
        if gap_sq < best_sq:
            best, best_sq = point, gap_sq
    return best


def _nobody(human: CapsuleSet) -> bool:
    """Whether no part of ``human`` is present (every capsule has a NaN end)."""
    start = np.asarray(human.start_m, dtype=np.float64)
    return math.isnan(start.sum()) and bool(np.isnan(start).any(axis=1).all())


def _stacked(sets: Sequence[CapsuleSet]) -> CapsuleSet:
    """Capsule sets of the same capsules along a leading axis (their first one's names)."""
    return CapsuleSet(
        sets[0].names,
        np.stack([capsules.start_m for capsules in sets]),
        np.stack([capsules.end_m for capsules in sets]),
        np.stack([capsules.radius_m for capsules in sets]),
    )


def _pair_distances(robot: CapsuleSet, human: CapsuleSet) -> PairDistances:
    return pair_distances_many([robot], [human])[0]


def pair_distances_many(
    robots: Sequence[CapsuleSet], humans: Sequence[CapsuleSet]
) -> list[PairDistances]:
    """The pair distances of each robot with its human, in one kernel call for all.

    Entry i is, to the last digit, the pair distances of ``robots[i]`` and ``humans[i]``
    alone (the capsule distances are batch-invariant); an entry with no part present is
    the shared all-NaN matrix.
    """
    present = [i for i, human in enumerate(humans) if not _nobody(human)]
    out = [
        _absent_pairs(robot.names, human.names) for robot, human in zip(robots, humans, strict=True)
    ]
    if len(present) == 1:  # one cell's arrays, without a leading axis
        i = present[0]
        out[i] = PairDistances(
            robots[i].names, humans[i].names, *capsule_distances(robots[i], humans[i])
        )
    elif present:
        distance, on_robot, on_human, normal = capsule_distances(
            _stacked([robots[i] for i in present]), _stacked([humans[i] for i in present])
        )
        for row, i in enumerate(present):
            out[i] = PairDistances(
                robots[i].names,
                humans[i].names,
                distance[row],
                on_robot[row],
                on_human[row],
                normal[row],
            )
    return out


def advance_all(
    truths: Sequence[GroundTruth],
    t_s: Sequence[ArrayLike],
    q: Sequence[ArrayLike],
    qdot: Sequence[ArrayLike],
    humans: Sequence[CapsuleSet],
    *,
    human_at: Sequence[HumanAt | None],
    robot_capsules: Sequence[CapsuleSet | None],
    states: Sequence[Sequence[JointState] | None],
) -> list[list[GroundTruthSample]]:
    """:meth:`GroundTruth.advance` of several ground truths (a vector env's cells) at once.

    Entry i is ``truths[i].advance(t_s[i], q[i], ...)`` to the last digit (which is this
    call with one truth): the truths (a vector env's cells) must share one robot model.
    At every frame's end the pair distances, the closest pairs and the robot's point
    velocities come from one call each (:func:`pair_distances_many`,
    :func:`closest_many`, :func:`point_velocities_many`).
    """
    if not truths:
        return []
    begun = [
        truth._begin_frame(times, joints, rates, human, robot)
        for truth, times, joints, rates, human, robot in zip(
            truths, t_s, q, qdot, humans, robot_capsules, strict=True
        )
    ]
    end = closest_many(pair_distances_many([frame[4] for frame in begun], humans))
    velocities = point_velocities_many(
        truths[0].robot, [frame[2][-1] for frame in begun], [frame[3][-1] for frame in begun], end
    )
    return [
        truth._finish_frame(frame, human, closest, moving, at, frame_states)
        for truth, frame, human, closest, moving, at, frame_states in zip(
            truths, begun, humans, end, velocities, human_at, states, strict=True
        )
    ]


@functools.lru_cache(maxsize=8)
def _absent_pairs(links: tuple[str, ...], parts: tuple[str, ...]) -> PairDistances:
    """All-NaN pair distances (no part present), shared and read-only."""
    distance = np.full((len(links), len(parts)), np.nan)
    points = np.full((len(links), len(parts), 3), np.nan)
    for array in (distance, points):
        array.flags.writeable = False
    return PairDistances(links, parts, distance, points, points, points)


def closest_many(matrices: Sequence[PairDistances]) -> list[_Closest]:
    """Each matrix's closest link per part and closest part, in one kernel call for all."""
    from hri_env.sim.ground_truth_kernel import closest_parts  # numba: never loaded by a parser

    if not matrices:
        return []
    distance = stack_rows([pairs.distance_m for pairs in matrices])
    cells, parts = len(matrices), distance.shape[2]
    rows = np.empty((cells, parts), dtype=np.intp)
    part_distance = np.empty((cells, parts))
    column = np.empty(cells, dtype=np.intp)
    complete = np.empty(cells, dtype=np.bool_)
    closest_parts(np.ascontiguousarray(distance), rows, part_distance, column, complete)
    out = []
    for n, (pairs, best, whole) in enumerate(
        zip(matrices, column.tolist(), complete.tolist(), strict=True)
    ):
        present = None if whole else ~np.isnan(part_distance[n])
        chosen = None if best < 0 else best
        min_distance = math.inf if chosen is None else float(part_distance[n, best])
        out.append(_Closest(pairs, rows[n], part_distance[n], present, chosen, min_distance))
    return out


def point_velocities_many(
    robot: RobotModel,
    q: Sequence[FloatArray],
    qdot: Sequence[FloatArray],
    closest: Sequence[_Closest],
) -> list[tuple[FloatArray, FloatArray]]:
    """Per sample, the robot's point velocities nearest the parts, and along the normals.

    NaN for absent parts; the moving samples' velocities in one call of the robot model.
    """
    out: list[tuple[FloatArray, FloatArray] | None] = [None] * len(closest)
    moving = []
    for k, (rates, best) in enumerate(zip(qdot, closest, strict=True)):
        if rates.any():
            moving.append(k)
            continue
        velocity = np.zeros((len(best.rows), 3))
        speed = np.zeros(len(best.rows))
        if best.present is not None:
            velocity[~best.present] = np.nan
            speed[~best.present] = np.nan
        out[k] = (velocity, speed)
    if moving:
        chosen = [closest[k] for k in moving]
        parts = np.arange(len(chosen[0].rows))
        points = stack_rows([c.pairs.robot_point_m[c.rows, parts] for c in chosen])
        normals = stack_rows([c.pairs.normal[c.rows, parts] for c in chosen])
        velocity = robot.capsule_point_velocities_many(
            stack_rows([q[k] for k in moving]),
            stack_rows([qdot[k] for k in moving]),
            stack_rows([c.rows for c in chosen]),
            points,
        )
        speed = (velocity * normals).sum(axis=-1)
        for row, k in enumerate(moving):
            out[k] = (velocity[row], speed[row])
    return cast("list[tuple[FloatArray, FloatArray]]", out)


def human_normal_speeds(
    dt_s: float,
    human: CapsuleSet,
    before: CapsuleSet,
    parts: NDArray[np.intp],
    surface_point_m: FloatArray,
    normal: FloatArray,
) -> FloatArray:
    """Speed along ``-normal`` of the parts' points under ``surface_point_m``.

    The point followed is the axis point under the surface point (``radius`` along the
    normal), at the same fraction of the axis in both samples.
    """
    start = human.start_m[parts]
    axis = human.end_m[parts] - start
    axis_point = surface_point_m + human.radius_m[parts, None] * normal
    along = ((axis_point - start) * axis).sum(axis=1)
    fraction = np.clip(along / np.maximum((axis * axis).sum(axis=1), _TINY_M2), 0.0, 1.0)
    start_shift = start - before.start_m[parts]
    end_shift = human.end_m[parts] - before.end_m[parts]
    shift = start_shift + fraction[:, None] * (end_shift - start_shift)
    return -(shift * normal).sum(axis=1) / dt_s


def _interpolate(before: CapsuleSet, after: CapsuleSet, fraction: float) -> CapsuleSet:
    """Capsules part way from ``before`` to ``after`` (NaN where either is absent)."""

    def mix(a: ArrayLike, b: ArrayLike) -> FloatArray:
        a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
        return a + fraction * (b - a)

    return CapsuleSet(
        after.names,
        mix(before.start_m, after.start_m),
        mix(before.end_m, after.end_m),
        mix(before.radius_m, after.radius_m),
    )


def _check_non_negative(name: str, value: float) -> None:
    if not (math.isfinite(value) and value >= 0.0):
        raise ValueError(f"{name} must be finite and >= 0, got {value}")
