"""ISO/TS 15066 speed and separation monitoring: the protective separation distance.

S_p = S_h + S_r + S_s + C + Z_d + Z_r in three forms: static (worst-case constants), dynamic
closed form for the robot's current speed, and the general integral over speed profiles
(Marvel & Norcross 2017).

Example:
    >>> inputs = SeparationInputs(1.6, 1.0, 0.1, 0.43, StoppingModel.AVERAGE_SPEED)
    >>> round(protective_separation(inputs, round_to_cm=True).total_m, 2)
    1.17
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, fields
from decimal import ROUND_HALF_UP, Decimal
from enum import StrEnum
from numbers import Real

import numpy as np
from numpy.typing import ArrayLike, NDArray

SpeedProfile = Callable[[NDArray[np.float64]], ArrayLike] | tuple[ArrayLike, ArrayLike]
"""A speed magnitude over time: a vectorised callable ``v(t_s)`` or samples ``(t_s, v_mps)``."""


class StoppingModel(StrEnum):
    """How the robot's stopping distance S_s is obtained."""

    WORST_CASE = "worst_case"
    """S_s = v_r t_s: full speed for the whole stopping time (the standard's conservative form)."""
    AVERAGE_SPEED = "average_speed"
    """S_s = v_r / 2 t_s: the average speed of a linear ramp to zero (the method's form)."""
    CONSTANT_DECELERATION = "constant_deceleration"
    """S_s = v_r^2 / (2 a); t_s = v_r / a unless a stopping time is given."""
    MEASURED = "measured"
    """S_s is a measured stopping distance (with its measured stopping time)."""


_UNIT_OF_SUFFIX = {"mps": "m/s", "mps2": "m/s^2", "s": "s", "m": "m"}
_REQUIRED_BY = {
    StoppingModel.WORST_CASE: ("stopping_time_s",),
    StoppingModel.AVERAGE_SPEED: ("stopping_time_s",),
    StoppingModel.CONSTANT_DECELERATION: ("deceleration_mps2",),
    StoppingModel.MEASURED: ("stopping_time_s", "stopping_distance_m"),
}
_SYMBOLS = ("S_h", "S_r", "S_s", "C", "Z_d", "Z_r")


def _non_negative(owner: str, name: str, value: object) -> float:
    """``value`` as a float, or ValueError naming ``owner.name``, the range and the unit."""
    if type(value) is float or isinstance(value, Real):
        number = float(value)
        if 0.0 <= number < math.inf:
            return number
    unit = _UNIT_OF_SUFFIX[name.rsplit("_", 1)[1]]
    raise ValueError(f"{owner}.{name} must be a finite number >= 0 ({unit}), got {value!r}")


