"""The shield: never faster than its shield's command, interventions counted, fail safe.

Hand-checked cases first, then a property test over random observation sequences (valid
ones, hidden rows, NaN on hidden and on visible rows, missing keys, time going back) with
rule shields (scenarios 3-5) and a continuous test shield, inner policies of both action
kinds; then the env wrapper on the real env.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hri_env import ENV_IDS
from hri_env.cell import load_cell
from hri_env.envs.wrappers import ShieldAction
from hri_env.observation import (
    COLUMNS,
    DISTANCE_SENTINEL_M,
    ROWS,
    Observation,
    make_observation,
    observation_space,
)
from hri_env.policies import ConstantPolicy, load
from hri_env.policies.loading import load_shielded, shielded
from hri_env.policies.shield import (
    SHIELD_MODES,
    ShieldedPolicy,
    ask_command,
    float32_at_most,
    reduced_fraction_of,
    shield_command,
)
from hri_env.robot.command import ActionKind, Regime, SpeedCommand, command_fraction

STOP, REDUCED, FULL = Regime.STOP, Regime.REDUCED, Regime.FULL
D, C = ActionKind.DISCRETE, ActionKind.CONTINUOUS
N_H, N_R = len(ROWS), len(COLUMNS)
RF = 0.42  # the paper cell's reduced fraction (0.42 / 1.0 m/s)


class RandomCommand:
    """Random commands of either kind from a seeded generator (the same seed, the same ones)."""

    def __init__(self, kind: ActionKind, seed: int = 0) -> None:
        self.action_kind = kind
        self.name = f"random_{kind}"
        self.seed = seed
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        self.rng = np.random.default_rng(self.seed if seed is None else seed)

    def act(self, observation: Observation) -> SpeedCommand:
        if self.action_kind is D:
            return Regime(int(self.rng.integers(3)))
        return float(self.rng.choice([0.0, 1.0, self.rng.uniform()]))


class Closeness:
    """A continuous policy: half the closest visible distance in m, clipped to [0, 1].

    Raises KeyError on a missing key (the shield takes it for a malformed observation,
    as ValueError) and ValueError on NaN in a visible row.
    """

    action_kind = C
    name = "closeness"

    def reset(self, seed: int | None = None) -> None:
        """Stateless."""

    def act(self, observation: Observation) -> float:
        distances = np.asarray(observation["distances_m"]).reshape(N_H, N_R)
        visible = np.asarray(observation["visible"]) != 0
        seen = distances[visible]
        if np.isnan(seen).any():
            raise ValueError("NaN on a visible row")
        return float(np.clip(seen.min(initial=DISTANCE_SENTINEL_M) / 2.0, 0.0, 1.0))


def observation_of(rng: np.random.Generator, time_s: float, kind: str) -> Observation:
    """A random observation of ``kind``: valid, hidden, nan_hidden, nan_visible or missing."""
    distances = rng.uniform(0.0, 3.0, (N_H, N_R)).astype(np.float32)
    visible = (rng.random(N_H) < 0.8).astype(np.int8)
    if kind in ("hidden", "nan_hidden"):
        visible[rng.random(N_H) < 0.5] = 0
    distances[visible == 0] = DISTANCE_SENTINEL_M
    hidden = np.flatnonzero(visible == 0)
    if kind == "nan_hidden" and hidden.size:
        row = rng.choice(hidden)
        distances[row, rng.random(N_R) < 0.5] = np.nan
    if kind == "nan_visible":
        row = int(rng.integers(N_H))
        visible[row] = 1
        distances[row, int(rng.integers(N_R))] = np.nan
    space = observation_space()  # every key of the observation, random where not set here
    space.seed(int(rng.integers(2**31)))
    obs = {
        **space.sample(),
        "distances_m": distances.reshape(-1),
        "visible": visible,
        "time_s": np.array([time_s], np.float32),
    }
    if kind == "missing":
        del obs[str(rng.choice(["distances_m", "visible", "time_s"]))]
    return obs


SHIELDS = ("scenario3", "scenario4", "scenario5", "ssm_dynamic", "closeness")
INNERS = ("full", "reduced", "random_discrete", "random_continuous", "ssm_dynamic", "closeness")
KINDS = ("valid", "valid", "hidden", "nan_hidden", "nan_visible", "missing", "time_back")


def make(name: str, seed: int = 0):
    if name == "closeness":
        return Closeness()
    if name.startswith("random_"):
        return RandomCommand(ActionKind(name.removeprefix("random_")), seed)
    return load(name)


# --- hand-checked --------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kind", "command", "shield", "expected", "intervened"),
    [
        (D, FULL, REDUCED, REDUCED, True),
        (D, REDUCED, FULL, REDUCED, False),
        (D, FULL, 0.9, REDUCED, True),  # 0.9 allows reduced (0.42), not full
        (D, FULL, 0.41, STOP, True),  # below the reduced fraction: only a stop fits
        (D, REDUCED, 0.5, REDUCED, False),
        (D, STOP, FULL, STOP, False),
        (D, REDUCED, STOP, STOP, True),
        (C, 0.8, REDUCED, float32_at_most(RF), True),
        (C, 0.3, REDUCED, float32_at_most(0.3), False),  # float32 rounding is no intervention
        (C, 0.3, 0.2, float32_at_most(0.2), True),
        (C, 1.0, STOP, 0.0, True),
        (C, 0.0, STOP, 0.0, False),
        (C, 1.0, FULL, 1.0, False),
    ],
)
def test_shield_command_by_hand(kind, command, shield, expected, intervened):
    result, did = shield_command(kind, command, shield, RF)
    assert (result, did) == (expected, intervened)
    assert type(result) is (Regime if kind is D else float)
    assert command_fraction(result, RF) <= command_fraction(shield, RF)


@pytest.mark.parametrize(
    ("command", "shield", "expected", "intervened"),
    [
        (0.5, 0.8, float32_at_most(0.4), True),  # half the shield's override
        (1.0, 0.6, float32_at_most(0.6), True),  # the agent's 1.0 is the shield's command
        (1.0, FULL, 1.0, False),
        (0.0, FULL, 0.0, False),
        (0.7, STOP, 0.0, True),
        (0.5, REDUCED, float32_at_most(0.5 * RF), True),
    ],
)
def test_scale_mode_takes_the_inner_fraction_of_the_shields(command, shield, expected, intervened):
    result, did = shield_command(C, command, shield, RF, mode="scale")
    assert (result, did) == (expected, intervened)
    assert result <= command_fraction(shield, RF)


def test_an_unknown_shield_mode_is_refused():
    with pytest.raises(ValueError, match="shield mode must be one of min, scale, got 'max'"):
        ShieldedPolicy(load("full"), load("reduced"), RF, mode="max")


def test_float32_at_most_never_rounds_up():
    for value in (0.1, 0.2, 0.3, RF, 0.6, 0.7, 1.0 / 3.0, 0.0, 1.0):
        low = float32_at_most(value)
        assert low <= value and float(np.float32(low)) == low
        assert value - low < 1e-7


def test_reduced_fraction_is_the_executors():
    """The helper gives the fraction the executor's path timing runs the reduced regime at."""
    env = gym.make(ENV_IDS[0], cycles=1, disable_env_checker=True)
    cell = env.unwrapped.cell
    assert reduced_fraction_of(cell) == env.unwrapped.sim.task.timing.reduced_fraction == RF
    env.close()


