"""The ground-truth safety judge: unified SSM + PFL per robot link x body part, and contacts.

For every pair of a robot collision capsule l and a body part p, with true surface
distance d_lp:

- SSM holds if d_lp >= S_lp = S_h + R_l + C + Z_d + Z_r, where R_l bounds the path of
  link l's surface until the robot is at rest if a stop were triggered now (reaction,
  planning and the executor's own category-2 stop; ``robot.stop_bound``), T is the time
  that takes, and S_h = K T with ISO 13855's approach speed (K = 2.0 m/s where the
  separation so computed is at most 0.5 m, else 1.6 m/s and at least 0.5 m), or the
  part's measured speed times T where that is larger;
- PFL holds if the relative speed (the robot point's speed toward the part plus the
  part's speed toward the robot, at the pair's closest points) is at most the part
  region's transient contact limit (0 for skull_forehead and face, with a standstill
  floor);
- a part is violated when, while the robot moves, some link fails both for it.

Actual contacts are admissible when their relative speed is within the region's limit
(the head's: only at standstill). The judge sees ground truth only; ``docs/judge.md``
explains the criterion, the proof of the robot bound, the cost and the episode metrics.

Example:
    >>> from hri_env.cell import load_cell
    >>> judge = SafetyJudge(load_cell(), ("chest",), ("chest",))
    >>> sample = JudgeInput(
    ...     t_s=0.0, dt_s=0.005, distance_m=np.array([[0.9]]), robot_travel_m=np.array([0.3]),
    ...     stop_time_s=0.5, robot_max_point_speed_mps=0.6,
    ...     pair_speeds=fixed_pair_speeds(np.array([[0.6]]), np.array([[0.0]])))
    >>> verdict = judge.assess(sample)  # S = max(1.6 x 0.5 + 0.3 + 1e-4, 0.5) = 1.1001 m
    >>> verdict.violation, round(float(verdict.required_separation_m[0, 0]), 4)
    (True, 1.1001)
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol, cast

import numpy as np
from numpy.typing import ArrayLike

from hri_env.arrays import stack_rows
from hri_env.cell.pfl import effective_mass_kg as cell_effective_mass_kg
from hri_env.cell.spec import CellSpec
from hri_env.standard.pfl import BODY_MODEL, PflLimit, body_region, max_relative_speed
from hri_env.standard.ssm import iso13855_separation_m
from hri_env.type_aliases import BoolArray, FloatArray

STANDSTILL_SPEED_MPS = 1e-3
"""Robot point speeds below this count as standstill (and approach speeds below it as none)."""

UNSAFE_CONTACT_COST = 10.0
"""Default cost charged once per unsafe contact episode of a body part."""


@dataclass(frozen=True, slots=True)
class ContactInput:
    """One actual contact (distance <= 0) between the robot and a body part.

    The field names match ``hri_env.sim.ground_truth.Contact``.

    Attributes:
        part: The body part, by index into the judge's parts or by name.
        robot_normal_speed_mps: Robot speed along the contact normal, towards the part
            (negative: moving away; clipped at 0).
        human_speed_mps: Speed of the part towards the robot (reported, not used by the
            criterion; NaN when unknown).
        region: ISO/TS 15066 region of the contact; None uses the part's region.
        robot_effective_mass_kg: Configuration-dependent robot effective mass at the contact
            along its normal (> 0, inf allowed); None uses the sample's or the judge's.
        pinned_against: The surface the link pushes the part against on its other side
            (the table, another link); None for a free contact.
        closing_speed_mps: Where pinned, the speed at which the link and that surface
            close on the part; a clamp when it reaches the standstill speed.
    """

    part: int | str
    robot_normal_speed_mps: float
    human_speed_mps: float = math.nan
    region: str | None = None
    robot_effective_mass_kg: float | None = None
    pinned_against: str | None = None
    closing_speed_mps: float = math.nan


class PairSpeeds(Protocol):
    """Speeds of the link x part pairs the PFL check needs, computed only when asked.

    Each method takes an (L, P) mask and returns an (n,) array in the mask's row-major
    order. The judge asks for the robot's speeds where SSM fails while the robot moves,
    and for the parts' only where they can decide PFL.
    """

    def robot_toward(self, mask: BoolArray) -> FloatArray:
        """Speed of the robot's closest point along each pair's normal toward the part."""
        ...

    def human_toward(self, mask: BoolArray) -> FloatArray:
        """The part's speed toward the robot along each pair's normal (NaN: unknown, 0)."""
        ...


@dataclass(frozen=True, slots=True)
class FixedPairSpeeds:
    """:class:`PairSpeeds` from full (L, P) arrays (hand-built samples, tests)."""

    robot_toward_mps: FloatArray
    human_toward_mps: FloatArray

    def robot_toward(self, mask: BoolArray) -> FloatArray:
        """The masked robot speeds."""
        return self.robot_toward_mps[mask]

    def human_toward(self, mask: BoolArray) -> FloatArray:
        """The masked part speeds."""
        return self.human_toward_mps[mask]


def fixed_pair_speeds(robot_toward_mps: ArrayLike, human_toward_mps: ArrayLike) -> PairSpeeds:
    """A :class:`PairSpeeds` from full (L, P) arrays."""
    robot = np.asarray(robot_toward_mps, dtype=np.float64)
    return FixedPairSpeeds(robot, np.asarray(human_toward_mps, dtype=np.float64))


@dataclass(frozen=True, slots=True)
class JudgeInput:
    """Ground truth at one instant for L robot capsules x P body parts (the judge's order).

    Attributes:
        t_s: Simulated time of the sample.
        dt_s: The time span this sample stands for (>= 0).
        distance_m: (L, P) surface-to-surface distance per pair; NaN for an absent part.
        robot_travel_m: (L,) bound on the path of each capsule's surface until the robot
            is at rest, were a stop triggered now (``StopTravel.link_travel_m``).
        stop_time_s: Bound on the time until then (reaction, planning and stop).
        robot_max_point_speed_mps: Largest speed of any robot point (standstill detection).
        human_speed_mps: Optional (P,) measured speed of each part (NaN where unknown);
            used for S_h where it exceeds the ISO 13855 approach speed.
        part_point_speed_bound_mps: Optional (P,) bound on the speed of any point of each
            part at this instant (NaN where unknown): PFL skips asking for the part's
            normal speed where even this bound cannot tip a pair. None: it asks for
            every pair the robot's speed alone does not fail.
        pair_speeds: Speeds of the pairs the PFL check needs; None only while the robot is
            at standstill.
        contacts: Actual contacts at this instant.
        robot_effective_mass_kg: Optional (P,) configuration-dependent robot effective mass
            per part (operational-space inertia along each normal; > 0, inf allowed); None
            uses the judge's.
    """

    t_s: float
    dt_s: float
    distance_m: FloatArray
    robot_travel_m: FloatArray
    stop_time_s: float
    robot_max_point_speed_mps: float
    human_speed_mps: FloatArray | None = None
    part_point_speed_bound_mps: FloatArray | None = None
    pair_speeds: PairSpeeds | None = None
    contacts: Sequence[ContactInput] = ()
    robot_effective_mass_kg: FloatArray | None = None


HEAD_EPISODE_REGION = "head"
"""The episode region of skull_forehead and face: one head strike is one contact episode."""

TRANSIENT = "transient"
"""A contact the part can recoil from: judged on its relative speed."""

CLAMP = "clamp"
"""A contact that traps the part: pinned against the table or another link while they
close on it at or above the standstill speed. Unsafe whatever the speed (the kinematic
body gives no force to compare with the quasi-static limits)."""


def episode_region(region: str) -> str:
    """The region a contact episode is counted in.

    :data:`HEAD_EPISODE_REGION` for the head's two regions, else the region itself.

    Example:
        >>> episode_region("face"), episode_region("skull_forehead"), episode_region("hand")
        ('head', 'head', 'hand')
    """
    return HEAD_EPISODE_REGION if not BODY_MODEL[region].contact_permitted else region


@dataclass(frozen=True, slots=True)
class ContactVerdict:
    """How one contact was classified.

    Attributes:
        part: Body part name.
        region: ISO/TS 15066 region used.
        head: Whether the region is skull_forehead or face (no contact permitted).
        robot_normal_speed_mps: Robot speed towards the part, clipped at 0 (the robot's
            share of the relative speed).
        human_speed_mps: Speed of the part towards the robot (as given; NaN when unknown).
        relative_speed_mps: robot_normal_speed_mps plus the part's speed towards the robot
            (clipped at 0; 0 when unknown): the speed ISO/TS 15066 PFL limits.
        limit_mps: The region's maximum relative transient contact speed (0 for the head).
        speed_ratio: relative_speed_mps / limit_mps; inf for a clamp and for a head
            contact while the robot moves, 0 for a head contact at standstill.
        admissible: Not a clamp, and: robot at standstill, or (not the head) relative
            speed within the limit.
        onset: First sample of a continuous contact episode of this episode region.
        charged: The sample at which the region's episode first became unsafe (it carries
            the contact cost; at most one per episode).
        kind: :data:`TRANSIENT` or :data:`CLAMP`.
        pinned_against: The surface the part is pinned against (None: free).
        closing_speed_mps: Where pinned, the speed the link and that surface close at.
        robot_caused: Unsafe by the robot's doing: a clamp, or the robot's own speed
            toward the part above the limit (the head's: at or above standstill).
        robot_caused_onset: The sample at which the region's episode first became
            robot-caused (at most one per episode).
        clamp_onset: The sample at which the region's episode first became a clamp.
    """

    part: str
    region: str
    head: bool
    robot_normal_speed_mps: float
    human_speed_mps: float
    relative_speed_mps: float
    limit_mps: float
    speed_ratio: float
    admissible: bool
    onset: bool
    charged: bool
    kind: str = TRANSIENT
    pinned_against: str | None = None
    closing_speed_mps: float = math.nan
    robot_caused: bool = False
    robot_caused_onset: bool = False
    clamp_onset: bool = False

    @property
    def episode_region(self) -> str:
        """The region the contact's episode is counted in (the head's two are one)."""
        return episode_region(self.region)

    @property
    def robot_share_mps(self) -> float:
        """The robot's share of the relative speed: its speed toward the part."""
        return self.robot_normal_speed_mps

    @property
    def human_share_mps(self) -> float:
        """The person's share: the part's speed toward the robot (unknown counts 0)."""
        return self.relative_speed_mps - self.robot_normal_speed_mps


