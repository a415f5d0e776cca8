import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from hri_env.cell import load_cell
from hri_env.human.body import BodyModel
from hri_env.safety import (
    STANDSTILL_SPEED_MPS,
    UNSAFE_CONTACT_COST,
    ContactInput,
    JudgeInput,
    SafetyJudge,
    fixed_pair_speeds,
)
from hri_env.safety.judge import FixedPairSpeeds
from hri_env.standard.pfl import max_relative_speed

CELL = load_cell()
CHEST_LIMIT_MPS = 0.5004  # 240 N / sqrt(mu k), mu = (1/40 + 1/11.95)^-1, k = 25 N/mm
Z_R = 0.0001  # the paper cell's Z_r (C = Z_d = 0)
PARTS = ("skull", "chest", "r_hand")
REGIONS = ("skull_forehead", "chest", "hand")


def judge(**kwargs: object) -> SafetyJudge:
    return SafetyJudge(CELL, PARTS, REGIONS, **kwargs)


def sample(
    distance_m: list[float] | list[list[float]],
    toward_mps: list[float] | list[list[float]],
    *,
    travel_m: list[float] | None = None,
    stop_time_s: float = 0.4,
    human_toward_mps: list[float] | list[list[float]] | None = None,
    human_speed_mps: list[float] | None = None,
    max_speed_mps: float | None = None,
    contacts: tuple[ContactInput, ...] = (),
    dt_s: float = 0.005,
    masses: list[float] | None = None,
) -> JudgeInput:
    """One link (1-D lists) or several (2-D lists: links x parts)."""
    distance = np.atleast_2d(np.array(distance_m, dtype=float))
    toward = np.atleast_2d(np.array(toward_mps, dtype=float))
    human = np.zeros_like(toward) if human_toward_mps is None else np.atleast_2d(human_toward_mps)
    if max_speed_mps is None:
        max_speed_mps = max(1.0, float(np.nanmax(toward)))
    return JudgeInput(
        t_s=1.0,
        dt_s=dt_s,
        distance_m=distance,
        robot_travel_m=np.full(len(distance), 0.2) if travel_m is None else np.array(travel_m),
        stop_time_s=stop_time_s,
        robot_max_point_speed_mps=max_speed_mps,
        human_speed_mps=None if human_speed_mps is None else np.array(human_speed_mps),
        pair_speeds=fixed_pair_speeds(toward, human),
        contacts=contacts,
        robot_effective_mass_kg=None if masses is None else np.array(masses),
    )


def hand_separation_m(travel_m: float, t_s: float, measured_mps: float = 0.0) -> float:
    """ISO 13855 by hand: K = 2.0 if that gives <= 0.5 m, else 1.6 and >= 0.5 m."""
    rest = travel_m + Z_R
    near = 2.0 * t_s + rest
    standard = near if near <= 0.5 else max(1.6 * t_s + rest, 0.5)
    return max(standard, measured_mps * t_s + rest)


def test_pfl_limits_per_part_from_the_cell() -> None:
    j = judge()
    assert j.pfl_limit_mps[0] == 0.0  # skull: no contact permitted
    assert j.pfl_limit_mps[1] == pytest.approx(CHEST_LIMIT_MPS, abs=5e-5)
    assert j.pfl_limit_mps[2] == max_relative_speed("hand", 11.95).max_relative_speed_mps
    assert j.head.tolist() == [True, False, False]


def test_chest_within_pfl_is_no_violation_even_inside_the_separation() -> None:
    verdict = judge().assess(sample([5.0, 0.5, 5.0], [0.0, 0.3, 0.0]))
    # 2.0 x 0.4 + 0.2 + 1e-4 > 0.5, so K = 1.6: 0.64 + 0.2001 = 0.8401 m
    assert verdict.required_separation_m[0, 1] == pytest.approx(0.8401, abs=1e-12)
    assert verdict.required_separation_m[0, 1] == pytest.approx(hand_separation_m(0.2, 0.4))
    assert verdict.separation_margin_m[1] == pytest.approx(0.5 - 0.8401)
    assert verdict.relative_speed_mps[1] == pytest.approx(0.3)
    assert math.isnan(verdict.relative_speed_mps[0])  # SSM holds for the skull
    assert not verdict.violation
    assert verdict.violating_parts == ()
    assert verdict.cost == 0.0