@dataclass(frozen=True, slots=True)
class SeparationInputs:
    """Inputs of the protective separation distance (SI units).

    Attributes:
        human_speed_mps: v_h, the operator's approach speed.
        robot_speed_mps: v_r, the robot's speed towards the operator (v_max in the static form).
        reaction_time_s: t_r, sensing and processing time until the robot reacts.
        stopping_time_s: t_s; may be None for the constant-deceleration model (then v_r / a).
        stopping_model: How S_s is computed (a :class:`StoppingModel` or its string value).
        deceleration_mps2: a, required (> 0) by the constant-deceleration model.
        stopping_distance_m: Required by the measured model.
        intrusion_distance_m: C, the intrusion distance before detection.
        human_position_uncertainty_m: Z_d, sensor position uncertainty.
        robot_position_uncertainty_m: Z_r, robot position uncertainty (iiwa: 0.1 mm).

    Inputs the chosen model does not use are ignored.

    Raises:
        ValueError: Naming the field and the allowed values, on a negative, non-finite or
            missing input.
    """

    human_speed_mps: float
    robot_speed_mps: float
    reaction_time_s: float
    stopping_time_s: float | None
    stopping_model: StoppingModel
    deceleration_mps2: float | None = None
    stopping_distance_m: float | None = None
    intrusion_distance_m: float = 0.0
    human_position_uncertainty_m: float = 0.0
    robot_position_uncertainty_m: float = 0.0001

    def __post_init__(self) -> None:
        owner = "SeparationInputs"
        model = self.stopping_model
        if type(model) is not StoppingModel:
            try:
                model = StoppingModel(model)
            except (TypeError, ValueError):
                allowed = ", ".join(StoppingModel)
                msg = f"{owner}.stopping_model must be one of {allowed}; got {model!r}"
                raise ValueError(msg) from None
            object.__setattr__(self, "stopping_model", model)
        required = _REQUIRED_BY[model]
        for name in _CHECKED_FIELDS:
            value = getattr(self, name)
            if type(value) is float and 0.0 <= value < math.inf:
                continue  # the common case, kept cheap for per-step calls
            if value is not None:
                _non_negative(owner, name, value)
            elif name in required:
                raise ValueError(f"{owner}.{name} is required by stopping_model '{model}'")
        if model is StoppingModel.CONSTANT_DECELERATION:
            a = self.deceleration_mps2
            assert a is not None  # required by this model, checked above
            if a <= 0.0:
                raise ValueError(f"{owner}.deceleration_mps2 must be > 0 (m/s^2), got {a!r}")
            ramp_s = self.robot_speed_mps / a
            if self.stopping_time_s is not None and self.stopping_time_s < ramp_s * (1 - 1e-12):
                raise ValueError(
                    f"{owner}.stopping_time_s must be >= robot_speed_mps / deceleration_mps2 "
                    f"({ramp_s:.6g} s), got {self.stopping_time_s!r}"
                )

    @property
    def effective_stopping_time_s(self) -> float:
        """t_s as used: the given stopping time, or v_r / a for constant deceleration."""
        if self.stopping_time_s is not None:
            return self.stopping_time_s
        # Every model but constant deceleration requires t_s, and that one requires a.
        assert self.deceleration_mps2 is not None
        return self.robot_speed_mps / self.deceleration_mps2


_CHECKED_FIELDS = tuple(f.name for f in fields(SeparationInputs) if f.name != "stopping_model")


@dataclass(frozen=True, slots=True)
class SeparationTerms:
    """The six terms of S_p in metres, and what they were computed from.

    Attributes:
        human_m: S_h, distance the operator covers until the robot has stopped.
        robot_reaction_m: S_r, distance the robot covers during the reaction time.
        robot_stopping_m: S_s, distance the robot covers while stopping.
        intrusion_m: C.
        human_uncertainty_m: Z_d.
        robot_uncertainty_m: Z_r.
        source: The closed-form inputs (None for the integral form), for :meth:`explain`;
            keyword-only, like ``rounded_to_cm``.
        rounded_to_cm: Whether each term was rounded half-up to centimetres.
    """

    human_m: float
    robot_reaction_m: float
    robot_stopping_m: float
    intrusion_m: float
    human_uncertainty_m: float
    robot_uncertainty_m: float
    source: SeparationInputs | None = field(default=None, kw_only=True)
    rounded_to_cm: bool = field(default=False, kw_only=True)

    @property
    def total_m(self) -> float:
        """S_p, the protective separation distance."""
        moving_m = self.human_m + self.robot_reaction_m + self.robot_stopping_m
        return moving_m + self.intrusion_m + self.human_uncertainty_m + self.robot_uncertainty_m

    def as_dict(self) -> dict[str, float]:
        """The six terms and ``total_m`` under stable snake_case keys."""
        return {key: getattr(self, key) for key in (*_TERM_KEYS, "total_m")}

    def explain(self) -> dict[str, str]:
        """One human-readable line per key of :meth:`as_dict`, with the formula inputs.

        Example: ``"S_h = v_h (t_r + t_s) = 1.6 m/s x (0.1 s + 0.43 s) = 0.848 m"``.
        """
        lines = _formulas(self.source) if self.source is not None else {}
        for key, symbol in zip(_TERM_KEYS, _SYMBOLS, strict=True):
            value = getattr(self, key)
            if key not in lines:
                lines[key] = f"{symbol} = {_f(value)} m"
            elif self.rounded_to_cm:
                lines[key] += f" -> {value:.2f} m (rounded half-up to cm)"
        parts = " + ".join(_f(getattr(self, key)) for key in _TERM_KEYS)
        lines["total_m"] = f"S_p = {' + '.join(_SYMBOLS)} = {parts} = {_f(self.total_m)} m"
        return lines