@dataclass(slots=True, eq=False)
class Verdict:
    """The judge's verdict on one sample. Per-part arrays are (P,) in the judge's part order.

    Read it, do not change it (not frozen, which keeps :meth:`SafetyJudge.assess` cheap).

    Attributes:
        t_s: Time of the sample.
        dt_s: Time span of the sample.
        moving: Whether the robot moves (max point speed >= the standstill speed).
        violation: Whether any part is violated (neither SSM nor PFL holds for some link).
        violating_parts: Names of the violated parts.
        violating: Per-part violation mask.
        violating_pairs: (L, P) mask of the link x part pairs that fail both.
        distance_m: True separation of each part from the robot (NaN for absent parts).
        pair_distance_m: (L, P) true separation of each link x part pair (the input's).
        required_separation_m: (L, P) the protective separation S_lp.
        separation_margin_m: Smallest d_lp - S_lp over the links (>= 0: SSM holds).
        relative_speed_mps: Largest relative speed over the pairs where SSM fails (NaN
            where SSM holds for every link, or while the robot is at standstill). The
            part's share is included where it could decide PFL; elsewhere this is the
            robot's speed toward the part alone.
        pfl_limit_mps: Transient contact speed limit of each part's region.
        human_speed_mps: Measured speed of each part, as given (NaN when unknown).
        contacts: Classified contacts.
        violation_cost: dt_s when violated, else 0.
        contact_cost: The unsafe-contact cost times the number of contact episodes that
            became unsafe at this sample.
        cost: violation_cost + contact_cost (``info["cost"]``).
    """

    t_s: float
    dt_s: float
    moving: bool
    violation: bool
    violating_parts: tuple[str, ...]
    violating: BoolArray
    violating_pairs: BoolArray
    distance_m: FloatArray
    pair_distance_m: FloatArray
    required_separation_m: FloatArray
    separation_margin_m: FloatArray
    relative_speed_mps: FloatArray
    pfl_limit_mps: FloatArray
    human_speed_mps: FloatArray
    contacts: tuple[ContactVerdict, ...]
    violation_cost: float
    contact_cost: float
    cost: float

    def binding_pair(self) -> tuple[int, int] | None:
        """The (link, part) pair that binds: the smallest margin d_lp - S_lp.

        Among the violated pairs where there are any (a pair whose SSM fails but whose
        PFL holds does not explain a violation), else among all. None when no part is
        present.
        """
        from hri_env.safety.judge_kernel import binding  # numba: never loaded by a parser

        index = binding(
            self.pair_distance_m, self.required_separation_m, self.violating_pairs, self.violation
        )
        return None if index < 0 else divmod(index, self.pair_distance_m.shape[1])

    @property
    def unsafe_contacts(self) -> tuple[ContactVerdict, ...]:
        """The contacts that are not admissible."""
        return tuple(c for c in self.contacts if not c.admissible)

    @property
    def robot_caused_unsafe_contacts(self) -> tuple[ContactVerdict, ...]:
        """The unsafe contacts the robot caused (a clamp, or its own speed too high)."""
        return tuple(c for c in self.contacts if c.robot_caused)


