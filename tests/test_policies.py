"""The policy runtime: protocol, constant policies, hold filter, loading, SB3 adapter."""

from __future__ import annotations

import json
import subprocess
import sys
import zipfile
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from hri_env.config import ConfigError
from hri_env.model_file import ModelMetadata, metadata_path, read_metadata
from hri_env.observation import COLUMNS, ROWS, make_observation, observation_space
from hri_env.policies import ConstantPolicy, Policy, RulePolicy, load
from hri_env.policies.rules import ReleaseFilter
from hri_env.robot.command import Regime

N_H, N_R = len(ROWS), len(COLUMNS)


def observation(time_s: float = 0.0, seed: int = 0) -> dict[str, np.ndarray]:
    """A random but valid observation: every human keypoint visible somewhere in the cell."""
    rng = np.random.default_rng(seed)
    return make_observation(
        rng.uniform(-2.0, 2.0, (N_H, 3)),
        rng.normal(0.0, 0.5, (N_H, 3)),
        rng.uniform(-0.8, 0.8, (N_R, 3)),
        np.zeros((N_R, 3)),
        1.0,
        time_s,
        age_s=np.zeros(N_H),  # every keypoint just measured (an env of version 3)
    )


# --- protocol and import graph -------------------------------------------------------------


def test_policies_satisfy_the_protocol():
    assert isinstance(ConstantPolicy("full"), Policy)
    assert isinstance(load("scenario4"), Policy)
    assert not isinstance(object(), Policy)