_TERM_KEYS = tuple(f.name for f in fields(SeparationTerms))[:6]


def _f(value: float) -> str:
    return f"{value:.6g}"


def _closed_form_terms(inputs: SeparationInputs) -> tuple[float, ...]:
    t_r, t_s = inputs.reaction_time_s, inputs.effective_stopping_time_s
    v_r, model = inputs.robot_speed_mps, inputs.stopping_model
    if model is StoppingModel.WORST_CASE:
        stopping_m = v_r * t_s
    elif model is StoppingModel.AVERAGE_SPEED:
        stopping_m = 0.5 * v_r * t_s
    elif model is StoppingModel.CONSTANT_DECELERATION:
        assert inputs.deceleration_mps2 is not None  # required by the model
        stopping_m = v_r * v_r / (2.0 * inputs.deceleration_mps2)
    else:
        assert inputs.stopping_distance_m is not None  # required by the model
        stopping_m = inputs.stopping_distance_m
    return (
        inputs.human_speed_mps * (t_r + t_s),
        v_r * t_r,
        stopping_m,
        inputs.intrusion_distance_m,
        inputs.human_position_uncertainty_m,
        inputs.robot_position_uncertainty_m,
    )


def _formulas(inputs: SeparationInputs) -> dict[str, str]:
    """Formula lines with their inputs and unrounded values, keyed like :meth:`as_dict`."""
    v_h, v_r, t_r = inputs.human_speed_mps, inputs.robot_speed_mps, inputs.reaction_time_s
    t_s, a = inputs.effective_stopping_time_s, inputs.deceleration_mps2 or 0.0
    stopping = {
        StoppingModel.WORST_CASE: f"S_s = v_r t_s = {_f(v_r)} m/s x {_f(t_s)} s",
        StoppingModel.AVERAGE_SPEED: f"S_s = v_r / 2 x t_s = {_f(v_r)} m/s / 2 x {_f(t_s)} s",
        StoppingModel.CONSTANT_DECELERATION: (
            f"S_s = v_r^2 / (2 a) = ({_f(v_r)} m/s)^2 / (2 x {_f(a)} m/s^2)"
        ),
        StoppingModel.MEASURED: "S_s = measured stopping distance",
    }[inputs.stopping_model]
    lines = (
        f"S_h = v_h (t_r + t_s) = {_f(v_h)} m/s x ({_f(t_r)} s + {_f(t_s)} s)",
        f"S_r = v_r t_r = {_f(v_r)} m/s x {_f(t_r)} s",
        stopping,
        "C = intrusion distance",
        "Z_d = human position uncertainty",
        "Z_r = robot position uncertainty",
    )
    raw = _closed_form_terms(inputs)
    return {k: f"{line} = {_f(v)} m" for k, line, v in zip(_TERM_KEYS, lines, raw, strict=True)}


def round_half_up_cm(distance_m: float) -> float:
    """Round a distance half-up to centimetres on its decimal value (0.215 -> 0.22).

    The value is first rounded to the nanometre, which removes binary floating-point noise
    (the float 0.215 is 0.21499999999999999...; Python's ``round`` gives 0.21).
    """
    nanometres = Decimal(f"{distance_m:.9f}")
    return float(nanometres.quantize(Decimal("0.01"), rounding=ROUND_HALF_UP))


