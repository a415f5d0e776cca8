import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from hri_env.standard.ssm import (
    SeparationInputs,
    SeparationTerms,
    StoppingModel,
    dynamic_protective_separation,
    integral_protective_separation,
    protective_separation,
    round_half_up_cm,
)

METHOD = SeparationInputs(1.6, 1.0, 0.1, 0.43, StoppingModel.AVERAGE_SPEED)
TERM_KEYS = [
    "human_m",
    "robot_reaction_m",
    "robot_stopping_m",
    "intrusion_m",
    "human_uncertainty_m",
    "robot_uncertainty_m",
]


def terms_of(terms: SeparationTerms) -> list[float]:
    return [terms.as_dict()[key] for key in TERM_KEYS]


# --- the method's numbers ---------------------------------------------------------------


def test_method_rounded_to_cm_gives_1_17_m() -> None:
    terms = protective_separation(METHOD, round_to_cm=True)
    assert terms_of(terms) == [0.85, 0.10, 0.22, 0.0, 0.0, 0.0]
    assert terms.total_m == pytest.approx(1.17, abs=1e-12)
    assert terms.rounded_to_cm


def test_method_unrounded_gives_1_1631_m() -> None:
    terms = protective_separation(METHOD)
    assert terms_of(terms) == pytest.approx([0.848, 0.1, 0.215, 0.0, 0.0, 0.0001], abs=1e-12)
    assert terms.total_m == pytest.approx(1.1631, abs=1e-12)


def test_as_dict_has_stable_keys_and_total() -> None:
    as_dict = protective_separation(METHOD).as_dict()
    assert list(as_dict) == [*TERM_KEYS, "total_m"]
    assert as_dict["total_m"] == pytest.approx(sum(as_dict[k] for k in TERM_KEYS), abs=1e-15)


def test_explain_shows_formula_inputs() -> None:
    lines = protective_separation(METHOD).explain()
    assert list(lines) == [*TERM_KEYS, "total_m"]
    assert lines["human_m"] == "S_h = v_h (t_r + t_s) = 1.6 m/s x (0.1 s + 0.43 s) = 0.848 m"
    assert lines["robot_reaction_m"] == "S_r = v_r t_r = 1 m/s x 0.1 s = 0.1 m"
    assert lines["robot_stopping_m"] == "S_s = v_r / 2 x t_s = 1 m/s / 2 x 0.43 s = 0.215 m"
    assert lines["robot_uncertainty_m"] == "Z_r = robot position uncertainty = 0.0001 m"
    assert lines["total_m"].endswith("= 0.848 + 0.1 + 0.215 + 0 + 0 + 0.0001 = 1.1631 m")


def test_explain_rounded_shows_raw_and_rounded_values() -> None:
    lines = protective_separation(METHOD, round_to_cm=True).explain()
    assert lines["robot_stopping_m"].startswith(
        "S_s = v_r / 2 x t_s = 1 m/s / 2 x 0.43 s = 0.215 m"
    )
    assert "-> 0.22 m" in lines["robot_stopping_m"]
    assert lines["total_m"].endswith("= 0.85 + 0.1 + 0.22 + 0 + 0 + 0 = 1.17 m")


def test_explain_constant_deceleration_and_measured() -> None:
    decel = SeparationInputs(1.6, 1.0, 0.1, None, "constant_deceleration", deceleration_mps2=2.0)
    lines = protective_separation(decel).explain()
    assert lines["robot_stopping_m"] == "S_s = v_r^2 / (2 a) = (1 m/s)^2 / (2 x 2 m/s^2) = 0.25 m"
    assert "(0.1 s + 0.5 s) = 0.96 m" in lines["human_m"]
    measured = SeparationInputs(1.6, 1.0, 0.1, 0.5, "measured", stopping_distance_m=0.3)
    lines = protective_separation(measured).explain()
    assert lines["robot_stopping_m"] == "S_s = measured stopping distance = 0.3 m"


def test_terms_are_frozen() -> None:
    terms = protective_separation(METHOD)
    with pytest.raises(dataclasses.FrozenInstanceError):
        terms.human_m = 0.0  # type: ignore[misc]
    with pytest.raises(dataclasses.FrozenInstanceError):
        METHOD.human_speed_mps = 0.0  # type: ignore[misc]


# --- each stopping model by hand -------------------------------------------------------------


def test_worst_case_uses_full_speed_for_whole_stop() -> None:
    terms = protective_separation(SeparationInputs(1.6, 1.0, 0.1, 0.43, StoppingModel.WORST_CASE))
    assert terms.robot_stopping_m == pytest.approx(0.43)
    assert terms.total_m == pytest.approx(0.848 + 0.1 + 0.43 + 0.0001)


