"""Sensor files: the format, the presets, and ``--sensor FILE`` wherever a sensor is taken."""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from hri_env import resources
from hri_env.bench import journal as journal_file
from hri_env.bench.runner import BenchmarkConfig
from hri_env.commands import audit_judge, benchmark, deploy, simulate
from hri_env.commands.arguments import sensor_spec
from hri_env.config import ConfigError
from hri_env.keypoints import COCO18, COCO18_INDEX
from hri_env.perception.sensor import SensorConfig
from hri_env.perception.sensor_file import (
    BUILT_IN,
    SENSOR_FILE_KEYS,
    load_sensor_file,
    parse_sensor_data,
    preset_path,
    sensor_fields,
    sensor_model,
)
from hri_env.presets import SENSOR_PRESETS
from hri_env.sim.cell_sim import SimulationConfig
from hri_env.training.config import parse_train_config

NOMINAL = SensorConfig.nominal()


def write(folder: Path, text: str, name: str = "sensor.toml") -> Path:
    path = folder / name
    path.write_text(text, encoding="utf-8")
    return path


# --- the format ------------------------------------------------------------------------


def test_a_file_without_keys_is_the_nominal_sensor(tmp_path):
    assert load_sensor_file(write(tmp_path, "# nothing set\n")) == NOMINAL


def test_a_key_overrides_that_field_only(tmp_path):
    config = load_sensor_file(write(tmp_path, "dropout_probability = 0.99\n"))
    assert config == dataclasses.replace(NOMINAL, dropout_probability=0.99)


def test_every_kind_of_field_is_read(tmp_path):
    text = (
        "latency_s = 0\n"  # an integer for a float field
        "pixel_noise_px = 4.5\n"
        "occlusion = false\n"
        "[base_confidence]\n"
        "r_wrist = 0.5\n"
        "l_wrist = 1\n"
    )
    config = load_sensor_file(write(tmp_path, text))
    confidence = list(NOMINAL.base_confidence)
    confidence[COCO18_INDEX["r_wrist"]] = 0.5
    confidence[COCO18_INDEX["l_wrist"]] = 1.0
    expected = dataclasses.replace(
        NOMINAL,
        latency_s=0.0,
        pixel_noise_px=4.5,
        occlusion=False,
        base_confidence=tuple(confidence),
    )
    assert config == expected
    assert isinstance(config.latency_s, float)


def test_an_unknown_key_names_the_file_and_the_allowed_keys(tmp_path):
    path = write(tmp_path, "dropout = 0.5\n")
    with pytest.raises(ConfigError) as exc:
        load_sensor_file(path)
    assert exc.value.key == "dropout"
    message = str(exc.value)
    assert str(path) in message
    assert f"unknown key; allowed: {', '.join(SENSOR_FILE_KEYS)}" in message
    assert "dropout_probability" in message and "frame_rate_hz" not in message


@pytest.mark.parametrize(
    ("text", "key", "message"),
    [
        ("dropout_probability = 1.5", "dropout_probability", "must be within [0, 1], got 1.5"),
        ("latency_s = -0.1", "latency_s", "must be >= 0, got -0.1"),
        ("pixel_noise_px = 'two'", "pixel_noise_px", "must be a finite number, got 'two'"),
        ("pixel_noise_px = nan", "pixel_noise_px", "must be a finite number"),
        ("latency_s = true", "latency_s", "must be a finite number, got True"),
        ("occlusion = 1", "occlusion", "must be True or False, got 1"),
        ("far_start_m = 0.0", "far_start_m", "must be > 0"),
        ("frame_rate_hz = 15.0", "frame_rate_hz", "is set by the simulation"),
        ("base_confidence = [0.5]", "base_confidence", "must be a table by COCO-18 keypoint"),
        ("[base_confidence]\nr_wrist = 1.5", "base_confidence.r_wrist", "must be <= 1, got 1.5"),
        ("[base_confidence]\nwrist = 0.5", "base_confidence.wrist", "allowed: nose, neck"),
    ],
)
def test_a_bad_value_names_its_key(tmp_path, text, key, message):
    path = write(tmp_path, text + "\n")
    with pytest.raises(ConfigError) as exc:
        load_sensor_file(path)
    assert exc.value.key == key
    assert str(exc.value).startswith(f"{path}: key '{key}': ")
    assert message in str(exc.value)


def test_a_missing_or_broken_file_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match="file not found"):
        load_sensor_file(tmp_path / "none.toml")
    with pytest.raises(ConfigError, match="invalid TOML"):
        load_sensor_file(write(tmp_path, "latency_s = = 1\n"))


