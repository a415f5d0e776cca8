"""Contacts as ISO/TS 15066 counts them: clamps, who caused an unsafe contact, episodes per region.

The geometry is worked by hand on the arm stretched along +x (``Q_HORIZONTAL``: link 4's
capsule on the axis z = 0.34 m from x = 0.4 to 0.6075 m, radius 0.07 m, so its underside
is at z = 0.27 m), with a hand ball of radius 0.05 m.
"""

import dataclasses
import math

import numpy as np
import pytest

from hri_env.cell import load_cell
from hri_env.envs.judging import FrameJudge
from hri_env.geometry import CapsuleSet, capsule_distances
from hri_env.robot.command import Regime
from hri_env.robot.model import RobotModel
from hri_env.robot.motion import JointState
from hri_env.safety import ContactInput, EpisodeMetrics, JudgeInput, SafetyJudge, fixed_pair_speeds
from hri_env.safety.judge import CLAMP, HEAD_EPISODE_REGION, TRANSIENT, ContactVerdict
from hri_env.sim.cell_sim import CellSimulation, SimulationConfig
from hri_env.sim.ground_truth import Contact, Fixture, GroundTruth

CELL = load_cell()
Q_HORIZONTAL = np.array([0.0, math.pi / 2, 0.0, 0.0, 0.0, 0.0, 0.0])
HAND_R = 0.05
HAND_LIMIT_MPS = 1.3527  # 280 N / sqrt(mu 75 N/mm), mu = (1/0.6 + 1/11.95)^-1 = 0.5713 kg
FAR = [0.0, 2.0, 2.0]


def qdot(joint: int, rate: float) -> np.ndarray:
    velocity = np.zeros(7)
    velocity[joint] = rate
    return velocity


def balls(centres, radius=HAND_R, names=("hand", "head")) -> CapsuleSet:
    centres = np.asarray(centres, dtype=float).reshape(-1, 3)
    return CapsuleSet(names[: len(centres)], centres, centres.copy(), np.full(len(centres), radius))


def table_at(top_z_m: float) -> Fixture:
    """A table under link 4 with its top at ``top_z_m``."""
    return Fixture("table", (0.0, -0.6, -0.75), (1.3, 0.6, top_z_m))


def truth_with(robot: RobotModel, *fixtures: Fixture) -> GroundTruth:
    return GroundTruth(robot, ("hand", "head"), ("hand", "skull_forehead"), fixtures=fixtures)


# ----------------------------------------------------------- ground truth: the clamp


def test_a_hand_between_link_4_and_the_table_top_is_pinned(robot_model):
    # Hand centre 0.5 mm into link 4 from below: z = 0.27 - 0.05 + 0.0005 = 0.2205; its
    # underside at 0.1705, 0.5 mm above a table top at 0.17 (within the 1 mm margin).
    # Joint 2 at 0.02 rad/s turns the arm down: the contact point (0.5, 0, 0.27) moves at
    # omega y x r = 0.02 (-0.07, 0, -0.5) = (-0.0014, 0, -0.01) m/s, 0.01 m/s along the
    # normal -z, toward the hand.
    truth = truth_with(robot_model, table_at(0.17))
    hand = [0.5, 0.0, 0.2205]
    (contact,) = truth.reset(0.0, Q_HORIZONTAL, qdot(1, 0.02), balls([hand, FAR])).contacts
    assert contact.link == "iiwa_link_4" and contact.penetration_m == pytest.approx(0.0005)
    np.testing.assert_allclose(contact.normal, [0, 0, -1], atol=1e-12)
    assert contact.robot_normal_speed_mps == pytest.approx(0.01, abs=1e-12)
    assert contact.pinned_against == "table"
    assert contact.closing_speed_mps == pytest.approx(0.01, abs=1e-12)


