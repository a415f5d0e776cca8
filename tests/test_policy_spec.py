"""Policy files: the scenarios' thresholds by hand, a user-written file, and validation."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hri_env.cell import DEFAULT_CELL_PATH, MeasuredStopping, StopMeasurement, load_cell
from hri_env.cell import write_measured_stopping as write_measured
from hri_env.config import ConfigError
from hri_env.keypoints import HEAD_KEYPOINTS, HUMAN_KEYPOINTS, ROBOT_KEYPOINTS
from hri_env.policies.spec import (
    available_policies,
    load_policy_spec,
    policy_path,
    resolve,
)
from hri_env.resources import POLICY_DIR
from hri_env.robot.command import Regime

CELL = load_cell()
MOVING = ("j3", "j4", "j5", "j6", "j7", "ee")
H = {name: i for i, name in enumerate(HUMAN_KEYPOINTS)}
R = {name: j for j, name in enumerate(ROBOT_KEYPOINTS)}


def resolved(name: str, cell=CELL):
    return resolve(load_policy_spec(name), cell)


def threshold(policy, regime: Regime, human: str, robot: str) -> float:
    rule = policy.rule(regime)
    return float(rule.threshold_m[rule.human.index(human), rule.robot.index(robot)])


def test_available_policies() -> None:
    assert available_policies() == (
        "full",
        "reduced",
        "scenario1",
        "scenario2",
        "scenario3",
        "scenario4",
        "scenario5",
        "ssm_dynamic",
    )
    assert "ssm_dynamic" not in available_policies("rules")
    assert available_policies("ssm_dynamic") == ("ssm_dynamic",)


@pytest.mark.parametrize(("name", "regime"), [("full", Regime.FULL), ("reduced", Regime.REDUCED)])
def test_constant_policies(name: str, regime: Regime) -> None:
    spec = load_policy_spec(name)
    assert spec.is_constant and spec.default_regime is regime and spec.hold_time_s == 0.0
    policy = resolve(spec, CELL)
    assert policy.rules == () and dict(policy.thresholds_m) == {}


def test_scenario4_matches_the_method_worked_example() -> None:
    policy = resolved("scenario4")
    assert policy.default_regime is Regime.FULL and policy.hold_time_s == 1.0
    # wrist (0.15) and j4 (0.15): 0.15 + (0.73 + 0.60) + 0.15 and 0.15 + 0.60 + 0.15
    assert threshold(policy, Regime.REDUCED, "r_wrist", "j4") == pytest.approx(1.63)
    assert threshold(policy, Regime.STOP, "l_wrist", "j6") == pytest.approx(0.90)
    # neck (0.25) and EE (0.01)
    assert threshold(policy, Regime.REDUCED, "neck", "ee") == pytest.approx(0.25 + 1.33 + 0.01)
    assert threshold(policy, Regime.STOP, "nose", "j7") == pytest.approx(0.10 + 0.60 + 0.11)
    for rule in policy.rules:
        assert rule.human == HUMAN_KEYPOINTS and rule.robot == MOVING and not rule.add_reach


def test_scenario1_uses_base_reach_and_the_cell_sp() -> None:
    policy = resolved("scenario1")
    (rule,) = policy.rules
    assert rule.regime is Regime.STOP and rule.robot == ("base",) and rule.add_reach
    s_p = policy.stages.stop_from_full.total_m
    assert s_p == pytest.approx(1.17)
    assert rule.separation_m == pytest.approx(s_p + 0.8)
    assert threshold(policy, Regime.STOP, "neck", "base") == pytest.approx(0.25 + s_p + 0.8 + 0.10)
    assert threshold(policy, Regime.STOP, "neck", "base") == pytest.approx(2.32)
    assert threshold(policy, Regime.STOP, "r_ear", "base") == pytest.approx(
        0.10 + 1.17 + 0.8 + 0.10
    )


def test_scenario2_two_base_zones() -> None:
    policy = resolved("scenario2")
    assert [r.regime for r in policy.rules] == [Regime.REDUCED, Regime.STOP]
    assert threshold(policy, Regime.REDUCED, "neck", "base") == pytest.approx(
        0.25 + 1.33 + 0.8 + 0.1
    )
    assert threshold(policy, Regime.STOP, "neck", "base") == pytest.approx(0.25 + 0.60 + 0.8 + 0.1)
    assert threshold(policy, Regime.STOP, "r_elbow", "base") == pytest.approx(1.65)
    for matrix in policy.thresholds_m.values():
        assert (matrix[:, 1:] == 0.0).all() and (matrix[:, 0] > 0.0).all()


def test_scenario3_has_no_base_column() -> None:
    policy = resolved("scenario3")
    (rule,) = policy.rules
    assert rule.robot == MOVING and "base" not in rule.robot
    assert rule.threshold_m.shape == (12, 6)
    assert threshold(policy, Regime.STOP, "nose", "ee") == pytest.approx(0.10 + 1.17 + 0.01)
    assert threshold(policy, Regime.STOP, "neck", "j3") == pytest.approx(0.25 + 1.17 + 0.15)
    full = policy.thresholds_m[Regime.STOP]
    assert (full[:, [R["base"], R["j1"], R["j2"]]] == 0.0).all()


def test_scenario5_stops_only_for_the_head() -> None:
    policy = resolved("scenario5")
    stop, reduced = policy.rule(Regime.STOP), policy.rule(Regime.REDUCED)
    assert stop.human == HEAD_KEYPOINTS and stop.threshold_m.shape == (5, 6)
    assert reduced.human == HUMAN_KEYPOINTS
    full_stop = policy.thresholds_m[Regime.STOP]
    body = [H[n] for n in HUMAN_KEYPOINTS if n not in HEAD_KEYPOINTS]
    assert (full_stop[body] == 0.0).all()
    assert full_stop[H["r_eye"], R["j5"]] == pytest.approx(0.10 + 0.60 + 0.15)
    assert (policy.thresholds_m[Regime.REDUCED][:, [R[n] for n in MOVING]] > 0.0).all()


@pytest.mark.parametrize("name", ["scenario1", "scenario2", "scenario3", "scenario4", "scenario5"])
def test_full_matrices_agree_with_the_rules(name: str) -> None:
    policy = resolved(name)
    assert list(policy.thresholds_m) == sorted(r.regime for r in policy.rules)
    for rule in policy.rules:
        full = policy.thresholds_m[rule.regime]
        assert full.shape == (12, 9)
        np.testing.assert_array_equal(
            full[np.ix_(rule.human_index, rule.robot_index)], rule.threshold_m
        )
        assert tuple(HUMAN_KEYPOINTS[i] for i in rule.human_index) == rule.human
        assert tuple(ROBOT_KEYPOINTS[j] for j in rule.robot_index) == rule.robot
        assert (full > 0.0).sum() == rule.threshold_m.size
        with pytest.raises(ValueError):
            full[0, 0] = 1.0
        with pytest.raises(ValueError):
            rule.threshold_m[0, 0] = 1.0


def test_full_matrix_triggers_only_watched_pairs() -> None:
    stop = resolved("scenario5").thresholds_m[Regime.STOP]
    distances = np.full((12, 9), 10.0)
    distances[H["neck"], R["j4"]] = 0.01  # the neck cannot trigger the stop in scenario 5
    distances[H["nose"], R["base"]] = 0.01  # nor can the base
    assert not (distances < stop).any()
    distances[H["nose"], R["j4"]] = 0.84
    assert (distances < stop).any()


def test_thresholds_follow_measured_stopping(tmp_path: Path) -> None:
    measured = MeasuredStopping(
        StopMeasurement(0.40, 0.19), StopMeasurement(0.20, 0.14), StopMeasurement(0.30, 0.06)
    )
    cell = load_cell(write_measured(DEFAULT_CELL_PATH, tmp_path / "cell.toml", measured))
    policy = resolved("scenario4", cell)
    # rounded: full->reduced 0.48 + 0.10 + 0.14 = 0.72, reduced->stop 0.64 + 0.04 + 0.06 = 0.74
    assert threshold(policy, Regime.REDUCED, "r_wrist", "j4") == pytest.approx(0.15 + 1.46 + 0.15)
    assert threshold(policy, Regime.STOP, "r_wrist", "j4") == pytest.approx(0.15 + 0.74 + 0.15)


USER_POLICY = """
name = "hands_near_tool"
description = "a user policy: reduced by default, stop when a wrist nears the wrist joints"
default_regime = "reduced"
hold_time_s = 0.5