@pytest.mark.parametrize("name", SENSOR_PRESETS)
def test_sensor_fields_written_back_give_the_same_sensor(name):
    config = sensor_model(name)
    fields = sensor_fields(config)
    never_fails = tuple(k for k in SENSOR_FILE_KEYS if k != "failure_time_s")
    assert tuple(fields) == never_fails  # a sensor that never fails has no failure time
    assert list(fields["base_confidence"]) == list(COCO18)
    assert parse_sensor_data(json.loads(json.dumps(fields))) == config


# --- presets and specs -----------------------------------------------------------------


def test_the_degraded_presets_are_the_shipped_files():
    shipped = sorted(p.stem for p in resources.SENSOR_DIR.glob("*.toml"))
    assert shipped == sorted(set(SENSOR_PRESETS) - set(BUILT_IN))
    repo = Path(__file__).resolve().parents[1]
    assert repo / "assets" / "sensors" == resources.SENSOR_DIR


def test_the_built_in_presets_are_the_sensor_configs_own():
    assert sensor_model("nominal") == SensorConfig.nominal()
    assert sensor_model("perfect") == SensorConfig.perfect()
    assert preset_path("nominal") is None


@pytest.mark.parametrize(
    ("name", "changes"),
    [
        ("dropout_50", {"dropout_probability": 0.5}),
        ("dropout_90", {"dropout_probability": 0.9}),
        ("dropout_99", {"dropout_probability": 0.99}),
        ("laggy", {"latency_s": 0.15}),
        ("noisy", {"pixel_noise_px": 6.0}),
    ],
)
def test_a_degraded_preset_is_nominal_but_its_fields(name, changes):
    assert sensor_model(name) == dataclasses.replace(NOMINAL, **changes)
    assert load_sensor_file(preset_path(name)) == sensor_model(name)


def test_a_spec_is_a_preset_a_file_or_a_sensor_config(tmp_path):
    path = write(tmp_path, "latency_s = 0.1\n")
    assert sensor_model(str(path)).latency_s == 0.1
    config = dataclasses.replace(NOMINAL, latency_s=0.2)
    assert sensor_model(config) is config
    with pytest.raises(ValueError, match=r"unknown sensor 'lidar': expected a preset \(perfect, "):
        sensor_model("lidar")


def test_the_simulation_takes_a_sensor_file_at_its_own_frame_rate(tmp_path):
    path = write(tmp_path, "latency_s = 0.1\ndropout_probability = 0.5\n")
    config = SimulationConfig(sensor=str(path), frame_rate_hz=15.0)
    expected = dataclasses.replace(
        NOMINAL, latency_s=0.1, dropout_probability=0.5, frame_rate_hz=15.0
    )
    assert config.sensor_config() == expected
    assert config.reaction_time_s == pytest.approx(0.1 + 1 / 15)
    with pytest.raises(ConfigError, match="latency_s"):
        SimulationConfig(sensor=str(write(tmp_path, "latency_s = -1\n", "bad.toml")))
    with pytest.raises(ValueError, match="unknown sensor"):
        BenchmarkConfig(sensor=str(tmp_path / "missing.toml"))


def test_the_deployed_simulated_source_uses_the_file(tmp_path):
    from hri_env.cell import load_cell
    from hri_env.hardware.sim_source import SimulatedOperator

    path = write(tmp_path, "dropout_probability = 0.5\n")
    source = SimulatedOperator(load_cell(), "none", sensor=str(path))
    assert source.sensor.config == dataclasses.replace(NOMINAL, dropout_probability=0.5)


# --- command lines ---------------------------------------------------------------------


def parser_of(module) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog=f"hri-env {module.__name__}")
    module.add_arguments(parser)
    return parser