def protective_separation(
    inputs: SeparationInputs, *, round_to_cm: bool = False
) -> SeparationTerms:
    """Static protective separation distance: S_h = v_h (t_r + t_s), S_r = v_r t_r, S_s per model.

    Args:
        inputs: The validated inputs.
        round_to_cm: Round each term half-up to centimetres before summing, as the method
            does (its 1.17 m).
    """
    terms = _closed_form_terms(inputs)
    if round_to_cm:
        terms = tuple(round_half_up_cm(term) for term in terms)
    return SeparationTerms(*terms, source=inputs, rounded_to_cm=round_to_cm)


def dynamic_protective_separation(
    robot_speed_mps: float,
    human_speed_mps: float,
    reaction_time_s: float,
    *,
    deceleration_mps2: float | None = None,
    stopping_time_s: float | None = None,
    stopping_distance_m: float | None = None,
    intrusion_distance_m: float = 0.0,
    human_position_uncertainty_m: float = 0.0,
    robot_position_uncertainty_m: float = 0.0001,
) -> SeparationTerms:
    """Dynamic S_p for the robot's current speed: constant during t_r, then a stop.

    The stop is, by priority: a measured ``stopping_distance_m`` (with ``stopping_time_s``);
    a constant ``deceleration_mps2`` (S_s = v^2 / 2a, t_s = v / a unless ``stopping_time_s``
    is given); or a ``stopping_time_s`` alone (linear ramp, S_s = v t_s / 2). This is the
    integral form in closed form, plain float math, cheap enough for every control step.

    Raises:
        ValueError: On a negative or non-finite input, or when the stop is not described.
    """
    if stopping_distance_m is not None:
        model = StoppingModel.MEASURED
    elif deceleration_mps2 is not None:
        model = StoppingModel.CONSTANT_DECELERATION
    elif stopping_time_s is not None:
        model = StoppingModel.AVERAGE_SPEED
    else:
        raise ValueError(
            "dynamic_protective_separation needs deceleration_mps2, stopping_time_s, or "
            "stopping_distance_m with stopping_time_s to describe the stop"
        )
    inputs = SeparationInputs(
        human_speed_mps,
        robot_speed_mps,
        reaction_time_s,
        stopping_time_s,
        model,
        deceleration_mps2,
        stopping_distance_m,
        intrusion_distance_m,
        human_position_uncertainty_m,
        robot_position_uncertainty_m,
    )
    return SeparationTerms(*_closed_form_terms(inputs), source=inputs)


def _integrate(profile: SpeedProfile, name: str, t_a: float, t_b: float, samples: int) -> float:
    """Trapezoid integral of a speed profile over [t_a, t_b]."""
    if callable(profile):
        times = np.linspace(t_a, t_b, samples)
        speeds = np.broadcast_to(np.asarray(profile(times), dtype=np.float64), times.shape)
    else:
        sample_t, sample_v = (np.asarray(a, dtype=np.float64) for a in profile)
        if sample_t.ndim != 1 or sample_t.shape != sample_v.shape or sample_t.size < 2:
            raise ValueError(f"{name}: samples (times_s, speeds_mps) must be 1-D, >= 2, same size")
        if not np.all(np.diff(sample_t) > 0.0):
            raise ValueError(f"{name}: sample times must be strictly increasing")
        if sample_t[0] > t_a or sample_t[-1] < t_b:
            span = f"[{sample_t[0]:g}, {sample_t[-1]:g}] s"
            raise ValueError(f"{name}: samples cover {span}, need [{t_a:g}, {t_b:g}] s")
        times = np.concatenate(([t_a], sample_t[(sample_t > t_a) & (sample_t < t_b)], [t_b]))
        speeds = np.interp(times, sample_t, sample_v)
    if not np.all(np.isfinite(speeds) & (speeds >= 0.0)):
        raise ValueError(f"{name}: speeds must be finite and >= 0 (m/s, magnitudes)")
    return float(np.sum((speeds[1:] + speeds[:-1]) * np.diff(times)) * 0.5)


