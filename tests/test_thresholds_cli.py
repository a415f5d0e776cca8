"""`hri-env thresholds`: the derivation in every format, checked against hand calculations."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from hri_env.cell import DEFAULT_CELL_PATH, MeasuredStopping, StopMeasurement
from hri_env.cell import write_measured_stopping as write_measured
from hri_env.cli import main
from hri_env.keypoints import HEAD_KEYPOINTS, HUMAN_KEYPOINTS

MOVING = ["j3", "j4", "j5", "j6", "j7", "ee"]


def run_json(capsys: pytest.CaptureFixture[str], *args: str) -> dict:
    assert main(["thresholds", "--format", "json", *args]) == 0
    return json.loads(capsys.readouterr().out)


def entry(data: dict, policy: str, regime: str, human: str, robot: str) -> float:
    rule = data["policies"][policy][regime]
    return rule["threshold_m"][rule["human"].index(human)][rule["robot"].index(robot)]


def test_json_separation_distances(capsys: pytest.CaptureFixture[str]) -> None:
    data = run_json(capsys)
    assert data["separation_m"] == {
        "stop_from_full": 1.17,
        "full_to_reduced": 0.73,
        "reduced_to_stop": 0.6,
    }
    assert data["separation_unrounded_m"]["stop_from_full"] == pytest.approx(1.1631)
    assert data["separation_source"] == {
        "stop_from_full": "computed",
        "full_to_reduced": "stated",
        "reduced_to_stop": "stated",
    }
    terms = data["separation_terms_m"]
    assert terms["full_to_reduced"] is None and terms["reduced_to_stop"] is None
    assert terms["stop_from_full"] == {
        "human_m": 0.85,
        "robot_reaction_m": 0.1,
        "robot_stopping_m": 0.22,
        "intrusion_m": 0.0,
        "human_uncertainty_m": 0.0,
        "robot_uncertainty_m": 0.0,
        "total_m": 1.17,
    }
    unrounded = data["separation_terms_unrounded_m"]["stop_from_full"]
    assert (unrounded["human_m"], unrounded["robot_stopping_m"]) == (0.848, 0.215)
    assert "0.215 m -> 0.22 m" in data["separation_formulas"]["stop_from_full"]["robot_stopping_m"]
    assert data["policy_stages_m"]["full_to_reduced_plus_stop"] == 1.33


def test_json_pfl(capsys: pytest.CaptureFixture[str]) -> None:
    data = run_json(capsys)
    assert data["pfl_inputs"]["robot_effective_mass_kg"] == 11.95
    pfl = data["pfl"]
    assert len(pfl) == 12
    chest = pfl["chest"]
    # mu = (1/40 + 1/11.95)^-1; v = 2 x 120 N/cm^2 x 1 cm^2 / sqrt(mu x 25000 N/m)
    mu = 1.0 / (1.0 / 40.0 + 1.0 / 11.95)
    assert chest["max_relative_speed_mps"] == pytest.approx(240.0 / (mu * 25000.0) ** 0.5)
    assert chest["limiting"] == "pressure" and chest["reduced_speed_ok"] is True
    assert pfl["face"]["limiting"] == "no_contact" and pfl["face"]["reduced_speed_ok"] is False
    # lower leg: force-limited at 2 x 130 N, v = 260 / sqrt(mu k) < 0.42 m/s
    assert pfl["lower_leg"]["limiting"] == "force" and pfl["lower_leg"]["reduced_speed_ok"] is False


def test_json_policies(capsys: pytest.CaptureFixture[str]) -> None:
    data = run_json(capsys)
    assert list(data["policies"]) == [
        "full", "reduced", "scenario1", "scenario2", "scenario3", "scenario4", "scenario5",
    ]  # fmt: skip
    assert (
        data["policies"]["full"] == {} and data["policy_info"]["full"]["default_regime"] == "full"
    )
    assert entry(data, "scenario4", "reduced", "r_wrist", "j4") == pytest.approx(1.63)
    assert entry(data, "scenario4", "stop", "r_wrist", "j4") == pytest.approx(0.90)
    assert entry(data, "scenario1", "stop", "neck", "base") == pytest.approx(2.32)
    assert entry(data, "scenario2", "reduced", "nose", "base") == pytest.approx(
        0.1 + 1.33 + 0.8 + 0.1
    )
    assert data["policies"]["scenario3"]["stop"]["robot"] == MOVING
    assert data["policies"]["scenario5"]["stop"]["human"] == list(HEAD_KEYPOINTS)
    assert data["policies"]["scenario5"]["reduced"]["human"] == list(HUMAN_KEYPOINTS)
    rule = data["policies"]["scenario4"]["stop"]
    assert len(rule["threshold_m"]) == 12 and {len(r) for r in rule["threshold_m"]} == {6}
    assert rule["stage"] == "reduced_to_stop" and rule["separation_m"] == 0.6


def test_policy_selection_and_user_files(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    path = tmp_path / "mine.toml"
    path.write_text(
        'name = "mine"\ndefault_regime = "full"\nhold_time_s = 0.5\n[[rules]]\nregime = "stop"\n'
        'human = ["neck"]\nrobot = ["ee"]\nstage = "stop_from_full"\nadd_reach = true\n',
        encoding="utf-8",
    )
    data = run_json(capsys, "--policy", "scenario3", "--policy", str(path))
    assert list(data["policies"]) == ["scenario3", "mine"]
    assert data["policies"]["mine"]["stop"]["threshold_m"] == [[pytest.approx(0.25 + 1.97 + 0.01)]]


def test_measured_cell(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    measured = MeasuredStopping(
        StopMeasurement(0.40, 0.19), StopMeasurement(0.20, 0.14), StopMeasurement(0.30, 0.06)
    )
    cell = write_measured(DEFAULT_CELL_PATH, tmp_path / "cell.toml", measured)
    data = run_json(capsys, "--cell", str(cell), "--policy", "scenario4")
    assert set(data["separation_source"].values()) == {"measured"}
    assert data["separation_m"] == {
        "stop_from_full": 1.09,
        "full_to_reduced": 0.72,
        "reduced_to_stop": 0.74,
    }
    assert data["separation_terms_m"]["reduced_to_stop"]["robot_stopping_m"] == 0.06
    assert "measured" in data["separation_formulas"]["full_to_reduced"]["robot_stopping_m"]
    assert entry(data, "scenario4", "stop", "neck", "ee") == pytest.approx(0.25 + 0.74 + 0.01)


def test_table_format(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["thresholds"]) == 0
    out = capsys.readouterr().out
    assert "stop_from_full: 1.17 m (computed; unrounded 1.1631 m)" in out
    assert "S_s = v_r / 2 x t_s = 1 m/s / 2 x 0.43 s = 0.215 m -> 0.22 m" in out
    assert "full_to_reduced: 0.73 m (stated in the cell file" in out
    assert "S = stop_from_full 1.17 + reach 0.80 = 1.97 m" in out
    neck_row = next(
        line for line in out.splitlines() if line.startswith("neck ") and "2.32" in line
    )
    assert neck_row.split() == ["neck", "2.32"]
    chest_row = next(line for line in out.splitlines() if line.startswith("chest "))
    assert chest_row.split()[1:] == ["pressure", "0.5004", "0.5838", "0.5004", "1.152", "yes"]


def test_markdown_format(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["thresholds", "--format", "markdown", "--policy", "scenario4"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("## Threshold derivation for ")
    assert "| human \\ robot | j3   | j4   | j5   | j6   | j7   | ee   |" in out
    assert "| r_wrist       | 1.63 | 1.63 | 1.63 | 1.63 | 1.59 | 1.49 |" in out
    assert "| r_wrist       | 0.90 | 0.90 | 0.90 | 0.90 | 0.86 | 0.76 |" in out


def test_bad_cell_exits_2_without_traceback(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    cell = tmp_path / "bad.toml"
    text = DEFAULT_CELL_PATH.read_text(encoding="utf-8")
    cell.write_text(text.replace("reduced_speed_mps = 0.42", "reduced_speed_mps = 1.5"), "utf-8")
    assert main(["thresholds", "--cell", str(cell)]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err == (
        f"hri-env thresholds: error: {cell}: key 'robot.reduced_speed_mps': "
        "must be <= robot.full_speed_mps (1), got 1.5\n"
    )


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--policy", "scenario9"], "unknown policy 'scenario9'; available: full, reduced"),
        (["--cell", "missing.toml"], "missing.toml: key '<file>': file not found"),
        (["--cell", "."], "hri-env thresholds: error:"),
    ],
)
def test_bad_arguments_exit_2(
    capsys: pytest.CaptureFixture[str], args: list[str], message: str
) -> None:
    assert main(["thresholds", *args]) == 2
    captured = capsys.readouterr()
    assert message in captured.err and "Traceback" not in captured.err
    assert captured.out == ""


def test_bad_policy_file_exits_2(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    path = tmp_path / "bad.toml"
    path.write_text('default_regime = "full"\n[[rules]]\nregime = "halt"\n', encoding="utf-8")
    assert main(["thresholds", "--policy", str(path)]) == 2
    err = capsys.readouterr().err
    assert f"{path}: key 'rules[0].regime': must be one of stop, reduced, full; got 'halt'" in err


def test_unknown_format_is_an_argparse_error(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main(["thresholds", "--format", "yaml"])
    assert info.value.code == 2
    assert "invalid choice: 'yaml'" in capsys.readouterr().err
