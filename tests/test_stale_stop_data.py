"""Stale stop data: a cell stating stops shorter than the executor's fails where it is run.

The cell under test is ``paper_measured.toml`` with both joint acceleration limits
scaled by 0.8: its ``[stopping_measured]`` (0.891 s from full speed) was measured
on the faster robot, and the executor now needs about 0.98-0.99 s.
"""

import argparse
import re
import warnings

import pytest

from hri_env.cell import load_cell
from hri_env.commands import characterize_stop
from hri_env.config import ConfigError
from hri_env.resources import CELL_DIR
from hri_env.robot import stop_data, stopping
from hri_env.robot.stop_data import (
    CHECK_POINTS,
    STALE_TOLERANCE,
    StaleStopDataError,
    StaleStopDataWarning,
    check_stop_data,
    executor_stop_maxima,
)
from hri_env.robot.task import PickPlaceTask
from hri_env.sim.cell_sim import CellSimulation, SimulationConfig

MEASURED = CELL_DIR / "paper_measured.toml"
URDF = (CELL_DIR / "../urdf/iiwa7.urdf").resolve()


def _scale_limits(text: str, factor: float) -> str:
    """The cell text with both joint acceleration limits scaled, the URDF path absolute."""

    def scaled(match: re.Match[str]) -> str:
        values = [float(v) * factor for v in match.group(2).split(",")]
        return f"{match.group(1)}[{', '.join(f'{v:g}' for v in values)}]"

    text = re.sub(
        r"^((?:joint|motion)_acceleration_limit_radps2 = )\[([^\]]*)\]",
        scaled,
        text,
        flags=re.MULTILINE,
    )
    return re.sub(r'^urdf = "[^"]*"', f'urdf = "{URDF}"', text, flags=re.MULTILINE)