def test_the_table_a_few_millimetres_lower_pins_nothing(robot_model):
    # Top at 0.165: the hand's underside 5.5 mm above it, beyond 1 mm + 0.5 mm of push.
    truth = truth_with(robot_model, table_at(0.165))
    (contact,) = truth.reset(
        0.0, Q_HORIZONTAL, qdot(1, 0.02), balls([[0.5, 0.0, 0.2205], FAR])
    ).contacts
    assert contact.pinned_against is None and math.isnan(contact.closing_speed_mps)


def test_a_deeper_push_reaches_a_table_the_hand_does_not_touch(robot_model):
    # Centre 6 mm into link 4 (z = 0.226): its underside 6 mm above a top at 0.17, beyond
    # the margin. The rigid hand does not yield; a real one pushed 6 mm down would lie on
    # the table: 6 mm <= 1 mm + 6 mm x (-n . n_table) = 7 mm. The hand does not fit
    # between the link (underside 0.27) and the table: 0.10 m for its 0.10 m.
    truth = truth_with(robot_model, table_at(0.17))
    hand = balls([[0.5, 0.0, 0.226], FAR])
    (contact,) = truth.reset(0.0, Q_HORIZONTAL, qdot(1, 0.02), hand).contacts
    assert contact.penetration_m == pytest.approx(0.006)
    assert contact.pinned_against == "table"
    # With 2.5 mm to spare (top at 0.1675) it fits: 8.5 mm > 1 mm + 6 mm
    truth = truth_with(robot_model, table_at(0.1675))
    (contact,) = truth.reset(0.0, Q_HORIZONTAL, qdot(1, 0.02), hand).contacts
    assert contact.penetration_m == pytest.approx(0.006)
    assert contact.pinned_against is None


def test_a_hand_pushed_sideways_along_the_table_is_not_pinned(robot_model):
    # Hand on the table (top at 0.29 = 0.34 - 0.05) beside link 4 (+y, 0.5 mm in): joint 1
    # pushes it along +y, parallel to the top (n . n_table = 0).
    truth = truth_with(robot_model, table_at(0.29))
    hand = [0.5, 0.07 + HAND_R - 0.0005, 0.34]
    (contact,) = truth.reset(0.0, Q_HORIZONTAL, qdot(0, 0.8), balls([hand, FAR])).contacts
    assert contact.robot_normal_speed_mps == pytest.approx(0.4, abs=1e-12)  # 0.8 x 0.5 m
    assert contact.pinned_against is None


def test_a_link_moving_away_from_the_pinned_hand_closes_at_a_negative_speed(robot_model):
    truth = truth_with(robot_model, table_at(0.17))
    (contact,) = truth.reset(
        0.0, Q_HORIZONTAL, qdot(1, -0.02), balls([[0.5, 0.0, 0.2205], FAR])
    ).contacts
    assert contact.pinned_against == "table"
    assert contact.closing_speed_mps == pytest.approx(-0.01, abs=1e-12)


def test_a_part_between_two_links_closes_at_the_rate_their_gap_shrinks(robot_model):
    # Folded at joints 4 and 6 the flange (link 7) faces the base 8.3 cm away. A ball in
    # the gap, 0.5 mm into each; joint 2 turns the arm, not the base.
    q = np.array([0.0, math.pi / 2, 0.0, -1.7, 0.0, 1.7, 0.0])
    capsules = robot_model.collision_capsules(q)
    base, flange = capsules.names.index("iiwa_link_0"), capsules.names.index("iiwa_link_7")
    gap, on_a, on_b, _ = capsule_distances(capsules, capsules)
    assert gap[base, flange] == pytest.approx(0.083, abs=5e-4)
    centre = 0.5 * (on_a[base, flange] + on_b[base, flange])
    radius = gap[base, flange] / 2 + 0.0005
    truth = GroundTruth(robot_model, ("hand",), ("hand",))
    dt = 1e-6
    for rate in (0.3, -0.3):
        velocity = qdot(1, rate)
        sample = truth.reset(0.0, q, velocity, balls([centre], radius=radius, names=("hand",)))
        by_link = {c.link: c for c in sample.contacts}
        assert set(by_link) == {"iiwa_link_0", "iiwa_link_7"}
        assert by_link["iiwa_link_0"].pinned_against == "iiwa_link_7"
        assert by_link["iiwa_link_7"].pinned_against == "iiwa_link_0"
        assert by_link["iiwa_link_0"].robot_normal_speed_mps == 0.0  # the base stands
        # The closing speed is the rate at which the two surfaces close (finite difference):
        later = robot_model.collision_capsules(q + velocity * dt)
        shrink = (gap[base, flange] - capsule_distances(later, later)[0][base, flange]) / dt
        assert abs(shrink) > 0.1
        for contact in by_link.values():
            assert contact.closing_speed_mps == pytest.approx(shrink, rel=1e-4)