def test_importing_policies_pulls_in_no_simulator_and_no_rl_stack():
    code = (
        "import sys, hri_env.policies\n"
        "bad = [m for m in sys.modules if m.split('.')[0] in ('pybullet', 'torch', "
        "'stable_baselines3') or m.startswith(('hri_env.sim', 'hri_env.envs'))]\n"
        "print(','.join(sorted(bad)))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout
    assert out.strip() == ""


class _Watched(dict):
    """An observation that records which keys are read."""

    def __init__(self, values: dict, read: set[str]) -> None:
        super().__init__(values)
        self._read = read

    def __getitem__(self, key: str):
        self._read.add(key)
        return super().__getitem__(key)

    def get(self, key, default=None):
        self._read.add(key)
        return super().get(key, default)


@pytest.mark.parametrize("name", ["full", "scenario1", "scenario3", "scenario5"])
@pytest.mark.parametrize("on_missing", ["ignore", "hold"])
def test_a_policy_reads_no_key_but_those_it_declares(name, on_missing):
    """The deploy loop skips the stop data and robot velocities for undeclared keys."""
    from hri_env.policies.base import ALL_OBSERVATION_KEYS, observation_keys

    policy = load(name) if name == "full" else load(name, on_missing=on_missing)
    declared = observation_keys(policy)
    assert declared < ALL_OBSERVATION_KEYS
    read: set[str] = set()
    policy.reset()
    for t in range(40):
        values = observation(0.1 * t, seed=t)
        if t % 3 == 0:
            values["visible"][: t % N_H] = 0  # some keypoints missing: holds and memories
        policy.act(_Watched(values, read))
    assert read <= declared
    assert observation_keys(object()) == ALL_OBSERVATION_KEYS  # undeclared: reads all


# --- constant policies ---------------------------------------------------------------------


@pytest.mark.parametrize(
    ("regime", "name"), [("full", "full"), (Regime.REDUCED, "reduced"), (0, "stop")]
)
def test_constant_policy_ignores_the_observation(regime, name):
    policy = ConstantPolicy(regime)
    policy.reset(seed=3)
    assert policy.name == name
    commands = {policy.act(observation(t, seed=t)) for t in range(5)}
    assert commands == {Regime.parse(regime)}


def test_constant_policy_rejects_unknown_regimes():
    with pytest.raises(ValueError, match="unknown regime 'fast'"):
        ConstantPolicy("fast")


@pytest.mark.parametrize("name", ["full", "reduced"])
def test_baselines_load_from_their_policy_files_as_constant_policies(name):
    policy = load(name)
    assert isinstance(policy, ConstantPolicy)
    assert policy.name == name
    assert policy.act(observation()) == Regime[name.upper()]


def test_unknown_policy_name_lists_the_available_ones():
    with pytest.raises(ValueError, match="scenario6") as info:
        load("scenario6")
    for name in ("full", "reduced", "scenario1", "scenario5"):
        assert name in str(info.value)


def test_rule_policy_options_are_validated():
    with pytest.raises(ValueError, match="on_missing must be one of worst, ignore, hold"):
        load("scenario3", on_missing="forget")  # type: ignore[arg-type]
    assert isinstance(load("scenario3", on_missing="hold"), RulePolicy)


# --- release (hold-time) filter ------------------------------------------------------------


def run_filter(hold_time_s: float, targets: list[tuple[float, Regime]]) -> list[Regime]:
    release = ReleaseFilter(hold_time_s)
    return [release.update(target, t) for t, target in targets]


def test_filter_restricts_at_once_and_releases_after_the_hold_time():
    s, r, f = Regime.STOP, Regime.REDUCED, Regime.FULL
    targets = [(0.0, f), (0.1, s), (0.2, f), (0.6, f), (0.69, f), (0.7, f), (0.8, r)]
    # stop at 0.1 at once; full from 0.2 on, so it applies at 0.2 + 0.5 = 0.7; reduced at once.
    assert run_filter(0.5, targets) == [f, s, s, s, s, f, r]


def test_filter_release_needs_the_condition_to_hold_continuously():
    s, f = Regime.STOP, Regime.FULL
    targets = [(0.0, s), (0.1, f), (0.4, s), (0.5, f), (0.9, f), (1.0, f)]
    assert run_filter(0.5, targets) == [s, s, s, s, s, f]


def test_filter_releases_step_by_step_through_reduced():
    s, r, f = Regime.STOP, Regime.REDUCED, Regime.FULL
    # reduced holds from 0.0, full only from 0.3: reduced at 0.5, full at 0.8.
    targets = [(-1.0, s), (0.0, r), (0.3, f), (0.5, f), (0.79, f), (0.8, f)]
    assert run_filter(0.5, targets) == [s, s, s, r, r, f]


def test_filter_applies_the_first_target_of_an_episode_as_is():
    release = ReleaseFilter(2.0)
    assert release.update(Regime.FULL, 5.0) == Regime.FULL
    release.reset()
    assert release.update(Regime.REDUCED, 0.0) == Regime.REDUCED


def test_filter_with_zero_hold_follows_the_target():
    targets = [(0.1 * i, Regime(i % 3)) for i in range(9)]
    assert run_filter(0.0, targets) == [t for _, t in targets]


def test_filter_rejects_bad_hold_times_and_time_going_back():
    for bad in (-0.1, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="hold_time_s must be a finite number >= 0"):
            ReleaseFilter(bad)
    release = ReleaseFilter(0.5)
    release.update(Regime.FULL, 1.0)
    with pytest.raises(ValueError, match=r"went back from 1 s to 0.5 s; call reset\(\)"):
        release.update(Regime.FULL, 0.5)
    with pytest.raises(ValueError, match="time_s must be finite"):
        release.update(Regime.FULL, float("nan"))


def test_filter_works_in_time_not_steps():
    # The same 0.5 s hold at 30 Hz and at 90 Hz releases at the same time (within one frame).
    for rate_hz in (30.0, 90.0):
        release = ReleaseFilter(0.5)
        release.update(Regime.STOP, 0.0)
        times = np.arange(1, int(2 * rate_hz)) / rate_hz
        applied = [release.update(Regime.FULL, float(np.float32(t))) for t in times]
        first_full = times[applied.index(Regime.FULL)]
        assert 0.5 + 1 / rate_hz - 1e-6 <= first_full <= 0.5 + 2 / rate_hz


# --- stable-baselines3 adapter -------------------------------------------------------------


def metadata(action_type: str = "discrete", **overrides) -> ModelMetadata:
    fields = {
        "algorithm": "PPO",
        "env_id": "hri_env/Test-v0",
        "observation_keys": tuple(observation_space().keys()),
        "action_type": action_type,
        "training_seed": 0,
        "timesteps": 0,
        "cell_file": "assets/cells/paper.toml",
    }
    fields.update(overrides)
    return ModelMetadata(**fields)  # type: ignore[arg-type]


class TinyEnv(gym.Env):
    """The real observation space with a constant observation; enough to build a model."""

    def __init__(self, action_space: gym.Space) -> None:
        self.observation_space = observation_space()
        self.action_space = action_space

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return observation(), {}

    def step(self, action):
        return observation(), 0.0, False, True, {}


@pytest.fixture(scope="module")
def sb3():
    return pytest.importorskip("stable_baselines3")


def tiny_model(sb3, algorithm: str, action_space: gym.Space):
    kwargs = {"n_steps": 8, "batch_size": 8} if algorithm == "PPO" else {"buffer_size": 8}
    return getattr(sb3, algorithm)("MultiInputPolicy", TinyEnv(action_space), seed=1, **kwargs)


@pytest.fixture(scope="module")
def discrete_zip(sb3, tmp_path_factory) -> Path:
    from hri_env.model_file import save_with_metadata

    path = tmp_path_factory.mktemp("models") / "tiny"
    return save_with_metadata(tiny_model(sb3, "PPO", gym.spaces.Discrete(3)), path, metadata())


def test_discrete_model_round_trip_gives_deterministic_regimes(discrete_zip):
    assert discrete_zip.name == "tiny.zip"
    assert not metadata_path(discrete_zip).exists()  # the metadata travels inside the zip
    saved = read_metadata(discrete_zip)
    assert saved == metadata("discrete", created=saved.created)

    policy = load(discrete_zip)
    assert isinstance(policy, Policy)
    assert policy.name == "tiny"
    first = [policy.act(observation(0.1 * i, seed=i)) for i in range(10)]
    policy.reset(seed=1)
    again = [policy.act(observation(0.1 * i, seed=i)) for i in range(10)]
    assert all(isinstance(c, Regime) for c in first)
    assert first == again


@pytest.mark.parametrize(
    ("algorithm", "space"),
    [
        ("PPO", gym.spaces.Box(-0.5, 1.5, (1,), np.float32)),  # clipped to the box, then [0, 1]
        ("SAC", gym.spaces.Box(0.2, 0.9, (1,), np.float32)),  # squashed: rescaled to the box
    ],
)
def test_continuous_models_give_predicts_action_within_unit_range(sb3, tmp_path, algorithm, space):
    from hri_env.model_file import save_with_metadata

    model = tiny_model(sb3, algorithm, space)
    meta = metadata("continuous", algorithm=algorithm)
    policy = load(save_with_metadata(model, tmp_path / "m", meta))
    for i in range(20):
        o = observation(0.1 * i, seed=i)
        expected, _ = model.predict(o, deterministic=True)
        command = policy.act(o)
        assert isinstance(command, float) and 0.0 <= command <= 1.0
        assert command == pytest.approx(float(np.clip(expected[0], 0.0, 1.0)), abs=1e-6)
    bad = observation()
    bad["distances_m"].reshape(12, 9)[3, 4] = np.nan
    assert policy.act(bad) == 0.0


def test_discrete_model_acts_as_predict_and_stops_on_non_finite_input(discrete_zip):
    policy = load(discrete_zip)
    for i in range(20):
        o = observation(0.1 * i, seed=i)
        assert policy.act(o) is Regime(int(policy.model.predict(o, deterministic=True)[0]))
    bad = observation()
    bad["closing_speed_mps"].reshape(12, 9)[0, 0] = np.inf
    assert policy.act(bad) is Regime.STOP
    bad["visible"] = np.ones(11, np.int8)
    with pytest.raises(ValueError, match=r"visible must have shape \(12,\), got \(11,\)"):
        policy.act(bad)
    del bad["visible"]
    with pytest.raises(ValueError, match="lacks key 'visible'"):
        policy.act(bad)


def test_saving_checks_metadata_against_the_model(discrete_zip, tmp_path):
    from hri_env.model_file import save_with_metadata

    model = load(discrete_zip).model
    with pytest.raises(ValueError, match="action_type is 'continuous'"):
        save_with_metadata(model, tmp_path / "m.zip", metadata("continuous"))
    with pytest.raises(ValueError, match="algorithm is 'DQN' but the model is a PPO"):
        save_with_metadata(model, tmp_path / "m.zip", metadata(algorithm="DQN"))


def test_loading_checks_metadata_against_the_model(discrete_zip, tmp_path):
    # The older layout: a bare model.save zip and its side-car JSON.
    zip_path = tmp_path / "m.zip"
    load(discrete_zip).model.save(zip_path)
    data = json.loads(metadata().to_json())
    data["observation_keys"] = ["distances_m", "visible"]
    metadata_path(zip_path).write_text(json.dumps(data))
    with pytest.raises(ConfigError, match=r"m\.json: key 'observation_keys'.*do not match"):
        load(zip_path)


@pytest.mark.parametrize(
    ("change", "key", "message"),
    [
        ({"action_type": "binary"}, "action_type", "must be one of discrete, continuous"),
        ({"algorithm": "XYZ"}, "algorithm", "must be one of A2C, DDPG, DQN, PPO, SAC, TD3"),
        ({"timesteps": -1}, "timesteps", "must be an integer >= 0"),
        (
            {"observation_keys": ["depth"]},
            "observation_keys",
            "must be a non-empty subset of closing_speed_mps",
        ),
        ({"colour": "red"}, "colour", "unknown key"),
    ],
)
def test_invalid_metadata_names_file_and_key(tmp_path, change, key, message):
    data = json.dumps(json.loads(metadata().to_json()) | change)
    inside, beside = tmp_path / "in.zip", tmp_path / "m.zip"
    with zipfile.ZipFile(inside, "w") as archive:
        archive.writestr("hri_env_metadata.json", data)
    zipfile.ZipFile(beside, "w").close()
    metadata_path(beside).write_text(data)
    with pytest.raises(
        ConfigError, match=rf"in\.zip:hri_env_metadata\.json: key '{key}': {message}"
    ):
        read_metadata(inside)
    with pytest.raises(ConfigError, match=rf"m\.json: key '{key}': {message}"):
        read_metadata(beside)


def test_missing_model_names_the_zip_not_the_json(tmp_path):
    metadata_path(tmp_path / "m.zip").write_text(metadata().to_json())
    with pytest.raises(ConfigError, match=r"m\.zip: key '<file>': model file not found"):
        load(tmp_path / "m.zip")


def test_missing_stable_baselines3_asks_for_the_rl_extra(tmp_path):
    with zipfile.ZipFile(tmp_path / "m.zip", "w") as archive:
        archive.writestr("hri_env_metadata.json", metadata().to_json())
    code = (
        "import sys\n"
        "sys.modules['stable_baselines3'] = None\n"
        "from hri_env.policies import load\n"
        "try:\n"
        f"    load({str(tmp_path / 'm.zip')!r})\n"
        "except ImportError as exc:\n"
        "    print(exc)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout
    assert "install the [rl] extra" in out
