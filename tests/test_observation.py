"""observation.make_observation: pair distances, closing speeds, masks and bounds."""

import warnings

import numpy as np
import pytest

from hri_env.observation import (
    AGE_KEY,
    DISTANCE_SENTINEL_M,
    MAX_CLOSING_SPEED_MPS,
    MAX_STOP_TIME_S,
    MAX_STOP_TRAVEL_M,
    MAX_TIME_S,
    OVERRIDE_LEVELS,
    StopData,
    WorstPoints,
    clamped_stop_data,
    make_observation,
    observation_row,
    observation_space,
    observations_of,
    pair_matrix,
)

ROBOT = np.column_stack((np.zeros(9), np.zeros(9), np.linspace(0.0, 1.2, 9)))
JUST_MEASURED = np.zeros(12)
"""``age_s``: every keypoint measured this frame."""


def test_distances_and_closing_speeds_by_hand():
    human = np.full((12, 3), np.nan)
    human[0] = [1.0, 0.0, 0.0]  # 1 m from the base keypoint (column 0), along +x
    velocity = np.zeros((12, 3))
    velocity[0] = [-0.5, 0.0, 0.0]  # walking towards the robot at 0.5 m/s
    obs = make_observation(human, velocity, ROBOT, np.zeros((9, 3)), 0.4, 2.0, age_s=JUST_MEASURED)
    distance, closing = pair_matrix(obs["distances_m"]), pair_matrix(obs["closing_speed_mps"])
    assert distance[0, 0] == pytest.approx(1.0)
    np.testing.assert_allclose(distance[0], np.hypot(1.0, ROBOT[:, 2]), rtol=1e-6)
    assert closing[0, 0] == pytest.approx(0.5)
    np.testing.assert_array_equal(distance[1:], DISTANCE_SENTINEL_M)
    np.testing.assert_array_equal(closing[1:], 0.0)
    assert obs["visible"].tolist() == [1] + [0] * 11
    assert observation_space().contains(obs)


def test_nobody_visible_gives_the_sentinel_everywhere():
    never = np.full(12, np.inf)  # nobody ever measured
    nan = np.full((12, 3), np.nan)
    obs = make_observation(nan, nan, ROBOT, np.ones((9, 3)), 2.0, -1.0, age_s=never)
    np.testing.assert_array_equal(obs["distances_m"], np.float32(DISTANCE_SENTINEL_M))
    np.testing.assert_array_equal(obs["closing_speed_mps"], 0.0)
    assert not obs["visible"].any()
    assert obs["robot_speed_fraction"][0] == 1.0 and obs["time_s"][0] == 0.0
    assert (obs[AGE_KEY] == observation_space()[AGE_KEY].high).all()  # never: the box's top
    assert observation_space().contains(obs)
    obs["distances_m"][0] = 0.0  # the caller owns the arrays
    again = make_observation(np.full((12, 3), np.nan), np.zeros((12, 3)), ROBOT, ROBOT, 0.5, 1.0)
    assert again["distances_m"][0] == np.float32(DISTANCE_SENTINEL_M)


def test_coincident_points_nan_velocities_and_clipping_never_warn():
    human = np.zeros((12, 3))
    human[1] = [0.0, 0.0, 0.15]  # exactly on robot keypoint 1
    human[2] = [100.0, 0.0, 0.0]  # beyond the sentinel
    velocity = np.zeros((12, 3))
    velocity[0] = np.nan  # visible, no velocity estimate: at rest
    velocity[3] = [-50.0, 0.0, 0.0]  # faster than the closing-speed box
    human[3] = [1.0, 0.0, 0.0]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        obs = make_observation(human, velocity, ROBOT, np.zeros((9, 3)), 1.0, 0.0)
    distance, closing = pair_matrix(obs["distances_m"]), pair_matrix(obs["closing_speed_mps"])
    assert distance[1, 1] == 0.0 and closing[1, 1] == 0.0
    np.testing.assert_array_equal(closing[0], 0.0)
    np.testing.assert_array_equal(distance[2], np.float32(DISTANCE_SENTINEL_M))
    assert closing[3, 0] == np.float32(MAX_CLOSING_SPEED_MPS)


def test_bad_inputs_raise():
    good = np.zeros((12, 3))
    with pytest.raises(ValueError, match=r"human_positions_m must have shape \(12, 3\)"):
        make_observation(np.zeros((11, 3)), good, ROBOT, ROBOT, 1.0, 0.0)
    bad_robot = ROBOT.copy()
    bad_robot[4, 2] = np.inf
    with pytest.raises(ValueError, match="must be finite"):
        make_observation(good, good, bad_robot, ROBOT, 1.0, 0.0)


def test_infinite_velocity_of_a_visible_keypoint_stays_inside_the_space():
    human = np.full((12, 3), np.nan)
    human[0] = [1.0, 0.0, 0.5]
    velocity = np.zeros((12, 3))
    velocity[0] = [np.inf, 0.0, 0.0]
    obs = make_observation(
        human, velocity, np.zeros((9, 3)), np.zeros((9, 3)), 0.5, 1.0, age_s=JUST_MEASURED
    )
    assert observation_space().contains(obs)
    assert np.isfinite(obs["closing_speed_mps"]).all()


