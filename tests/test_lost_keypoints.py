"""Lost keypoints outlive their detections: the sets they may be in, checked by hand."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from hri_env.cell import load_cell
from hri_env.keypoints import HUMAN_KEYPOINT_COCO_INDEX, HUMAN_KEYPOINTS
from hri_env.observation import AGE_KEY, DISTANCE_SENTINEL_M, make_observation, pair_matrix
from hri_env.perception.floor_view import IN_VIEW_KEYPOINTS, STATURES_M, FloorView
from hri_env.perception.lost_keypoints import (
    APPROACH_SPEEDS_MPS,
    LostConfig,
    LostKeypoints,
    body_bounds_m,
)
from hri_env.sim.cell_sim import sensor_camera

N = len(HUMAN_KEYPOINTS)
NOSE, R_WRIST = HUMAN_KEYPOINTS.index("nose"), HUMAN_KEYPOINTS.index("r_wrist")
ROBOT = np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.3]])


@pytest.fixture(scope="module")
def paper_view() -> FloorView:
    cell = load_cell()
    table = cell.layout.table
    return FloorView(
        sensor_camera(cell), cell.layout.floor_z_m, table.x_range_m, table.y_range_m, border_px=40
    )


def measured(lost: LostKeypoints, t_s: float, rows: list[int], at_m: np.ndarray) -> None:
    """The tracker measures ``rows`` at ``at_m`` at ``t_s`` (the others as before)."""
    positions = np.full((N, 3), np.nan)
    tracked = np.zeros(N, dtype=bool)
    positions[rows], tracked[rows] = at_m, True
    times = np.where(tracked, t_s, t_s - lost.age_s(t_s))
    lost.update(t_s, positions, tracked, times)


def test_a_keypoint_lost_in_view_is_a_ball_growing_at_the_approach_speed():
    lost = LostKeypoints(LostConfig(detection_time_s=5.0), view=None, floor_z_m=-0.75)
    p = np.array([2.0, 0.5, 0.4])
    measured(lost, 0.0, [NOSE], p)
    radius = APPROACH_SPEEDS_MPS[NOSE] * 0.5  # 1.6 m/s for the head
    worst = lost.worst(0.5, np.zeros(N, dtype=bool), ROBOT)
    expected = np.linalg.norm(p - ROBOT, axis=1) - radius  # both robot points outside
    assert (expected > 0).all()
    assert worst.lost.tolist() == [k == NOSE for k in range(N)]
    np.testing.assert_allclose(worst.distance_m[NOSE], expected)
    # The worst point is on the ball, toward the robot keypoint.
    offset = worst.offset_m[NOSE]
    np.testing.assert_allclose(np.linalg.norm(offset, axis=1), expected)
    np.testing.assert_allclose(ROBOT + offset + radius * offset / expected[:, None], [p, p])
    assert np.isnan(worst.distance_m[R_WRIST]).all()  # never measured: nobody
    np.testing.assert_allclose(lost.age_s(0.5)[NOSE], 0.5)


def test_a_track_that_coasts_past_the_fresh_age_is_a_ball_from_its_last_fresh_estimate():
    config = LostConfig(detection_time_s=5.0, fresh_age_s=0.1)
    lost = LostKeypoints(config, view=None, floor_z_m=-0.75)
    p = np.array([2.0, 0.5, 0.4])
    wrist, ahead = p + np.array([0.0, 0.3, 0.0]), p + np.array([1.0, 0.0, 0.0])
    measured(lost, 0.0, [NOSE, R_WRIST], np.stack([p, wrist]))
    tracked = np.zeros(N, dtype=bool)
    tracked[[NOSE, R_WRIST]] = True
    # 0.3 s on, the tracker still predicts the nose (its lost timeout is 0.5 s) at a
    # point 1 m away, but has measured only the wrist since.
    predicted = np.full((N, 3), np.nan)
    predicted[NOSE], predicted[R_WRIST] = ahead, wrist
    times = np.where(np.arange(N) == R_WRIST, 0.3, 0.0)
    times[~tracked] = -np.inf
    lost.update(0.3, predicted, tracked, times)
    worst = lost.worst(0.3, tracked, ROBOT)
    assert worst.lost[NOSE] and not worst.lost[R_WRIST]
    ball = np.linalg.norm(p - ROBOT, axis=1) - APPROACH_SPEEDS_MPS[NOSE] * 0.3
    body = np.linalg.norm(wrist - ROBOT, axis=1) - body_bounds_m()[NOSE, R_WRIST]
    np.testing.assert_allclose(worst.distance_m[NOSE], np.maximum(ball, body))
    # Within the fresh age the prediction is the estimate: no set.
    lost.update(0.35, predicted, tracked, np.where(tracked, 0.3, -np.inf))
    assert not lost.worst(0.35, tracked, ROBOT).lost[tracked].any()


def test_a_ball_that_holds_a_robot_keypoint_puts_it_at_distance_zero():
    lost = LostKeypoints(LostConfig(detection_time_s=5.0), view=None, floor_z_m=-0.75)
    measured(lost, 0.0, [NOSE], np.array([1.0, 0.0, 0.3]))
    worst = lost.worst(0.5, np.zeros(N, dtype=bool), ROBOT)  # radius 0.8 m
    assert worst.distance_m[NOSE].tolist() == [pytest.approx(math.hypot(1.0, 0.3) - 0.8), 0.0]
    assert worst.offset_m[NOSE, 1].tolist() == [0.0, 0.0, 0.0]


def test_while_the_person_is_seen_a_lost_keypoint_is_within_the_skeleton_of_the_seen_ones():
    lost = LostKeypoints(LostConfig(detection_time_s=0.1), view=None, floor_z_m=-0.75)
    nose = np.array([2.5, 0.0, 0.9])
    measured(lost, 0.0, [NOSE], nose)
    tracked = np.zeros(N, dtype=bool)
    tracked[NOSE] = True
    worst = lost.worst(0.0, tracked, ROBOT)
    reach = body_bounds_m()[R_WRIST, NOSE]  # neck, shoulder, upper arm, forearm
    assert reach == pytest.approx(2.0 * 1.1 * (0.15 + 0.1295 + 0.186 + 0.146))
    np.testing.assert_allclose(
        worst.distance_m[R_WRIST], np.linalg.norm(nose - ROBOT, axis=1) - reach
    )
    assert not worst.lost[NOSE] and worst.lost.sum() == N - 1


def test_body_bounds_are_a_metric_on_the_skeleton():
    d = body_bounds_m()
    assert (d == d.T).all() and (np.diag(d) == 0).all()
    assert (d[:, :, None] <= d[:, None, :] + d[None, :, :] + 1e-12).all()  # triangle


def test_the_detection_time_follows_the_dropout():
    nominal = LostConfig.for_sensor(0.067, 30.0, 0.02).detection_time_s
    heavy = LostConfig.for_sensor(0.067, 30.0, 0.99).detection_time_s
    # 0.99^(6 n) <= 1e-6 needs n = 230 frames, plus the capture's.
    assert heavy == pytest.approx(
        0.067 + (1 + math.ceil(math.log(1e-6) / (6 * math.log(0.99)))) / 30
    )
    assert nominal < 0.2 < heavy
    with pytest.raises(ValueError, match="detection_time_s"):
        LostConfig(detection_time_s=float("nan"))


def test_the_paper_cell_sees_the_work_edge_not_the_standby_spot(paper_view):
    assert paper_view.is_seen(np.array([1.45, 0.05]))  # at the +x edge, at work
    assert not paper_view.is_seen(np.array([2.6, 0.0]))  # the standby spot
    assert not paper_view.is_seen(np.array([0.5, 0.0]))  # under the table
    assert not paper_view.is_seen(np.array([50.0, 0.0]))  # off the grid


def test_a_seen_cell_shows_enough_keypoints_of_both_statures(paper_view):
    from hri_env.human.anthropometry import Anthropometry
    from hri_env.human.skeleton import Pose, synthesize_skeleton

    cell = paper_view.cell_of(np.array([1.45, 0.05]))
    assert cell is not None
    x, y = paper_view.centres_m[cell]
    for stature in STATURES_M:
        pose = Pose(pelvis_xy_m=(x, y), yaw_rad=math.atan2(-y, -x))
        points = synthesize_skeleton(pose, Anthropometry(stature), paper_view.floor_z_m)
        uv, depth = paper_view.camera.project(points[list(HUMAN_KEYPOINT_COCO_INDEX)])
        inside = paper_view.camera.in_image(uv, depth) & (uv[:, 0] >= 40) & (uv[:, 1] >= 40)
        assert inside.sum() >= IN_VIEW_KEYPOINTS


def test_a_person_who_left_the_view_is_on_unseen_cells_no_closer_than_they_were(paper_view):
    lost = LostKeypoints(LostConfig(detection_time_s=0.1), paper_view, floor_z_m=-0.75)
    exit_m = np.array([2.3, -0.3, 0.8])
    measured(lost, 0.0, [NOSE], exit_m)
    none = np.zeros(N, dtype=bool)
    robot = np.array([[0.0, 0.0, 0.0], [0.9, 0.0, 0.3]])
    worst = lost.worst(10.0, none, robot)  # long after: the set fills what it can reach
    assert worst.lost[NOSE]
    from_base = np.linalg.norm(exit_m[:2]) - APPROACH_SPEEDS_MPS[NOSE] * 0.1
    cell = paper_view.cell_m * math.sqrt(0.5)
    # No closer to the base than the exit, less what they walk in the detection time.
    assert worst.distance_m[NOSE, 0] >= from_base - 2 * cell
    assert worst.distance_m[NOSE, 0] <= from_base + 2 * cell  # ... and they may be there
    # The other keypoints of a person who left share the person's set.
    assert not worst.lost[R_WRIST]  # never measured


def strip_view(paper_view: FloorView, seen_x_m: tuple[float, float]) -> FloorView:
    """The paper cell's grid with a hand-made sight: seen only for x in ``seen_x_m``."""
    view = copy.copy(paper_view)
    x = view.centres_m[..., 0]
    object.__setattr__(view, "seen", view.walkable & (x > seen_x_m[0]) & (x < seen_x_m[1]))
    return view


