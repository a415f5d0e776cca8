import dataclasses
import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from hri_env.standard.pfl import (
    BODY_MODEL,
    max_relative_speed,
    pfl_table,
    reduced_mass_kg,
    robot_effective_mass_kg,
    transfer_energy_j,
)

IIWA_MASS_KG = 23.9
M_R = 11.95  # 23.9 / 2 + 0


def test_body_model_matches_annex_a_table_in_order() -> None:
    rows = [
        (r.name, r.max_pressure_n_per_cm2, r.max_force_n, r.spring_constant_n_per_mm,
         r.effective_mass_kg, r.contact_permitted)
        for r in BODY_MODEL.values()
    ]  # fmt: skip
    assert rows == [
        ("skull_forehead", 110, 130, 150, 4.4, False),
        ("face", 110, 65, 75, 4.4, False),
        ("neck", 140, 150, 50, 1.2, True),
        ("back_shoulders", 160, 210, 35, 40, True),
        ("chest", 120, 140, 25, 40, True),
        ("abdomen", 140, 110, 10, 40, True),
        ("pelvis", 210, 180, 25, 40, True),
        ("upper_arm", 190, 150, 30, 3, True),
        ("lower_arm", 180, 160, 40, 2, True),
        ("hand", 190, 140, 75, 0.6, True),
        ("thigh", 220, 220, 50, 75, True),
        ("lower_leg", 210, 130, 60, 75, True),
    ]
    assert all(name == region.name for name, region in BODY_MODEL.items())


def test_body_model_is_read_only_and_regions_frozen() -> None:
    with pytest.raises(TypeError):
        BODY_MODEL["chest"] = BODY_MODEL["hand"]  # type: ignore[index]
    with pytest.raises(dataclasses.FrozenInstanceError):
        BODY_MODEL["chest"].max_force_n = 1e6  # type: ignore[misc]


def test_transient_limits_are_twice_quasi_static() -> None:
    chest = BODY_MODEL["chest"]
    assert chest.transient_pressure_n_per_cm2 == 240.0
    assert chest.transient_force_n == 280.0
    assert chest.spring_constant_n_per_m == 25000.0
    for name in ("skull_forehead", "face"):
        assert BODY_MODEL[name].transient_pressure_n_per_cm2 == 0.0
        assert BODY_MODEL[name].transient_force_n == 0.0


def test_masses() -> None:
    assert robot_effective_mass_kg(IIWA_MASS_KG, 0.0) == pytest.approx(M_R)
    assert robot_effective_mass_kg(IIWA_MASS_KG, 1.5) == pytest.approx(13.45)
    assert reduced_mass_kg(40.0, M_R) == pytest.approx(9.2012, abs=1e-4)
    assert reduced_mass_kg(40.0, M_R) == pytest.approx(reduced_mass_kg(M_R, 40.0))
    assert reduced_mass_kg(2.0, 2.0) == pytest.approx(1.0)


def test_transfer_energy() -> None:
    assert transfer_energy_j(240.0, 25.0) == pytest.approx(240.0**2 / (2 * 25000.0))
    assert transfer_energy_j(240.0, 25.0) == pytest.approx(1.152)
    assert transfer_energy_j(0.0, 25.0) == 0.0


def test_chest_hand_check_from_the_method() -> None:
    limit = max_relative_speed("chest", robot_effective_mass_kg(IIWA_MASS_KG, 0.0))
    mu = 1.0 / (1.0 / 40.0 + 1.0 / 11.95)
    assert limit.reduced_mass_kg == pytest.approx(mu)
    assert limit.speed_from_pressure_mps == pytest.approx(240.0 / math.sqrt(mu * 25000.0))
    assert limit.speed_from_pressure_mps == pytest.approx(0.5004, abs=1e-4)
    assert limit.speed_from_force_mps == pytest.approx(0.5838, abs=1e-4)
    assert limit.max_relative_speed_mps == limit.speed_from_pressure_mps
    assert limit.limiting == "pressure"
    assert limit.contact_force_n == 240.0
    assert limit.transfer_energy_j == pytest.approx(1.152)
    assert limit.max_relative_speed_mps > 0.42  # the method's reduced speed is conservative