def test_constant_deceleration_derives_stopping_time() -> None:
    inputs = SeparationInputs(
        1.6, 1.0, 0.1, None, StoppingModel.CONSTANT_DECELERATION, deceleration_mps2=2.0
    )
    assert inputs.effective_stopping_time_s == pytest.approx(0.5)
    terms = protective_separation(inputs)
    assert terms.robot_stopping_m == pytest.approx(1.0**2 / (2 * 2.0))
    assert terms.human_m == pytest.approx(1.6 * (0.1 + 0.5))


def test_constant_deceleration_with_longer_given_stopping_time() -> None:
    inputs = SeparationInputs(1.6, 1.0, 0.1, 0.6, "constant_deceleration", deceleration_mps2=2.0)
    terms = protective_separation(inputs)
    assert terms.human_m == pytest.approx(1.6 * 0.7)
    assert terms.robot_stopping_m == pytest.approx(0.25)


def test_measured_uses_given_distance_and_time() -> None:
    inputs = SeparationInputs(1.6, 1.0, 0.1, 0.5, StoppingModel.MEASURED, stopping_distance_m=0.3)
    terms = protective_separation(inputs)
    assert terms.robot_stopping_m == 0.3
    assert terms.human_m == pytest.approx(0.96)


def test_intrusion_and_uncertainties_add_linearly() -> None:
    inputs = dataclasses.replace(
        METHOD,
        intrusion_distance_m=0.2,
        human_position_uncertainty_m=0.05,
        robot_position_uncertainty_m=0.01,
    )
    assert protective_separation(inputs).total_m == pytest.approx(1.163 + 0.26)


def test_model_given_as_string_becomes_enum() -> None:
    inputs = SeparationInputs(1.6, 1.0, 0.1, 0.43, "worst_case")
    assert inputs.stopping_model is StoppingModel.WORST_CASE


# --- dynamic closed form -----------------------------------------------------------------


def test_dynamic_linear_ramp_equals_static_average_speed() -> None:
    dynamic = dynamic_protective_separation(1.0, 1.6, 0.1, stopping_time_s=0.43)
    assert dynamic.as_dict() == pytest.approx(protective_separation(METHOD).as_dict())
    assert dynamic.source.stopping_model is StoppingModel.AVERAGE_SPEED


def test_dynamic_constant_deceleration_equals_static() -> None:
    dynamic = dynamic_protective_separation(0.42, 1.6, 0.1, deceleration_mps2=1.5)
    assert dynamic.robot_stopping_m == pytest.approx(0.42**2 / 3.0)
    assert dynamic.robot_reaction_m == pytest.approx(0.042)
    assert dynamic.human_m == pytest.approx(1.6 * (0.1 + 0.28))
    assert dynamic.total_m == pytest.approx(0.0588 + 0.042 + 0.608 + 0.0001)


def test_dynamic_measured_distance() -> None:
    dynamic = dynamic_protective_separation(
        1.0, 2.0, 0.1, stopping_time_s=0.4, stopping_distance_m=0.25, intrusion_distance_m=0.1
    )
    assert dynamic.as_dict() == pytest.approx(
        {**dict.fromkeys(TERM_KEYS, 0.0), "human_m": 1.0, "robot_reaction_m": 0.1}
        | {"robot_stopping_m": 0.25, "intrusion_m": 0.1, "robot_uncertainty_m": 0.0001}
        | {"total_m": 1.4501}
    )


def test_dynamic_robot_at_rest_leaves_only_human_reaction() -> None:
    dynamic = dynamic_protective_separation(0.0, 1.6, 0.1, deceleration_mps2=1.5)
    assert dynamic.robot_reaction_m == 0.0
    assert dynamic.robot_stopping_m == 0.0
    assert dynamic.human_m == pytest.approx(0.16)


def test_dynamic_without_stop_description_raises() -> None:
    with pytest.raises(ValueError, match="needs deceleration_mps2, stopping_time_s"):
        dynamic_protective_separation(1.0, 1.6, 0.1)


def test_dynamic_measured_without_time_raises() -> None:
    with pytest.raises(
        ValueError, match="stopping_time_s is required by stopping_model 'measured'"
    ):
        dynamic_protective_separation(1.0, 1.6, 0.1, stopping_distance_m=0.3)


# --- integral form -------------------------------------------------------------------------


def ramp_robot_speed(t: np.ndarray) -> np.ndarray:
    return np.where(t < 0.1, 1.0, np.clip(1.0 - (t - 0.1) / 0.43, 0.0, None))


