import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import hri_env
from hri_env.envs import IiwaCellEnv
from hri_env.keypoints import HUMAN_KEYPOINTS, ROBOT_KEYPOINTS

FAST = {"cycles": 1, "sensor": "nominal"}


def _action(env_id: str, k: int):
    if "Continuous" in env_id:
        return np.array([[1.0, 0.4, 0.0][k % 3]], dtype=np.float32)
    return [2, 1, 2, 0][k % 4]


def test_env_ids_are_registered_and_the_removed_ones_are_not():
    assert hri_env.ENV_IDS == ("hri_env/IiwaCell-v3", "hri_env/IiwaCellContinuous-v3")
    for env_id in hri_env.ENV_IDS:
        assert env_id in gym.registry
    assert hri_env.REMOVED_ENV_IDS == {
        "hri_env/IiwaCell-v2": "hri_env/IiwaCell-v3",
        "hri_env/IiwaCellContinuous-v2": "hri_env/IiwaCellContinuous-v3",
    }
    for removed, replacement in hri_env.REMOVED_ENV_IDS.items():
        assert removed not in gym.registry
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)  # Gymnasium's "out of date"
            with pytest.raises(gym.error.DeprecatedEnv, match=f"Please use `{replacement}`"):
                gym.make(removed)


@pytest.mark.parametrize("env_id", hri_env.ENV_IDS)
def test_the_envs_carry_the_keypoint_ages(env_id):
    env = gym.make(env_id, **FAST)
    assert "keypoint_age_s" in env.observation_space.spaces
    assert "keypoint_age_s" in env.reset(seed=0)[0]
    env.close()


@pytest.mark.parametrize("env_id", hri_env.ENV_IDS)
def test_gymnasium_check_env_passes_without_warnings(env_id):
    env = gym.make(env_id, **FAST).unwrapped
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env, skip_render_check=True)
    env.close()


@pytest.mark.parametrize("env_id", hri_env.ENV_IDS)
def test_sb3_check_env_passes_without_warnings(env_id):
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    env = gym.make(env_id, **FAST).unwrapped
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        if "Continuous" in env_id:
            # The override is a Box [0, 1] by design (the interface); SB3 only
            # *recommends* [-1, 1]. Every other check must pass without a warning.
            warnings.filterwarnings("ignore", message="We recommend you to use a symmetric")
        sb3_checker.check_env(env, warn=True)
    env.close()


