"""The static description of a cell, loaded from TOML (layer L2).

- :mod:`~hri_env.cell.spec`: the :class:`CellSpec` dataclass tree.
- :mod:`~hri_env.cell.loader`: :func:`load_cell` with validation, :data:`DEFAULT_CELL_PATH`.
- :mod:`~hri_env.cell.separation`: the stage separation distances (:func:`stage_distances`).
- :mod:`~hri_env.cell.measured`: :func:`write_measured_stopping` for measured stops.

Example:
    >>> cell = load_cell()
    >>> cell.robot.reduced_speed_mps, cell.human.group("head")[0]
    (0.42, 'nose')
"""

from hri_env.cell.loader import DEFAULT_CELL_PATH, load_cell
from hri_env.cell.measured import write_measured_stopping
from hri_env.cell.separation import STAGES, StageDistance, StageDistances, stage_distances
from hri_env.cell.spec import (
    TRANSITIONS,
    CellSpec,
    HumanSpec,
    LayoutSpec,
    MeasuredStopping,
    RobotSpec,
    StopMeasurement,
)

__all__ = [
    "DEFAULT_CELL_PATH",
    "STAGES",
    "TRANSITIONS",
    "CellSpec",
    "HumanSpec",
    "LayoutSpec",
    "MeasuredStopping",
    "RobotSpec",
    "StageDistance",
    "StageDistances",
    "StopMeasurement",
    "load_cell",
    "stage_distances",
    "write_measured_stopping",
]