def test_integral_equals_closed_form_for_constant_speed_and_linear_ramp() -> None:
    integral = integral_protective_separation(lambda t: 1.6, ramp_robot_speed, 0.1, 0.43)
    assert integral.as_dict() == pytest.approx(protective_separation(METHOD).as_dict(), abs=1e-9)
    assert integral.source is None
    assert integral.explain()["human_m"] == "S_h = 0.848 m"


def test_integral_from_samples_is_exact_for_piecewise_linear() -> None:
    robot = ([0.0, 0.1, 0.53, 1.0], [1.0, 1.0, 0.0, 0.0])
    human = ([0.0, 2.0], [1.6, 1.6])
    integral = integral_protective_separation(human, robot, 0.1, 0.43)
    assert terms_of(integral)[:3] == pytest.approx([0.848, 0.1, 0.215], abs=1e-12)


def test_integral_window_inside_samples_interpolates_the_ends() -> None:
    # v(t) = t sampled on [0, 1]; integral over [0.25, 0.25 + 0.5] = (0.75^2 - 0.25^2) / 2 = 0.25.
    speed = ([0.0, 1.0], [0.0, 1.0])
    integral = integral_protective_separation(speed, speed, 0.2, 0.3, start_time_s=0.25)
    assert integral.human_m == pytest.approx(0.25)
    assert integral.robot_reaction_m == pytest.approx((0.45**2 - 0.25**2) / 2)
    assert integral.robot_stopping_m == pytest.approx((0.75**2 - 0.45**2) / 2)


def test_integral_converges_to_closed_form_for_curved_profile() -> None:
    # v_h(t) = 2 (1 - exp(-t / tau)): S_h = 2 (T - tau (1 - exp(-T / tau))).
    tau, horizon = 0.2, 0.53
    exact = 2.0 * (horizon - tau * (1.0 - math.exp(-horizon / tau)))
    errors = [
        abs(
            integral_protective_separation(
                lambda t: 2.0 * (1.0 - np.exp(-t / tau)), lambda t: 0.0, 0.1, 0.43, samples=n
            ).human_m
            - exact
        )
        for n in (5, 50, 500)
    ]
    assert errors[0] > errors[1] > errors[2]
    assert errors[2] < 1e-6


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"samples": 1}, "samples must be an integer >= 2, got 1"),
        ({"reaction_time_s": -0.1}, "reaction_time_s must be a finite number >= 0 \\(s\\)"),
        ({"intrusion_distance_m": math.nan}, "intrusion_distance_m must be a finite number >= 0"),
        (
            {"robot_speed": ([0.0, 0.2], [1.0, 1.0])},
            r"samples cover \[0, 0.2\] s, need \[0.1, 0.53\] s",
        ),
        ({"robot_speed": ([0.0, 0.0, 1.0], [1.0, 1, 1])}, "strictly increasing"),
        ({"robot_speed": ([0.0, 1.0], [1.0])}, "1-D, >= 2, same size"),
        ({"human_speed": lambda t: -t}, "human_speed: speeds must be finite and >= 0"),
    ],
)
def test_integral_validation(kwargs: dict, message: str) -> None:
    args = {
        "human_speed": lambda t: 1.6,
        "robot_speed": lambda t: 1.0,
        "reaction_time_s": 0.1,
        "stopping_time_s": 0.43,
    } | kwargs
    with pytest.raises(ValueError, match=message):
        integral_protective_separation(**args)


