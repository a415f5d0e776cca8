"""The native vector env: Gymnasium's VectorEnv contract, and cell i = the single env."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import hri_env  # noqa: F401 (registers the envs)
from hri_env.envs.vector_env import IiwaCellContinuousVectorEnv, IiwaCellVectorEnv
from hri_env.envs.wrappers import StepHooks, StepResult
from hri_env.human import KeypointRecorder
from hri_env.robot.command import Regime

CLIPS = Path(__file__).parents[1] / "assets" / "motions" / "PickPlaceCloseHuman"
ADVERSARY = Path(__file__).parents[1] / "policies" / "operators" / "adversary_scenario5.zip"
SHORT = {"cycles": 1, "max_episode_time_s": 1.0}
"""Episodes of 30 steps: a few of them fit in a test."""


def make_vec(num_envs: int, env_id: str = "hri_env/IiwaCell-v3", **kwargs: Any) -> Any:
    return gym.make_vec(
        env_id, num_envs=num_envs, vectorization_mode="vector_entry_point", **kwargs
    )


def random_actions(steps: int, num_envs: int, seed: int, invalid: bool = False) -> np.ndarray:
    """(steps, N) discrete actions; with ``invalid``, some out of range."""
    rng = np.random.default_rng(seed)
    actions = rng.integers(0, 3, size=(steps, num_envs))
    if invalid:
        actions[rng.random((steps, num_envs)) < 0.1] = 7
    return actions


def single_run(
    seed: int, actions: np.ndarray, mode: AutoresetMode, **kwargs: Any
) -> list[tuple[Any, ...]]:
    """The single env under ``actions`` with the vector env's autoreset, step by step."""
    env = gym.make("hri_env/IiwaCell-v3", **kwargs).unwrapped
    obs, info = env.reset(seed=seed)
    out: list[tuple[Any, ...]] = [(obs, 0.0, False, False, info, None)]
    ended = False
    for action in actions:
        if ended and mode is AutoresetMode.NEXT_STEP:
            obs, info = env.reset()
            out.append((obs, 0.0, False, False, info, None))
            ended = False
            continue
        command = env.command_of(int(action)) if 0 <= action <= 2 else Regime.STOP
        obs, reward, terminated, truncated, info = env.step_command(command)
        ended = terminated or truncated
        final = None
        if ended and mode is AutoresetMode.SAME_STEP:
            final = (obs, info)
            obs, info = env.reset()
            ended = False
        out.append((obs, reward, terminated, truncated, info, final))
    env.close()
    return out


def assert_same_obs(vector_obs: dict[str, np.ndarray], cell: int, obs: dict[str, Any]) -> None:
    assert set(vector_obs) == set(obs)
    for key, value in obs.items():
        np.testing.assert_array_equal(vector_obs[key][cell], value, err_msg=key)


def same(a: Any, b: Any) -> bool:
    """Equal, NaN equal to NaN."""
    return bool(a == b) or (a != a and b != b)


def assert_same_info(infos: dict[str, Any], cell: int, info: dict[str, Any]) -> None:
    for key, value in info.items():
        assert infos[f"_{key}"][cell], key
        if isinstance(value, dict):
            for name, item in value.items():
                assert same(infos[key][name][cell], item), (key, name)
        else:
            assert same(infos[key][cell], value), key


def check_equivalence(num_envs: int, mode: AutoresetMode, steps: int, **kwargs: Any) -> None:
    seed = 11
    actions = random_actions(steps, num_envs, seed=num_envs, invalid=True)
    envs = make_vec(num_envs, autoreset_mode=mode, **kwargs)
    results = [envs.reset(seed=seed)]
    results += [envs.step(row) for row in actions]
    envs.close()
    for cell in range(num_envs):
        single = single_run(seed + cell, actions[:, cell], mode, **kwargs)
        assert len(single) == len(results)
        for (v_obs, *v_rest), (obs, reward, terminated, truncated, info, final) in zip(
            results, single, strict=True
        ):
            assert_same_obs(v_obs, cell, obs)
            infos = v_rest[-1]
            assert_same_info(infos, cell, info)
            if len(v_rest) == 4:  # a step
                assert v_rest[0][cell] == reward
                assert v_rest[1][cell] == terminated and v_rest[2][cell] == truncated
            if final is not None:  # as SyncVectorEnv: final_obs[cell], final_info[key][cell]
                assert infos["_final_obs"][cell]
                for key, value in final[0].items():
                    np.testing.assert_array_equal(infos["final_obs"][cell][key], value)
                assert_same_info(infos["final_info"], cell, final[1])
            elif "_final_obs" in infos:
                assert not infos["_final_obs"][cell]