def _rollout(env_id: str, seed: int, steps: int):
    env = gym.make(env_id, **FAST)
    obs, _ = env.reset(seed=seed)
    trace = [obs]
    infos = []
    for k in range(steps):
        obs, reward, terminated, truncated, info = env.step(_action(env_id, k // 10))
        trace.append(obs)
        infos.append((reward, info["cost"], info["min_true_separation_m"], info["time_s"]))
        if terminated or truncated:
            break
    env.close()
    return trace, infos


@pytest.mark.parametrize("env_id", hri_env.ENV_IDS)
def test_same_seed_same_rollout_bit_for_bit(env_id):
    trace_a, infos_a = _rollout(env_id, seed=3, steps=120)
    trace_b, infos_b = _rollout(env_id, seed=3, steps=120)
    assert infos_a == infos_b
    for obs_a, obs_b in zip(trace_a, trace_b, strict=True):
        for key in obs_a:
            assert obs_a[key].tobytes() == obs_b[key].tobytes(), key


def test_different_seeds_give_different_operators():
    _, infos_a = _rollout("hri_env/IiwaCell-v3", seed=1, steps=60)
    _, infos_b = _rollout("hri_env/IiwaCell-v3", seed=2, steps=60)
    separations_a = [info[2] for info in infos_a]
    separations_b = [info[2] for info in infos_b]
    assert separations_a != separations_b


@pytest.mark.parametrize("env_id", hri_env.ENV_IDS)
def test_env_pickles_and_reproduces_after_reset(env_id):
    env = gym.make(env_id, **FAST).unwrapped
    clone = pickle.loads(pickle.dumps(env))
    obs_a, _ = env.reset(seed=5)
    obs_b, _ = clone.reset(seed=5)
    for _ in range(20):
        obs_a, *_ = env.step(_action(env_id, 0))
        obs_b, *_ = clone.step(_action(env_id, 0))
    assert all(obs_a[k].tobytes() == obs_b[k].tobytes() for k in obs_a)


def _episodes(env, resets, steps=150):
    """Observation bytes and step infos of consecutive episodes, one per reset's kwargs."""
    out = []
    for kwargs in resets:
        obs, info = env.reset(**kwargs)
        trace = [b"".join(obs[k].tobytes() for k in sorted(obs)), info["min_true_separation_m"]]
        for k in range(steps):
            obs, reward, terminated, truncated, info = env.step(_action("IiwaCell", k // 10))
            trace += [b"".join(obs[k].tobytes() for k in sorted(obs)), reward, info["cost"]]
            trace.append(info["min_true_separation_m"])
            if terminated or truncated:
                break
        out.append(trace)
    return out


@pytest.mark.parametrize("operator", ["lean_in", "lean_over", "object"])
def test_the_operator_reset_option_gives_the_episodes_of_an_env_built_with_it(operator):
    """Switched by the option, the operator's episodes are bit for bit those of its own env."""
    from hri_env.human import make_operator
    from hri_env.sim.cell_sim import operator_layout

    env = gym.make("hri_env/IiwaCell-v3", **FAST)
    option = operator
    if operator == "object":
        operator = "reach_across"
        option = make_operator(operator, **operator_layout(env.unwrapped.cell))
    own = _episodes(gym.make("hri_env/IiwaCell-v3", operator=operator, **FAST), [{"seed": 4}, {}])
    switched = [{"seed": 4, "options": {"operator": option}}, {}]  # it stays for the next
    assert _episodes(env, switched) == own
    assert env.unwrapped.operator.name == operator
    none = _episodes(gym.make("hri_env/IiwaCell-v3", operator="none", **FAST), [{"seed": 4}])
    assert _episodes(env, [{"seed": 4, "options": {"operator": "none"}}]) == none != own[:1]
    env.close()


def test_reset_options_are_checked():
    env = gym.make("hri_env/IiwaCell-v3", **FAST)
    with pytest.raises(
        ValueError, match=r"unknown reset option\(s\) 'operators': expected operator"
    ):
        env.reset(seed=0, options={"operators": "lean_in"})
    with pytest.raises(ValueError, match="unknown operator 'nobody'") as built:
        gym.make("hri_env/IiwaCell-v3", operator="nobody", **FAST)
    with pytest.raises(ValueError, match="unknown operator 'nobody'") as reset:
        env.reset(seed=0, options={"operator": "nobody"})
    assert str(reset.value) == str(built.value)
    with pytest.raises(ValueError, match="an operator name or an Operator"):
        env.reset(seed=0, options={"operator": 3})
    env.close()


def test_metadata_names_rows_and_columns():
    env = gym.make("hri_env/IiwaCell-v3", **FAST)
    assert env.unwrapped.metadata["observation_rows"] == HUMAN_KEYPOINTS
    assert env.unwrapped.metadata["observation_columns"] == ROBOT_KEYPOINTS


def test_full_episode_rewards_sum_to_cycles_and_reports_metrics():
    env = gym.make("hri_env/IiwaCell-v3", cycles=1, operator="none", sensor="perfect")
    env.reset(seed=0)
    total = 0.0
    while True:
        _, reward, terminated, truncated, info = env.step(2)
        total += reward
        if terminated or truncated:
            break
    assert terminated and not truncated
    assert total == pytest.approx(1.0, abs=1e-9)
    metrics = info["episode_metrics"]
    assert metrics["cycles"] == 1
    # nobody in the cell: the judge must find nothing (no false positive without a person)
    assert metrics["violations"] == 0 and metrics["contacts"] == 0
    assert metrics["task_time_s"] == pytest.approx(info["time_s"], abs=1e-9)
    assert metrics["time_full_s"] == pytest.approx(metrics["task_time_s"], abs=1e-9)


def test_stop_forever_truncates_at_the_time_limit():
    env = gym.make("hri_env/IiwaCell-v3", cycles=1, operator="none", max_episode_time_s=1.0)
    env.reset(seed=0)
    for _ in range(100):
        _, reward, terminated, truncated, info = env.step(0)
        assert reward == 0.0
        if truncated:
            break
    assert truncated and not terminated
    assert info["time_s"] >= 1.0


@pytest.mark.parametrize(
    ("env_id", "action"),
    [
        ("hri_env/IiwaCell-v3", 3),
        ("hri_env/IiwaCell-v3", -1),
        ("hri_env/IiwaCell-v3", 1.5),
        ("hri_env/IiwaCell-v3", 2.9),
        ("hri_env/IiwaCell-v3", True),
        ("hri_env/IiwaCell-v3", "2"),
        ("hri_env/IiwaCell-v3", float("nan")),
        ("hri_env/IiwaCell-v3", np.float32(0.7)),
        ("hri_env/IiwaCellContinuous-v3", np.array([np.nan], dtype=np.float32)),
        ("hri_env/IiwaCellContinuous-v3", np.array([1.5], dtype=np.float32)),
    ],
)
def test_invalid_actions_raise_and_do_not_move_the_robot(env_id, action):
    env = gym.make(env_id, **FAST).unwrapped
    env.reset(seed=0)
    before = env.sim.executor.state
    with pytest.raises(ValueError, match=r"action|override"):
        env.step(action)
    assert env.sim.executor.state.t_s == before.t_s


def test_invalid_keyword_arguments_are_rejected():
    with pytest.raises(ValueError, match="render_mode"):
        IiwaCellEnv(render_mode="human")
    with pytest.raises(ValueError, match="max_episode_time_s"):
        gym.make("hri_env/IiwaCell-v3", max_episode_time_s=-1.0)
    with pytest.raises(ValueError, match="cycles"):
        gym.make("hri_env/IiwaCell-v3", cycles=0)
    with pytest.raises(ValueError, match="sensor"):
        gym.make("hri_env/IiwaCell-v3", sensor="blurry")


def test_rgb_array_render():
    env = gym.make("hri_env/IiwaCell-v3", render_mode="rgb_array", **FAST)
    env.reset(seed=0)
    image = env.render()
    assert image.dtype == np.uint8 and image.ndim == 3 and image.shape[2] == 3
    assert image.std() > 5.0
    env.close()


def test_restore_goes_back_to_the_snapshot_and_can_again():
    env = gym.make("hri_env/IiwaCellContinuous-v3", cycles=1, operator="lean_over").unwrapped
    env.reset(seed=4)
    rng = np.random.default_rng(0)
    for _ in range(80):
        env.step(np.array([rng.random()], np.float32))
    snap = env.snapshot()
    actions = [np.array([rng.random()], np.float32) for _ in range(60)]

    def run():
        out = []
        for action in actions:
            obs, reward, terminated, _, info = env.step(action)
            out.append((obs, reward, terminated, info["cost"], info["time_s"]))
        return out, env.frame_judge.metrics.as_dict()

    first, metrics = run()
    for _ in range(2):  # a snapshot restores any number of times
        env.restore(snap)
        again, again_metrics = run()
        assert again_metrics == metrics
        for (obs, *rest), (obs2, *rest2) in zip(first, again, strict=True):
            assert rest == rest2
            for key in obs:
                assert obs[key].tobytes() == obs2[key].tobytes(), key
    # after a restore, a reset without a seed draws what it drew the first time
    env.restore(snap)
    first_reset = env.reset()[0]
    env.restore(snap)
    assert env.reset()[0]["distances_m"].tobytes() == first_reset["distances_m"].tobytes()


def test_snapshot_before_reset_is_an_error():
    env = gym.make("hri_env/IiwaCell-v3", cycles=1).unwrapped
    with pytest.raises(RuntimeError, match=r"reset\(\) must be called before snapshot"):
        env.snapshot()