# --- validation ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        (
            "human_speed_mps",
            -1.0,
            "SeparationInputs.human_speed_mps must be a finite number >= 0 \\(m/s\\), got -1.0",
        ),
        ("robot_speed_mps", math.inf, "robot_speed_mps must be a finite number >= 0 \\(m/s\\)"),
        ("reaction_time_s", math.nan, "reaction_time_s must be a finite number >= 0 \\(s\\)"),
        (
            "stopping_time_s",
            "fast",
            "stopping_time_s must be a finite number >= 0 \\(s\\), got 'fast'",
        ),
        (
            "human_speed_mps",
            "1.6",
            r"human_speed_mps must be a finite number >= 0 \(m/s\), got '1.6'",
        ),
        (
            "intrusion_distance_m",
            -0.01,
            "intrusion_distance_m must be a finite number >= 0 \\(m\\)",
        ),
        ("deceleration_mps2", -2.0, "deceleration_mps2 must be a finite number >= 0 \\(m/s\\^2\\)"),
        ("stopping_time_s", None, "stopping_time_s is required by stopping_model 'average_speed'"),
        (
            "stopping_model",
            "fastest",
            "stopping_model must be one of worst_case, average_speed, "
            "constant_deceleration, measured; got 'fastest'",
        ),
    ],
)
def test_inputs_validation_names_field_and_range(field: str, value: object, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        dataclasses.replace(METHOD, **{field: value})


def test_constant_deceleration_needs_positive_deceleration() -> None:
    with pytest.raises(ValueError, match="deceleration_mps2 is required by stopping_model"):
        SeparationInputs(1.6, 1.0, 0.1, None, StoppingModel.CONSTANT_DECELERATION)
    with pytest.raises(ValueError, match=r"deceleration_mps2 must be > 0 \(m/s\^2\), got 0.0"):
        SeparationInputs(1.6, 1.0, 0.1, None, "constant_deceleration", deceleration_mps2=0.0)


def test_constant_deceleration_rejects_stopping_time_shorter_than_ramp() -> None:
    with pytest.raises(ValueError, match=r"stopping_time_s must be >= .* \(0.5 s\), got 0.4"):
        SeparationInputs(1.6, 1.0, 0.1, 0.4, "constant_deceleration", deceleration_mps2=2.0)


def test_measured_needs_distance() -> None:
    with pytest.raises(ValueError, match="stopping_distance_m is required by stopping_model"):
        SeparationInputs(1.6, 1.0, 0.1, 0.43, StoppingModel.MEASURED)


# --- rounding --------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("value", "rounded"),
    [
        (0.215, 0.22),
        (0.5 * 0.43, 0.22),
        (0.125, 0.13),
        (1.005, 1.01),
        (2.675, 2.68),
        (0.005, 0.01),
        (0.0049, 0.0),
        (0.7249999, 0.72),
        (0.0001, 0.0),
        (1.1631, 1.16),
        (0.0, 0.0),
    ],
)
def test_round_half_up_cm(value: float, rounded: float) -> None:
    assert round_half_up_cm(value) == rounded


def test_python_round_would_get_the_method_wrong() -> None:
    assert round(0.215, 2) == 0.21  # the pitfall round_half_up_cm avoids


# --- properties ------------------------------------------------------------------------------

speeds = st.floats(0.0, 3.0)
times = st.floats(0.0, 1.0)
models = st.sampled_from(list(StoppingModel))


def make_inputs(model: StoppingModel, v_h: float, v_r: float, t_r: float, t_s: float):
    if model is StoppingModel.CONSTANT_DECELERATION:
        return SeparationInputs(v_h, v_r, t_r, None, model, deceleration_mps2=1.5)
    return SeparationInputs(v_h, v_r, t_r, t_s, model, stopping_distance_m=0.3)


@given(models, speeds, speeds, times, times, st.booleans())
def test_terms_are_non_negative(model, v_h, v_r, t_r, t_s, rounded) -> None:
    terms = protective_separation(make_inputs(model, v_h, v_r, t_r, t_s), round_to_cm=rounded)
    assert all(term >= 0.0 for term in terms_of(terms))
    assert terms.total_m >= 0.0


@given(models, speeds, speeds, speeds, times, times)
def test_monotone_in_human_speed(model, v_h_a, v_h_b, v_r, t_r, t_s) -> None:
    low, high = sorted((v_h_a, v_h_b))
    s_low = protective_separation(make_inputs(model, low, v_r, t_r, t_s)).total_m
    s_high = protective_separation(make_inputs(model, high, v_r, t_r, t_s)).total_m
    assert s_low <= s_high


@given(models, speeds, speeds, times, times, times, st.booleans())
def test_monotone_in_reaction_time(model, v_h, v_r, t_r_a, t_r_b, t_s, rounded) -> None:
    low, high = sorted((t_r_a, t_r_b))
    s_low = protective_separation(make_inputs(model, v_h, v_r, low, t_s), round_to_cm=rounded)
    s_high = protective_separation(make_inputs(model, v_h, v_r, high, t_s), round_to_cm=rounded)
    assert s_low.total_m <= s_high.total_m + 1e-12


@given(speeds, speeds, times, st.floats(0.1, 10.0))
def test_dynamic_matches_static_constant_deceleration(v_r, v_h, t_r, a) -> None:
    dynamic = dynamic_protective_separation(v_r, v_h, t_r, deceleration_mps2=a)
    static = protective_separation(
        SeparationInputs(v_h, v_r, t_r, None, "constant_deceleration", deceleration_mps2=a)
    )
    assert dynamic.as_dict() == static.as_dict()