def test_the_argument_type_takes_presets_and_valid_files(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    write(tmp_path, "dropout_probability = 0.9\n")
    assert sensor_spec("dropout_90") == "dropout_90"
    assert sensor_spec("sensor.toml") == str(tmp_path / "sensor.toml")  # absolute
    with pytest.raises(argparse.ArgumentTypeError, match="neither a sensor preset"):
        sensor_spec("lidar")
    write(tmp_path, "dropout_probability = 2\n", "bad.toml")
    with pytest.raises(argparse.ArgumentTypeError, match="key 'dropout_probability'"):
        sensor_spec("bad.toml")


@pytest.mark.parametrize("module", [benchmark, simulate, deploy, audit_judge])
def test_every_sensor_option_takes_a_file(tmp_path, module, capsys):
    parser = parser_of(module)
    path = write(tmp_path, "latency_s = 0.1\n")
    assert parser.parse_args(["--sensor", str(path)]).sensor == str(path)
    assert parser.parse_args([]).sensor == "nominal"
    assert parser.parse_args(["--sensor", "dropout_99"]).sensor == "dropout_99"
    with pytest.raises(SystemExit):
        parser.parse_args(["--sensor", str(write(tmp_path, "latency = 1\n", "bad.toml"))])
    assert "unknown key; allowed: latency_s" in capsys.readouterr().err
    help_text = " ".join(parser.format_help().split())
    assert "perfect, nominal, dropout_50, dropout_90, dropout_99, laggy, noisy" in help_text


def test_a_training_config_takes_a_preset_or_a_file_beside_it(tmp_path):
    config_path = tmp_path / "train.toml"
    assert parse_train_config({"sensor": "laggy"}, config_path).sensor == "laggy"
    write(tmp_path, "latency_s = 0.1\n")
    config = parse_train_config({"sensor": "sensor.toml"}, config_path)
    assert config.sensor == str(tmp_path / "sensor.toml")
    assert config.env_kwargs("none")["sensor"] == config.sensor
    write(tmp_path, "latency_s = -1\n", "bad.toml")
    with pytest.raises(ConfigError) as exc:
        parse_train_config({"sensor": "bad.toml"}, config_path)
    assert exc.value.key == "sensor"
    assert "bad.toml: key 'latency_s': must be >= 0" in str(exc.value)
    with pytest.raises(ConfigError, match="key 'sensor': unknown sensor 'lidar'"):
        parse_train_config({"sensor": "lidar"}, config_path)


def test_simulate_runs_under_a_sensor_file(tmp_path, capsys):
    path = write(tmp_path, "latency_s = 0.1\n")
    args = ["--cycles", "1", "--operator", "none", "--json", "--sensor", str(path)]
    assert simulate.run(parser_of(simulate).parse_args(args)) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["sensor"] == str(path)
    assert data["judge_reaction_time_s"] == pytest.approx(0.1 + 1 / 30)


# --- what results record ---------------------------------------------------------------


def test_a_sweep_keys_a_sensor_file_by_its_contents(tmp_path):
    path = write(tmp_path, "dropout_probability = 0.5\n")
    config = BenchmarkConfig(policies=("full",), sensor=str(path))
    journal = benchmark._journal(tmp_path, config, {"full": "full"})
    assert journal.identity["sensor"] == journal_file.digest(path)
    preset = dataclasses.replace(config, sensor="dropout_50")
    assert benchmark._journal(tmp_path, preset, {"full": "full"}).identity["sensor"] == "dropout_50"


def test_benchmark_results_record_the_file_and_its_fields(tmp_path):
    path = write(tmp_path, "dropout_probability = 0.9\nlatency_s = 0.1\n")
    out = tmp_path / "out"
    argv = ["--policies", "full", "--seeds", "1", "--cycles", "1", "--jobs", "1"]
    args = parser_of(benchmark).parse_args([*argv, "--sensor", str(path), "--out", str(out)])
    assert benchmark.run(args) == 0
    config = json.loads((out / "results.json").read_text())["config"]
    assert config["sensor"] == str(path)
    model = dataclasses.replace(NOMINAL, dropout_probability=0.9, latency_s=0.1)
    assert config["sensor_model"] == json.loads(json.dumps(sensor_fields(model)))
    assert parse_sensor_data(config["sensor_model"]) == model
    assert config["judge_reaction_time_s"] == pytest.approx(0.1 + 1 / 30)
    assert f"sensor `{path}`" in (out / "results.md").read_text()


def test_a_dry_runs_log_records_the_file_and_its_fields(tmp_path):
    from hri_env.hardware.dry_run import DryRunConfig, dry_run
    from hri_env.hardware.log import read_log

    path = write(tmp_path, "dropout_probability = 0.5\n")
    config = DryRunConfig(
        policy="full",
        sensor=str(path),
        cycles=1,
        duration_s=1.0,
        send_period_ms=10,
        emulator_in_thread=True,
    )
    dry_run(config, tmp_path / "log")
    run, _ = read_log(tmp_path / "log")
    assert run["sensor"] == str(path)
    model = dataclasses.replace(NOMINAL, dropout_probability=0.5)
    assert parse_sensor_data(run["sensor_model"]) == model


def test_a_failure_time_reads_back_and_a_failed_sensor_queues_no_frame(tmp_path):
    from hri_env.cell import load_cell
    from hri_env.perception.sensor import KeypointSensor
    from hri_env.sim.cell_sim import sensor_camera

    config = load_sensor_file(write(tmp_path, "failure_time_s = 0.5\n"))
    assert config.failure_time_s == 0.5
    assert parse_sensor_data(sensor_fields(config)) == config
    with pytest.raises(ConfigError, match="failure_time_s"):
        load_sensor_file(write(tmp_path, "failure_time_s = -1.0\n"))
    sensor = KeypointSensor(config, sensor_camera(load_cell()))
    sensor.reset(np.random.default_rng(0))
    person = np.full((18, 3), 1.0)
    for k in range(30):
        sensor.capture(k / 30, person)
    available = sensor.pop_available(2.0)
    assert [f.t_capture_s for f in available] == [k / 30 for k in range(15)]  # before 0.5 s
