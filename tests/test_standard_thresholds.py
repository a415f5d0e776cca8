import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from hri_env.standard.thresholds import pair_thresholds_m

S_FULL_TO_REDUCED_M = 0.73
S_REDUCED_TO_STOP_M = 0.60


def test_method_worked_example_wrist_and_robot_keypoint() -> None:
    slow = pair_thresholds_m([0.15], S_FULL_TO_REDUCED_M + S_REDUCED_TO_STOP_M, [0.15])
    stop = pair_thresholds_m([0.15], S_REDUCED_TO_STOP_M, [0.15])
    assert slow.shape == (1, 1)
    assert slow[0, 0] == pytest.approx(1.63)
    assert stop[0, 0] == pytest.approx(0.90)


def test_matrix_is_human_by_robot_sum() -> None:
    human = [0.10, 0.25, 0.15]
    robot = [0.01, 0.11, 0.15, 0.10]
    matrix = pair_thresholds_m(human, 1.17, robot)
    assert matrix.shape == (3, 4)
    assert matrix.dtype == np.float64
    for i, h in enumerate(human):
        for j, r in enumerate(robot):
            assert matrix[i, j] == pytest.approx(h + 1.17 + r)


def test_accepts_arrays_and_integers_and_zero_stage() -> None:
    matrix = pair_thresholds_m(np.zeros(12), 0, np.array([0, 1]))
    assert matrix.shape == (12, 2)
    np.testing.assert_array_equal(matrix[:, 1], 1.0)


def test_empty_keypoint_sets_give_empty_matrix() -> None:
    assert pair_thresholds_m([], 1.0, [0.1, 0.2]).shape == (0, 2)


@pytest.mark.parametrize(
    ("human", "stage", "robot", "message"),
    [
        ([0.1, -0.2], 1.0, [0.1], r"human_radii_m\[1\] must be a finite number >= 0 \(m\)"),
        ([0.1], 1.0, [math.nan], r"robot_radii_m\[0\] must be a finite number >= 0"),
        ([[0.1, 0.2]], 1.0, [0.1], r"human_radii_m must be 1-D .* got shape \(1, 2\)"),
        (0.1, 1.0, [0.1], r"human_radii_m must be 1-D"),
        (["a"], 1.0, [0.1], r"human_radii_m must be a 1-D array of numbers"),
        ([0.1], -1.0, [0.1], r"stage_m must be a finite number >= 0 \(m\), got -1.0"),
        ([0.1], math.inf, [0.1], r"stage_m must be a finite number >= 0"),
        ([0.1], [1.0, 2.0], [0.1], r"stage_m must be a finite number >= 0"),
        ([0.1], "1.0", [0.1], r"stage_m must be a finite number >= 0 \(m\), got '1.0'"),
    ],
)
def test_validation(human, stage, robot, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        pair_thresholds_m(human, stage, robot)


radii = hnp.arrays(np.float64, st.integers(0, 12), elements=st.floats(0.0, 0.5))


@given(radii, st.floats(0.0, 3.0), radii)
def test_thresholds_are_at_least_the_stage_and_monotone(human, stage, robot) -> None:
    matrix = pair_thresholds_m(human, stage, robot)
    assert matrix.shape == (human.size, robot.size)
    assert np.all(matrix >= stage)
    assert np.all(pair_thresholds_m(human, stage + 0.1, robot) > matrix)