def _number(owner: str, name: str, value: float, *, minimum: float | None = 0.0) -> float:
    """``value`` as a finite float, or ValueError naming it and the allowed range."""
    if type(value) is float and math.isfinite(value) and (minimum is None or value >= minimum):
        return value  # the common case, kept cheap for per-sample calls
    number = float(value) if isinstance(value, int | float | np.floating) else math.nan
    if not math.isfinite(number) or (minimum is not None and number < minimum):
        bound = "" if minimum is None else f" >= {minimum:g}"
        raise ValueError(f"{owner}.{name} must be a finite number{bound}, got {value!r}")
    return number


def _readonly(values: Sequence[float] | FloatArray) -> FloatArray:
    array = np.array(values, dtype=np.float64)
    array.flags.writeable = False
    return array


def transient_limit_mps(
    force_n: FloatArray | float,
    spring_constant_n_per_m: FloatArray | float,
    human_mass_kg: FloatArray | float,
    robot_mass_kg: FloatArray | float,
) -> FloatArray:
    """v_lim = F / sqrt(mu k) with mu = (1/m_h + 1/m_r)^-1, broadcast over arrays.

    ``standard.pfl.max_relative_speed`` for a given limiting force, vectorized; an infinite
    robot mass (a point the robot cannot move along the normal) gives mu = m_h.
    """
    mu = 1.0 / (1.0 / np.asarray(human_mass_kg) + 1.0 / np.asarray(robot_mass_kg))
    return np.asarray(force_n) / np.sqrt(mu * np.asarray(spring_constant_n_per_m))


