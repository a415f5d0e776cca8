"""The one observe step: frames in, the tracked keypoints and the lost sets out."""

from __future__ import annotations

import numpy as np

from hri_env.cell import load_cell
from hri_env.observation import make_observation
from hri_env.perception.lost_keypoints import lost_keypoints_for
from hri_env.perception.person_estimate import PersonEstimator
from hri_env.robot.command import Regime
from hri_env.sim.cell_sim import CellSimulation, SimulationConfig, sensor_camera


def test_the_simulation_and_a_fresh_estimator_fed_its_frames_agree():
    """A second estimator fed the simulation's own frames estimates what the simulation's
    frames carry, bit for bit (so the deploy runner, which feeds one, agrees with it)."""
    cell = load_cell()
    config = SimulationConfig(cycles=1, operator="lean_over", sensor="dropout_90")
    sim = CellSimulation(cell, config)
    twin = PersonEstimator(lost_keypoints_for(cell, sensor_camera(cell), config.sensor_config()))
    twin.reset()
    fed = []
    original = sim.perception.ingest

    def ingest(frame):
        fed.append(frame)
        original(frame)

    sim.perception.ingest = ingest
    frame = sim.reset(np.random.default_rng(0))
    lost_rows = 0
    for _ in range(240):
        for keypoints in fed:
            twin.ingest(keypoints)
        fed.clear()
        estimate = twin.estimate(frame.t_s, frame.robot_keypoints_m)
        np.testing.assert_array_equal(estimate.positions_m, frame.human_keypoints_m)
        np.testing.assert_array_equal(estimate.velocities_mps, frame.human_velocities_mps)
        np.testing.assert_array_equal(estimate.age_s, frame.keypoint_age_s)
        np.testing.assert_array_equal(estimate.lost.distance_m, frame.lost.distance_m)
        lost_rows += int(estimate.lost.lost.sum())
        stop = sim.stop_data(frame.robot)
        observed = estimate.observation(
            frame.robot_keypoints_m,
            frame.robot_keypoint_velocities_mps,
            frame.robot.speed_fraction,
            frame.t_s,
            stop,
        )
        expected = sim.observation_of(frame)
        for key, value in expected.items():
            assert observed[key].tobytes() == value.tobytes(), key
        frame = sim.step(Regime.REDUCED)
    assert lost_rows > 0  # the dropout left lost keypoints to bound


def test_track_marks_the_keypoints_without_a_track():
    cell = load_cell()
    estimator = PersonEstimator(
        lost_keypoints_for(cell, sensor_camera(cell), SimulationConfig().sensor_config())
    )
    estimator.reset()
    positions, velocities, tracked = estimator.track(0.5)
    assert not tracked.any() and np.isnan(positions).all()
    lost, age = estimator.bound(0.5, positions, tracked, np.zeros((9, 3)))
    assert not lost.lost.any() and (age > 0.4).all()  # never seen: nobody to bound
    expected = make_observation(positions, velocities, np.zeros((9, 3)), np.zeros((9, 3)), 0.0, 0.5)
    assert (expected["distances_m"] == 10.0).all()
