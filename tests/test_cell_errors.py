"""Every broken cell file fails at load time, naming the file, the key and what is allowed."""

from __future__ import annotations

from pathlib import Path

import pytest

from hri_env.cell import DEFAULT_CELL_PATH, load_cell
from hri_env.config import ConfigError

PAPER_TEXT = DEFAULT_CELL_PATH.read_text(encoding="utf-8")


def broken(tmp_path: Path, old: str | tuple[str, ...], new: str | tuple[str, ...]) -> Path:
    text = PAPER_TEXT
    for o, n in zip(*((old,), (new,)) if isinstance(old, str) else (old, new), strict=True):
        assert text.count(o) == 1, o
        text = text.replace(o, n)
    path = tmp_path / "broken.toml"
    path.write_text(text, encoding="utf-8")
    return path


CASES = [
    # (id, old text, new text, dotted key, phrase telling what is allowed)
    ("missing key", "reach_m = 0.8\n", "", "robot.reach_m", "missing (required)"),
    ("missing table", "[pfl]\n", "[pfl_]\n", "pfl_", "unknown key; allowed: robot, human"),
    (
        "negative time",
        "reaction_time_s = 0.1",
        "reaction_time_s = -0.1",
        "timing.reaction_time_s",
        "must be >= 0, got -0.1",
    ),
    (
        "zero stopping time",
        "stopping_time_full_s = 0.43",
        "stopping_time_full_s = 0",
        "ssm.stopping_time_full_s",
        "must be > 0",
    ),
    (
        "stopping time below computation",
        "stopping_time_full_s = 0.43",
        "stopping_time_full_s = 0.001",
        "ssm.stopping_time_full_s",
        "must be >= timing.computation_time_s (0.005)",
    ),
    ("negative speed", "speed_mps = 1.6", "speed_mps = -1.6", "human.speed_mps", "must be > 0"),
    (
        "reduced above full",
        "reduced_speed_mps = 0.42",
        "reduced_speed_mps = 1.5",
        "robot.reduced_speed_mps",
        "must be <= robot.full_speed_mps (1), got 1.5",
    ),
    (
        "unknown robot keypoint",
        "j7 = 0.11",
        "j7 = 0.11\nj8 = 0.1",
        "robot.keypoints.j8",
        "allowed: base, j1, j2, j3, j4, j5, j6, j7, ee",
    ),
    (
        "unknown human keypoint",
        "neck = 0.25",
        "neck = 0.25\nr_hip = 0.2",
        "human.keypoints.r_hip",
        "allowed: nose, neck, r_shoulder",
    ),
    ("missing keypoint", "j4 = 0.15\n", "", "robot.keypoints.j4", "missing (required)"),
    ("negative radius", "ee = 0.01", "ee = -0.01", "robot.keypoints.ee", "must be >= 0"),
    (
        "typo",
        "full_speed_mps = 1.0",
        "ful_speed_mps = 1.0",
        "robot.ful_speed_mps",
        "unknown key; allowed: full_speed_mps, reduced_speed_mps",
    ),
    (
        "wrong type",
        "reach_m = 0.8",
        'reach_m = "0.8"',
        "robot.reach_m",
        "must be a number, got '0.8'",
    ),
    (
        "bool as number",
        "payload_kg = 0.0",
        "payload_kg = true",
        "robot.payload_kg",
        "must be a number",
    ),
    (
        "wrong type bool",
        "round_to_cm = true",
        "round_to_cm = 1",
        "ssm.round_to_cm",
        "must be true or false, got 1",
    ),
    (
        "nan",
        "moving_mass_kg = 23.9",
        "moving_mass_kg = nan",
        "robot.moving_mass_kg",
        "must be finite, got nan",
    ),
    (
        "inf",
        "contact_area_cm2 = 1.0",
        "contact_area_cm2 = inf",
        "pfl.contact_area_cm2",
        "must be finite, got inf",
    ),
    (
        "invalid stopping model",
        'stopping_model = "average_speed"',
        'stopping_model = "average"',
        "ssm.stopping_model",
        "must be one of worst_case, average_speed, constant_deceleration, measured; got 'average'",
    ),
    (
        "constant deceleration without deceleration",
        'stopping_model = "average_speed"',
        'stopping_model = "constant_deceleration"',
        "ssm.deceleration_mps2",
        "required (> 0) by stopping_model 'constant_deceleration'",
    ),
    (
        "deceleration ramp longer than stopping time",
        'stopping_model = "average_speed"',
        'stopping_model = "constant_deceleration"\ndeceleration_mps2 = 1.0',
        "ssm.stopping_time_full_s",
        "must be >= v / ssm.deceleration_mps2 = 1 / 1 = 1 s",
    ),
    (
        "both reduced stop inputs",
        "reduced_to_stop_m = 0.60",
        "reduced_to_stop_m = 0.60\nstopping_time_reduced_s = 0.2",
        "ssm.reduced_to_stop_m",
        "give exactly one of ssm.reduced_to_stop_m",
    ),
    (
        "no reduced stop input",
        "reduced_to_stop_m = 0.60\n",
        "",
        "ssm.reduced_to_stop_m",
        "give exactly one of",
    ),
    (
        "empty group",
        'head = ["nose", "r_eye", "l_eye", "r_ear", "l_ear"]',
        "head = []",
        "human.groups.head",
        "must list at least one keypoint of nose, neck",
    ),
    (
        "group with unknown keypoint",
        'head = ["nose", "r_eye", "l_eye", "r_ear", "l_ear"]',
        'head = ["nose", "chin"]',
        "human.groups.head",
        "unknown keypoint 'chin'; allowed: nose",
    ),
    (
        "group not a list",
        'head = ["nose", "r_eye", "l_eye", "r_ear", "l_ear"]',
        'head = "nose"',
        "human.groups.head",
        "must be a list of strings",
    ),
    (
        "group lists a keypoint twice",
        'head = ["nose", "r_eye", "l_eye", "r_ear", "l_ear"]',
        'head = ["nose", "nose"]',
        "human.groups.head",
        "lists a keypoint twice",
    ),
    (
        "partial all group",
        'head = ["nose", "r_eye", "l_eye", "r_ear", "l_ear"]',
        'all = ["nose"]',
        "human.groups.all",
        "must list every keypoint",
    ),
    (
        "moving with unknown keypoint",
        'moving = ["j3", "j4", "j5", "j6", "j7", "ee"]',
        'moving = ["j3", "flange"]',
        "robot.moving",
        "unknown keypoint 'flange'; allowed: base",
    ),
    (
        "unknown base keypoint",
        'base = "base"',
        'base = "foot"',
        "robot.base",
        "must be one of base, j1",
    ),
    (
        "bad vector length",
        "joint_acceleration_limit_radps2 = [1.5, 1.5, 1.5, 1.5, 1.5, 1.5, 1.5]",
        "joint_acceleration_limit_radps2 = [1.5, 1.5]",
        "robot.joint_acceleration_limit_radps2",
        "must be a list of 7 finite numbers",
    ),
    (
        "zero joint acceleration",
        "joint_acceleration_limit_radps2 = [1.5, 1.5, 1.5, 1.5, 1.5, 1.5, 1.5]",
        "joint_acceleration_limit_radps2 = [1.5, 1.5, 1.5, 0.0, 1.5, 1.5, 1.5]",
        "robot.joint_acceleration_limit_radps2",
        "every value must be > 0, got 0 at index 3",
    ),
    (
        "motion acceleration vector length",
        "motion_acceleration_limit_radps2 = [4.25, 4.25, 4.25, 4.25, 4.25, 4.25, 4.25]",
        "motion_acceleration_limit_radps2 = [5.0, 5.0, 5.0]",
        "robot.motion_acceleration_limit_radps2",
        "must be a list of 7 finite numbers",
    ),
    (
        "negative motion acceleration",
        "motion_acceleration_limit_radps2 = [4.25, 4.25, 4.25, 4.25, 4.25, 4.25, 4.25]",
        "motion_acceleration_limit_radps2 = [5.0, -5.0, 5.0, 5.0, 5.0, 5.0, 5.0]",
        "robot.motion_acceleration_limit_radps2",
        "every value must be > 0, got -5 at index 1",
    ),
    (
        "motion acceleration not finite",
        "motion_acceleration_limit_radps2 = [4.25, 4.25, 4.25, 4.25, 4.25, 4.25, 4.25]",
        "motion_acceleration_limit_radps2 = [5.0, 5.0, 5.0, 5.0, 5.0, 5.0, inf]",
        "robot.motion_acceleration_limit_radps2",
        "must be a list of 7 finite numbers",
    ),
    (
        "motion acceleration below the stop limit",
        "motion_acceleration_limit_radps2 = [4.25, 4.25, 4.25, 4.25, 4.25, 4.25, 4.25]",
        "motion_acceleration_limit_radps2 = [5.0, 5.0, 5.0, 5.0, 5.0, 1.0, 5.0]",
        "robot.motion_acceleration_limit_radps2",
        "every value must be >= robot.joint_acceleration_limit_radps2 at the same joint "
        "(the stop limit), got 1 < 1.5 at index 5",
    ),
    (
        "camera looks at itself",
        "look_at_m = [0.8, 0.0, 0.2]",
        "look_at_m = [1.6, -1.4, 1.2]",
        "layout.camera.look_at_m",
        "must differ from layout.camera.position_m",
    ),
    (
        "camera vector length",
        "position_m = [1.6, -1.4, 1.2]",
        "position_m = [1.6, -1.4]",
        "layout.camera.position_m",
        "must be a list of 3 finite numbers",
    ),
    (
        "object off the table",
        "[[0.55, -0.30, 0.025], [0.55, 0.30, 0.025]]",
        "[[0.55, -0.30, 0.025], [0.55, 0.90, 0.025]]",
        "layout.objects.positions_m[1]",
        "must lie on the table",
    ),
    (
        "three objects",
        "[[0.55, -0.30, 0.025], [0.55, 0.30, 0.025]]",
        "[[0.55, -0.30, 0.025], [0.55, 0.30, 0.025], [0.6, 0.0, 0.025]]",
        "layout.objects.positions_m",
        "must list the 2 task objects",
    ),
    (
        "object point length",
        "[[0.55, -0.30, 0.025], [0.55, 0.30, 0.025]]",
        "[[0.55, -0.30, 0.025], [0.55, 0.30]]",
        "layout.objects.positions_m[1]",
        "must be a list of 3 finite numbers",
    ),
    (
        "floor above table",
        "floor_z_m = -0.75",
        "floor_z_m = 0.1",
        "layout.floor_z_m",
        "must be < 0 (below the table top at z = 0)",
    ),
    (
        "table without the robot",
        "center_xy_m = [0.5, 0.0]",
        "center_xy_m = [1.5, 0.0]",
        "layout.table.center_xy_m",
        "must hold the robot base",
    ),
    (
        "standby on the table",
        "standby_xy_m = [2.6, 0.0]",
        "standby_xy_m = [1.4, 0.0]",
        "layout.operator.standby_xy_m",
        "must lie off the table",
    ),
    (
        "heights swapped",
        "height_max_m = 1.95",
        "height_max_m = 1.5",
        "layout.operator.height_max_m",
        "must be >= layout.operator.height_min_m (1.55), got 1.5",
    ),
    (
        "implausible height",
        "height_min_m = 1.55",
        "height_min_m = 0.2",
        "layout.operator.height_min_m",
        "must be >= 0.5",
    ),
    (
        "unknown approach side",
        'approach_side = "+x"',
        'approach_side = "x"',
        "layout.operator.approach_side",
        "must be one of +x, -x, +y, -y",
    ),
    (
        "unknown effective mass",
        'effective_mass = "half_moving_mass"',
        'effective_mass = "configuration_dependent"',
        "pfl.effective_mass",
        "must be one of half_moving_mass",
    ),
    (
        "table where a value belongs",
        "reach_m = 0.8",
        "reach_m = { m = 0.8 }",
        "robot.reach_m",
        "must be a number",
    ),
    (
        "value where a table belongs",
        (
            "floor_z_m = -0.75\n",
            "[layout.camera]\n",
            "position_m = [1.6, -1.4, 1.2]\n",
            "look_at_m = [0.8, 0.0, 0.2]\n",
        ),
        ("floor_z_m = -0.75\ncamera = 3\n", "", "", ""),
        "layout.camera",
        "must be a table, got int",
    ),
    ("syntax error", "reach_m = 0.8", "reach_m = = 0.8", "<file>", "invalid TOML"),
    (
        "measured without a transition",
        "[pfl]\n",
        "[stopping_measured.stop_from_full]\ntime_s = 0.4\ndistance_m = 0.2\n[pfl]\n",
        "stopping_measured.full_to_reduced",
        "missing (required)",
    ),
    (
        "measured negative distance",
        "[pfl]\n",
        "[stopping_measured.stop_from_full]\ntime_s = 0.4\ndistance_m = -0.2\n[pfl]\n",
        "stopping_measured.stop_from_full.distance_m",
        "must be >= 0",
    ),
    (
        "measured unknown key",
        "[pfl]\n",
        "[stopping_measured]\nsamples = 3\n[pfl]\n",
        "stopping_measured.samples",
        "allowed: stop_from_full, full_to_reduced, reduced_to_stop",
    ),
]


@pytest.mark.parametrize(
    ("old", "new", "key", "allowed"), [c[1:] for c in CASES], ids=[c[0] for c in CASES]
)
def test_broken_cell_names_file_key_and_allowed(
    tmp_path: Path, old: str | tuple[str, ...], new: str | tuple[str, ...], key: str, allowed: str
) -> None:
    path = broken(tmp_path, old, new)
    with pytest.raises(ConfigError) as info:
        load_cell(path)
    assert info.value.path == str(path)
    assert info.value.key == key
    message = str(info.value)
    assert message.startswith(f"{path}: key '{key}': ")
    assert allowed in message


def test_file_not_found(tmp_path: Path) -> None:
    path = tmp_path / "nowhere.toml"
    with pytest.raises(ConfigError, match=r"nowhere.toml: key '<file>': file not found"):
        load_cell(path)