def test_a_person_comes_no_closer_than_the_closest_cell_they_can_step_off_onto(paper_view):
    view = strip_view(paper_view, (-1.0, 2.0))  # unseen beyond x = 2 m (and x < -1 m)
    exit_xy = np.array([[1.5, 0.0]])
    mask = view.reachable_unseen(exit_xy, np.array([0.7]), np.zeros(2))
    from_base = np.linalg.norm(view.centres_m, axis=-1)
    # The closest unseen cells within 0.7 m of (1.5, 0) have their centres at
    # (2.05, +-0.05): the person is no closer to the base than their nearest corner.
    centre = math.hypot(2.05, 0.05)
    assert mask.any() and from_base[mask].min() >= centre - view.cell_m * math.sqrt(0.5)
    assert from_base[mask].min() == pytest.approx(centre)
    assert (view.centres_m[mask][:, 0] > 2.0).all()  # not the unseen side behind the robot
    assert not view.reachable_unseen(exit_xy, np.array([0.3]), np.zeros(2)).any()  # no exit


def test_a_seen_strip_narrower_than_the_detection_walk_does_not_stop_a_lost_person(paper_view):
    view = strip_view(paper_view, (2.0, 2.5))  # a seen strip 0.5 m wide at x = 2.0-2.5 m
    # The base is far on the +x side: going to x < 2 m is going away from it.
    exit_xy, radius, base = np.array([[3.0, 0.0]]), np.array([0.2]), np.array([9.0, 0.0])
    x = view.centres_m[..., 0]
    narrow = view.reachable_unseen(exit_xy, radius, base, crossing_m=0.45)
    assert not (narrow & (x < 2.0)).any()  # 0.45 m walked undetected: stays beyond it
    wide = view.reachable_unseen(exit_xy, radius, base, crossing_m=0.5)
    assert (wide & (x < 0.0)).any()  # crosses it, and goes on