def _write(tmp_path, text: str, name: str = "cell.toml"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def _stale_cell_text() -> str:
    return _scale_limits(MEASURED.read_text(encoding="utf-8"), 0.8)


def _stated(text: str) -> str:
    """The same cell, its stop data marked as knowingly stated."""
    return text.replace("[ssm]\n", '[ssm]\nstop_data = "stated"\n', 1)


def _config() -> SimulationConfig:
    return SimulationConfig(cycles=1, sensor="perfect")


def test_the_scaled_cell_is_stale_by_the_executors_own_measure(tmp_path):
    cell = load_cell(_write(tmp_path, _stale_cell_text()))
    assert cell.robot.joint_acceleration_limit_radps2 == (1.2,) * 7
    assert cell.stopping_measured.stop_from_full.time_s == pytest.approx(0.8907, abs=1e-4)
    task = PickPlaceTask.from_cell(cell, cycles=1, check_stops=False)
    maxima = executor_stop_maxima(task.timing, control_period_s=0.005, planning_time_s=0.02)
    time_s, _ = maxima["stop_from_full"]
    assert time_s > cell.stopping_measured.stop_from_full.time_s * (1 + STALE_TOLERANCE)
    assert time_s == pytest.approx(0.98, abs=0.01)


def test_a_simulation_on_the_scaled_cell_fails_naming_both_figures(tmp_path):
    path = _write(tmp_path, _stale_cell_text())
    cell = load_cell(path)  # loading alone stays silent: thresholds need no executor
    with pytest.raises(StaleStopDataError) as caught:
        CellSimulation(cell, _config())
    error = caught.value
    assert isinstance(error, ConfigError)  # every command reports it as a bad cell
    assert error.key == "stopping_measured.stop_from_full.time_s"
    message = str(error)
    task = PickPlaceTask.from_cell(cell, cycles=1, check_stops=False)
    executor_s = executor_stop_maxima(task.timing, control_period_s=0.005, planning_time_s=0.02)
    assert "stated 0.891 s (stopping_measured.stop_from_full.time_s)" in message
    assert f"the executor {executor_s['stop_from_full'][0]:.3f} s" in message
    assert str(path) in message
    assert "hri-env characterize-stop" in message and "--write" in message
    assert 'stop_data = "stated"' in message


def test_the_check_runs_at_the_executors_control_period(tmp_path, monkeypatch):
    cell = load_cell(_write(tmp_path, _stale_cell_text()))
    periods = []
    real = stopping.characterize_stops

    def spy(timing, **kwargs):
        periods.append(kwargs["control_period_s"])
        return real(timing, **kwargs)

    monkeypatch.setattr(stopping, "characterize_stops", spy)  # looked up at each call
    with pytest.raises(StaleStopDataError, match=r"control period 0\.004 s"):
        PickPlaceTask.from_cell(cell, cycles=1, control_period_s=0.004)
    assert periods == [0.004]


def test_stated_stop_data_warn_instead(tmp_path):
    cell = load_cell(_write(tmp_path, _stated(_stale_cell_text())))
    assert cell.ssm.stop_data == "stated"
    with pytest.warns(StaleStopDataWarning, match=r"stated 0\.891 s") as record:
        sim = CellSimulation(cell, _config())
    assert sim.executor is not None
    assert "the executor 0.98" in str(record[0].message)
    # once per process and cell file: the next simulation on it is quiet
    with warnings.catch_warnings():
        warnings.simplefilter("error", StaleStopDataWarning)
        CellSimulation(cell, _config())


def test_the_paper_cell_states_its_stop_data_knowingly(tmp_path):
    cell = load_cell()
    assert cell.ssm.stop_data == "stated"
    CellSimulation(cell, _config())  # no error (a warning, once per process)
    task = PickPlaceTask.from_cell(cell, cycles=1, check_stops=False)
    stale = check_stop_data(cell, task.timing)
    assert {(f.key, f.quantity) for f in stale} == {
        ("ssm.stopping_time_full_s", "time"),
        ("ssm.stopping_time_full_s", "distance"),
    }
    time = next(f for f in stale if f.quantity == "time")
    assert time.stated_value == 0.43 and time.executor_value > 0.8
    # without the marker the same file is an error
    text = (CELL_DIR / "paper.toml").read_text(encoding="utf-8")
    text = re.sub(r'^stop_data = "stated"\n', "", text, flags=re.MULTILINE)
    text = re.sub(r'^urdf = "[^"]*"', f'urdf = "{URDF}"', text, flags=re.MULTILINE)
    with pytest.raises(StaleStopDataError, match=r"stated 0\.430 s \(ssm\.stopping_time_full_s\)"):
        PickPlaceTask.from_cell(load_cell(_write(tmp_path, text)), cycles=1)


def test_the_measured_paper_cell_passes_silently():
    cell = load_cell(MEASURED)
    assert cell.ssm.stop_data == "measured"
    with warnings.catch_warnings():
        warnings.simplefilter("error", StaleStopDataWarning)
        sim = CellSimulation(cell, _config())
        assert check_stop_data(cell, sim.task.timing) == ()


def _characterize(argv: list[str]) -> int:
    parser = argparse.ArgumentParser()
    characterize_stop.add_arguments(parser)
    return characterize_stop.run(parser.parse_args(argv))


def test_a_cell_recharacterized_with_write_passes(tmp_path, capsys):
    stale = _write(tmp_path, _stale_cell_text(), "stale.toml")
    fresh = tmp_path / "fresh.toml"
    # characterize-stop runs on the stale cell: it is how its data get fixed
    assert _characterize(["--cell", str(stale), "--write", str(fresh), "--format", "json"]) == 0
    capsys.readouterr()
    cell = load_cell(fresh)
    assert cell.stopping_measured.stop_from_full.time_s > 0.95
    with warnings.catch_warnings():
        warnings.simplefilter("error", StaleStopDataWarning)
        CellSimulation(cell, _config())


def test_the_tolerance_absorbs_other_grids_but_no_real_shortfall(tmp_path):
    base = load_cell(MEASURED).stopping_measured.stop_from_full.time_s
    text = MEASURED.read_text(encoding="utf-8")
    text = re.sub(r'^urdf = "[^"]*"', f'urdf = "{URDF}"', text, flags=re.MULTILINE)
    # The 40 check points lie on characterize-stop's 200-point grid: the worst found is
    # at most the written one; 2 % below it (what a coarser grid might state) passes
    slightly = text.replace(f"time_s = {base!r}", f"time_s = {base * 0.98!r}", 1)
    PickPlaceTask.from_cell(load_cell(_write(tmp_path, slightly, "slightly.toml")), cycles=1)
    short = text.replace(f"time_s = {base!r}", f"time_s = {base * 0.9!r}", 1)
    with pytest.raises(StaleStopDataError, match=re.escape(f"stated {base * 0.9:.3f} s")):
        PickPlaceTask.from_cell(load_cell(_write(tmp_path, short, "short.toml")), cycles=1)


def test_the_executors_maxima_are_measured_once_per_process(tmp_path, monkeypatch):
    cell = load_cell(_write(tmp_path, _stated(_stale_cell_text())))
    calls = []
    real = stopping.characterize_stops

    def spy(timing, **kwargs):
        calls.append(kwargs)
        return real(timing, **kwargs)

    monkeypatch.setattr(stopping, "characterize_stops", spy)  # looked up at each call
    monkeypatch.setattr(stop_data, "_cache", {})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", StaleStopDataWarning)
        for _ in range(3):
            CellSimulation(cell, _config())
        CellSimulation(cell, SimulationConfig(cycles=1, sensor="perfect", control_period_s=0.004))
    assert [c["control_period_s"] for c in calls] == [0.005, 0.004]
    assert all(c["points"] == CHECK_POINTS for c in calls)


def test_without_a_measured_table_only_the_stop_from_full_is_triggered(monkeypatch):
    calls = []
    real = stopping.characterize_stops

    def spy(timing, **kwargs):
        calls.append(kwargs["transitions"])
        return real(timing, **kwargs)

    monkeypatch.setattr(stopping, "characterize_stops", spy)  # looked up at each call
    monkeypatch.setattr(stop_data, "_cache", {})
    cell = load_cell()
    task = PickPlaceTask.from_cell(cell, cycles=1, check_stops=False)
    check_stop_data(cell, task.timing)
    assert calls == [("stop_from_full",)]


def test_stop_data_must_be_measured_or_stated(tmp_path):
    text = MEASURED.read_text(encoding="utf-8").replace(
        "[ssm]\n", '[ssm]\nstop_data = "guessed"\n', 1
    )
    with pytest.raises(ConfigError, match=r"ssm\.stop_data.*measured, stated"):
        load_cell(_write(tmp_path, text))


def test_the_simulate_command_exits_2_naming_both_figures(tmp_path, capsys):
    from hri_env.commands import simulate

    path = _write(tmp_path, _stale_cell_text())
    parser = argparse.ArgumentParser()
    simulate.add_arguments(parser)
    assert simulate.run(parser.parse_args(["--cell", str(path), "--cycles", "1"])) == 2
    err = capsys.readouterr().err
    assert "hri-env simulate: error:" in err and "stale stop data" in err
    assert "stated 0.891 s" in err and "the executor 0.98" in err


def test_a_deploy_dry_run_refuses_the_stale_cell_before_it_starts(tmp_path):
    from hri_env.hardware.dry_run import DryRunConfig, dry_run

    path = _write(tmp_path, _stale_cell_text())
    with pytest.raises(StaleStopDataError, match=r"control period 0\.005 s"):
        dry_run(DryRunConfig(cell=str(path), cycles=1, duration_s=1.0), tmp_path / "log")
    assert not (tmp_path / "log").exists()
