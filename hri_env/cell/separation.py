"""The cell's three stage separation distances, from its inputs or its measured stops.

- ``stop_from_full`` (S_p): always computed (:func:`~hri_env.standard.ssm.protective_separation`).
- ``full_to_reduced`` and ``reduced_to_stop``: stated in the cell file unless the
  cell holds ``[stopping_measured]`` data (then all three are computed with the measured
  stopping model) or a ``stopping_time_reduced_s`` (then ``reduced_to_stop`` is computed).

Policies combine them into :data:`STAGES`: ``stop_from_full`` (S_p),
``full_to_reduced_plus_stop`` (slow down, then stop) and ``reduced_to_stop``.
"""

from __future__ import annotations

from dataclasses import dataclass

from hri_env.cell.spec import CellSpec, StopMeasurement
from hri_env.standard.ssm import (
    SeparationInputs,
    SeparationTerms,
    StoppingModel,
    protective_separation,
)

STAGES: tuple[str, ...] = ("stop_from_full", "full_to_reduced_plus_stop", "reduced_to_stop")
"""Separation distances a policy rule can use (the S of S_kp = h_i + S + r_j)."""

SOURCES: tuple[str, ...] = ("computed", "stated", "measured")
"""Where a stage distance comes from."""


@dataclass(frozen=True)
class StageDistance:
    """One stage's separation distance.

    Attributes:
        name: ``stop_from_full``, ``full_to_reduced`` or ``reduced_to_stop``.
        source: ``computed`` (from the cell's inputs), ``stated`` (given in the cell
            file) or ``measured`` (from ``[stopping_measured]``).
        total_m: The distance the policies use (rounded to cm when the cell rounds).
        unrounded_total_m: The distance before any rounding (the stated value when stated).
        terms: The six terms as used (rounded when the cell rounds); None when stated.
        unrounded_terms: The same terms without rounding; None when stated.
    """

    name: str
    source: str
    total_m: float
    unrounded_total_m: float
    terms: SeparationTerms | None = None
    unrounded_terms: SeparationTerms | None = None


@dataclass(frozen=True)
class StageDistances:
    """The three stage distances of a cell.

    Attributes:
        stop_from_full: S_p, stopping from full speed.
        full_to_reduced: Slowing from full to reduced speed.
        reduced_to_stop: Stopping from reduced speed.
    """

    stop_from_full: StageDistance
    full_to_reduced: StageDistance
    reduced_to_stop: StageDistance

    def stage_m(self, stage: str) -> float:
        """The separation S of a policy stage (a name in :data:`STAGES`).

        Raises:
            ValueError: on an unknown stage name.
        """
        if stage == "stop_from_full":
            return self.stop_from_full.total_m
        if stage == "full_to_reduced_plus_stop":
            return self.full_to_reduced.total_m + self.reduced_to_stop.total_m
        if stage == "reduced_to_stop":
            return self.reduced_to_stop.total_m
        raise ValueError(f"unknown stage '{stage}'; available: {', '.join(STAGES)}")


def _computed(
    cell: CellSpec,
    name: str,
    robot_speed_mps: float,
    *,
    stopping_time_s: float | None = None,
    measured: StopMeasurement | None = None,
) -> StageDistance:
    """A computed stage: from a stopping time (cell's model) or a measured stop."""
    ssm = cell.ssm
    inputs = SeparationInputs(
        human_speed_mps=cell.human.speed_mps,
        robot_speed_mps=robot_speed_mps,
        reaction_time_s=cell.timing.reaction_time_s,
        stopping_time_s=stopping_time_s if measured is None else measured.time_s,
        stopping_model=StoppingModel.MEASURED if measured else ssm.stopping_model,
        deceleration_mps2=ssm.deceleration_mps2,
        stopping_distance_m=None if measured is None else measured.distance_m,
        intrusion_distance_m=ssm.intrusion_distance_m,
        human_position_uncertainty_m=ssm.human_position_uncertainty_m,
        robot_position_uncertainty_m=ssm.robot_position_uncertainty_m,
    )
    terms = protective_separation(inputs, round_to_cm=ssm.round_to_cm)
    unrounded = protective_separation(inputs)
    return StageDistance(
        name=name,
        source="computed" if measured is None else "measured",
        total_m=terms.total_m,
        unrounded_total_m=unrounded.total_m,
        terms=terms,
        unrounded_terms=unrounded,
    )


def _stated(name: str, distance_m: float) -> StageDistance:
    return StageDistance(
        name=name, source="stated", total_m=distance_m, unrounded_total_m=distance_m
    )


def stage_distances(cell: CellSpec) -> StageDistances:
    """Compute (or take as stated) the cell's three stage distances.

    Example:
        >>> from hri_env.cell import load_cell
        >>> stages = stage_distances(load_cell())
        >>> stop = stages.stop_from_full
        >>> round(stop.total_m, 4), round(stop.unrounded_total_m, 4)
        (1.17, 1.1631)
    """
    robot, ssm, measured = cell.robot, cell.ssm, cell.stopping_measured
    if measured is not None:
        return StageDistances(
            *(
                _computed(cell, name, speed, measured=measured.transition(name))
                for name, speed in (
                    ("stop_from_full", robot.full_speed_mps),
                    ("full_to_reduced", robot.full_speed_mps),
                    ("reduced_to_stop", robot.reduced_speed_mps),
                )
            )
        )
    if ssm.reduced_to_stop_m is not None:
        reduced_to_stop = _stated("reduced_to_stop", ssm.reduced_to_stop_m)
    else:
        reduced_to_stop = _computed(
            cell,
            "reduced_to_stop",
            robot.reduced_speed_mps,
            stopping_time_s=ssm.stopping_time_reduced_s,
        )
    return StageDistances(
        stop_from_full=_computed(
            cell, "stop_from_full", robot.full_speed_mps, stopping_time_s=ssm.stopping_time_full_s
        ),
        full_to_reduced=_stated("full_to_reduced", ssm.full_to_reduced_m),
        reduced_to_stop=reduced_to_stop,
    )
