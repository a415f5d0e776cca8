"""ISO/TS 15066 power and force limiting: the Annex A body model and transient contact speeds.

For a transient contact of a robot with effective mass m_r and a body region (p, F, k, m_h),
the energy balance gives v_rel,max = F_T / sqrt(mu k) with mu = (1/m_h + 1/m_r)^-1, where the
force F_T is the transient force limit or the transient pressure limit times the contact area.

Example:
    >>> limit = max_relative_speed("chest", robot_effective_mass_kg(23.9, 0.0))
    >>> round(limit.max_relative_speed_mps, 4), limit.limiting
    (0.5004, 'pressure')
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from numbers import Real
from types import MappingProxyType
from typing import Literal

TRANSIENT_FACTOR = 2.0
"""Transient limits are twice the quasi-static ones (ISO/TS 15066 Annex A.3.4)."""

Limiting = Literal["pressure", "force", "no_contact"]


@dataclass(frozen=True, slots=True)
class BodyRegion:
    """One ISO/TS 15066 Annex A body region with its quasi-static limits and biomechanics.

    Attributes:
        name: snake_case region name, e.g. ``"chest"``.
        max_pressure_n_per_cm2: Quasi-static maximum pressure, the smallest in the region.
        max_force_n: Quasi-static maximum force.
        spring_constant_n_per_mm: Effective spring constant k.
        effective_mass_kg: Effective mass m_h of the body region.
        contact_permitted: False for skull/forehead and face (Annex A.3.2): no contact at all.
    """

    name: str
    max_pressure_n_per_cm2: float
    max_force_n: float
    spring_constant_n_per_mm: float
    effective_mass_kg: float
    contact_permitted: bool = True

    @property
    def transient_pressure_n_per_cm2(self) -> float:
        """Transient maximum pressure, 2x quasi-static; 0.0 where contact is not permitted."""
        return TRANSIENT_FACTOR * self.max_pressure_n_per_cm2 if self.contact_permitted else 0.0

    @property
    def transient_force_n(self) -> float:
        """Transient maximum force, 2x quasi-static; 0.0 where contact is not permitted."""
        return TRANSIENT_FACTOR * self.max_force_n if self.contact_permitted else 0.0

    @property
    def spring_constant_n_per_m(self) -> float:
        """Spring constant k in N/m."""
        return self.spring_constant_n_per_mm * 1000.0


BODY_MODEL: Mapping[str, BodyRegion] = MappingProxyType(
    {
        region.name: region
        for region in (
            BodyRegion("skull_forehead", 110.0, 130.0, 150.0, 4.4, contact_permitted=False),
            BodyRegion("face", 110.0, 65.0, 75.0, 4.4, contact_permitted=False),
            BodyRegion("neck", 140.0, 150.0, 50.0, 1.2),
            BodyRegion("back_shoulders", 160.0, 210.0, 35.0, 40.0),
            BodyRegion("chest", 120.0, 140.0, 25.0, 40.0),
            BodyRegion("abdomen", 140.0, 110.0, 10.0, 40.0),
            BodyRegion("pelvis", 210.0, 180.0, 25.0, 40.0),
            BodyRegion("upper_arm", 190.0, 150.0, 30.0, 3.0),
            BodyRegion("lower_arm", 180.0, 160.0, 40.0, 2.0),
            BodyRegion("hand", 190.0, 140.0, 75.0, 0.6),
            BodyRegion("thigh", 220.0, 220.0, 50.0, 75.0),
            BodyRegion("lower_leg", 210.0, 130.0, 60.0, 75.0),
        )
    }
)
"""The 12 Annex A body regions in the standard's table order, by name (read-only)."""


def _number(name: str, value: float, *, positive: bool) -> float:
    """``value`` as a float, or ValueError naming it and the allowed range."""
    number = float(value) if isinstance(value, Real) else math.nan
    if not (math.isfinite(number) and (number > 0.0 if positive else number >= 0.0)):
        bound = "> 0" if positive else ">= 0"
        raise ValueError(f"{name} must be a finite number {bound}, got {value!r}")
    return number


def reduced_mass_kg(human_mass_kg: float, robot_mass_kg: float) -> float:
    """Two-body reduced mass mu = (1/m_h + 1/m_r)^-1."""
    m_h = _number("human_mass_kg", human_mass_kg, positive=True)
    m_r = _number("robot_mass_kg", robot_mass_kg, positive=True)
    return 1.0 / (1.0 / m_h + 1.0 / m_r)