def integral_protective_separation(
    human_speed: SpeedProfile,
    robot_speed: SpeedProfile,
    reaction_time_s: float,
    stopping_time_s: float,
    *,
    start_time_s: float = 0.0,
    samples: int = 1001,
    intrusion_distance_m: float = 0.0,
    human_position_uncertainty_m: float = 0.0,
    robot_position_uncertainty_m: float = 0.0001,
) -> SeparationTerms:
    """General dynamic S_p by trapezoid integration of arbitrary speed profiles.

    S_h = int v_h over [t0, t0 + t_r + t_s], S_r = int v_r over [t0, t0 + t_r] and
    S_s = int v_r over [t0 + t_r, t0 + t_r + t_s].

    Args:
        human_speed: v_h(t): a vectorised callable of time (s) or samples (times_s, speeds_mps),
            linearly interpolated, that cover the window.
        robot_speed: v_r(t) over the reaction and the stop, in the same forms.
        reaction_time_s: t_r.
        stopping_time_s: t_s.
        start_time_s: t0.
        samples: Evaluation points per interval for callables (>= 2).
        intrusion_distance_m: C.
        human_position_uncertainty_m: Z_d.
        robot_position_uncertainty_m: Z_r.
    """
    owner = "integral_protective_separation"
    if not isinstance(samples, int) or samples < 2:
        raise ValueError(f"{owner}.samples must be an integer >= 2, got {samples!r}")
    given = {
        "start_time_s": start_time_s,
        "reaction_time_s": reaction_time_s,
        "stopping_time_s": stopping_time_s,
        "intrusion_distance_m": intrusion_distance_m,
        "human_position_uncertainty_m": human_position_uncertainty_m,
        "robot_position_uncertainty_m": robot_position_uncertainty_m,
    }
    t0, t_r, t_s, *rest = (_non_negative(owner, name, v) for name, v in given.items())
    return SeparationTerms(
        _integrate(human_speed, "human_speed", t0, t0 + t_r + t_s, samples),
        _integrate(robot_speed, "robot_speed", t0, t0 + t_r, samples),
        _integrate(robot_speed, "robot_speed", t0 + t_r, t0 + t_r + t_s, samples),
        *rest,
    )


ISO13855_NEAR_SPEED_MPS = 2.0
"""ISO 13855 approach speed K when the separation so computed is at most 0.5 m."""
ISO13855_FAR_SPEED_MPS = 1.6
"""ISO 13855 approach speed K when the separation with K = 2.0 m/s exceeds 0.5 m."""
ISO13855_SWITCH_M = 0.5
"""The separation at which K switches, and the least separation with K = 1.6 m/s."""


def iso13855_separation_m(time_s: ArrayLike, other_terms_m: ArrayLike) -> NDArray[np.float64]:
    """Separation S = K T + other terms with ISO 13855's approach speed rule, vectorized.

    S = 2.0 T + rest when that is at most 0.5 m; otherwise S = max(1.6 T + rest, 0.5 m).
    The rule switches on the computed distance, not on the body part.

    Args:
        time_s: T, the time the person approaches for (reaction plus stopping), >= 0.
        other_terms_m: The rest of the separation (robot travel, C, Z_d, Z_r), >= 0.

    Example:
        >>> iso13855_separation_m([0.1, 0.5], [0.2, 0.2]).round(3).tolist()
        [0.4, 1.0]
    """
    time = np.asarray(time_s, dtype=np.float64)
    rest = np.asarray(other_terms_m, dtype=np.float64)
    near = ISO13855_NEAR_SPEED_MPS * time + rest
    far = np.maximum(ISO13855_FAR_SPEED_MPS * time + rest, ISO13855_SWITCH_M)
    return np.where(near <= ISO13855_SWITCH_M, near, far)
