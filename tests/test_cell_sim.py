"""CellSimulation: frames on the control grid, the operator's batched frame ends, sharing."""

import numpy as np
import pytest

from hri_env.cell import load_cell
from hri_env.human.factory import make_operator
from hri_env.robot.command import Regime
from hri_env.sim.cell_sim import CellSimulation, SimulationConfig, operator_layout


@pytest.fixture(scope="module")
def cell():
    return load_cell()


def test_frame_ends_carry_the_operator_at_that_time_bit_for_bit(cell):
    sim = CellSimulation(cell, SimulationConfig(cycles=1, operator="reach_across"))
    reference = make_operator("reach_across", **operator_layout(cell))
    frame = sim.reset(np.random.default_rng(3))
    reference.reset(np.random.default_rng(3))
    commands = [Regime.FULL] * 40 + [Regime.STOP] * 15 + [0.3] * 20
    for k in range(150):
        frame = sim.step(commands[k % len(commands)])
        assert frame.t_s == pytest.approx((k + 1) / 30, abs=0.0025 + 1e-12)
        expected = reference.keypoints_at(frame.t_s)
        np.testing.assert_array_equal(frame.true_keypoints_m, expected)
        parts = sim.body.capsules(expected)
        np.testing.assert_array_equal(frame.ground_truth[-1].human.end_m, parts.end_m)


def test_same_seed_same_frames_and_results_do_not_alias(cell):
    def run():
        sim = CellSimulation(cell, SimulationConfig(cycles=1))
        frames = [sim.reset(np.random.default_rng(0))]
        frames += [sim.step(Regime.FULL) for _ in range(60)]
        return frames

    first, second = run(), run()
    for a, b in zip(first, second, strict=True):
        np.testing.assert_array_equal(a.human_keypoints_m, b.human_keypoints_m)
        np.testing.assert_array_equal(
            a.robot_keypoint_velocities_mps, b.robot_keypoint_velocities_mps
        )
        assert a.ground_truth[-1].min_distance_m == b.ground_truth[-1].min_distance_m
    later = first[11].true_keypoints_m.copy()
    first[10].true_keypoints_m[:] = 0.0  # a caller's change stays in its frame
    np.testing.assert_array_equal(first[11].true_keypoints_m, later)


def test_parts_are_shared_or_built_never_both():
    from hri_env.sim.cell_sim import CellParts

    cell = load_cell()
    config = SimulationConfig(cycles=1, sensor="perfect")
    parts = CellParts.build(cell, config)
    sim = CellSimulation(cell, config, parts=parts)
    assert sim.parts is parts and sim.model is parts.model and sim.task is parts.task
    with pytest.raises(ValueError, match="either parts or model and task"):
        CellSimulation(cell, config, model=parts.model, parts=parts)
    with pytest.raises(ValueError, match="task has 1 cycles, config 2"):
        CellParts.build(cell, SimulationConfig(cycles=2), task=parts.task)