def rule_obs(nose_to_j4_m: float, time_s: float) -> Observation:
    """The nose at a distance from j4 (robot keypoints 5 m apart); nothing else visible."""
    robot = np.array([[5.0 * j, 0.0, 0.0] for j in range(N_R)])
    human = np.full((N_H, 3), np.nan)
    human[ROWS.index("nose")] = robot[COLUMNS.index("j4")] + (0.0, nose_to_j4_m, 0.0)
    zeros = np.zeros((N_R, 3))
    return make_observation(human, np.zeros_like(human), robot, zeros, 1.0, time_s)


def test_full_under_scenario5_stops_for_the_head_and_counts_it():
    """Scenario 5 stops below 0.85 m nose-j4 and releases after its 1 s hold."""
    policy = ShieldedPolicy(ConstantPolicy("full"), load("scenario5"), RF)
    assert policy.name == "full+scenario5" and policy.action_kind is D
    steps = [(3.0, 0.0), (0.5, 0.1), (3.0, 0.2), (3.0, 1.2)]
    commands = [policy.act(rule_obs(d, t)) for d, t in steps]
    assert commands == [FULL, STOP, STOP, FULL]  # held 1 s after the nose left
    assert (policy.decisions, policy.interventions, policy.failures) == (4, 2, 0)
    assert policy.counts()["shield_intervention_share"] == 0.5
    policy.reset()
    assert (policy.decisions, policy.interventions) == (0, 0)
    assert policy.act(rule_obs(3.0, 0.0)) is FULL  # the shield's hold timer was reset too


