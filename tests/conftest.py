"""Fixtures shared by several test modules."""

import numpy as np
import pytest

from hri_env.cell import CellSpec, load_cell
from hri_env.robot.model import RobotModel
from hri_env.robot.path import JointPath, PathTiming


@pytest.fixture(scope="session")
def robot_model() -> RobotModel:
    """The iiwa 7 model, built once per test session (its caches are keyed by input)."""
    return RobotModel()


@pytest.fixture(scope="session")
def paper_cell() -> CellSpec:
    """The shipped paper cell, loaded once per test session."""
    return load_cell()


@pytest.fixture
def straight_open_timing() -> PathTiming:
    """A 1 rad straight, open two-joint path with unit limits and an identity-like EE map."""
    return PathTiming(
        JointPath([[0.0, 0.0], [1.0, 0.0]]),
        lambda q: np.eye(3, 2),
        velocity_limits_radps=[1.0, 1.0],
        acceleration_limits_radps2=[1.0, 1.0],
        full_speed_mps=1.0,
        reduced_speed_mps=0.5,
    )