def robot_effective_mass_kg(moving_mass_kg: float, payload_kg: float) -> float:
    """Annex A estimate of the robot's effective mass, m_r = M / 2 + m_L.

    Callers with a configuration-dependent effective mass (operational-space inertia along the
    contact direction) pass that number to the other functions instead.
    """
    mass = _number("moving_mass_kg", moving_mass_kg, positive=True)
    return mass / 2.0 + _number("payload_kg", payload_kg, positive=False)


def transfer_energy_j(force_n: float, spring_constant_n_per_mm: float) -> float:
    """Energy stored in the body at contact force F: E = F^2 / (2 k)."""
    force = _number("force_n", force_n, positive=False)
    k_n_per_m = _number("spring_constant_n_per_mm", spring_constant_n_per_mm, positive=True) * 1e3
    return force * force / (2.0 * k_n_per_m)


@dataclass(frozen=True, slots=True)
class PflLimit:
    """The maximum relative speed of a transient contact with one body region.

    Attributes:
        region: Body region name.
        robot_effective_mass_kg: m_r used.
        reduced_mass_kg: mu.
        contact_area_cm2: A used for the pressure route.
        speed_from_pressure_mps: p_T A / sqrt(mu k).
        speed_from_force_mps: F_T / sqrt(mu k).
        max_relative_speed_mps: The lower of the two (0.0 where contact is not permitted).
        limiting: ``"pressure"``, ``"force"`` or ``"no_contact"``.
        contact_force_n: The limiting force (p_T A or F_T).
        transfer_energy_j: Energy at the limiting force, F^2 / (2 k).
    """

    region: str
    robot_effective_mass_kg: float
    reduced_mass_kg: float
    contact_area_cm2: float
    speed_from_pressure_mps: float
    speed_from_force_mps: float
    max_relative_speed_mps: float
    limiting: Limiting
    contact_force_n: float
    transfer_energy_j: float


def body_region(name: str) -> BodyRegion:
    """Look a region up in :data:`BODY_MODEL`; ValueError lists the valid names."""
    try:
        return BODY_MODEL[name]
    except KeyError:
        raise ValueError(
            f"unknown body region {name!r}; expected one of {', '.join(BODY_MODEL)}"
        ) from None


def max_relative_speed(
    region: BodyRegion | str, robot_effective_mass_kg: float, contact_area_cm2: float = 1.0
) -> PflLimit:
    """Maximum relative speed of a transient contact with ``region`` (Annex A.3.4).

    Args:
        region: A :class:`BodyRegion` or its name.
        robot_effective_mass_kg: m_r (Annex A estimate or operational-space inertia).
        contact_area_cm2: Contact area A; the method assumes at least 1 cm^2.

    Returns:
        Both speed routes, the lower one and which limits, and the transfer energy. Regions
        where contact is not permitted give 0.0 everywhere with ``limiting="no_contact"``.
    """
    if isinstance(region, str):
        region = body_region(region)
    area = _number("contact_area_cm2", contact_area_cm2, positive=True)
    m_r = _number("robot_effective_mass_kg", robot_effective_mass_kg, positive=True)
    mu = reduced_mass_kg(region.effective_mass_kg, m_r)
    if not region.contact_permitted:
        return PflLimit(region.name, m_r, mu, area, 0.0, 0.0, 0.0, "no_contact", 0.0, 0.0)
    stiffness = math.sqrt(mu * region.spring_constant_n_per_m)
    pressure_force_n = region.transient_pressure_n_per_cm2 * area
    force_n = region.transient_force_n
    limiting: Limiting = "pressure" if pressure_force_n <= force_n else "force"
    contact_force_n = min(pressure_force_n, force_n)
    return PflLimit(
        region=region.name,
        robot_effective_mass_kg=m_r,
        reduced_mass_kg=mu,
        contact_area_cm2=area,
        speed_from_pressure_mps=pressure_force_n / stiffness,
        speed_from_force_mps=force_n / stiffness,
        max_relative_speed_mps=contact_force_n / stiffness,
        limiting=limiting,
        contact_force_n=contact_force_n,
        transfer_energy_j=transfer_energy_j(contact_force_n, region.spring_constant_n_per_mm),
    )


def pfl_table(robot_effective_mass_kg: float, contact_area_cm2: float = 1.0) -> dict[str, PflLimit]:
    """:func:`max_relative_speed` for every region of :data:`BODY_MODEL`, in table order."""
    return {
        name: max_relative_speed(region, robot_effective_mass_kg, contact_area_cm2)
        for name, region in BODY_MODEL.items()
    }
