"""Anthropometry, the kinematic skeleton and the body-part capsules."""

import math

import numpy as np
import pytest

from hri_env.human.anthropometry import PART_MASS_FRACTION, Anthropometry
from hri_env.human.body import (
    KEYPOINT_PARTS,
    PART_INDEX,
    PART_NAMES,
    PART_REGIONS,
    BodyModel,
    grasp_points,
    present_parts,
)
from hri_env.human.skeleton import (
    ARM_SLICE,
    POSE_SIZE,
    ArmPose,
    Pose,
    solve_arm,
    synthesize_skeleton,
)
from hri_env.keypoints import COCO18_INDEX as K

ISO_REGIONS = {
    "skull_forehead",
    "face",
    "neck",
    "back_shoulders",
    "chest",
    "abdomen",
    "pelvis",
    "upper_arm",
    "lower_arm",
    "hand",
    "thigh",
    "lower_leg",
}

ATOL_M = 1e-12
"""Coordinates by hand vs computed: a zero component may come out as ~1e-18."""


def _random_poses(rng: np.random.Generator, n: int) -> np.ndarray:
    poses = np.zeros((n, POSE_SIZE))
    poses[:, :2] = rng.uniform(-2, 2, size=(n, 2))
    poses[:, 2:15] = rng.uniform(-math.pi, math.pi, size=(n, 13))
    poses[:, 15] = rng.uniform(0.0, 0.3, n)
    poses[:, 16] = rng.uniform(-0.3, 0.3, n)
    return poses


def _dist(kp: np.ndarray, a: str, b: str) -> np.ndarray:
    return np.linalg.norm(kp[..., K[a], :] - kp[..., K[b], :], axis=-1)


def _point_segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    t = 0.0 if ab @ ab == 0 else float(np.clip((p - a) @ ab / (ab @ ab), 0, 1))
    return float(np.linalg.norm(p - (a + t * ab)))


@pytest.mark.parametrize("height_m", [1.55, 1.75, 1.95])
def test_standing_skeleton_matches_the_facts_fractions(height_m):
    body = Anthropometry(height_m)
    floor = -0.75
    kp = synthesize_skeleton(
        Pose(pelvis_xy_m=(2.0, 0.3), yaw_rad=1.0, foot_spread_m=0.0), body, floor
    )
    h = height_m
    for side in ("r", "l"):
        assert _dist(kp, f"{side}_shoulder", f"{side}_elbow") == pytest.approx(0.186 * h)
        assert _dist(kp, f"{side}_elbow", f"{side}_wrist") == pytest.approx(0.146 * h)
        assert kp[K[f"{side}_hip"], 2] - floor == pytest.approx(0.530 * h)
        assert kp[K[f"{side}_knee"], 2] - floor == pytest.approx(0.285 * h)
        assert kp[K[f"{side}_shoulder"], 2] - floor == pytest.approx(0.818 * h)
    assert _dist(kp, "r_shoulder", "l_shoulder") == pytest.approx(0.259 * h)
    assert _dist(kp, "r_hip", "l_hip") == pytest.approx(0.191 * h)
    assert kp[K["neck"], 2] - floor == pytest.approx(0.818 * h)
    # The head keypoints lie between shoulder height and the top of the head.
    head = kp[[K[n] for n in ("nose", "r_eye", "l_eye", "r_ear", "l_ear")], 2] - floor
    assert (head > 0.87 * h).all() and (head < h).all()


def test_segment_lengths_hold_in_any_pose():
    rng = np.random.default_rng(3)
    body = Anthropometry(1.8)
    kp = synthesize_skeleton(_random_poses(rng, 200), body)
    np.testing.assert_allclose(_dist(kp, "r_shoulder", "r_elbow"), body.upper_arm_m)
    np.testing.assert_allclose(_dist(kp, "l_elbow", "l_wrist"), body.forearm_m)
    np.testing.assert_allclose(_dist(kp, "r_shoulder", "l_shoulder"), body.shoulder_width_m)
    np.testing.assert_allclose(_dist(kp, "r_hip", "l_hip"), body.hip_width_m)
    leg = _dist(kp, "r_hip", "r_knee") + _dist(kp, "r_knee", "r_ankle")
    np.testing.assert_allclose(leg, body.thigh_m + body.shank_m)
    # The ankles stand on the floor.
    np.testing.assert_allclose(kp[:, [K["r_ankle"], K["l_ankle"]], 2], body.ankle_height_m)