@pytest.mark.parametrize("num_envs", [1, 7])
def test_cell_i_is_the_single_env_with_seed_s_plus_i(num_envs):
    check_equivalence(num_envs, AutoresetMode.NEXT_STEP, 70, sensor="nominal", **SHORT)


def test_64_cells_are_the_single_envs():
    check_equivalence(64, AutoresetMode.NEXT_STEP, 33, sensor="perfect", **SHORT)


def test_same_step_autoreset_returns_the_next_episode_and_the_final_one():
    check_equivalence(3, AutoresetMode.SAME_STEP, 70, sensor="nominal", **SHORT)


@pytest.mark.parametrize(
    ("operator", "sensor"),
    [
        ("lean_over", "dropout_90"),  # a reacting operator
        ("reach_into_path", "dropout_50"),
        ("handover_early", "dropout_99"),
        ("replace_object", "perfect"),
        ("none", "nominal"),  # nobody
        (f"motions:{CLIPS}", "noisy"),  # recorded clips
        ("walk_past", "laggy"),
        (f"learned:{ADVERSARY}", "nominal"),  # a learned operator, through its model
        ("recording", "nominal"),  # a recording file
    ],
)
def test_equivalence_over_operator_kinds_and_sensors(operator, sensor, tmp_path):
    if operator.startswith("learned:"):
        pytest.importorskip("stable_baselines3")
    if operator == "recording":
        operator = str(record_scripted_run(tmp_path / "run.npz"))
    check_equivalence(3, AutoresetMode.NEXT_STEP, 40, operator=operator, sensor=sensor, **SHORT)


def record_scripted_run(path: Path) -> Path:
    """A recording file of 2 s of the default scripted operator (seed 3)."""
    env = gym.make("hri_env/IiwaCell-v3", cycles=1).unwrapped
    env.reset(seed=3)
    recorder = KeypointRecorder(source="scripted seed 3", height_m=env.operator.height_m)
    for t in np.arange(0.0, 2.0, 1 / 30):
        recorder.record(t, env.operator.keypoints_at(t))
    env.close()
    recorder.save(path)
    return path


def test_spaces_metadata_and_observations_in_the_space():
    envs = make_vec(4, sensor="perfect", **SHORT)
    assert isinstance(envs, IiwaCellVectorEnv)
    assert envs.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP
    assert envs.action_space == gym.spaces.MultiDiscrete([3, 3, 3, 3])
    assert envs.single_action_space == gym.spaces.Discrete(3)
    obs, infos = envs.reset(seed=0)
    assert envs.observation_space.contains(obs)
    assert infos["_time_s"].all() and (infos["time_s"] == 0.0).all()
    obs, reward, terminated, truncated, infos = envs.step(envs.action_space.sample())
    assert envs.observation_space.contains(obs)
    assert reward.shape == terminated.shape == truncated.shape == (4,)
    assert terminated.dtype == truncated.dtype == np.bool_
    assert infos["cost"].shape == (4,) and infos["_cost"].all()
    envs.close()


def test_the_cells_share_the_read_only_parts():
    envs = make_vec(3, sensor="perfect", **SHORT)
    sims = envs.get_attr("sim")
    assert sims[0].parts is sims[1].parts is sims[2].parts
    assert sims[1].model is sims[0].parts.model and sims[2].stop_bound is sims[0].stop_bound
    assert sims[0].executor is not sims[1].executor and sims[0].tracker is not sims[2].tracker
    envs.close()


def test_continuous_cells_take_a_column_of_overrides_and_stop_on_nan():
    envs = make_vec(3, "hri_env/IiwaCellContinuous-v3", sensor="perfect", **SHORT)
    assert isinstance(envs, IiwaCellContinuousVectorEnv)
    assert envs.action_space.shape == (3, 1)
    envs.reset(seed=0)
    actions = np.array([[1.0], [np.nan], [1.5]], dtype=np.float32)
    for _ in range(10):
        _, _, _, _, infos = envs.step(actions)
    assert infos["invalid_action"].tolist() == [False, True, True]
    assert infos["invalid_actions"].tolist() == [0, 10, 10]
    assert infos["regime"].tolist() == ["full", "stop", "stop"]  # override 1.0 is full
    assert infos["speed_fraction"][0] > 0.0 and infos["speed_fraction"][1:].tolist() == [0, 0]
    envs.close()


def test_an_invalid_action_stops_its_cell_only_and_counts_per_episode():
    envs = make_vec(2, sensor="perfect", **SHORT)
    envs.reset(seed=3)
    for _ in range(29):
        _, _, _, truncated, infos = envs.step(np.array([2, -1]))
    assert infos["invalid_actions"].tolist() == [0, 29]
    assert infos["speed_fraction"][1] == 0.0 and infos["speed_fraction"][0] > 0.0
    _, _, _, truncated, infos = envs.step(np.array([2, -1]))
    assert truncated.all()  # 1 s: 30 steps
    _, _, _, _, infos = envs.step(np.array([2, -1]))  # next-step autoreset
    assert infos["invalid_actions"].tolist() == [0, 0]
    envs.close()


