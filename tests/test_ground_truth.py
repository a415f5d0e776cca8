import math

import numpy as np
import pytest

from hri_env.cell import load_cell
from hri_env.geometry import CapsuleSet
from hri_env.human.body import BodyModel
from hri_env.human.skeleton import Pose, synthesize_skeleton
from hri_env.robot.model import RobotModel
from hri_env.robot.sweep import link_sweep_radii
from hri_env.sim.ground_truth import GroundTruth
from hri_env.sim.world import BulletWorld

Q_HORIZONTAL = np.array([0.0, math.pi / 2, 0.0, 0.0, 0.0, 0.0, 0.0])
"""Arm stretched along +x at the shoulder height z = 0.34 m: joint 4 at x = 0.4 m,
joint 5 at x = 0.6075 m (link 4, radius 0.07 m, between them)."""


@pytest.fixture(scope="module")
def robot(robot_model: RobotModel) -> RobotModel:
    return robot_model


@pytest.fixture(scope="module")
def body():
    return BodyModel(1.75)


def balls(centres, radius=0.05, names=("hand", "head")):
    centres = np.asarray(centres, dtype=float).reshape(-1, 3)
    return CapsuleSet(names[: len(centres)], centres, centres.copy(), np.full(len(centres), radius))


@pytest.fixture
def truth(robot):
    return GroundTruth(robot, ("hand", "head"), ("hand", "skull_forehead"))


FAR = [0.0, 2.0, 2.0]


def test_exact_distance_to_a_ball_over_the_flange(truth):
    # Flange at z = 1.266 m, last capsule radius 0.045 m: 0.2 m between the surfaces.
    sample = truth.reset(0.0, np.zeros(7), np.zeros(7), balls([[0, 0, 1.266 + 0.045 + 0.25], FAR]))
    assert sample.min_distance_m == pytest.approx(0.2, abs=1e-12)
    assert (sample.closest_link, sample.closest_part) == ("iiwa_link_7", "hand")
    assert sample.region_distance_m["hand"] == pytest.approx(0.2, abs=1e-12)
    assert sample.region_distance_m["skull_forehead"] > 1.0
    assert sample.contacts == []
    pairs = sample.pairs
    assert pairs.distance_m.shape == (8, 2)
    np.testing.assert_allclose(pairs.robot_point_m[7, 0], [0, 0, 1.311], atol=1e-12)
    np.testing.assert_allclose(pairs.human_point_m[7, 0], [0, 0, 1.511], atol=1e-12)
    np.testing.assert_allclose(pairs.normal[7, 0], [0, 0, 1], atol=1e-12)


