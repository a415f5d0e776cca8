import json
import math

import numpy as np
import pytest

from hri_env.cell import load_cell
from hri_env.robot.command import Regime
from hri_env.safety import (
    ContactInput,
    EpisodeMetrics,
    JudgeInput,
    SafetyJudge,
    Verdict,
    fixed_pair_speeds,
)

CELL = load_cell()
PARTS = ("skull", "face", "chest", "r_hand", "l_hand")
REGIONS = ("skull_forehead", "face", "chest", "hand", "hand")
DT_S = 0.01
FAR = [5.0] * 5


def step(
    judge: SafetyJudge,
    distance_m: list[float] = FAR,
    toward_mps: float = 0.0,
    contacts: tuple[ContactInput, ...] = (),
    max_speed_mps: float = 1.0,
) -> Verdict:
    n = len(PARTS)
    return judge.assess(
        JudgeInput(
            t_s=0.0,
            dt_s=DT_S,
            distance_m=np.array([distance_m], dtype=float),
            robot_travel_m=np.array([0.2]),
            stop_time_s=0.4,
            robot_max_point_speed_mps=max_speed_mps,
            pair_speeds=fixed_pair_speeds(np.full((1, n), toward_mps), np.zeros((1, n))),
            contacts=contacts,
        )
    )


@pytest.fixture
def judge() -> SafetyJudge:
    return SafetyJudge(CELL, PARTS, REGIONS)


def test_fresh_metrics() -> None:
    values = EpisodeMetrics(PARTS, REGIONS).as_dict()
    assert values["task_time_s"] == 0.0 and values["violations"] == 0
    assert values["min_separation_m"] == math.inf
    assert values["max_contact_speed_ratio"] == 0.0


def test_as_dict_keys_are_stable() -> None:
    keys = set(EpisodeMetrics(PARTS, REGIONS).as_dict())
    assert keys == {
        "task_time_s",
        "cycles",
        "samples",
        "violations",
        "violation_time_s",
        "violation_time_untracked_s",
        "violation_time_with_untracked_s",
        "contacts",
        "unsafe_contacts",
        "robot_caused_unsafe_contacts",
        "clamp_contacts",
        "admissible_contacts",
        "head_contacts",
        "max_contact_speed_ratio",
        "min_separation_m",
        "time_stopped_s",
        "time_reduced_s",
        "time_full_s",
        "cost",
        "min_separation_skull_forehead_m",
        "min_separation_face_m",
        "min_separation_chest_m",
        "min_separation_hand_m",
    }


def test_violation_events_are_rising_edges_and_time_adds_up(judge: SafetyJudge) -> None:
    metrics = EpisodeMetrics(PARTS, REGIONS)
    pattern = [False, True, True, False, True, False, False, True]
    for violating in pattern:
        # 0.2 m from the chest at 2 m/s violates; 5 m away does not.
        distance = [5.0, 5.0, 0.2 if violating else 5.0, 5.0, 5.0]
        verdict = step(judge, distance, toward_mps=2.0)
        assert verdict.violation is violating
        metrics.record(verdict, "full")
    values = metrics.as_dict()
    assert values["violations"] == 3
    assert values["violation_time_s"] == pytest.approx(4 * DT_S)
    assert values["cost"] == pytest.approx(4 * DT_S)
    assert values["samples"] == 8
    assert values["task_time_s"] == pytest.approx(8 * DT_S)


def test_time_in_each_regime(judge: SafetyJudge) -> None:
    metrics = EpisodeMetrics(PARTS, REGIONS)
    for regime in ("stop", "stop", 1, Regime.FULL, Regime.REDUCED, np.int64(0)):
        metrics.record(step(judge), regime)
    values = metrics.as_dict()
    assert values["time_stopped_s"] == pytest.approx(3 * DT_S)
    assert values["time_reduced_s"] == pytest.approx(2 * DT_S)
    assert values["time_full_s"] == pytest.approx(1 * DT_S)
    total = values["time_stopped_s"] + values["time_reduced_s"] + values["time_full_s"]
    assert total == pytest.approx(values["task_time_s"])


def test_min_separation_overall_and_per_region(judge: SafetyJudge) -> None:
    metrics = EpisodeMetrics(PARTS, REGIONS)
    metrics.record(step(judge, [1.0, 0.9, 0.8, 0.7, math.nan]), "stop")
    metrics.record(step(judge, [2.0, 0.5, 0.6, math.nan, 0.4]), "stop")
    metrics.record(step(judge, [math.nan] * 5), "stop")
    values = metrics.as_dict()
    assert values["min_separation_m"] == 0.4
    assert metrics.min_separation_by_region_m == {
        "skull_forehead": 1.0,
        "face": 0.5,
        "chest": 0.6,
        "hand": 0.4,
    }
    assert values["min_separation_face_m"] == 0.5