def test_batched_skeleton_equals_single_poses_bit_for_bit():
    rng = np.random.default_rng(4)
    body = Anthropometry(1.65)
    poses = _random_poses(rng, 20).reshape(4, 5, POSE_SIZE)
    batch = synthesize_skeleton(poses, body, -0.75)
    assert batch.shape == (4, 5, 18, 3)
    single = np.array([[synthesize_skeleton(p, body, -0.75) for p in row] for row in poses])
    assert np.array_equal(batch, single)


def test_facing_and_sides():
    # Facing -x (toward the robot): right is +y, the nose is ahead of the neck.
    kp = synthesize_skeleton(Pose(yaw_rad=math.pi), Anthropometry(1.75))
    assert kp[K["r_shoulder"], 1] > kp[K["neck"], 1] > kp[K["l_shoulder"], 1]
    assert kp[K["r_eye"], 1] > 0 > kp[K["l_eye"], 1]
    assert kp[K["nose"], 0] < kp[K["neck"], 0]
    # Leaning forward moves the neck forward (-x) and down by the trunk length.
    body = Anthropometry(1.75)
    lean = synthesize_skeleton(Pose(yaw_rad=math.pi, trunk_pitch_rad=0.5), body)
    hip_mid = 0.5 * (lean[K["r_hip"]] + lean[K["l_hip"]])
    assert lean[K["neck"], 0] - hip_mid[0] == pytest.approx(-body.trunk_m * math.sin(0.5))
    assert lean[K["neck"], 2] - hip_mid[2] == pytest.approx(body.trunk_m * math.cos(0.5))


def test_head_keypoints_are_rigid_and_symmetric():
    body = Anthropometry(1.75)
    rng = np.random.default_rng(5)
    kp = synthesize_skeleton(_random_poses(rng, 50), body)
    # Symmetric about the head's mid-sagittal plane: eyes and ears pair up around the nose.
    np.testing.assert_allclose(_dist(kp, "nose", "r_eye"), _dist(kp, "nose", "l_eye"))
    np.testing.assert_allclose(_dist(kp, "nose", "r_ear"), _dist(kp, "nose", "l_ear"))
    np.testing.assert_allclose(_dist(kp, "r_ear", "l_ear"), 2 * 0.044 * 1.75)
    np.testing.assert_allclose(_dist(kp, "r_eye", "l_eye"), 2 * 0.018 * 1.75)
    # Rigid: the same distances in every pose.
    assert np.ptp(_dist(kp, "nose", "r_ear")) < 1e-12
    # The nose is in front of the ears: farther from the ear midpoint than the ear half-width.
    ears = 0.5 * (kp[:, K["r_ear"]] + kp[:, K["l_ear"]])
    assert (np.linalg.norm(kp[:, K["nose"]] - ears, axis=1) > 0.09).all()


def test_pose_validation():
    with pytest.raises(ValueError, match="finite"):
        Pose(yaw_rad=math.nan)
    with pytest.raises(ValueError, match="17 values"):
        synthesize_skeleton(np.zeros(5), Anthropometry(1.75))
    with pytest.raises(ValueError, match="height_m must be within"):
        Anthropometry(0.5)
    with pytest.raises(ValueError, match="mass_kg"):
        Anthropometry(1.7, mass_kg=-3.0)