def test_chest_above_pfl_the_separation_decides() -> None:
    inside = judge().assess(sample([5.0, 0.5, 5.0], [0.0, 0.6, 0.0]))
    assert inside.violation
    assert inside.violating_parts == ("chest",)
    assert inside.violating.tolist() == [False, True, False]
    assert inside.violation_cost == inside.cost == 0.005
    assert not judge().assess(sample([5.0, 0.8402, 5.0], [0.0, 0.6, 0.0])).violation
    assert judge().assess(sample([5.0, 0.8400, 5.0], [0.0, 0.6, 0.0])).violation


def test_iso13855_approach_speed_switches_on_the_distance() -> None:
    # Short stop: 2.0 x 0.1 + 0.05 + 1e-4 = 0.2501 m <= 0.5, so K = 2.0 stands.
    near = judge().assess(sample([5.0, 0.2, 5.0], [0.0, 0.6, 0.0], travel_m=[0.05],
                                 stop_time_s=0.1))  # fmt: skip
    assert near.required_separation_m[0, 1] == pytest.approx(0.2501, abs=1e-12)
    # 2.0 x 0.2 + 0.15 + 1e-4 = 0.5501 > 0.5: K = 1.6 gives 0.4701, raised to 0.5 m.
    floor = judge().assess(sample([5.0, 0.2, 5.0], [0.0, 0.6, 0.0], travel_m=[0.15],
                                  stop_time_s=0.2))  # fmt: skip
    assert floor.required_separation_m[0, 1] == pytest.approx(0.5, abs=1e-12)


def test_measured_part_speed_above_the_standard_raises_the_separation() -> None:
    # A hand measured at 2.5 m/s: 2.5 x 0.4 + 0.2001 = 1.2001 m instead of 0.8401 m.
    verdict = judge().assess(
        sample([5.0, 5.0, 1.0], [0.0, 0.0, 2.0], human_speed_mps=[0.0, math.nan, 2.5])
    )
    assert verdict.required_separation_m[0].tolist() == pytest.approx([0.8401, 0.8401, 1.2001])
    assert verdict.violating_parts == ("r_hand",)  # 1.0 < 1.2001 and 2.0 m/s > the hand limit
    assert not judge().assess(sample([5.0, 5.0, 1.0], [0.0, 0.0, 2.0])).violation


def test_every_link_is_judged_the_farther_faster_one_violates() -> None:
    # Link 0 is closest to the chest but does not approach; link 1 is farther and fast.
    verdict = judge().assess(
        sample([[5.0, 0.3, 5.0], [5.0, 0.6, 5.0]], [[0.0, 0.0, 0.0], [0.0, 0.9, 0.0]])
    )
    assert verdict.distance_m[1] == 0.3  # the part's separation: its closest link
    assert verdict.violating_pairs.tolist() == [[False, False, False], [False, True, False]]
    assert verdict.violating_parts == ("chest",)
    assert verdict.relative_speed_mps[1] == pytest.approx(0.9)


def test_the_binding_pair_is_the_violated_one_else_the_smallest_margin() -> None:
    # Link 0 is closest to the chest but still; link 1 is farther and fast: it violates
    # and binds, though link 0's margin is smaller.
    violated = judge().assess(
        sample([[5.0, 0.3, 5.0], [5.0, 0.6, 5.0]], [[0.0, 0.0, 0.0], [0.0, 0.9, 0.0]])
    )
    assert violated.binding_pair() == (1, 1)
    # Nothing approaches: the smallest margin d - S binds (same S for every pair here).
    calm = judge().assess(sample([[5.0, 2.0, 1.5], [5.0, 1.2, 5.0]], [[0.0] * 3] * 2))
    assert not calm.violation and calm.binding_pair() == (1, 1)
    assert calm.pair_distance_m[1, 1] == 1.2
    nobody = judge().assess(sample([[np.nan] * 3], [[0.0] * 3]))
    assert nobody.binding_pair() is None