def test_a_malformed_observation_stops_and_counts_a_failure():
    policy = ShieldedPolicy(ConstantPolicy("full"), load("scenario4"), RF)
    broken = rule_obs(3.0, 0.0)
    del broken["visible"]
    assert policy.act(broken) is STOP
    # The shield failed, the inner (full) did not: its full speed was overridden.
    assert (policy.failures, policy.interventions) == (1, 1)
    continuous = ShieldedPolicy(Closeness(), load("scenario4"), RF)
    assert continuous.act(broken) == 0.0
    # The inner failed too: no command of its own, so no intervention.
    assert (continuous.failures, continuous.interventions) == (1, 0)


def test_load_shielded_wraps_once_per_shield():
    policy = load_shielded("full", "scenario5")
    assert isinstance(policy, ShieldedPolicy) and policy.name == "full+scenario5"
    assert shielded(policy, load("scenario5"), load_cell(None)) is policy
    twice = shielded(policy, load("scenario4"), load_cell(None))
    assert twice.name == "full+scenario5+scenario4"
    assert load_shielded("full", "none").name == "full"


# --- property test -------------------------------------------------------------------------


@settings(max_examples=150, deadline=None)
@given(
    shield_name=st.sampled_from(SHIELDS),
    inner_name=st.sampled_from(INNERS),
    kinds=st.lists(st.sampled_from(KINDS), min_size=1, max_size=25),
    seed=st.integers(0, 2**32 - 1),
    reduced_fraction=st.one_of(st.just(RF), st.floats(0.05, 1.0)),
    mode=st.sampled_from(SHIELD_MODES),
)
def test_shielded_command_is_never_faster_than_the_shields(
    shield_name, inner_name, kinds, seed, reduced_fraction, mode
):
    """Against independent copies of both policies fed the same observations."""
    rng = np.random.default_rng(seed)
    policy = ShieldedPolicy(make(inner_name, seed), make(shield_name), reduced_fraction, mode=mode)
    inner, shield = make(inner_name, seed), make(shield_name)
    policy.reset(seed)
    inner.reset(seed)
    shield.reset(seed)
    time_s, interventions, failures = 0.0, 0, 0
    for kind in kinds:
        time_s += float(rng.choice([0.0, 1.0 / 30.0, 0.4, 1.5]))
        at = time_s - 0.5 if kind == "time_back" else time_s
        obs = observation_of(rng, at, "valid" if kind == "time_back" else kind)
        command = policy.act(obs)
        theirs, own = ask_command(shield, obs), ask_command(inner, obs)
        fraction = command_fraction(command, reduced_fraction)
        assert type(command) is (Regime if inner.action_kind is D else float)
        if inner.action_kind is C:
            assert float(np.float32(command)) == command  # the env's float32 action is exact
        if theirs is None or own is None:
            failures += 1
            assert fraction == 0.0  # fail safe: a stop
            interventions += own is not None and command_fraction(own, reduced_fraction) > 0.0
            continue
        shield_fraction = command_fraction(theirs, reduced_fraction)
        own_fraction = command_fraction(own, reduced_fraction)
        assert fraction <= shield_fraction and fraction <= own_fraction
        combined = (
            min(own_fraction, shield_fraction) if mode == "min" else own_fraction * shield_fraction
        )
        if inner.action_kind is D:
            # the fastest regime within the combined fraction
            assert command == regime_of(combined, reduced_fraction)
            interventions += fraction < own_fraction
        else:
            assert fraction == pytest.approx(combined, abs=1e-7)
            interventions += combined < own_fraction
    assert (policy.decisions, policy.interventions, policy.failures) == (
        len(kinds),
        interventions,
        failures,
    )