@pytest.mark.parametrize("side", ["right", "left"])
def test_arm_ik_puts_the_grasp_point_on_the_target(side):
    body = Anthropometry(1.7)
    pose = Pose(pelvis_xy_m=(1.45, 0.0), yaw_rad=math.pi, trunk_pitch_rad=0.8).as_vector()
    target = np.array([0.8, 0.25 if side == "right" else -0.25, 0.1])
    solution = solve_arm(pose, side, target, body, -0.75)
    assert solution.reached
    pose[ARM_SLICE[side]] = solution.angles
    hands = grasp_points(synthesize_skeleton(pose, body, -0.75), body)
    np.testing.assert_allclose(hands[0 if side == "right" else 1], target, atol=1e-9)
    # Out of reach: the arm stretches toward the target.
    far = np.array([-1.0, 0.0, 0.1])
    stretched = solve_arm(pose, side, far, body, -0.75)
    assert not stretched.reached


def test_body_parts_and_regions():
    model = BodyModel(1.75)
    assert len(PART_NAMES) == len(PART_REGIONS) == len(model.radius_m) == len(model.mass_kg)
    assert set(PART_REGIONS) == ISO_REGIONS
    assert dict(zip(PART_NAMES, PART_REGIONS, strict=True))["skull"] == "skull_forehead"
    assert dict(zip(PART_NAMES, PART_REGIONS, strict=True))["l_forearm"] == "lower_arm"
    # The hands are the last two parts (the capsule builder relies on it).
    assert PART_NAMES[-2:] == ("r_hand", "l_hand")
    capsules = model.capsules(synthesize_skeleton(Pose(), model.anthropometry))
    assert capsules.names == PART_NAMES
    assert present_parts(capsules).all()


def test_masses_sum_to_body_mass_and_radii_scale_with_height():
    assert sum(PART_MASS_FRACTION.values()) + sum(
        PART_MASS_FRACTION[k] for k in ("upper_arm", "forearm", "hand", "thigh", "lower_leg")
    ) == pytest.approx(1.0)
    model = BodyModel(1.8, mass_kg=80.0)
    assert model.mass_kg.sum() == pytest.approx(80.0)
    assert model.mass_kg[PART_INDEX["r_thigh"]] == pytest.approx(8.0)
    assert BodyModel(1.75).mass_kg.sum() == pytest.approx(24.5 * 1.75**2)
    np.testing.assert_allclose(BodyModel(1.96).radius_m, BodyModel(1.75).radius_m * 1.96 / 1.75)
    assert BodyModel(1.75).radius_m[PART_INDEX["skull"]] == pytest.approx(0.10)
    assert BodyModel(1.75).radius_m[PART_INDEX["chest"]] == pytest.approx(0.15)


def test_capsule_end_points_by_hand():
    model = BodyModel(1.75)
    body = model.anthropometry
    kp = synthesize_skeleton(Pose(trunk_pitch_rad=0.3, right_arm=ArmPose(1.0, 0.2, 0.6, 0.1)), body)
    c = model.capsules(kp)
    hip_mid = 0.5 * (kp[K["r_hip"]] + kp[K["l_hip"]])
    neck = kp[K["neck"]]
    i = PART_INDEX
    np.testing.assert_allclose(c.start_m[i["chest"]], neck + 0.30 * (hip_mid - neck), atol=ATOL_M)
    np.testing.assert_allclose(c.end_m[i["abdomen"]], neck + 0.85 * (hip_mid - neck), atol=ATOL_M)
    ears = 0.5 * (kp[K["r_ear"]] + kp[K["l_ear"]])
    np.testing.assert_allclose(c.start_m[i["skull"]], ears, atol=ATOL_M)
    np.testing.assert_allclose(c.end_m[i["neck"]], neck + 0.5 * (ears - neck), atol=ATOL_M)
    np.testing.assert_allclose(c.start_m[i["r_upper_arm"]], kp[K["r_shoulder"]], atol=ATOL_M)
    np.testing.assert_allclose(c.end_m[i["r_forearm"]], kp[K["r_wrist"]], atol=ATOL_M)
    # The pelvis capsule's surface spans the hips exactly.
    pelvis_span = np.linalg.norm(c.end_m[i["pelvis"]] - c.start_m[i["pelvis"]])
    assert pelvis_span + 2 * c.radius_m[i["pelvis"]] == pytest.approx(body.hip_width_m)
    # The fingertips (hand length beyond the wrist along the forearm) touch the surface.
    wrist, elbow = kp[K["r_wrist"]], kp[K["r_elbow"]]
    u = (wrist - elbow) / np.linalg.norm(wrist - elbow)
    tip = c.end_m[i["r_hand"]] + c.radius_m[i["r_hand"]] * u
    np.testing.assert_allclose(tip, wrist + body.hand_m * u, atol=ATOL_M)
    np.testing.assert_allclose(
        grasp_points(kp, body)[0], wrist + 0.5 * body.hand_m * u, atol=ATOL_M
    )