def test_part_speeds_are_asked_for_only_where_they_can_decide() -> None:
    asked = []

    class Counting(FixedPairSpeeds):
        def human_toward(self, mask):
            asked.append(int(mask.sum()))
            return super().human_toward(mask)

    speeds = Counting(np.array([[0.0, 0.3, 2.0]]), np.array([[0.0, 0.3, 0.0]]))
    base = sample([0.1, 0.1, 0.1], [0.0, 0.0, 0.0])
    bound = np.array([0.0, 0.4, 0.0])  # the parts' point speeds now
    verdict = judge().assess(
        dataclasses.replace(base, pair_speeds=speeds, part_point_speed_bound_mps=bound)
    )
    # skull: robot 0 + part at most 0 -> decided; hand: robot 2.0 > limit -> decided;
    # chest: robot 0.3 + part up to 0.4 could exceed 0.5004 -> asked (0.3 more: 0.6).
    assert asked == [1]
    assert verdict.violating_parts == ("chest", "r_hand")
    assert verdict.relative_speed_mps[1] == pytest.approx(0.6)


def test_pfl_takes_the_instantaneous_part_speed_not_the_windowed_one() -> None:
    # The chest averaged 0.1 m/s over the S_h window but moves 0.3 m/s toward the robot
    # now: robot 0.3 + 0.3 > 0.5004. The windowed speed must not skip the question.
    speeds = FixedPairSpeeds(np.array([[0.0, 0.3, 0.0]]), np.array([[0.0, 0.3, 0.0]]))
    base = sample([0.1, 0.1, 0.1], [0.0, 0.0, 0.0], human_speed_mps=[0.0, 0.1, 0.0])
    verdict = judge().assess(dataclasses.replace(base, pair_speeds=speeds))
    assert verdict.violating_parts == ("chest",)
    assert verdict.relative_speed_mps[1] == pytest.approx(0.6)
    # With the point-speed bound of that instant (0.35 m/s) it is asked, and fails, too.
    bounded = dataclasses.replace(
        base, pair_speeds=speeds, part_point_speed_bound_mps=np.array([0.0, 0.35, 0.0])
    )
    assert judge().assess(bounded).violating_parts == ("chest",)


def test_pfl_on_the_relative_speed_by_hand() -> None:
    # Robot 0.3 m/s toward the chest is within 0.5004 m/s; with the chest moving 0.25 m/s
    # toward the robot the relative speed 0.55 m/s is not.
    robot_only = judge().assess(sample([5.0, 0.5, 5.0], [0.0, 0.3, 0.0]))
    both = judge().assess(
        sample([5.0, 0.5, 5.0], [0.0, 0.3, 0.0], human_toward_mps=[0.0, 0.25, 0.0])
    )
    assert not robot_only.violation and both.violating_parts == ("chest",)
    assert both.relative_speed_mps[1] == pytest.approx(0.55)
    # A part moving away does not lower the robot's speed; unknown (NaN) counts 0.
    away = judge().assess(
        sample([5.0, 0.5, 5.0], [0.0, 0.6, 0.0], human_toward_mps=[0.0, -1.0, math.nan])
    )
    assert away.relative_speed_mps[1] == pytest.approx(0.6) and away.violation


def test_stop_bound_enters_the_separation() -> None:
    verdict = judge().assess(sample([5.0, 0.5, 5.0], [0.0, 0.6, 0.0], travel_m=[0.7],
                                    stop_time_s=0.9))  # fmt: skip
    assert verdict.required_separation_m[0, 1] == pytest.approx(1.6 * 0.9 + 0.7 + Z_R)


def test_head_approached_inside_the_separation_is_a_violation() -> None:
    approach = STANDSTILL_SPEED_MPS * 2
    verdict = judge().assess(sample([0.5, 5.0, 5.0], [approach, 0.0, 0.0]))
    assert verdict.violating_parts == ("skull",)
    # Below the standstill speed an approach is no approach.
    creeping = judge().assess(sample([0.5, 5.0, 5.0], [STANDSTILL_SPEED_MPS / 2, 0.0, 0.0]))
    assert not creeping.violation


