"""Stopping data of the executor on a path, gathered the way ISO 10218-1 Annex B asks.

A transition is triggered at many points along the path while the robot runs
at its initial regime (on that regime's profile); each trigger is simulated with
the real executor, planning delay included, until the transition is complete:

- ``stop_from_full``: FULL -> STOP, until the path speed is zero;
- ``full_to_reduced``: FULL -> REDUCED, until the speed is at or below the
  reduced profile (0 when it already is);
- ``reduced_to_stop``: REDUCED -> STOP.

Stops and slow-downs run at the timing's stop limits; where the initial profile
brakes harder (at the motion limits, into a rest point or a blend) the robot
follows it, so a stop there ends sooner than ``max_j |qdot_j| / a_stop_j``.
Time runs from the command to the end of the transition; distances are the
end-effector path length (the integral of |J_v dq/ds| over s) and the
joint-space arc length travelled. The worst case (maximum), where it occurs,
and the median are reported; the maxima become the cell's ``[stopping_measured]``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hri_env.cell.spec import TRANSITIONS, MeasuredStopping, StopMeasurement
from hri_env.robot.command import Regime
from hri_env.robot.motion import SpeedExecutor
from hri_env.robot.path import PathTiming
from hri_env.type_aliases import FloatArray

_PLAN: dict[str, tuple[Regime, Regime]] = {
    "stop_from_full": (Regime.FULL, Regime.STOP),
    "full_to_reduced": (Regime.FULL, Regime.REDUCED),
    "reduced_to_stop": (Regime.REDUCED, Regime.STOP),
}
_MAX_TRANSITION_S = 30.0


@dataclass(frozen=True)
class TransitionSamples:
    """One transition triggered at many points of the path.

    Attributes:
        name: One of :data:`hri_env.cell.spec.TRANSITIONS`.
        trigger_s_rad: (N,) path parameter where each command was given.
        initial_ee_speed_mps: (N,) end-effector speed at the command.
        time_s: (N,) duration from the command to the end of the transition.
        ee_distance_m: (N,) end-effector path distance travelled meanwhile.
        joint_distance_rad: (N,) joint-space arc length travelled meanwhile.
    """

    name: str
    trigger_s_rad: FloatArray
    initial_ee_speed_mps: FloatArray
    time_s: FloatArray
    ee_distance_m: FloatArray
    joint_distance_rad: FloatArray

    def summary(self) -> dict[str, float]:
        """Maxima (with the trigger point of each) and medians, as plain floats."""
        result: dict[str, float] = {}
        for key, values in (
            ("time_s", self.time_s),
            ("ee_distance_m", self.ee_distance_m),
            ("joint_distance_rad", self.joint_distance_rad),
        ):
            worst = int(np.argmax(values))
            result[f"max_{key}"] = float(values[worst])
            result[f"max_{key}_at_s_rad"] = float(self.trigger_s_rad[worst])
            result[f"median_{key}"] = float(np.median(values))
        result["max_initial_ee_speed_mps"] = float(self.initial_ee_speed_mps.max())
        return result


@dataclass(frozen=True)
class StoppingCharacterization:
    """Stopping data of an executor on a path.

    Attributes:
        path_length_rad: Length of the path in s.
        control_period_s: The executor's control period.
        planning_time_s: The executor's planning delay t_calc.
        transitions: Name -> samples, for every transition triggered (all of
            TRANSITIONS unless :func:`characterize_stops` was asked for fewer).
    """

    path_length_rad: float
    control_period_s: float
    planning_time_s: float
    transitions: dict[str, TransitionSamples]

    def measured(self, source: str = "") -> MeasuredStopping:
        """The worst cases as the cell's measured stopping data (max time, max EE distance).

        Raises:
            ValueError: when not every transition of TRANSITIONS was triggered.
        """
        missing = [name for name in TRANSITIONS if name not in self.transitions]
        if missing:
            raise ValueError(f"not characterized: {', '.join(missing)}")
        stops = {
            name: StopMeasurement(
                time_s=float(samples.time_s.max()), distance_m=float(samples.ee_distance_m.max())
            )
            for name, samples in self.transitions.items()
        }
        return MeasuredStopping(**stops, source=source)

    def as_dict(self) -> dict[str, object]:
        """A JSON-ready summary."""
        return {
            "path_length_rad": self.path_length_rad,
            "control_period_s": self.control_period_s,
            "planning_time_s": self.planning_time_s,
            "points": len(next(iter(self.transitions.values())).trigger_s_rad),
            "transitions": {name: t.summary() for name, t in self.transitions.items()},
        }


def characterize_stops(
    timing: PathTiming,
    *,
    control_period_s: float = 0.005,
    planning_time_s: float = 0.02,
    points: int = 200,
    transitions: tuple[str, ...] = TRANSITIONS,
) -> StoppingCharacterization:
    """Trigger every transition at ``points`` evenly spaced points of the path.

    Args:
        timing: The timed path (e.g. ``PickPlaceTask.timing``).
        control_period_s: Executor control period.
        planning_time_s: Executor planning delay t_calc (counted in the times).
        points: Number of trigger points, at s = (k + 1/2) L / points.
        transitions: The transitions to trigger (names in TRANSITIONS); all by default.

    Raises:
        ValueError: on points < 1, an unknown transition or invalid executor settings.
    """
    if isinstance(points, bool) or not isinstance(points, int) or points < 1:
        raise ValueError(f"points must be an integer >= 1, got {points!r}")
    unknown = [name for name in transitions if name not in _PLAN]
    if unknown or not transitions:
        raise ValueError(
            f"transitions must name some of {', '.join(TRANSITIONS)}, got {list(transitions)}"
        )
    executor = SpeedExecutor(
        timing, control_period_s=control_period_s, planning_time_s=planning_time_s
    )
    length = timing.path.length
    trigger = (np.arange(points) + 0.5) * length / points
    cell_ee = 0.5 * (timing.ee_gain[:-1] + timing.ee_gain_arriving[1:]) * np.diff(timing.s_grid)
    ee_arc = np.concatenate(([0.0], np.cumsum(cell_ee)))
    samples = {}
    for name in TRANSITIONS:
        if name not in transitions:
            continue
        initial, target = _PLAN[name]
        rows = [_trigger(executor, timing, s, initial, target) for s in trigger]
        time_s, start_s, end_s = (np.array(column) for column in zip(*rows, strict=True))
        start_profile = timing.full if initial is Regime.FULL else timing.reduced
        gain = np.interp(trigger, timing.s_grid, timing.ee_gain)
        samples[name] = TransitionSamples(
            name=name,
            trigger_s_rad=trigger,
            initial_ee_speed_mps=start_profile.sdot_max(trigger) * gain,
            time_s=time_s,
            ee_distance_m=np.interp(end_s, timing.s_grid, ee_arc)
            - np.interp(start_s, timing.s_grid, ee_arc),
            joint_distance_rad=end_s - start_s,
        )
    return StoppingCharacterization(
        path_length_rad=length,
        control_period_s=executor.control_period_s,
        planning_time_s=executor.planning_time_s,
        transitions=samples,
    )


def _trigger(
    executor: SpeedExecutor, timing: PathTiming, s: float, initial: Regime, target: Regime
) -> tuple[float, float, float]:
    """Run one transition from the initial profile at ``s``: (time, start s, end s)."""
    start = timing.full if initial is Regime.FULL else timing.reduced
    state = executor.reset(command=initial, s_rad=s, sdot_radps=float(start.sdot_max(s)))
    executor.set_command(target)
    excess = _excess(timing, state.s_rad, state.sdot_radps) if target is Regime.REDUCED else 0.0
    if target is Regime.REDUCED and excess <= 0.0:
        return 0.0, s, s
    for _ in range(math.ceil(_MAX_TRANSITION_S / executor.control_period_s)):
        previous = state
        state = executor.step()
        if target is Regime.STOP:
            if executor.stopped_since_s is not None:
                return executor.stopped_since_s, s, state.s_rad
            continue
        new_excess = _excess(timing, state.s_rad, state.sdot_radps)
        if new_excess <= 0.0:
            share = excess / (excess - new_excess)
            end_s = previous.s_rad + share * (state.s_rad - previous.s_rad)
            return previous.t_s + share * executor.control_period_s, s, end_s
        excess = new_excess
    raise RuntimeError(f"transition to {target.name} did not complete in {_MAX_TRANSITION_S} s")


def _excess(timing: PathTiming, s: float, sdot: float) -> float:
    """Path speed above the reduced profile at ``s`` (negative or zero when at or below)."""
    return sdot - float(timing.reduced.sdot_max(s)) * (1.0 + 1e-9)