def regime_of(fraction: float, reduced_fraction: float) -> Regime:
    """The fastest regime not above ``fraction``, written out again for the test."""
    for regime in (FULL, REDUCED, STOP):
        if (1.0, reduced_fraction, 0.0)[2 - regime] <= fraction:
            return regime
    raise AssertionError(fraction)


# --- the env wrapper -----------------------------------------------------------------------


class RecordActions(gym.Wrapper):
    """Records the observation each action was taken on and the action the env executed."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.steps: list[tuple[Observation, object]] = []
        self._obs: Observation | None = None

    def reset(self, **kwargs):
        self._obs, info = self.env.reset(**kwargs)
        return self._obs, info

    def step(self, action):
        self.steps.append((self._obs, action))
        self._obs, *rest = self.env.step(action)
        return (self._obs, *rest)


@pytest.mark.parametrize(
    ("env_id", "shield_name", "mode"),
    [(ENV_IDS[0], "scenario4", "min"), (ENV_IDS[1], "scenario5", "min"),
     (ENV_IDS[1], "ssm_dynamic", "scale")],
)  # fmt: skip
def test_shield_action_never_executes_a_faster_command_than_the_shield(env_id, shield_name, mode):
    """Random agent actions on the real env (1 cycle, walk_past): each executed command vs
    the shield's on the observation the agent acted on."""
    raw = gym.make(env_id, cycles=1, operator="walk_past", disable_env_checker=True)
    recorder = RecordActions(raw)
    env = ShieldAction(recorder, load(shield_name), mode=mode)
    assert env.reduced_fraction == pytest.approx(RF)
    env.action_space.seed(3)
    env.reset(seed=3)
    intervened, done = [], False
    info: dict = {}
    while not done:
        action = env.action_space.sample()
        _, _, terminated, truncated, info = env.step(action)
        intervened.append(info["shield_intervened"])
        assert info["agent_action"] is action
        done = terminated or truncated
    env.close()
    kind = raw.unwrapped.action_kind
    reference = load(shield_name)
    reference.reset(3)
    for obs, executed in recorder.steps:
        theirs = command_fraction(reference.act(obs), RF)
        sent = command_fraction(raw.unwrapped.command_of(executed), RF)
        assert sent <= theirs
    assert sum(intervened) == env.interventions > 0 and env.decisions == len(recorder.steps)
    metrics = info["episode_metrics"]
    assert metrics["shield_interventions"] == env.interventions
    assert metrics["shield_intervention_share"] == pytest.approx(env.interventions / env.decisions)
    assert kind in (D, C) and not math.isnan(metrics["shield_intervention_share"])


def test_a_shielded_policy_reads_what_either_of_its_policies_reads():
    from hri_env.policies.base import ALL_OBSERVATION_KEYS, observation_keys

    rule_keys = observation_keys(load("scenario5"))
    assert observation_keys(load_shielded("full", "scenario5")) == rule_keys
    assert observation_keys(load_shielded("scenario5", "ssm_dynamic")) == ALL_OBSERVATION_KEYS