@given(st.floats(0.0, 5.0), st.floats(0.0, 1.0), st.floats(0.0, 1.0), st.sampled_from([0, 1, 2]))
def test_outside_the_separation_no_violation_at_any_speed(
    speed_mps: float, stop_time_s: float, travel_m: float, part: int
) -> None:
    toward = [0.0, 0.0, 0.0]
    toward[part] = speed_mps
    distance = [10.0, 10.0, 10.0]
    distance[part] = hand_separation_m(travel_m, stop_time_s) + 1e-9
    verdict = judge().assess(sample(distance, toward, travel_m=[travel_m], stop_time_s=stop_time_s))
    assert not verdict.violation


def test_moving_away_is_clipped_to_zero_and_pfl_holds() -> None:
    verdict = judge().assess(sample([0.1, 0.1, 0.1], [-0.5, -2.0, -1.0]))
    assert verdict.relative_speed_mps.tolist() == [0.0, 0.0, 0.0]
    assert verdict.required_separation_m[0] == pytest.approx(np.full(3, 0.8401))
    assert not verdict.violation


def test_standstill_cannot_violate() -> None:
    below = STANDSTILL_SPEED_MPS * 0.9
    verdict = judge().assess(sample([0.1, 0.1, 0.1], [2.0, 2.0, 2.0], max_speed_mps=below))
    assert not verdict.moving
    assert not verdict.violation
    assert verdict.separation_margin_m[1] < 0
    moving = judge().assess(sample([0.1, 0.1, 0.1], [2.0, 2.0, 2.0], max_speed_mps=2.0))
    assert moving.violating_parts == PARTS


def test_absent_part_is_not_judged() -> None:
    verdict = judge().assess(sample([math.nan, 0.1, 5.0], [math.nan, 2.0, 0.0]))
    assert verdict.violating_parts == ("chest",)
    assert math.isnan(verdict.separation_margin_m[0]) and math.isnan(verdict.distance_m[0])


@given(st.floats(0.0, 2.0), st.floats(0.0, 3.0), st.floats(0.0, 0.3), st.floats(0.0, 0.01))
def test_separation_equals_iso13855_by_hand(
    stop_time_s: float, travel_m: float, c_m: float, z_r_m: float
) -> None:
    ssm = dataclasses.replace(
        CELL.ssm, intrusion_distance_m=c_m, robot_position_uncertainty_m=z_r_m
    )
    j = SafetyJudge(dataclasses.replace(CELL, ssm=ssm), PARTS, REGIONS)
    got = j.required_separation_m(np.array([travel_m]), stop_time_s)
    rest = travel_m + c_m + z_r_m
    near = 2.0 * stop_time_s + rest
    expected = near if near <= 0.5 else max(1.6 * stop_time_s + rest, 0.5)
    assert got.shape == (1, 3)
    assert got[0] == pytest.approx([expected] * 3, rel=1e-12, abs=1e-15)


@pytest.mark.parametrize("mass_kg", [0.5, 3.0, 11.95, 40.0])
def test_per_sample_effective_mass_equals_the_standard(mass_kg: float) -> None:
    j = judge()
    got = j.pfl_limits_mps(np.full(3, mass_kg))
    expected = [max_relative_speed(r, mass_kg).max_relative_speed_mps for r in REGIONS]
    assert got == pytest.approx(expected, rel=1e-12)
    # A heavier robot lowers the chest limit, and the sample's mass is what decides.
    heavy = j.assess(sample([5.0, 0.5, 5.0], [0.0, 0.45, 0.0], masses=[40.0] * 3))
    assert heavy.pfl_limit_mps[1] < 0.45 and heavy.violating_parts == ("chest",)