@pytest.mark.parametrize(
    ("actions", "message"),
    [
        (np.array([1, 2, 0]), r"shape \(2,\) of integers .* got shape \(3,\)"),
        (np.array([1.0, 2.0]), r"shape \(2,\) of integers .* dtype float64"),
        (np.array([[1], [2]]), r"shape \(2,\) .* got shape \(2, 1\)"),
    ],
)
def test_a_misshapen_action_array_is_an_error_naming_the_expected_one(actions, message):
    envs = make_vec(2, sensor="perfect", **SHORT)
    envs.reset(seed=0)
    with pytest.raises(ValueError, match=message):
        envs.step(actions)
    envs.close()


def test_disabled_autoreset_parks_ended_cells_until_reset_by_mask():
    envs = make_vec(2, autoreset_mode="Disabled", sensor="perfect", **SHORT)
    envs.reset(seed=0)
    for _ in range(30):
        obs, _, _, truncated, _ = envs.step(np.array([1, 1]))
    assert truncated.all()
    parked, reward, _, truncated, infos = envs.step(np.array([1, 1]))
    assert truncated.all() and reward.tolist() == [0.0, 0.0] and "_time_s" not in infos
    assert all(np.array_equal(parked[key], obs[key]) for key in obs)
    _, infos = envs.reset(options={"reset_mask": np.array([True, False])})
    assert infos["_time_s"].tolist() == [True, False]
    _, _, _, truncated, infos = envs.step(np.array([1, 1]))
    assert truncated.tolist() == [False, True] and infos["_time_s"].tolist() == [True, False]
    envs.reset(options={"reset_mask": np.array([False, True])})
    _, _, _, truncated, infos = envs.step(np.array([1, 1]))
    assert not truncated.any() and infos["time_s"][0] > infos["time_s"][1] > 0.0
    envs.close()


class LateClock(StepHooks):
    """Changes the observation it returns (a copy, ``time_s`` plus a second)."""

    def after_step(self, result: StepResult) -> StepResult:
        obs, reward, terminated, truncated, info = result
        return {**obs, "time_s": obs["time_s"] + 1.0}, reward, terminated, truncated, info


def test_a_wrapper_that_changes_observations_gets_its_own_rows():
    """The batch's rows are bypassed for a cell whose wrapper returns another observation."""
    envs = make_vec(3, wrap=LateClock, sensor="perfect", **SHORT)
    plain = make_vec(3, sensor="perfect", **SHORT)
    envs.reset(seed=4)
    plain.reset(seed=4)
    resets = 0
    for step in range(35):  # past the 30-step episodes: the next-step resets come through
        actions = np.array([step % 3, 2, 1])
        obs, *_ = envs.step(actions)
        expected, *_ = plain.step(actions)
        after_reset = obs["time_s"][:, 0] == 0.0
        shift = np.where(after_reset, 0.0, 1.0).astype(np.float32)
        np.testing.assert_array_equal(obs["time_s"][:, 0], expected["time_s"][:, 0] + shift)
        np.testing.assert_array_equal(obs["distances_m"], expected["distances_m"])
        resets += int(after_reset.sum())
    assert resets == 3, "every cell's episode ended and was reset once"
    envs.close()
    plain.close()


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"num_envs": 0}, "num_envs must be an integer >= 1"),
        ({"num_envs": 2, "autoreset_mode": "Sometimes"}, "autoreset_mode must be one of"),
    ],
)
def test_bad_settings_are_errors(kwargs, message):
    with pytest.raises(ValueError, match=message):
        IiwaCellVectorEnv(**kwargs, sensor="perfect", cycles=1)


def test_bad_seeds_and_masks_are_errors():
    envs = make_vec(2, sensor="perfect", **SHORT)
    with pytest.raises(ValueError, match=r"one per cell \(2\), got 3"):
        envs.reset(seed=[1, 2, 3])
    with pytest.raises(ValueError, match="first reset must reset every cell"):
        envs.reset(options={"reset_mask": np.array([True, False])})
    envs.reset(seed=[5, None])
    with pytest.raises(ValueError, match=r"reset_mask'\] must be a \(2,\) bool array"):
        envs.reset(options={"reset_mask": [True, False]})
    envs.close()


def test_operator_reset_option_reaches_every_cell():
    envs = make_vec(2, sensor="perfect", **SHORT)
    envs.reset(seed=0, options={"operator": "lean_in"})
    assert [op.name for op in envs.get_attr("operator")] == ["lean_in", "lean_in"]
    envs.close()