def test_keypoints_lie_in_their_own_parts():
    model = BodyModel(1.75)
    rng = np.random.default_rng(6)
    for pose in _random_poses(rng, 10):
        kp = synthesize_skeleton(pose, model.anthropometry)
        c = model.capsules(kp)
        for k, parts in enumerate(KEYPOINT_PARTS):
            assert parts, f"keypoint {k} belongs to no part"
            for j in parts:
                d = _point_segment_distance(kp[k], c.start_m[j], c.end_m[j])
                assert d <= c.radius_m[j] + 0.02, (k, PART_NAMES[j], d)


def test_missing_keypoints_remove_their_parts():
    model = BodyModel(1.75)
    kp = synthesize_skeleton(Pose(), model.anthropometry)
    full = model.capsules(kp)
    i = PART_INDEX

    no_elbow = kp.copy()
    no_elbow[K["l_elbow"]] = np.nan
    c = model.capsules(no_elbow)
    present = present_parts(c)
    assert not present[i["l_upper_arm"]] and not present[i["l_forearm"]]
    assert np.isnan(c.start_m[i["l_forearm"]]).all() and np.isnan(c.end_m[i["l_forearm"]]).all()
    # Without the elbow the hand is a sphere at the wrist.
    np.testing.assert_allclose(c.start_m[i["l_hand"]], kp[K["l_wrist"]])
    np.testing.assert_allclose(c.end_m[i["l_hand"]], kp[K["l_wrist"]])
    # Everything else is unchanged.
    others = [
        j
        for j in range(len(PART_NAMES))
        if j not in (i["l_upper_arm"], i["l_forearm"], i["l_hand"])
    ]
    np.testing.assert_array_equal(c.start_m[others], full.start_m[others])
    np.testing.assert_array_equal(c.end_m[others], full.end_m[others])

    no_ear = kp.copy()
    no_ear[K["r_ear"]] = np.nan
    c = model.capsules(no_ear)
    head = [K[n] for n in ("nose", "r_eye", "l_eye", "l_ear")]
    np.testing.assert_allclose(c.start_m[i["skull"]], kp[head].mean(axis=0))
    assert present_parts(c)[[i["skull"], i["face"], i["neck"]]].all()

    no_head = kp.copy()
    no_head[[K[n] for n in ("nose", "r_eye", "l_eye", "r_ear", "l_ear")]] = np.nan
    c = model.capsules(no_head)
    assert not present_parts(c)[[i["skull"], i["face"]]].any()
    np.testing.assert_allclose(c.end_m[i["neck"]], kp[K["neck"]])

    nobody = model.capsules(np.full((18, 3), np.nan))
    assert not present_parts(nobody).any()
    assert model.capsules(np.full((18, 3), np.nan)) is nobody  # one shared, read-only set
    with pytest.raises(ValueError, match="read-only"):
        nobody.start_m[0] = 0.0
    assert np.isnan(nobody.start_m).all() and np.isnan(nobody.end_m).all()


def test_capsules_reject_bad_shapes():
    with pytest.raises(ValueError, match=r"shape \(18, 3\)"):
        BodyModel(1.75).capsules(np.zeros((12, 3)))