def test_infinite_effective_mass_uses_the_human_mass_alone() -> None:
    # chest: 240 N / sqrt(40 kg x 25000 N/m) = 0.24 m/s
    assert judge().pfl_limits_mps(np.array([1.0, math.inf, 1.0]))[1] == pytest.approx(0.24)


def test_judge_uses_the_given_mass_instead_of_the_cell() -> None:
    j = judge(robot_effective_mass_kg=40.0)
    assert j.pfl_limit_mps[1] == max_relative_speed("chest", 40.0).max_relative_speed_mps


def test_whole_body_model() -> None:
    body = BodyModel(1.75)
    j = SafetyJudge(CELL, body.names, body.regions)
    n = len(body.names)
    heads = [name for name, head in zip(body.names, j.head, strict=True) if head]
    assert sorted(heads) == ["face", "skull"]
    verdict = j.assess(
        JudgeInput(
            t_s=0.0,
            dt_s=0.005,
            distance_m=np.full((1, n), 0.3),
            robot_travel_m=np.array([0.2]),
            stop_time_s=0.43,
            robot_max_point_speed_mps=0.45,
            pair_speeds=fixed_pair_speeds(np.full((1, n), 0.45), np.zeros((1, n))),
        )
    )
    expected = {name for name, lim in zip(body.names, j.pfl_limit_mps, strict=True) if lim < 0.45}
    assert set(verdict.violating_parts) == expected
    assert {"skull", "face", "r_lower_leg", "l_lower_leg"} <= expected
    assert "chest" not in expected  # 0.45 < 0.5004


# ------------------------------------------------------------------ contacts


def test_contact_classification() -> None:
    contacts = (
        ContactInput("chest", 0.3, human_speed_mps=0.1),
        ContactInput(2, 2.0),
        ContactInput("skull", 0.0),
        ContactInput("chest", -0.4, region="back_shoulders"),
    )
    verdict = judge().assess(sample([-0.01, -0.002, 0.0], [0.0, 0.3, 2.0], contacts=contacts))
    chest, hand, skull, back = verdict.contacts
    assert chest.admissible and not chest.head and chest.onset
    assert chest.relative_speed_mps == pytest.approx(0.4)  # robot 0.3 + chest 0.1
    assert chest.speed_ratio == pytest.approx(0.4 / CHEST_LIMIT_MPS, rel=1e-4)
    assert chest.human_speed_mps == 0.1
    hand_limit = max_relative_speed("hand", 11.95).max_relative_speed_mps
    assert not hand.admissible and hand.part == "r_hand" and hand.speed_ratio == 2.0 / hand_limit
    assert skull.head and not skull.admissible and skull.speed_ratio == math.inf
    assert back.region == "back_shoulders" and back.admissible
    assert back.robot_normal_speed_mps == 0.0 and back.speed_ratio == 0.0
    assert [c.part for c in verdict.unsafe_contacts] == ["r_hand", "skull"]
    assert verdict.contact_cost == 2 * UNSAFE_CONTACT_COST
    assert verdict.cost == verdict.violation_cost + verdict.contact_cost


def test_contact_admissibility_uses_the_relative_speed() -> None:
    # 0.3 m/s alone is within the chest's 0.5004 m/s; the chest coming at 0.3 m/s is not.
    contacts = (ContactInput("chest", 0.3, human_speed_mps=0.3),)
    (chest,) = judge().assess(sample([1.0, 0.0, 1.0], [0.0, 0.3, 0.0], contacts=contacts)).contacts
    assert not chest.admissible and chest.relative_speed_mps == pytest.approx(0.6)
    away = (ContactInput("chest", 0.3, human_speed_mps=-0.5),)
    (chest,) = judge().assess(sample([1.0, 0.0, 1.0], [0.0, 0.3, 0.0], contacts=away)).contacts
    assert chest.admissible and chest.relative_speed_mps == pytest.approx(0.3)


def test_head_contact_at_standstill_is_admissible() -> None:
    verdict = judge().assess(
        sample([0.0, 1.0, 1.0], [0.0, 0.0, 0.0], max_speed_mps=0.0,
               contacts=(ContactInput("skull", 0.0),))
    )  # fmt: skip
    (skull,) = verdict.contacts
    assert skull.admissible and skull.speed_ratio == 0.0 and verdict.cost == 0.0