def test_a_person_lost_deep_in_seen_space_after_the_detection_time_is_gone(paper_view):
    lost = LostKeypoints(LostConfig(detection_time_s=0.1), paper_view, floor_z_m=-0.75)
    measured(lost, 0.0, [NOSE], np.array([1.45, 0.05, 0.8]))
    none = np.zeros(N, dtype=bool)
    assert lost.worst(0.05, none, ROBOT).lost[NOSE]  # within the detection time: a ball
    assert not lost.worst(1.0, none, ROBOT).lost.any()  # seen space would show them


def test_the_observation_puts_the_worst_point_in_a_lost_row():
    lost = LostKeypoints(LostConfig(detection_time_s=5.0), view=None, floor_z_m=-0.75)
    p = np.array([2.0, 0.0, 0.3])
    measured(lost, 0.0, [NOSE], p)
    robot = np.zeros((9, 3))
    robot[:, 0] = np.linspace(0.0, 0.8, 9)
    robot_v = np.zeros((9, 3))
    robot_v[:, 0] = 0.5  # every robot keypoint moves toward the nose at 0.5 m/s
    worst = lost.worst(0.5, np.zeros(N, dtype=bool), robot)
    nobody = np.full((N, 3), np.nan)
    obs = make_observation(
        nobody, nobody, robot, robot_v, 1.0, 0.5, lost=worst, age_s=lost.age_s(0.5)
    )
    distance = pair_matrix(obs["distances_m"])
    expected = np.linalg.norm(p - robot, axis=1) - 1.6 * 0.5
    np.testing.assert_allclose(distance[NOSE], expected, rtol=1e-6)
    assert (distance[R_WRIST] == DISTANCE_SENTINEL_M).all()
    toward = 0.5 * (p - robot)[:, 0] / np.linalg.norm(p - robot, axis=1)
    np.testing.assert_allclose(pair_matrix(obs["robot_closing_speed_mps"])[NOSE], toward, rtol=1e-5)
    np.testing.assert_allclose(pair_matrix(obs["closing_speed_mps"])[NOSE], 1.6 + toward, rtol=1e-5)
    assert obs["visible"].sum() == 0
    assert obs[AGE_KEY][NOSE] == pytest.approx(0.5) and obs[AGE_KEY][R_WRIST] == 1.0e6
    without = make_observation(nobody, nobody, robot, robot_v, 1.0, 0.5)  # no sets, no ages
    assert AGE_KEY not in without and (without["distances_m"] == DISTANCE_SENTINEL_M).all()


def test_a_sensor_that_delivers_no_frame_stops_the_robot(tmp_path):
    import gymnasium as gym

    sensor = tmp_path / "dies.toml"
    sensor.write_text("failure_time_s = 1.0\n", encoding="utf-8")
    env = gym.make("hri_env/IiwaCell-v3", cycles=1, operator="none", sensor=str(sensor))
    env.reset(seed=0)
    faults, speeds = [], []
    for _ in range(60):  # 2 s at full speed (action 2)
        _, _, _, _, info = env.step(2)
        faults.append(info["sensor_fault"])
        speeds.append(info["speed_fraction"])
    first = faults.index(True)  # info of the frame that ends at (first + 1) / 30
    # The last capture, at 29/30 s, comes in 0.067 s later; three periods on it is a fault.
    assert (first + 1) / 30 == pytest.approx(29 / 30 + 0.067 + 3 / 30, abs=1 / 30 + 1e-9)
    assert not any(faults[:first]) and all(faults[first:])
    assert speeds[first - 1] > 0.0 and speeds[-1] == 0.0  # a category-2 stop, then at rest