[[rules]]
regime = "stop"
human = ["l_wrist", "r_wrist"]
robot = ["ee", "j7"]
stage = "reduced_to_stop"
"""


def test_a_user_written_policy_loads(tmp_path: Path) -> None:
    path = tmp_path / "mine.toml"
    path.write_text(USER_POLICY, encoding="utf-8")
    spec = load_policy_spec(path)
    assert spec.name == "hands_near_tool" and spec.path == path
    assert spec.default_regime is Regime.REDUCED and spec.hold_time_s == 0.5
    policy = resolve(spec, CELL)
    (rule,) = policy.rules
    assert rule.human == ("r_wrist", "l_wrist") and rule.robot == ("j7", "ee")
    np.testing.assert_allclose(rule.threshold_m, [[0.86, 0.76], [0.86, 0.76]])
    assert load_policy_spec(str(path)) == spec


def test_name_defaults_to_the_file_stem(tmp_path: Path) -> None:
    path = tmp_path / "plain.toml"
    path.write_text('default_regime = "full"\n', encoding="utf-8")
    assert load_policy_spec(path).name == "plain"


def test_policy_path_resolution() -> None:
    assert policy_path("scenario4") == POLICY_DIR / "scenario4.toml"
    assert policy_path("policies/scenario4.toml") == Path("policies/scenario4.toml")
    with pytest.raises(ValueError, match="unknown policy 'scenario9'; available: full, reduced"):
        load_policy_spec("scenario9")


def test_rule_lookup_error() -> None:
    with pytest.raises(ValueError, match="policy 'scenario3' has no rule for regime 'reduced'"):
        resolved("scenario3").rule("reduced")


RULE = '\n[[rules]]\nregime = "stop"\nhuman = "all"\nrobot = "moving"\nstage = "reduced_to_stop"\n'
HEAD = 'name = "x"\ndefault_regime = "full"\nhold_time_s = 1.0\n'

ERRORS = [
    (
        "unknown regime",
        HEAD + RULE.replace('"stop"', '"slow"'),
        "rules[0].regime",
        "must be one of stop, reduced, full; got 'slow'",
    ),
    (
        "unknown default regime",
        HEAD.replace('"full"', '"fast"'),
        "default_regime",
        "must be one of stop, reduced, full",
    ),
    (
        "unknown keypoint",
        HEAD + RULE.replace('"all"', '["nose", "chin"]'),
        "rules[0].human",
        "unknown keypoint 'chin'; allowed: nose, neck",
    ),
    (
        "unknown robot keypoint",
        HEAD + RULE.replace('"moving"', '["j8"]'),
        "rules[0].robot",
        "unknown keypoint 'j8'; allowed: base, j1",
    ),
    (
        "empty keypoint list",
        HEAD + RULE.replace('"all"', "[]"),
        "rules[0].human",
        "must be a group name or a non-empty list of keypoint names",
    ),
    (
        "unknown stage",
        HEAD + RULE.replace('"reduced_to_stop"', '"stop"'),
        "rules[0].stage",
        "must be one of stop_from_full, full_to_reduced_plus_stop, reduced_to_stop; got 'stop'",
    ),
    ("negative hold time", HEAD.replace("1.0", "-1.0") + RULE, "hold_time_s", "must be >= 0"),
    (
        "missing hold time",
        HEAD.replace("hold_time_s = 1.0\n", "") + RULE,
        "hold_time_s",
        "missing (required)",
    ),
    (
        "duplicate regimes",
        HEAD + RULE + RULE,
        "rules[1].regime",
        "'stop' already has a rule (rules[0]); give each regime one rule",
    ),
    (
        "rule in a constant policy",
        HEAD.replace('"full"', '"reduced"') + RULE.replace('"stop"', '"reduced"'),
        "rules[0].regime",
        "must be more restrictive than default_regime 'reduced' (allowed: stop), got 'reduced'",
    ),
    (
        "rule in a stop policy",
        HEAD.replace('"full"', '"stop"') + RULE,
        "rules[0].regime",
        "allowed: none: a stop policy has no rules",
    ),
    (
        "typo in a rule",
        HEAD + RULE.replace("stage", "stag"),
        "rules[0].stag",
        "unknown key; allowed: regime, human, robot, stage, add_reach",
    ),
    (
        "typo at the root",
        HEAD.replace("hold_time_s", "hold_s"),
        "hold_s",
        "unknown key; allowed: name, kind, description, default_regime, hold_time_s, rules",
    ),
    ("wrong type", HEAD + RULE + "add_reach = 1\n", "rules[0].add_reach", "must be true or false"),
    ("rules not tables", HEAD + "rules = [1]\n", "rules", "must be an array of tables"),
    ("nan hold time", HEAD.replace("1.0", "nan") + RULE, "hold_time_s", "must be finite"),
    ("empty name", HEAD.replace('"x"', '""'), "name", "must be a non-empty string"),
    ("syntax error", HEAD + "[[rules]\n", "<file>", "invalid TOML"),
]


@pytest.mark.parametrize(
    ("text", "key", "allowed"), [e[1:] for e in ERRORS], ids=[e[0] for e in ERRORS]
)
def test_invalid_policy_files(tmp_path: Path, text: str, key: str, allowed: str) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ConfigError) as info:
        load_policy_spec(path)
    assert info.value.key == key
    assert str(info.value).startswith(f"{path}: key '{key}': ")
    assert allowed in str(info.value)


def test_unknown_group_fails_at_resolve(tmp_path: Path) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(HEAD + RULE.replace('"all"', '"arms"'), encoding="utf-8")
    spec = load_policy_spec(path)
    with pytest.raises(
        ConfigError, match=r"key 'rules\[0\].human': unknown group 'arms'; the cell has: head, all"
    ):
        resolve(spec, CELL)
    path.write_text(HEAD + RULE.replace('"moving"', '"arm"'), encoding="utf-8")
    with pytest.raises(ConfigError, match="unknown group 'arm'; the cell has: base, moving, all"):
        resolve(load_policy_spec(path), CELL)


def test_missing_policy_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="file not found"):
        load_policy_spec(tmp_path / "none.toml")


def test_a_variant_scales_the_stage_distances_and_is_named_for_it():
    from hri_env.policies import load
    from hri_env.policies.spec import split_variant

    cell = load_cell()
    plain = resolve(load_policy_spec("scenario5"), cell)
    scaled = resolve(load_policy_spec("scenario5[stage_factor=0.8]"), cell)
    assert scaled.name == "scenario5[stage_factor=0.8]"
    for regime in (Regime.REDUCED, Regime.STOP):
        # by hand: S = 0.8 x the stage distance (1.33 and 0.60 m on the paper cell)
        assert scaled.rule(regime).separation_m == pytest.approx(
            0.8 * plain.rule(regime).separation_m
        )
        assert np.allclose(
            plain.rule(regime).threshold_m - scaled.rule(regime).threshold_m,
            0.2 * plain.rule(regime).separation_m,
        )
    assert load("ssm_dynamic[margin_m=0.1]").name == "ssm_dynamic[margin_m=0.1]"
    assert split_variant("scenario5") == ("scenario5", {})
    with pytest.raises(ValueError, match="not a TOML value"):
        split_variant("scenario5[stage_factor=fast]")
    with pytest.raises(ConfigError, match=r"stage_factor.*must be > 0"):
        load_policy_spec("scenario5[stage_factor=0]")
    with pytest.raises(ConfigError, match="'margin_m': unknown key"):
        load_policy_spec("scenario5[margin_m=0.1]")