def test_fixture_distances_and_the_cells_table(robot_model):
    table = Fixture.table(CELL)
    np.testing.assert_allclose([table.low_m, table.high_m], [[-0.3, -0.6, -0.75], [1.3, 0.6, 0]])
    arm = CapsuleSet(
        ("above", "inside", "beyond"),
        np.array([[0.5, 0.0, 0.10], [0.5, 0.0, -0.01], [1.5, 0.0, 0.03]]),
        np.array([[0.8, 0.0, 0.10], [0.8, 0.0, 0.05], [1.8, 0.0, 0.43]]),
        np.array([0.04, 0.04, 0.05]),
    )
    distance, normal = table.distance(arm, np.arange(3))
    # above: 0.10 - 0.04; inside: its axis reaches 1 cm into the top, -radius, out through
    # the top; beyond: the start is 0.2 m past the edge x = 1.3, 0.03 above the top.
    np.testing.assert_allclose(distance, [0.06, -0.04, math.hypot(0.2, 0.03) - 0.05])
    np.testing.assert_allclose(normal[:2], [[0, 0, 1], [0, 0, 1]], atol=1e-12)
    np.testing.assert_allclose(normal[2], np.array([0.2, 0.0, 0.03]) / math.hypot(0.2, 0.03))
    with pytest.raises(ValueError, match="low_m <= high_m"):
        Fixture("box", (0.0, 0.0, 1.0), (1.0, 1.0, 0.0))


def test_the_simulation_pins_against_its_table_and_the_frame_judge_passes_it_on(robot_model):
    sim = CellSimulation(CELL, SimulationConfig(cycles=1, sensor="perfect"), model=robot_model)
    assert [f.name for f in sim.ground_truth.fixtures] == ["table"]
    truth = truth_with(robot_model, table_at(0.17))
    rate = qdot(1, 0.02)
    state = JointState(0.0, Q_HORIZONTAL, rate, 0.0, 0.5, 0.01, 0.5, 0, Regime.STOP)
    sample = truth.reset(0.0, Q_HORIZONTAL, rate, balls([[0.5, 0.0, 0.2205], FAR]), state=state)
    frame_judge = FrameJudge(sim)
    judge_input = frame_judge.judge_input(sample, 0.005)
    (contact,) = judge_input.contacts
    assert contact.pinned_against == "table"
    assert contact.closing_speed_mps == pytest.approx(0.01, abs=1e-12)
    two_parts = SafetyJudge(CELL, ("hand", "head"), ("hand", "skull_forehead"))
    (verdict,) = two_parts.assess(judge_input).contacts
    assert verdict.kind == CLAMP and verdict.robot_caused and not verdict.admissible
    # ContactInput's fields are named as Contact's
    names = {f.name for f in dataclasses.fields(Contact)}
    assert {f.name for f in dataclasses.fields(ContactInput)} <= names


# ------------------------------------------------------------------- the judge

PARTS = ("skull", "face", "chest", "r_hand", "l_hand")
REGIONS = ("skull_forehead", "face", "chest", "hand", "hand")


@pytest.fixture
def judge() -> SafetyJudge:
    return SafetyJudge(CELL, PARTS, REGIONS)


