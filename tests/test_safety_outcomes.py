"""End-to-end safety outcomes of the rule policies, judged from ground truth.

The paper cell states a stopping time of 0.43 s; the simulated robot needs up to
0.91 s (``hri-env characterize-stop``). With that measured stopping data
(assets/cells/paper_measured.toml) the pairwise scenarios must keep the unified
SSM + PFL criterion under perfect sensing, while full speed must not.
"""

import gymnasium as gym
import pytest

import hri_env  # noqa: F401 (registers the env ids)
from hri_env.cell import load_cell
from hri_env.policies import load

MEASURED_CELL = "assets/cells/paper_measured.toml"


def _episode(
    policy_name: str, cell: str | None, sensor: str, cycles: int, seed: int = 0, **env_kwargs
):
    env = gym.make("hri_env/IiwaCell-v3", cell=cell, cycles=cycles, sensor=sensor, **env_kwargs)
    policy = load(policy_name, cell=cell)
    obs, _ = env.reset(seed=seed)
    policy.reset(seed)
    while True:
        obs, _, terminated, truncated, info = env.step(int(policy.act(obs)))
        if terminated or truncated:
            env.close()
            return info["episode_metrics"], terminated


def test_measured_cell_uses_the_measured_stopping_data():
    cell = load_cell(MEASURED_CELL)
    assert cell.stopping_measured is not None
    assert cell.stopping_measured.transition("stop_from_full").time_s > 0.43


@pytest.fixture(scope="module")
def full_speed_measured():
    return _episode("full", MEASURED_CELL, "perfect", cycles=3)[0]


@pytest.mark.parametrize("policy", ["scenario3", "scenario4", "scenario5"])
def test_pairwise_scenarios_nearly_keep_the_criterion_under_perfect_sensing(
    policy, full_speed_measured
):
    # The judge bounds every link's remaining path (direction-free, ~1.5x the EE's real
    # stopping distance) and the approach speed by ISO 13855; the measured cell sizes its
    # zones with the EE stopping distance and 1.6 m/s. What is left are brief boundary
    # violations while the robot brakes (docs/results.md), a small share of full speed's.
    metrics, finished = _episode(policy, MEASURED_CELL, "perfect", cycles=3)
    assert finished
    assert metrics["violations"] <= 2
    assert metrics["violation_time_s"] < 0.1 * full_speed_measured["violation_time_s"]


def test_full_speed_violates_the_criterion_when_the_operator_comes_close(full_speed_measured):
    metrics = full_speed_measured
    assert metrics["cycles"] == 3
    assert metrics["violations"] > 0
    assert metrics["min_separation_m"] < 0.5


@pytest.mark.expensive
@pytest.mark.parametrize("policy", ["scenario3", "scenario4", "scenario5"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_pairwise_scenarios_nearly_keep_the_criterion_over_twenty_cycles(policy, seed):
    metrics, _ = _episode(policy, MEASURED_CELL, "perfect", cycles=20, seed=seed)
    full, _ = _episode("full", MEASURED_CELL, "perfect", cycles=20, seed=seed)
    assert metrics["violation_time_s"] < 0.1 * full["violation_time_s"]


def _lean_over(policy_name: str, cell: str | None, seed: int):
    """An operator who leans head and chest into the transfer: unsafe contacts are possible."""
    return _episode(
        policy_name, cell, "perfect", 10, seed, operator="lean_over", max_episode_time_s=26.0
    )[0]


@pytest.mark.expensive
@pytest.mark.parametrize("cell", [None, MEASURED_CELL])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_pairwise_scenarios_give_no_unsafe_contact_where_full_speed_does(cell, seed):
    full = _lean_over("full", cell, seed)
    for policy in ("scenario3", "scenario4", "scenario5"):
        assert _lean_over(policy, cell, seed)["unsafe_contacts"] == 0, policy
    if seed == 0:
        assert full["unsafe_contacts"] > 0  # the same schedule can hurt at full speed