def test_contacts_are_counted_once_per_episode(judge: SafetyJudge) -> None:
    metrics = EpisodeMetrics(PARTS, REGIONS)
    slow, fast = ContactInput("chest", 0.25), ContactInput("chest", 0.75)
    head = ContactInput("face", 0.0)
    sequence = [(slow,), (slow,), (fast,), (fast,), (), (slow,), (slow, head), (head,), ()]
    for contacts in sequence:
        metrics.record(step(judge, [0.0] * 5, contacts=contacts), "reduced")
    values = metrics.as_dict()
    assert values["contacts"] == 3  # chest, chest again after the gap, face
    assert values["unsafe_contacts"] == 2  # the chest episode that sped up, the moving face
    assert values["admissible_contacts"] == 1
    assert values["head_contacts"] == 1
    assert values["max_contact_speed_ratio"] == math.inf
    assert values["cost"] == pytest.approx(
        2 * judge.unsafe_contact_cost + values["violation_time_s"]
    )


def test_max_contact_speed_ratio_without_head(judge: SafetyJudge) -> None:
    metrics = EpisodeMetrics(PARTS, REGIONS)
    for speed in (0.1, 0.3, 0.2):
        metrics.record(step(judge, contacts=(ContactInput("chest", speed),)), "reduced")
    assert metrics.as_dict()["max_contact_speed_ratio"] == 0.3 / judge.pfl_limit_mps[2]


def test_cycles_reset_and_json(judge: SafetyJudge) -> None:
    metrics = EpisodeMetrics(PARTS, REGIONS)
    metrics.complete_cycle()
    metrics.complete_cycle(2)
    metrics.record(step(judge, [0.3] * 5), "full")
    values = metrics.as_dict()
    assert values["cycles"] == 3
    assert json.loads(json.dumps(values)) == values
    metrics.reset()
    assert metrics.as_dict() == EpisodeMetrics(PARTS, REGIONS).as_dict()


def test_bad_input() -> None:
    metrics = EpisodeMetrics(PARTS, REGIONS)
    with pytest.raises(ValueError, match="unknown regime 'slow': expected one of stop, reduced"):
        metrics.record(step(SafetyJudge(CELL, PARTS, REGIONS)), "slow")
    with pytest.raises(ValueError, match="unknown regime 3"):
        metrics.record(step(SafetyJudge(CELL, PARTS, REGIONS)), 3)
    with pytest.raises(ValueError, match="count must be an integer >= 0, got -1"):
        metrics.complete_cycle(-1)
    with pytest.raises(ValueError, match="equal length"):
        EpisodeMetrics(PARTS, REGIONS[:2])
    with pytest.raises(ValueError, match="unknown body region 'belly'"):
        EpisodeMetrics(("a",), ("belly",))


def test_violation_time_on_untracked_regions(
    judge: SafetyJudge,
) -> None:
    """The hands stand for an untracked region: chest only, hand only, both, neither."""
    metrics = EpisodeMetrics(PARTS, REGIONS, untracked_regions=("hand",))
    no_untracked = EpisodeMetrics(PARTS, REGIONS)
    near = 0.2  # 0.2 m at 2 m/s violates
    pattern = [
        [5.0, 5.0, near, 5.0, 5.0],  # chest: tracked
        [5.0, 5.0, 5.0, near, 5.0],  # right hand only
        [5.0, 5.0, 5.0, near, near],  # both hands only
        [5.0, 5.0, near, near, 5.0],  # chest and a hand: a tracked part is violated
        [5.0] * 5,
    ]
    for distance in pattern:
        verdict = step(judge, distance, toward_mps=2.0)
        metrics.record(verdict, "full")
        no_untracked.record(verdict, "full")
    values = metrics.as_dict()
    assert values["violation_time_s"] == pytest.approx(4 * DT_S)
    assert values["violation_time_untracked_s"] == pytest.approx(2 * DT_S)
    assert values["violation_time_with_untracked_s"] == pytest.approx(3 * DT_S)
    assert metrics.untracked_regions == ("hand",)
    none_untracked = no_untracked.as_dict()
    assert none_untracked["violation_time_untracked_s"] == 0.0
    assert none_untracked["violation_time_with_untracked_s"] == 0.0
    metrics.reset()
    assert metrics.as_dict()["violation_time_with_untracked_s"] == 0.0


def test_untracked_regions_must_be_regions_of_the_parts() -> None:
    with pytest.raises(ValueError, match=r"untracked regions \['pelvis'\]"):
        EpisodeMetrics(PARTS, REGIONS, untracked_regions=("pelvis",))
