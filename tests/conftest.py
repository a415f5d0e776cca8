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


@pytest.fixture(scope="session")
def local_ray():
    """A local Ray on 127.0.0.1 with 2 CPUs, started once per test session (it takes seconds).

    Skips without the [ray] extra; shut down at the end of the session.
    """
    import importlib.util

    if importlib.util.find_spec("ray") is None:  # importorskip would import Ray too early
        pytest.skip("needs the [ray] extra")
    from hri_env.bench.ray_backend import ray_session

    with ray_session(num_cpus=2) as ray:
        yield ray