def step(judge: SafetyJudge, *contacts: ContactInput, max_speed_mps: float = 0.5):
    n = len(PARTS)
    return judge.assess(
        JudgeInput(
            t_s=0.0,
            dt_s=0.01,
            distance_m=np.full((1, n), 5.0),
            robot_travel_m=np.array([0.2]),
            stop_time_s=0.4,
            robot_max_point_speed_mps=max_speed_mps,
            pair_speeds=fixed_pair_speeds(np.zeros((1, n)), np.zeros((1, n))),
            contacts=contacts,
        )
    )


def test_a_clamp_is_unsafe_at_a_speed_far_below_the_limit(judge):
    # The hand-worked clamp: 0.01 m/s, under 1 % of the hand's 1.3527 m/s.
    (clamp,) = step(
        judge, ContactInput("r_hand", 0.01, 0.0, pinned_against="table", closing_speed_mps=0.01)
    ).contacts
    assert clamp.limit_mps == pytest.approx(HAND_LIMIT_MPS, abs=1e-4)
    assert clamp.kind == CLAMP and not clamp.admissible and clamp.robot_caused
    assert clamp.speed_ratio == math.inf and clamp.charged and clamp.clamp_onset
    assert clamp.pinned_against == "table" and clamp.closing_speed_mps == 0.01


def test_a_pinned_part_the_link_does_not_close_on_is_a_transient(judge):
    # Below the standstill speed (1 mm/s), or opening: judged on speed as any contact.
    for closing in (0.0009, -0.01):
        judge.reset()
        (contact,) = step(
            judge,
            ContactInput("r_hand", 0.0009, 0.0, pinned_against="table", closing_speed_mps=closing),
        ).contacts
        assert contact.kind == TRANSIENT and contact.admissible and not contact.robot_caused
        assert contact.speed_ratio == pytest.approx(0.0009 / HAND_LIMIT_MPS, rel=1e-4)
    with pytest.raises(ValueError, match="closing_speed_mps must be a finite"):
        step(judge, ContactInput("r_hand", 0.0, pinned_against="table"))


def test_a_hand_striking_a_braking_robot_is_unsafe_but_not_robot_caused(judge):
    # Robot braking at 0.02 m/s toward the hand, the hand coming at 2.5 m/s: 2.52 > 1.3527.
    (hit,) = step(judge, ContactInput("r_hand", 0.02, human_speed_mps=2.5)).contacts
    assert not hit.admissible and hit.charged and not hit.robot_caused
    assert hit.robot_share_mps == pytest.approx(0.02) and hit.human_share_mps == pytest.approx(2.5)
    assert hit.relative_speed_mps == pytest.approx(2.52)
    # the robot moving away: its share is 0
    judge.reset()
    (away,) = step(judge, ContactInput("r_hand", -0.3, human_speed_mps=1.4)).contacts
    assert not away.admissible and not away.robot_caused and away.robot_share_mps == 0.0
    assert away.human_share_mps == pytest.approx(1.4)


def test_a_robot_striking_a_still_hand_too_fast_is_unsafe_and_robot_caused(judge):
    (hit,) = step(judge, ContactInput("r_hand", 1.4, human_speed_mps=0.0)).contacts
    assert not hit.admissible and hit.robot_caused and hit.robot_caused_onset
    assert hit.human_share_mps == 0.0
    # together they exceed the limit, the robot alone does not: unsafe, the person's doing
    judge.reset()
    (hit,) = step(judge, ContactInput("r_hand", 1.3, human_speed_mps=0.1)).contacts
    assert not hit.admissible and not hit.robot_caused
    # an unknown part speed counts 0 in the person's share
    judge.reset()
    (hit,) = step(judge, ContactInput("r_hand", 1.0)).contacts
    assert hit.admissible and hit.human_share_mps == 0.0