def test_touching_part_gives_a_contact_with_its_region_and_link(truth):
    # 0.5 mm into link 4 from +y at x = 0.5 m.
    hand = [0.5, 0.07 + 0.05 - 0.0005, 0.34]
    sample = truth.reset(0.0, Q_HORIZONTAL, np.zeros(7), balls([hand, FAR]))
    (contact,) = sample.contacts
    assert (contact.part, contact.region, contact.link) == ("hand", "hand", "iiwa_link_4")
    assert contact.penetration_m == pytest.approx(0.0005, abs=1e-12)
    np.testing.assert_allclose(contact.normal, [0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(contact.point_m, [0.5, 0.07 - 0.00025, 0.34], atol=1e-12)
    assert contact.robot_normal_speed_mps == 0.0
    assert math.isnan(contact.human_speed_mps)
    assert sample.min_distance_m == pytest.approx(-0.0005, abs=1e-12)


def test_no_contact_just_outside_the_margin(truth):
    hand = [0.5, 0.07 + 0.05 + truth.contact_margin_m + 1e-6, 0.34]
    assert truth.reset(0.0, Q_HORIZONTAL, np.zeros(7), balls([hand, FAR])).contacts == []
    hand = [0.5, 0.07 + 0.05 + truth.contact_margin_m - 1e-6, 0.34]
    (contact,) = truth.reset(0.0, Q_HORIZONTAL, np.zeros(7), balls([hand, FAR])).contacts
    assert contact.penetration_m == 0.0


def test_robot_normal_speed_is_omega_cross_r_along_the_normal(truth, robot):
    omega = 0.8
    qdot = np.array([omega, 0, 0, 0, 0, 0, 0])
    hand = [0.5, 0.12, 0.34]  # touching link 4 at (0.5, 0.07, 0.34)
    (contact,) = truth.reset(0.0, Q_HORIZONTAL, qdot, balls([hand, FAR])).contacts
    # Joint 1 turns about z through the origin: v = omega z x r = omega (-y, x, 0).
    expected_velocity = omega * np.array([-0.07, 0.5, 0.0])
    assert contact.robot_normal_speed_mps == pytest.approx(expected_velocity @ [0, 1, 0], abs=1e-12)
    assert contact.robot_normal_speed_mps == pytest.approx(0.4, abs=1e-12)
    mass = robot.effective_mass_kg(Q_HORIZONTAL, "iiwa_link_4", contact.point_m, [0, 1, 0])
    assert contact.robot_effective_mass_kg == pytest.approx(mass)
    assert 0.0 < mass < robot.moving_mass_kg


def test_human_speed_by_finite_difference(truth):
    truth.reset(0.0, Q_HORIZONTAL, np.zeros(7), balls([[0.5, 0.14, 0.34], FAR]))
    (sample,) = truth.advance(
        [0.01], [Q_HORIZONTAL], [np.zeros(7)], balls([[0.5, 0.12, 0.34], FAR])
    )
    (contact,) = sample.contacts
    # 0.02 m towards the robot in 0.01 s.
    assert contact.human_speed_mps == pytest.approx(2.0, abs=1e-9)
    assert contact.relative_speed_mps == pytest.approx(2.0, abs=1e-9)


def test_human_speed_follows_the_point_on_a_moving_capsule(robot):
    truth = GroundTruth(robot, ("forearm",), ("lower_arm",))
    radius = np.array([0.04])

    def arm(offset):
        # A forearm along x over link 4, sliding along its own axis and moving down.
        start = np.array([[0.45 + offset, 0.0, 0.34 + 0.07 + 0.04 + 0.01 - offset]])
        return CapsuleSet(("forearm",), start, start + np.array([[0.1, 0.0, 0.0]]), radius)

    truth.reset(0.0, Q_HORIZONTAL, np.zeros(7), arm(0.0))
    (sample,) = truth.advance([0.02], [Q_HORIZONTAL], [np.zeros(7)], arm(0.01))
    (contact,) = sample.contacts
    assert contact.link == "iiwa_link_4"
    # Only the 0.01 m downward motion counts along the normal (+z): 0.5 m/s.
    assert contact.human_speed_mps == pytest.approx(0.5, abs=1e-9)


def test_analytic_distances_agree_with_pybullet(robot, body):
    cell = load_cell()
    truth = GroundTruth(robot, body.names, body.regions)
    rng = np.random.default_rng(7)
    with BulletWorld.from_cell(cell, shape_tolerance_m=0.0) as world:
        for _ in range(6):
            q = rng.uniform(robot.lower_limits_rad, robot.upper_limits_rad) * 0.8
            pose = Pose(
                pelvis_xy_m=(rng.uniform(0.3, 0.9), rng.uniform(-0.4, 0.4)),
                yaw_rad=rng.uniform(-math.pi, math.pi),
                trunk_pitch_rad=rng.uniform(0.0, 0.6),
            )
            keypoints = synthesize_skeleton(pose, body.anthropometry, cell.layout.floor_z_m)
            keypoints[rng.integers(0, 18)] = np.nan  # one part or more absent
            human = body.capsules(keypoints)
            pairs = truth.reset(0.0, q, np.zeros(7), human).pairs
            world.set_robot_joint_positions(q)
            world.set_human(human)
            distance, on_robot, on_human, normal = world.robot_human_distances(robot.link_names)
            np.testing.assert_array_equal(np.isnan(distance), np.isnan(pairs.distance_m))
            np.testing.assert_allclose(distance, pairs.distance_m, atol=1e-6, equal_nan=True)
            present = ~np.isnan(distance) & (np.abs(distance) > 1e-3)
            np.testing.assert_allclose(on_robot[present], pairs.robot_point_m[present], atol=1e-6)
            np.testing.assert_allclose(on_human[present], pairs.human_point_m[present], atol=1e-6)
            np.testing.assert_allclose(normal[present], pairs.normal[present], atol=1e-6)


def test_summaries_follow_the_matrix_and_absent_parts(robot, body):
    cell = load_cell()
    truth = GroundTruth(robot, body.names, body.regions)
    pose = Pose(pelvis_xy_m=(0.75, 0.0), yaw_rad=math.pi, trunk_pitch_rad=0.3)
    keypoints = synthesize_skeleton(pose, body.anthropometry, cell.layout.floor_z_m)
    keypoints[[0, 14, 15, 16, 17]] = np.nan  # the whole head is missing
    q = np.array([0, 0.4, 0, -1.6, 0, math.pi - 2, 0])
    sample = truth.reset(0.0, q, np.zeros(7), body.capsules(keypoints))
    distance = sample.pairs.distance_m
    assert np.isnan(distance[:, body.names.index("skull")]).all()
    assert sample.region_distance_m["skull_forehead"] == math.inf
    assert sample.region_distance_m["face"] == math.inf
    assert sample.min_distance_m == np.nanmin(distance)
    for region in truth.regions:
        columns = [j for j, r in enumerate(body.regions) if r == region]
        block = distance[:, columns]
        expected = math.inf if np.isnan(block).all() else np.nanmin(block)
        assert sample.region_distance_m[region] == expected
    row, column = np.unravel_index(np.nanargmin(distance), distance.shape)
    assert (sample.closest_link, sample.closest_part) == (robot.link_names[row], body.names[column])


def test_nobody_present_is_infinitely_far(robot, body):
    truth = GroundTruth(robot, body.names, body.regions)
    human = body.capsules(np.full((18, 3), np.nan))
    sample = truth.reset(0.0, np.zeros(7), np.zeros(7), human)
    assert sample.min_distance_m == math.inf
    assert sample.closest_link is None and sample.closest_part is None
    assert set(sample.region_distance_m.values()) == {math.inf}


def test_a_contact_inside_a_frame_is_found_by_refinement(truth):
    # The hand crosses link 4 (top at z = 0.41 m) from above to below within one frame:
    # apart at both frame ends, in contact at the middle control instant only.
    times = np.arange(1, 8) * 0.005
    top = 0.34 + 0.07 + 0.05
    start, end = [0.5, 0.0, top + 0.03], [0.5, 0.0, 0.34 - 0.07 - 0.05 - 0.03]
    q = np.tile(Q_HORIZONTAL, (7, 1))

    def hand_at(t_s):
        z = start[2] + (end[2] - start[2]) * t_s / times[-1]
        return balls([[0.5, 0.0, z], FAR])

    assert truth.reset(0.0, Q_HORIZONTAL, np.zeros(7), balls([start, FAR])).contacts == []
    samples = truth.advance(times, q, np.zeros((7, 7)), balls([end, FAR]), human_at=hand_at)
    assert [s.t_s for s in samples] == pytest.approx(times.tolist())
    assert samples[-1].contacts == []
    touching = [s for s in samples if s.contacts]
    assert touching and all("iiwa_link_4" in {c.link for c in s.contacts} for s in touching)
    # The hand moves down at (0.16 + 0.14 + 0.06) m / 0.035 s; the normal points up or down.
    speed = (start[2] - end[2]) / times[-1]
    for s in touching:
        for c in s.contacts:
            assert abs(c.human_speed_mps) == pytest.approx(speed * abs(c.normal[2]), rel=1e-9)


def test_refinement_without_a_callback_interpolates(truth):
    times = np.arange(1, 8) * 0.005
    start, end = [0.5, 0.0, 0.49], [0.5, 0.0, 0.19]
    truth.reset(0.0, Q_HORIZONTAL, np.zeros(7), balls([start, FAR]))
    samples = truth.advance(
        times, np.tile(Q_HORIZONTAL, (7, 1)), np.zeros((7, 7)), balls([end, FAR])
    )
    assert len(samples) == 7
    assert any(s.contacts for s in samples)


def test_far_apart_frames_are_sampled_once(truth):
    times = np.arange(1, 8) * 0.005
    q = np.tile(Q_HORIZONTAL, (7, 1))
    q[:, 0] = np.linspace(0.0, 0.05, 7)
    truth.reset(0.0, Q_HORIZONTAL, np.zeros(7), balls([[0.5, 1.2, 0.34], FAR]))
    (sample,) = truth.advance(times, q, np.full((7, 7), 1.0), balls([[0.5, 1.1, 0.34], FAR]))
    assert sample.t_s == times[-1]


def test_fast_robot_motion_triggers_refinement(truth):
    # The hand rests 0.1 m beside link 4 at an angle of 0.414 rad about joint 1; the arm
    # swings through it from 0 to 0.8 rad within one frame and ends 0.085 m past it.
    times = np.arange(1, 8) * 0.005
    q = np.tile(Q_HORIZONTAL, (7, 1))
    q[:, 0] = np.linspace(0.0, 0.8, 7)
    qdot = np.zeros((7, 7))
    qdot[:, 0] = 0.8 / 0.03
    hand = balls([[0.5, 0.22, 0.34], FAR])
    assert truth.reset(0.0, Q_HORIZONTAL, np.zeros(7), hand).contacts == []
    samples = truth.advance(times, q, qdot, hand)
    assert len(samples) == 7 and samples[-1].contacts == []
    contacts = [c for s in samples for c in s.contacts]
    # Approaching while the arm closes in, receding once it has passed the hand's centre.
    speeds = [c.robot_normal_speed_mps for c in contacts]
    assert max(speeds) > 1.0 and min(speeds) < -1.0
    assert all(abs(c.human_speed_mps) < 1e-9 for c in contacts)


def test_sweep_radii_bound_the_capsule_motion(robot):
    radii = link_sweep_radii(robot)
    rng = np.random.default_rng(3)
    for _ in range(50):
        q = rng.uniform(robot.lower_limits_rad, robot.upper_limits_rad) * 0.9
        dq = rng.normal(size=7) * 0.02
        before, after = robot.collision_capsules(q), robot.collision_capsules(q + dq)
        moved = np.maximum(
            np.linalg.norm(after.start_m - before.start_m, axis=1),
            np.linalg.norm(after.end_m - before.end_m, axis=1),
        )
        assert (moved <= radii @ np.abs(dq) + 1e-12).all()
    # The base never moves; link 1 spins about its own axis; joint 7 spins the last link.
    assert not radii[0].any() and not radii[1].any()
    assert radii[-1, -1] == 0.0 and radii[-1, 0] > 1.0


def test_bad_input_raises_clear_errors(robot, truth):
    with pytest.raises(ValueError, match="one region per part"):
        GroundTruth(robot, ("a", "b"), ("hand",))
    with pytest.raises(ValueError, match="contact_margin_m"):
        GroundTruth(robot, ("a",), ("hand",), contact_margin_m=-1.0)
    with pytest.raises(ValueError, match="human_speed_bound_mps"):
        GroundTruth(robot, ("a",), ("hand",), human_speed_bound_mps=math.nan)
    human = balls([FAR, FAR])
    with pytest.raises(RuntimeError, match="before reset"):
        truth.advance([0.1], [np.zeros(7)], [np.zeros(7)], human)
    with pytest.raises(ValueError, match="t_s must be finite"):
        truth.reset(math.nan, np.zeros(7), np.zeros(7), human)
    with pytest.raises(ValueError, match="q must be 7 finite"):
        truth.reset(0.0, np.zeros(6), np.zeros(7), human)
    with pytest.raises(ValueError, match="human parts must be"):
        truth.reset(0.0, np.zeros(7), np.zeros(7), balls([FAR]))
    truth.reset(1.0, np.zeros(7), np.zeros(7), human)
    with pytest.raises(ValueError, match="increase strictly"):
        truth.advance([1.0], [np.zeros(7)], [np.zeros(7)], human)
    with pytest.raises(ValueError, match=r"q must be \(2, 7\)"):
        truth.advance([1.1, 1.2], [np.zeros(7)], [np.zeros(7)], human)


def test_swept_check_never_misses_a_contact_seen_at_the_control_rate(robot):
    """Against a reference that samples every control instant, over random frames."""
    rng = np.random.default_rng(11)
    swept = GroundTruth(robot, ("hand", "head"), ("hand", "skull_forehead"))
    reference = GroundTruth(robot, ("hand", "head"), ("hand", "skull_forehead"))
    q_ref = np.array([0, 0.4, 0, -1.6, 0, math.pi - 2, 0])
    hand_ref = robot.ee_position(q_ref) - np.array([0.0, 0.0, 0.1])
    missed = refined = touching = 0
    for _ in range(40):
        times = np.arange(1, 8) * (1 / 30 / 7)
        q0 = q_ref + rng.normal(size=7) * 0.1
        q1 = q0 + rng.normal(size=7) * 0.15
        q = q0 + np.outer(times / times[-1], q1 - q0)
        qdot = np.tile((q1 - q0) / times[-1], (7, 1))
        c0 = hand_ref + rng.normal(size=3) * 0.15
        velocity = rng.normal(size=3) * 2.0

        def human_at(t_s, c0=c0, velocity=velocity):
            return balls([c0 + velocity * t_s, FAR])

        swept.reset(0.0, q0, np.zeros(7), human_at(0.0))
        samples = swept.advance(times, q, qdot, human_at(times[-1]), human_at=human_at)
        refined += len(samples) > 1
        reference.reset(0.0, q0, np.zeros(7), human_at(0.0))
        for k, t_s in enumerate(times):
            (truth,) = reference.advance([t_s], [q[k]], [qdot[k]], human_at(t_s))
            touching += bool(truth.contacts)
            if truth.contacts and not any(s.t_s == t_s and s.contacts for s in samples):
                missed += 1
    assert touching > 0 and missed == 0
    assert 0 < refined < 40


def test_samples_carry_their_joint_state(robot, body):
    truth = GroundTruth(robot, body.names, body.regions)
    human = body.capsules(np.full((18, 3), np.nan))
    first = truth.reset(0.0, np.zeros(7), np.zeros(7), human, state="s0")
    times = [0.005, 0.01]
    samples = truth.advance(times, np.zeros((2, 7)), np.zeros((2, 7)), human, states=["a", "b"])
    assert first.state == "s0" and [s.state for s in samples] == ["b"]  # nobody: no refinement


def test_part_human_speeds_by_finite_difference(truth):
    truth.reset(0.0, Q_HORIZONTAL, np.zeros(7), balls([[0.5, 0.5, 0.34], [0.5, 0.0, 1.0]]))
    moved = balls([[0.5, 0.45, 0.34], [0.5, 0.0, 1.0]])
    (sample,) = truth.advance([0.1], [Q_HORIZONTAL], [np.zeros(7)], moved)
    # The hand moves 0.05 m towards link 4 (normal +y) in 0.1 s; the head stays put.
    np.testing.assert_allclose(sample.part_human_speed_mps, [0.5, 0.0], atol=1e-9)
    np.testing.assert_array_equal(sample.part_robot_normal_speed_mps, [0.0, 0.0])


def test_nobody_present_skips_the_geometry_and_never_refines(robot, body):
    truth = GroundTruth(robot, body.names, body.regions)
    nobody = body.capsules(np.full((18, 3), np.nan))
    truth.reset(0.0, np.zeros(7), np.zeros(7), nobody)
    times = np.arange(1, 8) * 0.005
    q = np.tile(Q_HORIZONTAL, (7, 1))
    q[:, 0] = np.linspace(0.0, 0.8, 7)  # fast motion: would refine with a person near
    (sample,) = truth.advance(times, q, np.full((7, 7), 1.0), nobody)
    assert sample.min_distance_m == math.inf and sample.contacts == []
    assert np.isnan(sample.pairs.distance_m).all() and np.isnan(sample.pairs.normal).all()
    assert not sample.pairs.distance_m.flags.writeable  # shared between samples
    assert np.isnan(sample.part_robot_velocity_mps).all()
    assert set(sample.region_distance_m.values()) == {math.inf}


def test_pair_distances_of_many_cells_are_each_cells_alone(robot):
    """One kernel call for every cell: each entry's arrays equal its own call, as bytes."""
    from hri_env.sim.ground_truth import pair_distances_many

    rng = np.random.default_rng(3)
    robots, humans = [], []
    for cell in range(7):
        robots.append(robot.collision_capsules(rng.uniform(-2.0, 2.0, 7)))
        centres = rng.uniform(-1.0, 1.0, (2, 3)) + np.array([0.3, 0.0, 0.6])
        if cell in (2, 5):
            centres[:] = np.nan  # nobody in these cells
        elif cell == 3:
            centres[1] = np.nan  # the head absent
        humans.append(balls(centres))
    for chosen in ([0, 1, 2, 3, 4, 5, 6], [2, 3], [5], [4]):
        together = pair_distances_many([robots[i] for i in chosen], [humans[i] for i in chosen])
        for i, pairs in zip(chosen, together, strict=True):
            (alone,) = pair_distances_many([robots[i]], [humans[i]])
            assert pairs.links == alone.links and pairs.parts == alone.parts
            for field in ("distance_m", "robot_point_m", "human_point_m", "normal"):
                assert getattr(pairs, field).tobytes() == getattr(alone, field).tobytes(), field
            assert np.isnan(pairs.distance_m).all() == (i in (2, 5))


def test_the_compiled_closest_parts_follow_numpys_argmins():
    """Ties, signed zeros, absent parts (NaN columns), nobody present: numpy's choices."""
    from hri_env.sim.ground_truth_kernel import closest_parts

    rng = np.random.default_rng(8)
    cells, links, parts = 400, 8, 17
    distance = rng.choice([0.0, -0.0, 0.1, 0.2, -0.05, 1.0], size=(cells, links, parts))
    absent = rng.random((cells, parts)) < 0.2
    absent[::7] = True  # nobody in every seventh cell
    distance[np.broadcast_to(absent[:, None, :], distance.shape)] = np.nan
    rows = np.empty((cells, parts), dtype=np.intp)
    part_distance = np.empty((cells, parts))
    column = np.empty(cells, dtype=np.intp)
    complete = np.empty(cells, dtype=bool)
    closest_parts(distance, rows, part_distance, column, complete)
    for n in range(cells):
        d = distance[n]
        expected_rows = np.where(np.isnan(d), np.inf, d).argmin(axis=0)
        chosen = d[expected_rows, np.arange(parts)]
        present = ~np.isnan(chosen)
        best = int(np.where(present, chosen, np.inf).argmin())
        assert rows[n].tolist() == expected_rows.tolist()
        assert part_distance[n].tobytes() == chosen.tobytes()
        assert column[n] == (best if present[best] else -1)
        assert complete[n] == (not np.isnan(d).any())