@pytest.mark.parametrize(
    ("region", "m_h", "k_n_per_m", "pressure_force_n", "force_n", "speeds", "limiting"),
    [
        ("hand", 0.6, 75000.0, 380.0, 280.0, (1.8358, 1.3527), "force"),
        ("lower_arm", 2.0, 40000.0, 360.0, 320.0, (1.3752, 1.2224), "force"),
        ("upper_arm", 3.0, 30000.0, 380.0, 300.0, (1.4168, 1.1185), "force"),
        ("neck", 1.2, 50000.0, 280.0, 300.0, (1.1991, 1.2848), "pressure"),
        ("abdomen", 40.0, 10000.0, 280.0, 220.0, (0.9231, 0.7253), "force"),
    ],
)
def test_other_regions_by_hand(region, m_h, k_n_per_m, pressure_force_n, force_n, speeds, limiting):
    limit = max_relative_speed(region, M_R)
    mu = 1.0 / (1.0 / m_h + 1.0 / M_R)
    root = math.sqrt(mu * k_n_per_m)
    assert limit.speed_from_pressure_mps == pytest.approx(pressure_force_n / root)
    assert limit.speed_from_force_mps == pytest.approx(force_n / root)
    assert (limit.speed_from_pressure_mps, limit.speed_from_force_mps) == pytest.approx(
        speeds, abs=1e-4
    )
    assert limit.limiting == limiting
    lower_force = min(pressure_force_n, force_n)
    assert limit.max_relative_speed_mps == pytest.approx(lower_force / root)
    assert limit.transfer_energy_j == pytest.approx(lower_force**2 / (2 * k_n_per_m))


def test_larger_contact_area_moves_the_limit_to_force() -> None:
    limit = max_relative_speed(BODY_MODEL["chest"], M_R, contact_area_cm2=2.0)
    assert limit.speed_from_pressure_mps == pytest.approx(2 * 0.5004, abs=2e-4)
    assert limit.limiting == "force"
    assert limit.max_relative_speed_mps == pytest.approx(0.5838, abs=1e-4)
    assert limit.contact_force_n == 280.0


@pytest.mark.parametrize("region", ["skull_forehead", "face"])
def test_head_regions_permit_no_contact(region: str) -> None:
    limit = max_relative_speed(region, M_R)
    assert limit.limiting == "no_contact"
    assert limit.max_relative_speed_mps == 0.0
    assert limit.speed_from_pressure_mps == 0.0
    assert limit.speed_from_force_mps == 0.0
    assert limit.transfer_energy_j == 0.0


def test_pfl_table_covers_every_region_in_order() -> None:
    table = pfl_table(M_R, 1.0)
    assert list(table) == list(BODY_MODEL)
    assert table["chest"] == max_relative_speed("chest", M_R, 1.0)
    permitted = [limit for limit in table.values() if limit.limiting != "no_contact"]
    assert min(permitted, key=lambda limit: limit.max_relative_speed_mps).region == "lower_leg"


@given(st.floats(0.5, 100.0), st.floats(0.5, 100.0), st.sampled_from(list(BODY_MODEL)))
def test_heavier_robot_allows_lower_speed(mass_a: float, mass_b: float, region: str) -> None:
    light, heavy = sorted((mass_a, mass_b))
    fast = max_relative_speed(region, light).max_relative_speed_mps
    slow = max_relative_speed(region, heavy).max_relative_speed_mps
    assert 0.0 <= slow <= fast


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: max_relative_speed("chest", 0.0), "robot_effective_mass_kg must be a finite"),
        (lambda: max_relative_speed("chest", -1.0), "robot_effective_mass_kg .* > 0, got -1.0"),
        (lambda: max_relative_speed("chest", 10.0, 0.0), "contact_area_cm2 .* > 0, got 0.0"),
        (lambda: max_relative_speed("chest", math.nan), "robot_effective_mass_kg"),
        (lambda: max_relative_speed("belly", 10.0), "unknown body region 'belly'; expected one"),
        (lambda: reduced_mass_kg(0.0, 1.0), "human_mass_kg must be a finite number > 0"),
        (lambda: reduced_mass_kg(1.0, math.inf), "robot_mass_kg must be a finite number > 0"),
        (lambda: robot_effective_mass_kg(0.0, 0.0), "moving_mass_kg .* > 0"),
        (lambda: robot_effective_mass_kg(23.9, -1.0), "payload_kg must be a finite number >= 0"),
        (lambda: transfer_energy_j(-1.0, 25.0), "force_n must be a finite number >= 0"),
        (lambda: transfer_energy_j(1.0, 0.0), "spring_constant_n_per_mm .* > 0"),
        (lambda: pfl_table("10"), "robot_effective_mass_kg .* got '10'"),
        (lambda: pfl_table("heavy"), "robot_effective_mass_kg .* got 'heavy'"),
    ],
)
def test_validation_names_the_value(call, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        call()