def test_a_head_contact_is_robot_caused_only_when_the_robot_moves_toward_it(judge):
    # The robot moves (elsewhere), the head comes at 1 m/s: unsafe, not robot-caused.
    (head,) = step(judge, ContactInput("face", 0.0, human_speed_mps=1.0)).contacts
    assert not head.admissible and not head.robot_caused and head.episode_region == "head"
    judge.reset()
    (head,) = step(judge, ContactInput("face", 0.001, human_speed_mps=1.0)).contacts
    assert not head.admissible and head.robot_caused  # at the standstill speed: robot-caused


def test_one_head_strike_on_face_and_skull_counts_once(judge):
    metrics = EpisodeMetrics(PARTS, REGIONS)
    strike = (ContactInput("skull", 0.0, 1.2), ContactInput("face", 0.0, 1.2))
    for contacts in (strike, strike[1:], strike[:1], ()):
        verdict = step(judge, *contacts)
        metrics.record(verdict, "stop")
    first = step(judge)  # nothing: the episode is over
    assert first.contacts == ()
    values = metrics.as_dict()
    assert values["contacts"] == 1 and values["head_contacts"] == 1
    assert values["unsafe_contacts"] == 1 and values["robot_caused_unsafe_contacts"] == 0
    assert values["cost"] == pytest.approx(judge.unsafe_contact_cost)  # charged once, not twice


def test_episodes_are_counted_per_region(judge):
    metrics = EpisodeMetrics(PARTS, REGIONS)
    right, left = ContactInput("r_hand", 0.1), ContactInput("l_hand", 0.1)
    chest = ContactInput("chest", 0.1)
    onsets: list[list[bool]] = []
    for contacts in ((right,), (right, left), (left, chest), (chest,), (), (left,)):
        verdict = step(judge, *contacts)
        metrics.record(verdict, "reduced")
        onsets.append([c.onset for c in verdict.contacts])
    # the hands share one region: left joining right continues its episode; the chest
    # starts its own; the left hand after a gap is a new hand episode
    assert onsets == [[True], [False, False], [False, True], [False], [], [True]]
    assert metrics.as_dict()["contacts"] == 3
    assert all(isinstance(c, ContactVerdict) for c in verdict.contacts)
    assert verdict.contacts[0].episode_region == "hand" != HEAD_EPISODE_REGION


def test_an_episode_counts_unsafe_robot_caused_and_clamp_once_each(judge):
    metrics = EpisodeMetrics(PARTS, REGIONS)
    person = ContactInput("r_hand", 0.02, human_speed_mps=2.0)  # unsafe, the person's doing
    robot = ContactInput("l_hand", 1.6)  # the robot's (same region, same episode)
    clamp = ContactInput("r_hand", 0.02, pinned_against="iiwa_link_6", closing_speed_mps=0.05)
    costs = []
    flags = []
    for contacts in ((person,), (robot,), (robot, clamp), (clamp,), (), (clamp,)):
        verdict = step(judge, *contacts)
        metrics.record(verdict, "reduced")
        costs.append(verdict.contact_cost)
        flags.append([(c.charged, c.robot_caused_onset, c.clamp_onset) for c in verdict.contacts])
    c = judge.unsafe_contact_cost
    assert costs == [c, 0.0, 0.0, 0.0, 0.0, c]
    assert flags == [
        [(True, False, False)],
        [(False, True, False)],
        [(False, False, False), (False, False, True)],
        [(False, False, False)],
        [],
        [(True, True, True)],
    ]
    values = metrics.as_dict()
    assert values["contacts"] == 2 and values["unsafe_contacts"] == 2
    assert values["robot_caused_unsafe_contacts"] == 2 and values["clamp_contacts"] == 2
    assert values["max_contact_speed_ratio"] == math.inf  # the clamp


def test_frame_verdicts_list_the_robot_caused_contacts(judge):
    verdict = step(
        judge, ContactInput("r_hand", 0.02, human_speed_mps=2.0), ContactInput("chest", 0.6)
    )
    assert [c.part for c in verdict.unsafe_contacts] == ["r_hand", "chest"]
    assert [c.part for c in verdict.robot_caused_unsafe_contacts] == ["chest"]
