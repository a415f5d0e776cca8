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


def _episode(policy_name: str, cell: str | None, sensor: str, cycles: int, seed: int = 0):
    env = gym.make("hri_env/IiwaCell-v0", cell=cell, cycles=cycles, sensor=sensor)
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


@pytest.mark.parametrize("policy", ["scenario3", "scenario4", "scenario5"])
def test_pairwise_scenarios_keep_the_criterion_under_perfect_sensing(policy):
    metrics, finished = _episode(policy, MEASURED_CELL, "perfect", cycles=3)
    assert finished
    assert metrics["violations"] == 0
    assert metrics["violation_time_s"] == 0.0
    assert metrics["unsafe_contacts"] == 0


def test_full_speed_violates_the_criterion_when_the_operator_comes_close():
    metrics, finished = _episode("full", MEASURED_CELL, "perfect", cycles=3)
    assert finished
    assert metrics["violations"] > 0
    assert metrics["min_separation_m"] < 0.5


@pytest.mark.expensive
@pytest.mark.parametrize("policy", ["scenario3", "scenario4", "scenario5"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_pairwise_scenarios_keep_the_criterion_over_twenty_cycles(policy, seed):
    metrics, _ = _episode(policy, MEASURED_CELL, "perfect", cycles=20, seed=seed)
    assert metrics["violations"] == 0 and metrics["unsafe_contacts"] == 0