def test_the_closing_speed_splits_into_the_robots_share_and_the_humans():
    human = np.zeros((12, 3))
    human[:, 0] = 2.0  # every keypoint 2 m along +x from the origin
    velocity = np.zeros((12, 3))
    velocity[:, 0] = -0.3  # the human approaches at 0.3 m/s
    robot_v = np.zeros((9, 3))
    robot_v[:, 0] = 0.5  # the robot's keypoints move toward it at 0.5 m/s
    obs = make_observation(human, velocity, np.zeros((9, 3)), robot_v, 1.0, 0.0)
    assert np.allclose(obs["closing_speed_mps"], 0.8)
    assert np.allclose(obs["robot_closing_speed_mps"], 0.5)
    hidden = human.copy()
    hidden[3] = np.nan
    obs = make_observation(
        hidden, velocity, np.zeros((9, 3)), robot_v, 1.0, 0.0, age_s=JUST_MEASURED
    )
    assert (obs["robot_closing_speed_mps"].reshape(12, 9)[3] == 0.0).all()
    assert observation_space().contains(obs)


def test_stop_data_is_checked_and_unknown_is_the_worst_case():
    unknown = make_observation(np.zeros((12, 3)), np.zeros((12, 3)), ROBOT, ROBOT, 1.0, 0.0)
    assert (unknown["stop_time_s"] == MAX_STOP_TIME_S).all()
    assert (unknown["stop_travel_m"] == MAX_STOP_TRAVEL_M).all()
    with pytest.raises(ValueError, match="time_s"):
        StopData(np.zeros(3), np.zeros((11, 9)))
    with pytest.raises(ValueError, match="finite"):
        StopData(np.full(11, np.nan), np.zeros((11, 9)))
    clipped = StopData(np.full(11, 99.0), np.full((11, 9), -1.0))
    assert clipped.time_s.max() == MAX_STOP_TIME_S and clipped.travel_m.min() == 0.0


def test_the_envs_stop_data_is_the_stop_bound_per_override(paper_cell):
    import gymnasium as gym

    from hri_env.robot.command import Regime

    env = gym.make("hri_env/IiwaCell-v3", cell=paper_cell, cycles=1, sensor="perfect")
    env.reset(seed=0)
    sim = env.unwrapped.sim
    for action in [int(Regime.FULL)] * 25 + [int(Regime.STOP)] * 3:
        obs = env.step(action)[0]
    state = env.unwrapped.last_frame.robot
    assert state.sdot_radps > 0.0  # braking: its own speed bounds the low levels
    times = obs["stop_time_s"]
    travel = obs["stop_travel_m"].reshape(11, 9)
    for k, level in enumerate(OVERRIDE_LEVELS):
        bound = sim.stop_bound.travel(state, (level,), sim.follow_time_s)
        assert times[k] == pytest.approx(bound.time_s, rel=1e-6)
        by_link = np.where(sim.keypoint_links, bound.link_travel_m, 0.0).max(axis=1)
        assert np.allclose(travel[k], by_link, rtol=1e-6)
    assert (np.diff(times) >= 0.0).all() and (np.diff(travel, axis=0) >= -1e-7).all()
    assert (travel[:, 0] <= travel[:, -1]).all()  # the base keypoint (links 0, 1) moves least


def random_worst_points(rng: np.random.Generator) -> WorstPoints:
    lost = rng.random(12) < 0.3
    distance = np.where(lost[:, None], rng.uniform(0.0, 12.0, (12, 9)), np.nan)
    offset = np.where(lost[:, None, None], rng.normal(size=(12, 9, 3)), np.nan)
    return WorstPoints(distance, offset, lost, rng.uniform(-1.0, 25.0, 12))


def test_a_batch_of_observations_is_each_rows_observation_to_the_bit():
    """observations_of row i == make_observation of row i: sets in some rows, edge values."""
    rng = np.random.default_rng(7)
    cells = 9
    human = rng.normal(0.0, 1.5, (cells, 12, 3))
    human[rng.random((cells, 12)) < 0.3] = np.nan
    human[4] = np.nan  # nobody seen
    velocity = rng.normal(0.0, 3.0, (cells, 12, 3))
    velocity[rng.random((cells, 12, 3)) < 0.1] = np.nan
    robot = rng.normal(0.0, 1.0, (cells, 9, 3))
    robot_v = rng.normal(0.0, 1.0, (cells, 9, 3))
    fractions = [-0.0, 0.5, 1.5, -0.2, float("nan"), 0.0, 1.0, 0.25, 0.75]
    times = [0.0, -0.0, 3.0, 2e6, 1.5, -1.0, 7.0, 0.1, 1e-9]
    stop_time = rng.uniform(-1.0, 12.0, (cells, 11))
    stop_travel = rng.uniform(-1.0, 12.0, (cells, 11, 9))
    lost = [random_worst_points(rng) if i % 3 else None for i in range(cells)]
    age = rng.uniform(-1.0, 2.0, (cells, 12))
    age[0, :3] = [np.nan, np.inf, -0.0]
    batch = observations_of(
        human, velocity, robot, robot_v, fractions, times,
        *clamped_stop_data(stop_time, stop_travel), lost, age,
    )  # fmt: skip
    for i in range(cells):
        single = make_observation(
            human[i], velocity[i], robot[i], robot_v[i], fractions[i], times[i],
            StopData(stop_time[i], stop_travel[i]), lost[i], age[i],
        )  # fmt: skip
        row = observation_row(batch, i)
        assert list(row) == list(single)
        for key, value in single.items():
            assert row[key].dtype == value.dtype and row[key].shape == value.shape, key
            assert row[key].tobytes() == value.tobytes(), (i, key)
    assert any(points is not None and points.lost.any() for points in lost)
    assert batch["robot_speed_fraction"][0, 0] == 0.0
    assert np.signbit(batch["robot_speed_fraction"][0, 0])  # Python's max keeps -0.0
    assert batch["keypoint_age_s"][0, :2].tolist() == [MAX_TIME_S, MAX_TIME_S]