def test_contact_uses_its_own_effective_mass() -> None:
    contact = ContactInput("chest", 0.3, robot_effective_mass_kg=math.inf)
    (verdict,) = judge().assess(sample([1.0, 0.0, 1.0], [0, 0.3, 0], contacts=(contact,))).contacts
    assert verdict.limit_mps == pytest.approx(0.24) and not verdict.admissible


def test_contact_cost_is_charged_once_per_episode() -> None:
    j = judge()
    fast = (ContactInput("r_hand", 2.0), ContactInput("r_hand", 1.5))  # two links, one part
    slow = (ContactInput("r_hand", 0.1),)
    costs, onsets, charged = [], [], []
    for contacts in (slow, fast, fast, slow, (), fast):
        verdict = j.assess(sample([1.0, 1.0, 0.0], [0.0, 0.0, 0.0], contacts=contacts))
        costs.append(verdict.contact_cost)
        onsets.append([c.onset for c in verdict.contacts])
        charged.append([c.charged for c in verdict.contacts])
    c = UNSAFE_CONTACT_COST
    assert costs == [0.0, c, 0.0, 0.0, 0.0, c]
    assert onsets == [[True], [False, False], [False, False], [False], [], [True, False]]
    assert charged == [[False], [True, False], [False, False], [False], [], [True, False]]
    j.reset()
    again = j.assess(sample([1.0, 1.0, 0.0], [0.0, 0.0, 0.0], contacts=fast))
    assert again.contacts[0].onset and again.contact_cost == c


def test_assess_is_deterministic() -> None:
    s = sample([0.2, 0.5, 0.1], [0.3, 0.6, 1.5], contacts=(ContactInput(1, 0.6),))
    a, b = judge().assess(s), judge().assess(s)
    assert a.violating_parts == b.violating_parts and a.cost == b.cost
    assert np.array_equal(a.required_separation_m, b.required_separation_m)
    assert np.array_equal(a.relative_speed_mps, b.relative_speed_mps, equal_nan=True)
    assert a.contacts == b.contacts


# ---------------------------------------------------------------- bad input


def test_constructor_rejects_bad_parts() -> None:
    with pytest.raises(ValueError, match="equal length, got 3 names and 2 regions"):
        SafetyJudge(CELL, PARTS, REGIONS[:2])
    with pytest.raises(ValueError, match="distinct"):
        SafetyJudge(CELL, ("a", "a"), ("chest", "chest"))
    with pytest.raises(ValueError, match="unknown body region 'belly'; expected one of"):
        SafetyJudge(CELL, ("a",), ("belly",))
    with pytest.raises(ValueError, match=r"standstill_speed_mps must be > 0"):
        judge(standstill_speed_mps=0.0)
    with pytest.raises(ValueError, match=r"unsafe_contact_cost must be a finite number >= 0"):
        judge(unsafe_contact_cost=-1.0)
    with pytest.raises(ValueError, match="robot_effective_mass_kg must be a finite number > 0"):
        judge(robot_effective_mass_kg=-3.0)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"distance_m": np.ones((1, 2))}, r"must have shape \(L, 3\) and robot_travel_m"),
        ({"robot_travel_m": np.ones(2)}, r"must have shape \(L, 3\) and robot_travel_m \(L,\)"),
        ({"robot_travel_m": np.array([-0.1])}, r"robot_travel_m must be finite and >= 0"),
        ({"human_speed_mps": np.ones(2)}, r"human_speed_mps must have shape \(3,\)"),
        ({"dt_s": -0.1}, r"JudgeInput.dt_s must be a finite number >= 0"),
        ({"stop_time_s": math.nan}, r"stop_time_s must be a finite number"),
        ({"robot_max_point_speed_mps": "fast"}, r"robot_max_point_speed_mps must be a finite"),
        ({"pair_speeds": None}, r"pair_speeds is needed while the robot moves"),
        (
            {"pair_speeds": fixed_pair_speeds(np.full((1, 3), math.inf), np.zeros((1, 3)))},
            r"pair_speeds.robot_toward must return 3 finite speeds",
        ),
        ({"robot_effective_mass_kg": np.array([1.0, 0.0, 1.0])}, r"values > 0 \(kg, inf"),
        ({"contacts": (ContactInput("knee", 0.1),)}, r"unknown part 'knee'; expected one of"),
        ({"contacts": (ContactInput(3, 0.1),)}, r"an index in \[0, 3\), got 3"),
        ({"contacts": (ContactInput(1, 0.1, region="belly"),)}, r"unknown body region 'belly'"),
        ({"contacts": (ContactInput(1, math.nan),)}, r"robot_normal_speed_mps must be a finite"),
        (
            {"contacts": (ContactInput(1, 0.1, robot_effective_mass_kg=-1.0),)},
            r"ContactInput.robot_effective_mass_kg must be > 0",
        ),
    ],
)
def test_assess_rejects_bad_input(change: dict[str, object], message: str) -> None:
    bad = dataclasses.replace(sample([0.1, 0.1, 0.1], [0.0, 0.0, 0.0]), **change)
    with pytest.raises(ValueError, match=message):
        judge().assess(bad)


