"""A cell's stated stopping figures against what the executor does on the cell.

The separation thresholds rest on the cell file's stopping figures: the
``[stopping_measured]`` table when the file has one (all three transitions, time
and end-effector distance), else ``ssm.stopping_time_full_s`` and the stopping
distance S_s its ``ssm.stopping_model`` gives from full speed (and the same from
reduced speed when ``ssm.stopping_time_reduced_s`` is given). The stated separations
``ssm.full_to_reduced_m`` and ``ssm.reduced_to_stop_m`` are whole separations, not
stopping figures, and are not compared.

:func:`check_stop_data` triggers the same transitions with the executor on the
task's path, as ``hri-env characterize-stop`` does, at :data:`CHECK_POINTS` trigger
points: a stop measured there that lasts or travels longer than stated is proof
that the stated figure is too small (a lower bound needs no dense grid). The 40
points are every fifth of characterize-stop's default 200 (s = (k + 1/2) L / 200
for k = 2, 7, 12, ...), so a table that ``characterize-stop --write`` wrote with its
defaults never fails the check; :data:`STALE_TOLERANCE` absorbs the maxima of other
grids and control periods (up to 2.5 % apart on the shipped cells at 50 or more
points, 0.001 or 0.005 s). A stated figure below the executor's by more than it is
an error (:class:`StaleStopDataError`) unless the file says ``stop_data =
"stated"`` in ``[ssm]``; then a :class:`StaleStopDataWarning`, once per process and
cell file.

The executor's maxima are cached per process, keyed on the timed path's content,
the control period and the planning time, so the many simulations a process builds
on one cell pay for them once.
"""

from __future__ import annotations

import hashlib
import warnings
from dataclasses import dataclass

import numpy as np

from hri_env.cell.separation import stage_distances
from hri_env.cell.spec import TRANSITIONS, CellSpec
from hri_env.config import ConfigError
from hri_env.robot.path import PathTiming

CHECK_POINTS = 40
"""Trigger points per transition of the check (a subset of characterize-stop's 200)."""

STALE_TOLERANCE = 0.03
"""How far (relative) the executor's figure may exceed a stated one before it is stale."""

_LABELS = {
    "stop_from_full": "stop from full speed",
    "full_to_reduced": "slow-down from full to reduced speed",
    "reduced_to_stop": "stop from reduced speed",
}
_CACHE_SIZE = 64
_cache: dict[tuple[bytes, float, float, tuple[str, ...]], dict[str, tuple[float, float]]] = {}
_warned: set[tuple[str, tuple[tuple[str, str, float], ...]]] = set()
"""Cell file and stale figures already warned of (any control period)."""


class StaleStopDataError(ConfigError):
    """A cell states a stopping time or distance below what the executor does on it."""


class StaleStopDataWarning(UserWarning):
    """A cell's knowingly stated (``stop_data = "stated"``) stop data are below the executor's."""


@dataclass(frozen=True)
class StopFigure:
    """One stated stopping figure and the executor's on the same cell.

    Attributes:
        transition: A name in :data:`~hri_env.cell.spec.TRANSITIONS`.
        quantity: ``"time"`` (s) or ``"distance"`` (end-effector path length, m).
        key: The dotted cell-file key the stated figure comes from.
        source: How the stated figure is obtained, when not the key's value itself.
        stated_value: The stated figure.
        executor_value: The executor's worst case over the check's trigger points.
    """

    transition: str
    quantity: str
    key: str
    source: str
    stated_value: float
    executor_value: float

    @property
    def unit(self) -> str:
        """``s`` or ``m``."""
        return "s" if self.quantity == "time" else "m"

    @property
    def stale(self) -> bool:
        """Whether the executor exceeds the stated figure by more than STALE_TOLERANCE."""
        return self.executor_value > self.stated_value * (1.0 + STALE_TOLERANCE)

    def describe(self) -> str:
        """E.g. ``stop from full speed, time: stated 0.891 s (key), the executor 0.993 s``."""
        where = self.source or self.key
        return (
            f"{_LABELS[self.transition]}, {self.quantity}: stated {self.stated_value:.3f} "
            f"{self.unit} ({where}), the executor {self.executor_value:.3f} {self.unit}"
        )


def _stated(cell: CellSpec) -> list[tuple[str, str, str, str, float]]:
    """(transition, quantity, key, source, value) of every stated stopping figure."""
    measured = cell.stopping_measured
    if measured is not None:
        rows = []
        for name in TRANSITIONS:
            stop = measured.transition(name)
            rows.append((name, "time", f"stopping_measured.{name}.time_s", "", stop.time_s))
            rows.append(
                (name, "distance", f"stopping_measured.{name}.distance_m", "", stop.distance_m)
            )
        return rows
    ssm = cell.ssm
    stages = stage_distances(cell)
    model = ssm.stopping_model.value
    rows = []
    for name, time_key, time_s, stage in (
        ("stop_from_full", "stopping_time_full_s", ssm.stopping_time_full_s, stages.stop_from_full),
        (
            "reduced_to_stop",
            "stopping_time_reduced_s",
            ssm.stopping_time_reduced_s,
            stages.reduced_to_stop,
        ),
    ):
        if time_s is None or stage.unrounded_terms is None:
            continue
        rows.append((name, "time", f"ssm.{time_key}", "", time_s))
        key = "ssm.deceleration_mps2" if model == "constant_deceleration" else f"ssm.{time_key}"
        source = f"S_s by ssm.stopping_model '{model}' from {key}"
        rows.append((name, "distance", key, source, stage.unrounded_terms.robot_stopping_m))
    return rows


