"""The cell's power and force limiting numbers: robot effective mass and per-region limits."""

from __future__ import annotations

from hri_env.cell.spec import CellSpec
from hri_env.standard.pfl import PflLimit, pfl_table, robot_effective_mass_kg


def effective_mass_kg(cell: CellSpec) -> float:
    """Robot effective mass m_r as the cell's ``pfl.effective_mass`` says.

    ``half_moving_mass`` (the only model so far) is the Annex A estimate M/2 + m_L; a
    configuration-dependent mass would come from the robot model, not from the cell.
    """
    return robot_effective_mass_kg(cell.robot.moving_mass_kg, cell.robot.payload_kg)


def pfl_limits(cell: CellSpec) -> dict[str, PflLimit]:
    """Maximum relative transient contact speed per Annex A body region, in table order.

    Example:
        >>> from hri_env.cell import load_cell
        >>> limits = pfl_limits(load_cell())
        >>> round(limits["chest"].max_relative_speed_mps, 4) >= load_cell().robot.reduced_speed_mps
        True
    """
    return pfl_table(effective_mass_kg(cell), cell.pfl.contact_area_cm2)
