"""The numpy actor gives SB3's own deterministic action, and stands aside where it cannot."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from hri_env.resources import POLICY_DIR
from tests.test_policies import TinyEnv, observation

sb3 = pytest.importorskip("stable_baselines3")
torch = pytest.importorskip("torch")

from hri_env.model_file import ObservationNormalization  # noqa: E402
from hri_env.policies import load  # noqa: E402 (after the importorskip)
from hri_env.policies.sb3_forward import FlatInput, NumpyActor  # noqa: E402

CONTINUOUS = gym.spaces.Box(0.0, 1.0, (1,), np.float32)


def torch_action(policy, inputs: dict[str, np.ndarray]) -> np.ndarray:
    """What SB3's policy object computes (the path the numpy actor replaces)."""
    with torch.no_grad():
        batch = {k: torch.as_tensor(np.asarray(v)[None]) for k, v in inputs.items()}
        return policy._predict(batch, deterministic=True).numpy()[0]


@pytest.mark.parametrize(
    ("space", "kwargs"),
    [
        (gym.spaces.Discrete(3), {}),
        (CONTINUOUS, {}),
        (CONTINUOUS, {"policy_kwargs": {"net_arch": [32, 16], "activation_fn": torch.nn.ReLU}}),
    ],
)
def test_numpy_actor_gives_the_policy_objects_action(space, kwargs):
    model = sb3.PPO("MultiInputPolicy", TinyEnv(space), n_steps=8, batch_size=8, seed=3, **kwargs)
    with torch.no_grad():  # weights away from their initial scale, so the check bites
        for parameter in model.policy.parameters():
            parameter.mul_(3.0)
    actor = NumpyActor.of(model.policy)
    assert actor is not None
    for i in range(40):
        inputs = {k: v.astype(np.float32) for k, v in observation(0.1 * i, seed=i).items()}
        expected = torch_action(model.policy, inputs)
        if isinstance(space, gym.spaces.Discrete):
            assert actor(inputs) == int(expected)
        else:
            assert actor(inputs) == pytest.approx(float(expected[0]), abs=1e-5)


@pytest.mark.parametrize("algorithm", ["SAC", "DQN"])
def test_other_policies_keep_the_torch_forward(algorithm):
    space = CONTINUOUS if algorithm == "SAC" else gym.spaces.Discrete(3)
    model = getattr(sb3, algorithm)("MultiInputPolicy", TinyEnv(space), buffer_size=8, seed=1)
    assert NumpyActor.of(model.policy) is None


def test_the_shipped_model_acts_the_same_without_torch():
    """policies/ppo_shielded.zip (bare of its shield) on observations of the real chain."""
    policy = load(POLICY_DIR / "ppo_shielded.zip", shield=False)
    assert policy._numpy is not None
    torch_policy = load(POLICY_DIR / "ppo_shielded.zip", shield=False)
    torch_policy._numpy = None
    rng = np.random.default_rng(7)
    raw = []
    for i in range(40):
        o = observation(0.2 * i, seed=100 + i)
        stop = {"stop_time_s": rng.uniform(0.1, 0.9, 11), "stop_travel_m": rng.uniform(0, 0.4, 99)}
        o = {**o, **stop}
        assert policy.act(o) == pytest.approx(torch_policy.act(o), abs=1e-5)
        # The network's own output, before the override is clipped to [0, 1] (the shipped
        # model asks for full speed nearly everywhere and leaves the rest to its shield).
        x = policy._flat(o, policy.name)
        batch = {k: torch.as_tensor(v[None]) for k, v in _normalized(torch_policy, o).items()}
        with torch.no_grad():
            expected = float(torch_policy._network._predict(batch, deterministic=True)[0])
        raw.append(policy._numpy.forward(x))
        assert raw[-1] == pytest.approx(expected, abs=1e-5)
    assert len(set(np.round(raw, 3))) > 1  # observations the model tells apart


def _normalized(policy, o):
    """The model's observation keys as the torch path feeds them (normalized, cast)."""
    from hri_env.observation import observation_values

    inputs = observation_values(o, policy._shapes, policy.name)
    inputs = policy._normalization.apply(inputs)
    return {k: v.astype(policy._dtypes[k], copy=False) for k, v in inputs.items()}


def test_flat_input_is_the_key_by_key_normalization_bit_for_bit():
    """One pass over the concatenated vector == VecNormalize per key, cast, concatenated."""
    rng = np.random.default_rng(3)
    shapes = {"a": (4,), "b": (2, 3), "visible": (5,)}
    norm = ObservationNormalization(
        {"a": rng.normal(size=4), "b": rng.normal(size=(2, 3))},
        {"a": rng.uniform(0.01, 4, 4), "b": rng.uniform(0.01, 4, (2, 3))},
        clip_obs=2.5,
    )
    flat = FlatInput(("a", "b", "visible"), shapes, norm.mean_std(), norm.clip_obs)
    for _ in range(50):
        obs = {
            "a": rng.normal(scale=5, size=4).astype(np.float32),
            "b": rng.normal(scale=5, size=(2, 3)).astype(np.float32),
            "visible": rng.integers(0, 2, 5).astype(np.int8),
        }
        by_key = norm.apply(obs)
        expected = np.concatenate(
            [np.asarray(by_key[k]).astype(np.float32).ravel() for k in ("a", "b", "visible")]
        )
        got = flat(obs, "m")
        assert got.dtype == np.float32 and got.tobytes() == expected.tobytes()
    assert flat({**obs, "b": np.full((2, 3), np.nan)}, "m") is None
    with pytest.raises(ValueError, match="lacks key 'visible' that model m needs"):
        flat({"a": obs["a"], "b": obs["b"]}, "m")
    with pytest.raises(ValueError, match=r"observation a must have shape \(4,\)"):
        flat({**obs, "a": np.zeros(3)}, "m")