def _fingerprint(timing: PathTiming) -> bytes:
    """A digest of what the executor's stops on ``timing`` depend on."""
    digest = hashlib.blake2b(digest_size=16)
    for array in (
        timing.path.waypoints_rad,
        timing.path.rest_s,
        timing.s_grid,
        timing.full.sdot_sq,
        timing.reduced.sdot_sq,
        timing.ee_gain,
        timing.ee_gain_arriving,
        timing.velocity_limits_radps,
        timing.acceleration_limits_radps2,
        timing.stop_acceleration_limits_radps2,
    ):
        digest.update(np.ascontiguousarray(array, dtype=np.float64).tobytes())
    return digest.digest()


def executor_stop_maxima(
    timing: PathTiming,
    *,
    control_period_s: float,
    planning_time_s: float,
    transitions: tuple[str, ...] = TRANSITIONS,
) -> dict[str, tuple[float, float]]:
    """Transition -> (max time s, max EE distance m) over the check's trigger points; cached.

    Args:
        timing: The timed path (``PickPlaceTask.timing``).
        control_period_s: The executor's control period.
        planning_time_s: The executor's planning delay t_calc (counted in the times).
        transitions: The transitions to trigger.
    """
    key = (_fingerprint(timing), float(control_period_s), float(planning_time_s), transitions)
    cached = _cache.get(key)
    if cached is None:
        from hri_env.robot.stopping import characterize_stops  # compiles the executor

        result = characterize_stops(
            timing,
            control_period_s=control_period_s,
            planning_time_s=planning_time_s,
            points=CHECK_POINTS,
            transitions=transitions,
        )
        cached = {
            name: (float(samples.time_s.max()), float(samples.ee_distance_m.max()))
            for name, samples in result.transitions.items()
        }
        if len(_cache) >= _CACHE_SIZE:
            del _cache[next(iter(_cache))]
        _cache[key] = cached
    return dict(cached)


def stop_figures(
    cell: CellSpec, timing: PathTiming, *, control_period_s: float = 0.005
) -> tuple[StopFigure, ...]:
    """Every stated stopping figure of ``cell`` with the executor's on ``timing``.

    Args:
        cell: The cell.
        timing: The cell task's timed path (``PickPlaceTask.from_cell(cell).timing``).
        control_period_s: The control period of the executor that will run it.
    """
    stated = _stated(cell)
    needed = tuple(name for name in TRANSITIONS if any(row[0] == name for row in stated))
    if not needed:
        return ()
    maxima = executor_stop_maxima(
        timing,
        control_period_s=control_period_s,
        planning_time_s=cell.timing.planning_time_s,
        transitions=needed,
    )
    return tuple(
        StopFigure(
            transition=name,
            quantity=quantity,
            key=key,
            source=source,
            stated_value=value,
            executor_value=maxima[name][0 if quantity == "time" else 1],
        )
        for name, quantity, key, source, value in stated
    )


def check_stop_data(
    cell: CellSpec, timing: PathTiming, *, control_period_s: float = 0.005
) -> tuple[StopFigure, ...]:
    """Fail (or, for knowingly stated stop data, warn) where the cell's figures are stale.

    Args:
        cell: The cell.
        timing: The cell task's timed path.
        control_period_s: The control period of the executor that will run it.

    Returns:
        The stale figures (empty when none); only a cell with ``stop_data = "stated"``
        returns a non-empty tuple, after a :class:`StaleStopDataWarning`.

    Raises:
        StaleStopDataError: when a figure is stale and the cell's stop data are
            ``measured`` (the default).
    """
    stale = tuple(
        f for f in stop_figures(cell, timing, control_period_s=control_period_s) if f.stale
    )
    if not stale:
        return ()
    findings = "; ".join(figure.describe() for figure in stale)
    executor = (
        f"the executor on this cell (control period {control_period_s:g} s, t_calc "
        f"{cell.timing.planning_time_s:g} s, worst of {CHECK_POINTS} trigger points of the "
        f"pick-and-place cycle)"
    )
    if cell.ssm.stop_data == "stated":
        marker = (str(cell.path), tuple((f.key, f.quantity, f.stated_value) for f in stale))
        if marker not in _warned:
            _warned.add(marker)
            warnings.warn(
                f"{cell.path}: the stop data are stated (ssm.stop_data = 'stated'), and below "
                f"what {executor} does: {findings}. The thresholds rest on the stated figures.",
                StaleStopDataWarning,
                stacklevel=3,
            )
        return stale
    raise StaleStopDataError(
        cell.path,
        stale[0].key,
        f"stale stop data, below what {executor} does: {findings}. Measure them with "
        f"'hri-env characterize-stop --cell {cell.path} --write CELL_OUT' (a copy with the "
        f"executor's [stopping_measured]), or, if the figures are knowingly stated and not "
        f'measured, set stop_data = "stated" in [ssm] (then this is a warning)',
    )
