"""ExecutorBatch: cell i of N is the executor alone to the last digit; resets, masks, room."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from hri_env.robot import executor_kernel as kernel
from hri_env.robot.command import Regime
from hri_env.robot.motion import ExecutorBatch, SpeedExecutor
from hri_env.robot.stop_data import StaleStopDataWarning
from hri_env.robot.task import PickPlaceTask

COMMANDS = (Regime.STOP, Regime.REDUCED, Regime.FULL, 0.0, 0.35, 0.8, 1.0)
OPTIONS = {"control_period_s": 0.005, "planning_time_s": 0.02, "passes": 2, "dwell_s": 0.1}


@pytest.fixture(scope="module")
def task(paper_cell, robot_model) -> PickPlaceTask:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", StaleStopDataWarning)  # the paper cell's, known
        return PickPlaceTask.from_cell(paper_cell, robot_model, cycles=2)


def as_code(command) -> tuple[int, float]:
    if isinstance(command, Regime):
        return int(command), 0.0
    return kernel.OVERRIDE, float(command)


def assert_cell_is(batch: ExecutorBatch, cell: int, single: SpeedExecutor) -> None:
    state = single.state
    floats, ints = batch.fstate[cell], batch.istate[cell]
    np.testing.assert_array_equal(batch.vectors[cell, kernel.Q], state.q_rad)
    np.testing.assert_array_equal(batch.vectors[cell, kernel.QDOT], state.qdot_radps)
    assert floats[kernel.S] == state.s_rad and floats[kernel.SDOT] == state.sdot_radps
    assert floats[kernel.EE_SPEED] == state.ee_speed_mps
    assert floats[kernel.FRACTION] == state.speed_fraction
    assert ints[kernel.PASS] == state.pass_index
    assert ints[kernel.STEP] * single.control_period_s == state.t_s
    assert as_code(state.command) == (ints[kernel.CODE], floats[kernel.VALUE])
    assert bool(batch.finished[cell]) == single.finished


@pytest.mark.parametrize("count", [1, 7, 64])
def test_cell_i_of_a_batch_is_the_executor_alone_to_the_last_digit(task, count: int) -> None:
    """Random commands per cell, single steps and runs of several; a whole 2-cycle task."""
    rng = np.random.default_rng(count)
    batch = ExecutorBatch(task.timing, count, **OPTIONS)
    checked = range(count) if count <= 7 else sorted(rng.choice(count, 5, replace=False))
    singles = {cell: SpeedExecutor(task.timing, **OPTIONS) for cell in checked}
    wanted = [Regime.FULL] * count
    codes, values = np.zeros(count, dtype=np.int64), np.zeros(count)
    steps = 0
    while not batch.finished.all() and steps < 12000:
        for cell in range(count):
            if rng.random() < 0.03:
                wanted[cell] = COMMANDS[rng.integers(len(COMMANDS))]
            codes[cell], values[cell] = as_code(wanted[cell])
        batch.give(codes, values)
        for cell, single in singles.items():
            single.set_command(wanted[cell])
        if rng.random() < 0.5:
            batch.step()
            for single in singles.values():
                single.step()
            run = 1
        else:
            run = int(rng.integers(2, 8))
            records = batch.run(run)
            for cell, single in singles.items():
                alone = single.run(run)
                for k, state in enumerate(alone):
                    np.testing.assert_array_equal(records.joints[cell, k, 0], state.q_rad)
                    assert records.fstate[cell, k, kernel.S] == state.s_rad
        steps += run
        for cell, single in singles.items():
            assert_cell_is(batch, cell, single)
    assert batch.finished.all(), "every cell completes its cycles"


def test_inactive_cells_and_cells_not_reset_keep_their_state(task) -> None:
    batch = ExecutorBatch(task.timing, 3, **OPTIONS)
    batch.give(np.full(3, int(Regime.FULL)), np.zeros(3))
    batch.run(40)
    frozen = batch.fstate[1].copy()
    batch.run(10, active=np.array([True, False, True]))
    np.testing.assert_array_equal(batch.fstate[1], frozen)
    assert batch.istate[0, kernel.STEP] == 50 and batch.istate[1, kernel.STEP] == 40
    batch.reset([0], command=Regime.REDUCED)
    assert batch.istate[0, kernel.STEP] == 0 and batch.fstate[0, kernel.S] == 0.0
    assert batch.istate[0, kernel.CODE] == int(Regime.REDUCED)
    assert batch.istate[2, kernel.STEP] == 50


def test_commands_given_faster_than_the_planning_time_all_take_effect_in_order(task) -> None:
    executor = SpeedExecutor(task.timing, **OPTIONS)
    overrides = [0.1 * k for k in range(1, 10)]  # nine before the first is due
    for value in overrides:
        executor.set_command(value)
    assert executor.step().pending == tuple(overrides)
    states = executor.run(4)
    assert states[2].pending == tuple(overrides) and states[3].pending == ()
    assert states[3].command == overrides[-1]
    executor.set_command(overrides[-1])  # the one in force: not queued again
    assert executor.step().pending == ()


def test_run_until_stops_at_the_control_instant_nearest_the_frame_tick(task) -> None:
    executor = SpeedExecutor(task.timing, **OPTIONS)
    states = executor.run_until(1.0 / 30.0)
    assert [round(state.t_s, 9) for state in states] == [0.005 * k for k in range(1, 8)]
    assert executor.run_until(1.0 / 30.0) == []


def test_a_batch_of_no_cells_is_refused(task) -> None:
    with pytest.raises(ValueError, match="count must be an integer >= 1, got 0"):
        ExecutorBatch(task.timing, 0)


def test_commands_of_the_wrong_shape_or_dtype_are_refused_by_name(task) -> None:
    batch = ExecutorBatch(task.timing, 2)
    with pytest.raises(ValueError, match=r"codes must be \(2,\) int64, got \(3,\) int64"):
        batch.give(np.zeros(3, dtype=np.int64), np.zeros(3))
    with pytest.raises(ValueError, match=r"values must be \(2,\) float64, got \(2,\) float32"):
        batch.give(np.zeros(2, dtype=np.int64), np.zeros(2, dtype=np.float32))
    with pytest.raises(ValueError, match=r"codes must be in 0\.\.3"):
        batch.give(np.array([0, 7]), np.zeros(2))
    assert batch.istate[:, kernel.PENDING].tolist() == [0, 0]