def test_the_compiled_separation_has_the_digits_of_the_numpy_formulation():
    """Required separations and SSM verdicts, a batch of samples at once: ties, NaN, signed
    zeros, unknown speeds; each sample's rows are the numpy formulation's of that sample."""
    from hri_env.safety.judge_kernel import separation
    from hri_env.standard.ssm import iso13855_separation_m

    rng = np.random.default_rng(0)
    for trial in range(200):
        samples = int(rng.integers(1, 12))
        distance = rng.choice([0.0, -0.0, 0.25, 0.3, 0.5, 1.0, np.nan], size=(samples, 8, 17))
        if trial % 3 == 0:
            distance = rng.uniform(-0.1, 2.0, size=(samples, 8, 17))
        rest = rng.choice([0.0, 0.1, 0.2, 0.25], size=(samples, 8)) + 0.2
        stop_s = rng.choice([0.0, 0.1, 0.3], size=samples)
        measured = rng.random(samples) < 0.5
        human = rng.choice([np.nan, -0.0, 0.0, 1.0, 2.0], size=(samples, 17))
        required = np.empty(distance.shape)
        fails = np.empty(distance.shape, dtype=bool)
        any_fail = np.empty(samples, dtype=bool)
        standard = iso13855_separation_m(stop_s[:, None], rest)
        separation(distance, rest, standard, stop_s, human, measured, required, fails, any_fail)
        for k in range(samples):
            alone = iso13855_separation_m(stop_s[k], rest[k][:, None])
            expected = (
                np.fmax(alone, human[k][None, :] * stop_s[k] + rest[k][:, None])
                if measured[k]
                else np.broadcast_to(alone, distance[k].shape)
            )
            assert required[k].tobytes() == np.ascontiguousarray(expected).tobytes()
            below = distance[k] < expected
            assert np.array_equal(fails[k], below) and any_fail[k] == below.any()


def test_the_compiled_binding_pair_is_nanargmin_of_the_margins():
    """Ties, NaN, absent parts, signed zeros, violating masks: numpy's index every time."""
    from hri_env.safety.judge_kernel import binding

    rng = np.random.default_rng(1)
    for trial in range(3000):
        distance = rng.choice([0.0, -0.0, 0.25, 0.5, np.nan], size=(8, 17))
        required = rng.choice([0.0, -0.0, 0.25, 0.5], size=(8, 17))
        if trial % 5 == 0:
            distance[:] = np.nan  # nobody present
        mask = rng.random((8, 17)) < 0.05
        violated = bool(trial % 2 and mask.any())
        margin = distance - required
        if violated:
            margin = np.where(mask, margin, np.inf)
        expected = -1 if not violated and np.isnan(margin).all() else int(np.nanargmin(margin))
        assert binding(distance, required, mask, violated) == expected