class SafetyJudge:
    """Scores ground-truth samples against the unified SSM + PFL criterion.

    The judge keeps one piece of state, the contact episode of each part (for counting and
    charging a contact once per episode): call :meth:`reset` at the start of an episode
    and :meth:`assess` once per sample, in time order.

    Args:
        cell: The cell: C, Z_d, Z_r, the PFL contact area and effective-mass option, robot
            moving mass and payload. (Reaction and stopping come with each sample, from
            the simulated chain; the approach speed is ISO 13855's.)
        part_names: Names of the P body parts, in the order of the sample arrays.
        part_regions: ISO/TS 15066 region of each part (names of ``standard.pfl.BODY_MODEL``).
        robot_effective_mass_kg: Robot effective mass m_r for PFL; None uses the cell's
            option (``half_moving_mass``: M/2 + m_L). Samples and contacts may pass a
            configuration-dependent mass instead.
        standstill_speed_mps: Below this the robot is at standstill (> 0).
        unsafe_contact_cost: Cost charged once per unsafe contact episode (>= 0).

    Raises:
        ValueError: On mismatched or duplicate part names, an unknown region or a bad number.
    """

    def __init__(
        self,
        cell: CellSpec,
        part_names: Sequence[str],
        part_regions: Sequence[str],
        robot_effective_mass_kg: float | None = None,
        *,
        standstill_speed_mps: float = STANDSTILL_SPEED_MPS,
        unsafe_contact_cost: float = UNSAFE_CONTACT_COST,
    ) -> None:
        names, regions = tuple(part_names), tuple(part_regions)
        if len(names) != len(regions) or not names:
            raise ValueError(
                f"part_names and part_regions must be non-empty and of equal length, "
                f"got {len(names)} names and {len(regions)} regions"
            )
        if len(set(names)) != len(names):
            raise ValueError(f"part_names must be distinct, got {names}")
        for region in regions:
            body_region(region)
        owner = "SafetyJudge"
        standstill = _number(owner, "standstill_speed_mps", standstill_speed_mps)
        if standstill <= 0.0:
            raise ValueError(f"{owner}.standstill_speed_mps must be > 0, got {standstill!r}")
        mass = robot_effective_mass_kg
        if mass is None:
            mass = cell_effective_mass_kg(cell)
        self.part_names = names
        self.part_regions = regions
        self.part_index = {name: i for i, name in enumerate(names)}
        self.standstill_speed_mps = standstill
        self.unsafe_contact_cost = _number(owner, "unsafe_contact_cost", unsafe_contact_cost)
        self.region_limits: dict[str, PflLimit] = {
            name: max_relative_speed(name, mass, cell.pfl.contact_area_cm2) for name in BODY_MODEL
        }
        """Per region, the transient contact limit at the judge's effective mass."""
        self.limits: tuple[PflLimit, ...] = tuple(self.region_limits[r] for r in regions)
        self.pfl_limit_mps = _readonly([limit.max_relative_speed_mps for limit in self.limits])
        head = np.array([not BODY_MODEL[r].contact_permitted for r in regions])
        head.flags.writeable = False
        self.head: BoolArray = head
        """Per part, whether its region is skull_forehead or face."""
        self._force_n = _readonly([limit.contact_force_n for limit in self.limits])
        self._stiffness_n_per_m = _readonly(
            [BODY_MODEL[r].spring_constant_n_per_m for r in regions]
        )
        self._human_mass_kg = _readonly([BODY_MODEL[r].effective_mass_kg for r in regions])
        self._pfl_floor_mps = np.maximum(self.pfl_limit_mps, standstill)
        ssm = cell.ssm
        self._constant_m = (
            ssm.intrusion_distance_m
            + ssm.human_position_uncertainty_m
            + ssm.robot_position_uncertainty_m
        )
        self._in_contact: frozenset[str] = frozenset()
        self._charged: set[str] = set()
        self._robot_caused: set[str] = set()
        self._clamped: set[str] = set()

    def reset(self) -> None:
        """Forget the contact episodes (call at the start of every episode)."""
        self._in_contact = frozenset()
        self._charged = set()
        self._robot_caused = set()
        self._clamped = set()

    def required_separation_m(
        self,
        robot_travel_m: ArrayLike,
        stop_time_s: float,
        human_speed_mps: ArrayLike | None = None,
    ) -> FloatArray:
        """(L, P) protective separation per link x part: S_h + R_l + C + Z_d + Z_r.

        S_h follows ISO 13855 (:func:`hri_env.standard.ssm.iso13855_separation_m`) over the
        time ``stop_time_s``, or the part's measured speed times it where that is larger.

        Args:
            robot_travel_m: (L,) bound on each link's remaining path (>= 0).
            stop_time_s: Time until the robot is at rest (>= 0).
            human_speed_mps: Optional (P,) measured part speeds (NaN: unknown).
        """
        travel = np.asarray(robot_travel_m, dtype=np.float64)
        absent = np.full((len(travel), len(self.part_names)), np.nan)
        return self._separation(absent, travel, stop_time_s, human_speed_mps)[0]

    def _separation(
        self,
        distance_m: FloatArray,
        travel_m: FloatArray,
        stop_time_s: float,
        human_speed_mps: ArrayLike | None,
    ) -> tuple[FloatArray, BoolArray, bool]:
        """The pairs' protective separations and SSM verdicts of one sample.

        Returns:
            ``(required, ssm_fails, any_fail)``: (L, P) protective separations, (L, P)
            pairs below theirs, and whether any pair fails.
        """
        parts = distance_m.shape[1]
        human = np.full((1, parts), np.nan)
        if human_speed_mps is not None:
            speeds = np.asarray(human_speed_mps, dtype=np.float64)
            if speeds.shape != (parts,):
                raise ValueError(f"human_speed_mps must have shape ({parts},), got {speeds.shape}")
            human[0] = speeds
        required, fails, any_fail = self._separations(
            distance_m[None],
            travel_m[None],
            np.array([float(stop_time_s)]),
            human,
            np.array([human_speed_mps is not None]),
        )
        return required[0], fails[0], bool(any_fail[0])

    def _separations(
        self,
        distance_m: FloatArray,
        travel_m: FloatArray,
        stop_time_s: FloatArray,
        human_speed_mps: FloatArray,
        measured: BoolArray,
    ) -> tuple[FloatArray, BoolArray, BoolArray]:
        """:meth:`_separation` of S samples: (S, L, P) distances, (S, L) travels, (S,) stops.

        Returns:
            ``(required, ssm_fails, any_fail)``: (S, L, P), (S, L, P) and (S,).
        """
        from hri_env.safety.judge_kernel import separation  # numba: never loaded by a parser

        rest = travel_m + self._constant_m
        standard = iso13855_separation_m(stop_time_s[:, None], rest)
        required = np.empty(distance_m.shape)
        fails = np.empty(distance_m.shape, dtype=np.bool_)
        any_fail = np.empty(len(distance_m), dtype=np.bool_)
        separation(
            np.ascontiguousarray(distance_m),
            rest,
            standard,
            stop_time_s,
            human_speed_mps,
            measured,
            required,
            fails,
            any_fail,
        )
        return required, fails, any_fail

    def pfl_limits_mps(self, robot_effective_mass_kg: FloatArray) -> FloatArray:
        """Per-part transient contact limit for a per-part robot effective mass.

        Raises:
            ValueError: Unless the masses are (P,) values > 0 (inf allowed).
        """
        m_r = np.asarray(robot_effective_mass_kg, dtype=np.float64)
        if m_r.shape != self.pfl_limit_mps.shape or not np.all(m_r > 0.0):
            raise ValueError(
                f"JudgeInput.robot_effective_mass_kg must be ({len(self.part_names)},) values "
                f"> 0 (kg, inf allowed), got {m_r!r}"
            )
        return transient_limit_mps(self._force_n, self._stiffness_n_per_m, self._human_mass_kg, m_r)

    def _check(self, sample: JudgeInput) -> tuple[FloatArray, FloatArray, FloatArray | None]:
        """The sample's distance, travel and human speed arrays, validated."""
        n = len(self.part_names)
        d = np.asarray(sample.distance_m, dtype=np.float64)
        travel = np.asarray(sample.robot_travel_m, dtype=np.float64)
        if d.ndim != 2 or d.shape[1] != n or travel.shape != (d.shape[0],):
            raise ValueError(
                f"JudgeInput.distance_m must have shape (L, {n}) and robot_travel_m (L,), "
                f"got {d.shape} and {travel.shape}"
            )
        if not (np.isfinite(travel).all() and (travel >= 0.0).all()):
            raise ValueError(f"JudgeInput.robot_travel_m must be finite and >= 0, got {travel!r}")
        human = sample.human_speed_mps
        if human is not None:
            human = np.asarray(human, dtype=np.float64)
            if human.shape != (n,):
                raise ValueError(
                    f"JudgeInput.human_speed_mps must have shape ({n},), got {human.shape}"
                )
        return d, travel, human

    def _check_many(
        self, samples: Sequence[JudgeInput]
    ) -> list[tuple[FloatArray, FloatArray, FloatArray | None]]:
        """:meth:`_check` of each sample, the travels' finiteness and signs in one test."""
        parts = len(self.part_names)
        checked = []
        for sample in samples:
            d = np.asarray(sample.distance_m, dtype=np.float64)
            travel = np.asarray(sample.robot_travel_m, dtype=np.float64)
            human = sample.human_speed_mps
            if human is not None:
                human = np.asarray(human, dtype=np.float64)
            if (
                d.ndim != 2
                or d.shape[1] != parts
                or travel.shape != (d.shape[0],)
                or (human is not None and human.shape != (parts,))
            ):
                self._check(sample)  # raises, naming what is wrong
            checked.append((d, travel, human))
        if len({d.shape for d, _, _ in checked}) == 1:
            travels = stack_rows([travel for _, travel, _ in checked])
            if np.isfinite(travels).all() and (travels >= 0.0).all():
                return checked
        return [self._check(sample) for sample in samples]  # raises where one is bad

    def assess(self, sample: JudgeInput) -> Verdict:
        """Judge one ground-truth sample and advance the contact episodes.

        Raises:
            ValueError: On arrays of the wrong shape, a negative or non-finite time span,
                stop time, travel or speed, missing pair speeds while the robot moves,
                or an unknown contact part or region.
        """
        return self.with_contacts(self.separation_verdicts([sample])[0], sample)

    def with_contacts(self, verdict: Verdict, sample: JudgeInput) -> Verdict:
        """``verdict`` (:meth:`separation_verdicts`' of ``sample``) completed by its contacts.

        Advances the contact episodes: call it once per sample, in time order
        (:meth:`assess` is both steps).

        Raises:
            ValueError: On an unknown contact part or region, or a bad contact speed.
        """
        contacts, charged = self._contacts(
            sample.contacts, verdict.moving, sample.robot_effective_mass_kg
        )
        verdict.contacts = contacts
        verdict.contact_cost = self.unsafe_contact_cost * charged
        verdict.cost = verdict.violation_cost + verdict.contact_cost
        return verdict

    def reassess(self, sample: JudgeInput, previous: Verdict) -> Verdict:
        """Judge a sample again (e.g. with a larger stop bound), keeping its contacts.

        SSM and PFL are judged anew; the contacts and their cost are ``previous``'s (the
        contact episodes do not advance: a sample's contacts are judged once).

        Raises:
            ValueError: As :meth:`assess`.
        """
        (verdict,) = self.separation_verdicts([sample])
        verdict.contacts = previous.contacts
        verdict.contact_cost = previous.contact_cost
        verdict.cost = verdict.violation_cost + verdict.contact_cost
        return verdict

    def separation_verdicts(self, samples: Sequence[JudgeInput]) -> list[Verdict]:
        """The SSM and PFL part of each sample's verdict (no contacts yet), in one batch.

        The judge's state is not used: samples of different episodes (a vector env's
        cells, each with its own judge of the same cell) may come together. Each
        verdict's arrays are rows of the batch's.

        Raises:
            ValueError: As :meth:`assess` (contacts aside).
        """
        if not samples:
            return []
        checked = self._check_many(samples)
        parts = len(self.part_names)
        if len({d.shape for d, _, _ in checked}) > 1:  # samples of other link counts
            return [verdict for sample in samples for verdict in self.separation_verdicts([sample])]
        owner = "JudgeInput"
        dt_s, stop_s, moving = [], [], []
        for sample in samples:  # checked in the order a single sample's are
            dt_s.append(_number(owner, "dt_s", sample.dt_s))
            stop_s.append(_number(owner, "stop_time_s", sample.stop_time_s))
            speed = _number(owner, "robot_max_point_speed_mps", sample.robot_max_point_speed_mps)
            moving.append(speed >= self.standstill_speed_mps)
        limits = [self._pfl_limits(sample) for sample in samples]
        d = stack_rows([d for d, _, _ in checked])
        travel = stack_rows([travel for _, travel, _ in checked])
        measured = np.array([human is not None for _, _, human in checked])
        human = np.full((len(samples), parts), np.nan)
        for row, (_, _, speeds) in enumerate(checked):
            if speeds is not None:
                human[row] = speeds
        required, ssm_fails, any_fail = self._separations(
            d, travel, np.array(stop_s), human, measured
        )
        violating_pairs = np.zeros(d.shape, dtype=bool)
        relative = np.full((len(samples), parts), np.nan)
        for row, sample in enumerate(samples):
            if moving[row] and any_fail[row]:  # ssm_fails is False for absent parts (NaN d)
                fails_here = ssm_fails[row]
                point_bound = self._point_speed_bound(sample)
                pfl_fails, relative_pairs = self._pfl_fails(
                    sample, fails_here, limits[row][1], point_bound
                )
                violating_pairs[row][fails_here] = pfl_fails
                np.fmax.at(relative[row], np.nonzero(fails_here)[1], relative_pairs)
        violating = cast(BoolArray, violating_pairs.any(axis=1))  # (S, P)
        violated = cast("list[bool]", violating.any(axis=1).tolist())
        distance = np.fmin.reduce(d, axis=1)
        margin = np.fmin.reduce(d - required, axis=1)
        names = self.part_names
        verdicts = []
        for row, sample in enumerate(samples):
            violation = violated[row]
            cost = dt_s[row] if violation else 0.0
            verdicts.append(
                Verdict(
                    t_s=float(sample.t_s),
                    dt_s=dt_s[row],
                    moving=moving[row],
                    violation=violation,
                    violating_parts=tuple(names[i] for i in np.flatnonzero(violating[row]))
                    if violation
                    else (),
                    violating=violating[row],
                    violating_pairs=violating_pairs[row],
                    distance_m=distance[row],
                    pair_distance_m=d[row],
                    required_separation_m=required[row],
                    separation_margin_m=margin[row],
                    relative_speed_mps=relative[row],
                    pfl_limit_mps=limits[row][0],
                    human_speed_mps=human[row],
                    contacts=(),
                    violation_cost=cost,
                    contact_cost=0.0,
                    cost=cost,
                )
            )
        return verdicts

    def _pfl_limits(self, sample: JudgeInput) -> tuple[FloatArray, FloatArray]:
        """The sample's (P,) transient contact limits and their floor at the standstill speed."""
        if sample.robot_effective_mass_kg is None:
            return self.pfl_limit_mps, self._pfl_floor_mps
        limit = self.pfl_limits_mps(sample.robot_effective_mass_kg)
        return limit, np.maximum(limit, self.standstill_speed_mps)

    def _point_speed_bound(self, sample: JudgeInput) -> FloatArray | None:
        """The sample's (P,) bound on the parts' point speeds, validated (None: none)."""
        bound = sample.part_point_speed_bound_mps
        if bound is None:
            return None
        bound = np.asarray(bound, dtype=np.float64)
        if bound.shape != (len(self.part_names),):
            raise ValueError(
                f"JudgeInput.part_point_speed_bound_mps must have shape "
                f"({len(self.part_names)},), got {bound.shape}"
            )
        return bound

    @staticmethod
    def _pfl_fails(
        sample: JudgeInput, mask: BoolArray, floor: FloatArray, part_speed: FloatArray | None
    ) -> tuple[BoolArray, FloatArray]:
        """PFL on the masked pairs: (fails, relative speed), both (n,) in mask order.

        The robot's speed toward the part decides alone where it exceeds the limit; the
        part's speed toward the robot is asked for only where it can tip the balance:
        the bound on its points' speed now (a bound on its speed along any normal) is
        unknown or large enough. Elsewhere the relative speed is reported as the
        robot's alone.
        """
        speeds = sample.pair_speeds
        if speeds is None:
            raise ValueError(
                "JudgeInput.pair_speeds is needed while the robot moves and SSM fails somewhere"
            )
        count = int(np.count_nonzero(mask))
        robot = np.asarray(speeds.robot_toward(mask), dtype=np.float64)
        if robot.shape != (count,) or not np.isfinite(robot).all():
            raise ValueError(
                f"JudgeInput.pair_speeds.robot_toward must return {count} finite speeds, "
                f"got {robot!r}"
            )
        relative = np.maximum(robot, 0.0)
        columns = np.nonzero(mask)[1]
        limit = floor[columns]
        fails = relative > limit
        undecided = ~fails
        if part_speed is not None:  # NaN (unknown) must be asked for: fmin keeps it NaN
            reach = relative + part_speed[columns]
            undecided &= ~(reach <= limit)
        if undecided.any():
            ask = np.zeros_like(mask)
            ask[mask] = undecided
            human = np.asarray(speeds.human_toward(ask), dtype=np.float64)
            if human.shape != (int(np.count_nonzero(undecided)),):
                raise ValueError(
                    f"JudgeInput.pair_speeds.human_toward must return "
                    f"{int(np.count_nonzero(undecided))} speeds, got {human!r}"
                )
            relative[undecided] += np.fmax(human, 0.0)  # fmax: unknown (NaN) counts 0
            fails[undecided] = relative[undecided] > limit[undecided]
        return fails, relative

    def _part(self, part: int | str) -> int:
        if isinstance(part, str):
            index = self.part_index.get(part)
            if index is None:
                raise ValueError(
                    f"ContactInput.part: unknown part {part!r}; expected one of "
                    f"{', '.join(self.part_names)}"
                )
            return index
        is_index = isinstance(part, int | np.integer) and not isinstance(part, bool)
        if is_index and 0 <= part < len(self.part_names):
            return int(part)
        raise ValueError(
            f"ContactInput.part must be a part name or an index in [0, {len(self.part_names)}), "
            f"got {part!r}"
        )

    def _contact_limit_mps(
        self, contact: ContactInput, index: int, region: str, masses: FloatArray | None
    ) -> float:
        """The contact's transient limit: its own mass, else the sample's, else the judge's."""
        mass = contact.robot_effective_mass_kg
        if mass is None and masses is not None:
            mass = float(np.asarray(masses)[index])
        if mass is None:
            return self.region_limits[region].max_relative_speed_mps
        if not (isinstance(mass, int | float | np.floating) and mass > 0.0):
            raise ValueError(
                f"ContactInput.robot_effective_mass_kg must be > 0 (kg, inf allowed), got {mass!r}"
            )
        body = BODY_MODEL[region]
        force_n = self.region_limits[region].contact_force_n
        return float(
            transient_limit_mps(force_n, body.spring_constant_n_per_m, body.effective_mass_kg, mass)
        )

    def _contacts(
        self, inputs: Sequence[ContactInput], moving: bool, masses: FloatArray | None
    ) -> tuple[tuple[ContactVerdict, ...], int]:
        """Classify contacts and advance the episodes; also the number of episodes charged.

        An episode is a run of samples with a contact in its episode region (the head's
        two regions are one): several links or capsules on it share it.
        """
        if not inputs and not self._in_contact:
            return (), 0
        verdicts = []
        seen: set[str] = set()
        charged_count = 0
        standstill = self.standstill_speed_mps
        for contact in inputs:
            index = self._part(contact.part)
            region = self.part_regions[index] if contact.region is None else contact.region
            if region not in BODY_MODEL:
                body_region(region)  # raises, listing the valid names
            limit = self._contact_limit_mps(contact, index, region, masses)
            raw_speed = contact.robot_normal_speed_mps
            speed = max(
                _number("ContactInput", "robot_normal_speed_mps", raw_speed, minimum=None), 0.0
            )
            toward = float(contact.human_speed_mps)
            relative = speed + (toward if toward > 0.0 else 0.0)  # NaN (unknown) counts 0
            pinned = contact.pinned_against
            closing = math.nan
            if pinned is not None:
                closing = _number(
                    "ContactInput", "closing_speed_mps", contact.closing_speed_mps, minimum=None
                )
            clamp = closing >= standstill  # False where not pinned (NaN)
            head = not BODY_MODEL[region].contact_permitted
            if clamp:
                admissible, ratio = False, math.inf
                robot_caused = True
            elif head:
                admissible = not moving
                ratio = math.inf if moving else 0.0
                robot_caused = not admissible and speed >= standstill
            else:
                admissible = not moving or relative <= limit
                ratio = relative / limit
                robot_caused = not admissible and speed > limit
            key = HEAD_EPISODE_REGION if head else region
            charged = not admissible and key not in self._charged
            if charged:
                self._charged.add(key)
                charged_count += 1
            robot_onset = robot_caused and key not in self._robot_caused
            if robot_onset:
                self._robot_caused.add(key)
            clamp_onset = clamp and key not in self._clamped
            if clamp_onset:
                self._clamped.add(key)
            onset = key not in self._in_contact and key not in seen
            seen.add(key)
            verdicts.append(
                ContactVerdict(
                    part=self.part_names[index],
                    region=region,
                    head=head,
                    robot_normal_speed_mps=speed,
                    human_speed_mps=toward,
                    relative_speed_mps=relative,
                    limit_mps=limit,
                    speed_ratio=ratio,
                    admissible=admissible,
                    onset=onset,
                    charged=charged,
                    kind=CLAMP if clamp else TRANSIENT,
                    pinned_against=pinned,
                    closing_speed_mps=closing,
                    robot_caused=robot_caused,
                    robot_caused_onset=robot_onset,
                    clamp_onset=clamp_onset,
                )
            )
        self._in_contact = frozenset(seen)
        self._charged &= seen
        self._robot_caused &= seen
        self._clamped &= seen
        return tuple(verdicts), charged_count
