"""The default cell, its accessors, its stage distances and measured-stop files."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from hri_env.cell import (
    DEFAULT_CELL_PATH,
    MeasuredStopping,
    StopMeasurement,
    load_cell,
    stage_distances,
    write_measured_stopping,
)
from hri_env.keypoints import HEAD_KEYPOINTS, HUMAN_KEYPOINTS, ROBOT_KEYPOINTS
from hri_env.standard.ssm import StoppingModel

PAPER_TEXT = DEFAULT_CELL_PATH.read_text(encoding="utf-8")

MEASURED = MeasuredStopping(
    stop_from_full=StopMeasurement(time_s=0.40, distance_m=0.19),
    full_to_reduced=StopMeasurement(time_s=0.20, distance_m=0.14),
    reduced_to_stop=StopMeasurement(time_s=0.30, distance_m=0.06),
    source="unit test",
)


def write_cell(tmp_path: Path, text: str, name: str = "cell.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def edited(old: str, new: str) -> str:
    assert PAPER_TEXT.count(old) == 1, old
    return PAPER_TEXT.replace(old, new)


def test_default_cell_loads_the_method_values() -> None:
    cell = load_cell()
    assert cell.path == DEFAULT_CELL_PATH
    assert (cell.robot.full_speed_mps, cell.robot.reduced_speed_mps) == (1.0, 0.42)
    assert cell.robot.joint_acceleration_limit_radps2 == (1.5,) * 7
    assert cell.robot.motion_acceleration_limit_radps2 == (4.25,) * 7
    assert cell.robot.urdf_path == DEFAULT_CELL_PATH.parent.parent / "urdf" / "iiwa7.urdf"
    assert cell.human.speed_mps == 1.6
    assert cell.ssm.stopping_model is StoppingModel.AVERAGE_SPEED
    assert cell.ssm.round_to_cm
    assert cell.stopping_measured is None
    assert cell.pfl.contact_area_cm2 == 1.0
    assert cell.timing.planning_time_s == 0.02
    assert cell.timing.grasp_dwell_s == 2.0


def test_motion_acceleration_defaults_to_the_stop_limit(tmp_path: Path) -> None:
    # a cell without the key plans its motion with the stop limit (one limit for both)
    motion = "motion_acceleration_limit_radps2 = [4.25, 4.25, 4.25, 4.25, 4.25, 4.25, 4.25]\n"
    text = edited(motion, "")
    text = text.replace(
        "[1.5, 1.5, 1.5, 1.5, 1.5, 1.5, 1.5]", "[1.5, 1.2, 1.5, 1.5, 2.0, 1.5, 1.5]"
    )
    robot = load_cell(write_cell(tmp_path, text)).robot
    assert robot.joint_acceleration_limit_radps2 == (1.5, 1.2, 1.5, 1.5, 2.0, 1.5, 1.5)
    assert robot.motion_acceleration_limit_radps2 == robot.joint_acceleration_limit_radps2


def test_motion_acceleration_may_equal_the_stop_limit_per_joint(tmp_path: Path) -> None:
    text = edited(
        "motion_acceleration_limit_radps2 = [4.25, 4.25, 4.25, 4.25, 4.25, 4.25, 4.25]",
        "motion_acceleration_limit_radps2 = [1.5, 5.0, 5.0, 5.0, 5.0, 5.0, 8.0]",
    )
    robot = load_cell(write_cell(tmp_path, text)).robot
    assert robot.motion_acceleration_limit_radps2 == (1.5, 5.0, 5.0, 5.0, 5.0, 5.0, 8.0)


def test_load_cell_accepts_none_str_and_path() -> None:
    assert load_cell(None) == load_cell(str(DEFAULT_CELL_PATH)) == load_cell(DEFAULT_CELL_PATH)


def test_radii_arrays_follow_canonical_order_and_are_read_only() -> None:
    cell = load_cell()
    robot = cell.robot.radii_m
    assert robot.shape == (len(ROBOT_KEYPOINTS),)
    np.testing.assert_array_equal(robot, [0.10, 0.14, 0.15, 0.15, 0.15, 0.15, 0.15, 0.11, 0.01])
    human = cell.human.radii_m
    assert human.shape == (len(HUMAN_KEYPOINTS),)
    assert human[HUMAN_KEYPOINTS.index("neck")] == 0.25
    assert human[HUMAN_KEYPOINTS.index("l_wrist")] == 0.15
    assert cell.human.radius_m("r_ear") == 0.10
    assert cell.robot.radius_m("j7") == 0.11
    with pytest.raises(ValueError):
        robot[0] = 1.0


def test_groups() -> None:
    cell = load_cell()
    assert cell.human.group("head") == HEAD_KEYPOINTS
    assert cell.human.group("all") == HUMAN_KEYPOINTS
    assert cell.robot.group("moving") == ("j3", "j4", "j5", "j6", "j7", "ee")
    assert cell.robot.group("base") == ("base",)
    assert cell.robot.group("all") == ROBOT_KEYPOINTS
    with pytest.raises(
        ValueError, match="unknown human keypoint group 'arms'; available: head, all"
    ):
        cell.human.group("arms")
    with pytest.raises(ValueError, match="available: base, moving, all"):
        cell.robot.group("wrist")


def test_user_group_members_are_stored_in_canonical_order(tmp_path: Path) -> None:
    text = edited(
        'head = ["nose", "r_eye", "l_eye", "r_ear", "l_ear"]',
        'head = ["nose", "r_eye", "l_eye", "r_ear", "l_ear"]\nhands = ["l_wrist", "r_wrist"]',
    )
    cell = load_cell(write_cell(tmp_path, text))
    assert cell.human.group("hands") == ("r_wrist", "l_wrist")


def test_layout() -> None:
    layout = load_cell().layout
    assert layout.floor_z_m == -0.75
    assert layout.table.x_range_m == pytest.approx((-0.3, 1.3))
    assert layout.table.y_range_m == pytest.approx((-0.6, 0.6))
    assert layout.objects.positions_m == ((0.55, -0.30, 0.025), (0.55, 0.30, 0.025))
    assert layout.objects.size_m == 0.05
    assert layout.camera.position_m == (1.6, -1.4, 1.2)
    assert layout.operator.standby_xy_m == (2.6, 0.0)
    assert layout.approach_edge_m == pytest.approx(1.3)
    assert (layout.operator.height_min_m, layout.operator.height_max_m) == (1.55, 1.95)


@pytest.mark.parametrize(("side", "edge_m"), [("-x", -0.3), ("+y", 0.6), ("-y", -0.6)])
def test_approach_edge_per_side(tmp_path: Path, side: str, edge_m: float) -> None:
    text = edited('approach_side = "+x"', f'approach_side = "{side}"')
    assert load_cell(write_cell(tmp_path, text)).layout.approach_edge_m == pytest.approx(edge_m)


def test_default_stage_distances_match_the_method() -> None:
    stages = stage_distances(load_cell())
    stop = stages.stop_from_full
    assert stop.source == "computed"
    # S_h = 1.6 (0.1 + 0.43) = 0.848, S_r = 1.0 x 0.1 = 0.1, S_s = 0.43 x 1.0 / 2 = 0.215
    assert stop.unrounded_terms.human_m == pytest.approx(0.848)
    assert stop.unrounded_terms.robot_reaction_m == pytest.approx(0.1)
    assert stop.unrounded_terms.robot_stopping_m == pytest.approx(0.215)
    assert stop.unrounded_total_m == pytest.approx(1.1631)
    # rounded half-up per term: 0.85 + 0.10 + 0.22 + 0 + 0 + 0.00
    assert stop.terms.robot_stopping_m == pytest.approx(0.22)
    assert stop.terms.robot_uncertainty_m == 0.0
    assert stop.total_m == pytest.approx(1.17)
    for stated, value in ((stages.full_to_reduced, 0.73), (stages.reduced_to_stop, 0.60)):
        assert stated.source == "stated"
        assert stated.terms is None and stated.unrounded_terms is None
        assert stated.total_m == stated.unrounded_total_m == value
    assert stages.stage_m("stop_from_full") == pytest.approx(1.17)
    assert stages.stage_m("full_to_reduced_plus_stop") == pytest.approx(1.33)
    assert stages.stage_m("reduced_to_stop") == pytest.approx(0.60)
    with pytest.raises(ValueError, match="unknown stage 'stop'; available: stop_from_full"):
        stages.stage_m("stop")


def test_unrounded_cell_uses_the_unrounded_total(tmp_path: Path) -> None:
    cell = load_cell(write_cell(tmp_path, edited("round_to_cm = true", "round_to_cm = false")))
    stop = stage_distances(cell).stop_from_full
    assert stop.total_m == stop.unrounded_total_m == pytest.approx(1.1631)


def test_worst_case_model_uses_full_speed_for_the_stop(tmp_path: Path) -> None:
    text = edited('stopping_model = "average_speed"', 'stopping_model = "worst_case"')
    stop = stage_distances(load_cell(write_cell(tmp_path, text))).stop_from_full
    # S_s = 1.0 x 0.43: 0.848 + 0.1 + 0.43 + 0.0001
    assert stop.unrounded_total_m == pytest.approx(1.3781)
    assert stop.total_m == pytest.approx(0.85 + 0.10 + 0.43)


def test_constant_deceleration_model(tmp_path: Path) -> None:
    text = edited(
        'stopping_model = "average_speed"',
        'stopping_model = "constant_deceleration"\ndeceleration_mps2 = 2.5',
    )
    stop = stage_distances(load_cell(write_cell(tmp_path, text))).stop_from_full
    # S_s = v^2 / (2 a) = 1 / 5 = 0.2
    assert stop.unrounded_terms.robot_stopping_m == pytest.approx(0.2)


def test_stopping_time_reduced_computes_reduced_to_stop(tmp_path: Path) -> None:
    text = edited("reduced_to_stop_m = 0.60", "stopping_time_reduced_s = 0.2")
    stage = stage_distances(load_cell(write_cell(tmp_path, text))).reduced_to_stop
    assert stage.source == "computed"
    # 1.6 (0.1 + 0.2) + 0.42 x 0.1 + 0.42 / 2 x 0.2 + 0.0001 = 0.48 + 0.042 + 0.042 + 0.0001
    assert stage.unrounded_total_m == pytest.approx(0.5641)
    # rounded: 0.48 + 0.04 + 0.04 + 0.00
    assert stage.total_m == pytest.approx(0.56)


def test_measured_stopping_computes_every_stage(tmp_path: Path) -> None:
    path = write_measured_stopping(DEFAULT_CELL_PATH, tmp_path / "measured.toml", MEASURED)
    cell = load_cell(path)
    assert cell.stopping_measured == MEASURED
    stages = stage_distances(cell)
    assert {s.source for s in (stages.stop_from_full, stages.full_to_reduced)} == {"measured"}
    # stop from full: 1.6 (0.1 + 0.4) + 1.0 x 0.1 + 0.19 + 0.0001
    assert stages.stop_from_full.unrounded_total_m == pytest.approx(1.0901)
    assert stages.stop_from_full.total_m == pytest.approx(1.09)
    # full to reduced: 1.6 (0.1 + 0.2) + 1.0 x 0.1 + 0.14 + 0.0001
    assert stages.full_to_reduced.unrounded_total_m == pytest.approx(0.7201)
    # reduced to stop: 1.6 (0.1 + 0.3) + 0.42 x 0.1 + 0.06 + 0.0001
    assert stages.reduced_to_stop.unrounded_total_m == pytest.approx(0.7421)
    assert stages.reduced_to_stop.total_m == pytest.approx(0.64 + 0.04 + 0.06)


def test_write_measured_stopping_keeps_text_and_replaces_the_table(tmp_path: Path) -> None:
    src = write_cell(tmp_path, PAPER_TEXT)
    write_measured_stopping(src, src, MEASURED)
    first = src.read_text(encoding="utf-8")
    assert first.startswith(PAPER_TEXT)
    again = MeasuredStopping(
        MEASURED.stop_from_full, MEASURED.full_to_reduced, StopMeasurement(0.25, 0.05), "second"
    )
    write_measured_stopping(src, src, again)
    second = src.read_text(encoding="utf-8")
    assert second.startswith(PAPER_TEXT)
    assert len(re.findall(r"^\[stopping_measured\]$", second, flags=re.MULTILINE)) == 1
    assert 'source = "second"' in second and 'source = "unit test"' not in second
    assert load_cell(src).stopping_measured == again
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cell.toml"]


def test_write_measured_stopping_keeps_the_tables_after_it(tmp_path: Path) -> None:
    head, tail = PAPER_TEXT.split("[pfl]\n")
    text = head + "[stopping_measured]\nsource = 'old'\n[stopping_measured.stop_from_full]\n"
    text += "time_s = 1.0\ndistance_m = 0.3\n[stopping_measured.full_to_reduced]\n"
    text += "time_s = 1.0\ndistance_m = 0.3\n[stopping_measured.reduced_to_stop]\n"
    text += "time_s = 1.0\ndistance_m = 0.3\n\n# power and force limiting\n[pfl]\n" + tail
    src = write_cell(tmp_path, text)
    write_measured_stopping(src, src, MEASURED)
    out = src.read_text(encoding="utf-8")
    assert "source = 'old'" not in out
    assert "# power and force limiting\n[pfl]\n" in out
    assert out.endswith(tail)
    assert load_cell(src).stopping_measured == MEASURED


def test_write_measured_stopping_rebases_a_relative_urdf(tmp_path: Path) -> None:
    dst = tmp_path / "deep" / "er" / "cell.toml"
    write_measured_stopping(DEFAULT_CELL_PATH, dst, MEASURED)
    assert load_cell(dst).robot.urdf_path == load_cell().robot.urdf_path
    assert "# relative to this file" in dst.read_text(encoding="utf-8")


def test_write_measured_stopping_rejects_a_bad_source_and_leaves_dst(tmp_path: Path) -> None:
    src = write_cell(tmp_path, edited("reach_m = 0.8", "reach_m = -0.8"), "bad.toml")
    dst = write_cell(tmp_path, "untouched", "dst.toml")
    with pytest.raises(ValueError, match=r"bad.toml: key 'robot.reach_m'"):
        write_measured_stopping(src, dst, MEASURED)
    assert dst.read_text(encoding="utf-8") == "untouched"


def test_write_measured_stopping_rejects_an_inline_table(tmp_path: Path) -> None:
    inline = (
        "stopping_measured = { source = 'x', stop_from_full = { time_s = 1.0, distance_m = 0.1 }"
    )
    inline += ", full_to_reduced = { time_s = 1.0, distance_m = 0.1 }"
    inline += ", reduced_to_stop = { time_s = 1.0, distance_m = 0.1 } }\n"
    src = write_cell(tmp_path, inline + PAPER_TEXT)
    with pytest.raises(
        ValueError, match=r"key 'stopping_measured': must be a \[stopping_measured\]"
    ):
        write_measured_stopping(src, src, MEASURED)


@pytest.mark.parametrize(
    ("time_s", "distance_m", "message"),
    [(0.0, 0.1, "time_s must be finite and > 0"), (0.2, math.nan, "distance_m must be finite")],
)
def test_stop_measurement_validates(time_s: float, distance_m: float, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        StopMeasurement(time_s=time_s, distance_m=distance_m)


def test_measured_model_requires_measured_data(tmp_path: Path) -> None:
    text = edited('stopping_model = "average_speed"', 'stopping_model = "measured"')
    with pytest.raises(ValueError, match=r"needs a \[stopping_measured\] table"):
        load_cell(write_cell(tmp_path, text))
    path = write_measured_stopping(DEFAULT_CELL_PATH, tmp_path / "m.toml", MEASURED)
    path.write_text(path.read_text().replace('"average_speed"', '"measured"'), encoding="utf-8")
    assert load_cell(path).ssm.stopping_model is StoppingModel.MEASURED
