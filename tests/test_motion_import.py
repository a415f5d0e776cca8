"""BVH import: rotation conventions, reading hand-made files, retargeting, placement, checks."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from hri_env.cli import main
from hri_env.human import Anthropometry
from hri_env.human.motion_import import (
    SYNTHESIZED,
    SYNTHESIZED_MASK,
    ImplausibleMotionError,
    Placement,
    euler_matrices,
    heading_rad,
    import_clip,
    mirror_keypoints,
    place,
    plausibility,
    read_clip,
    retarget,
)
from hri_env.keypoints import COCO18, COCO18_INDEX

IDX = COCO18_INDEX
ASSETS = Path(__file__).resolve().parents[1] / "assets" / "motions"
SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "motions"

# A right-handed person in a BVH y-up frame facing +z: left is +x. Millimetres.
# Upper arms hang, forearms point forward (elbows bent 90 degrees).
OFFSETS = {
    "hip": (0, 0, 0),
    "torso": (0, 0, 0),
    "neck": (0, 300, 0),
    "head": (0, 250, 0),
    "left_collar": (0, 300, 0),
    "left_upper_arm": (150, 0, 0),
    "left_forearm": (0, -300, 0),
    "left_hand": (0, 0, 250),
    "right_collar": (0, 300, 0),
    "right_upper_arm": (-150, 0, 0),
    "right_forearm": (0, -300, 0),
    "right_hand": (0, 0, 250),
}
CHAIN = {
    "torso": "hip",
    "neck": "torso",
    "head": "neck",
    "left_collar": "torso",
    "left_upper_arm": "left_collar",
    "left_forearm": "left_upper_arm",
    "left_hand": "left_forearm",
    "right_collar": "torso",
    "right_upper_arm": "right_collar",
    "right_forearm": "right_upper_arm",
    "right_hand": "right_forearm",
}
JOINTS = list(OFFSETS)


def write_bvh(path, frames, offsets=OFFSETS, frame_time=0.01):
    """A BVH file of the clips' skeleton; frames: (root xyz mm, {joint: 3 angles}) pairs."""
    lines = ["HIERARCHY"]

    def block(name, depth):
        pad = "  " * depth
        kind = "ROOT" if name == "hip" else "JOINT"
        lines.append(f"{pad}{kind} {name}")
        lines.append(pad + "{")
        lines.append(pad + "  OFFSET " + " ".join(str(float(v)) for v in offsets[name]))
        if name == "hip":
            lines.append(
                pad + "  CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation"
            )
        else:
            lines.append(pad + "  CHANNELS 3 Zrotation Xrotation Yrotation")
        children = [c for c, p in CHAIN.items() if p == name]
        for child in children:
            block(child, depth + 1)
        if not children:
            lines.append(pad + "  End Site")
            lines.append(pad + "  {")
            lines.append(pad + "    OFFSET 0.0 0.0 0.0")
            lines.append(pad + "  }")
        lines.append(pad + "}")

    block("hip", 0)
    lines += ["MOTION", f"Frames: {len(frames)}", f"Frame Time: {frame_time}"]
    for root, angles in frames:
        values = list(root)
        for name in JOINTS:
            values += list(angles.get(name, (0.0, 0.0, 0.0)))
        lines.append(" ".join(str(float(v)) for v in values))
    Path(path).write_text("\n".join(lines) + "\n")
    return path


def still(n=3, root=(0.0, 1000.0, 0.0)):
    return [(root, {}) for _ in range(n)]


def test_euler_conventions_against_hand_rotations():
    x = np.array([1.0, 0.0, 0.0])
    angles = np.array([[90.0, 90.0, 0.0]])
    # extrinsic z then x: x -> y (about z) -> z (about x)
    np.testing.assert_allclose(
        euler_matrices(angles, "ZXY", "zxy-extrinsic")[0] @ x, [0, 0, 1], atol=1e-12
    )
    # intrinsic Z X Y: Rz Rx x = Rz x = y
    np.testing.assert_allclose(
        euler_matrices(angles, "ZXY", "channels")[0] @ x, [0, 1, 0], atol=1e-12
    )
    # the root's header axes do not matter for zxy-extrinsic, they do for channels
    yaw = np.array([[0.0, 0.0, 90.0]])
    np.testing.assert_allclose(
        euler_matrices(yaw, "ZYX", "zxy-extrinsic")[0] @ x, [0, 0, -1], atol=1e-12
    )
    np.testing.assert_allclose(euler_matrices(yaw, "ZYX", "channels")[0] @ x, [1, 0, 0], atol=1e-12)
    with pytest.raises(ValueError, match="unknown rotation convention"):
        euler_matrices(angles, "ZXY", "quaternion")


def test_reads_a_hand_made_file_in_metres_z_up(tmp_path):
    path = write_bvh(tmp_path / "a.bvh", [((0, 1000, 0), {}), ((100, 1000, 200), {})])
    clip = read_clip(path, repair=False)  # a 22 m/s step: the repair would refuse it
    assert clip.frames == 2 and clip.frame_time_s == pytest.approx(0.01)
    assert not clip.mirrored
    # BVH (x, y, z) -> cell (z, x, y); mm -> m
    np.testing.assert_allclose(clip.positions_m["pelvis"][1], [0.2, 0.1, 1.0])
    np.testing.assert_allclose(clip.positions_m["l_shoulder"][0], [0.0, 0.15, 1.3])
    np.testing.assert_allclose(clip.positions_m["r_wrist"][0], [0.25, -0.15, 1.0])
    lengths = clip.segment_lengths_m()
    assert lengths == pytest.approx({"shoulder_width": 0.3, "upper_arm": 0.3, "forearm": 0.25})
    assert clip.stature_m == pytest.approx(0.55 / (0.186 + 0.146))


def test_root_yaw_turns_the_whole_body(tmp_path):
    # zxy-extrinsic values (z, x, y): 90 deg about the BVH vertical y
    path = write_bvh(tmp_path / "a.bvh", [((0, 1000, 0), {"hip": (0, 0, 90)})] * 2)
    p = read_clip(path).positions_m
    # facing cell +y after a left turn: the left shoulder is at -x, the hands at +y
    np.testing.assert_allclose(p["l_shoulder"][0], [-0.15, 0.0, 1.3], atol=1e-12)
    np.testing.assert_allclose(p["l_wrist"][0], [-0.15, 0.25, 1.0], atol=1e-12)


def test_a_mirrored_file_is_detected_and_mirrored_back(tmp_path):
    mirrored = {name: (-x, y, z) for name, (x, y, z) in OFFSETS.items()}
    plain = read_clip(write_bvh(tmp_path / "a.bvh", still()))
    flipped = read_clip(write_bvh(tmp_path / "b.bvh", still(), offsets=mirrored))
    assert flipped.mirrored and not plain.mirrored
    for role, p in plain.positions_m.items():
        np.testing.assert_allclose(flipped.positions_m[role], p, atol=1e-12)
    forced = read_clip(tmp_path / "a.bvh", mirror=True)
    np.testing.assert_allclose(forced.positions_m["l_shoulder"][0], [0.0, -0.15, 1.3])


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("HIERARCHY\nROOT hip\n{\n OFFSET 0 0\n", "not a readable BVH"),
        ("nothing here\n", "not a readable BVH|needs at least 2 frames"),
    ],
)
def test_bad_files_get_clear_errors(tmp_path, text, message):
    path = tmp_path / "bad.bvh"
    path.write_text(text)
    with pytest.raises(ValueError, match=message):
        read_clip(path)


def test_missing_file_joint_and_non_finite_values(tmp_path):
    with pytest.raises(ValueError, match="file not found"):
        read_clip(tmp_path / "none.bvh")
    path = write_bvh(tmp_path / "a.bvh", still())
    with pytest.raises(ValueError, match="joints wrist not in the skeleton"):
        read_clip(path, joints={"pelvis": "hip", "head": "wrist"})
    nan = write_bvh(tmp_path / "nan.bvh", [((0, float("nan"), 0), {})] * 2)
    with pytest.raises(ValueError, match="non-finite"):
        read_clip(nan)
    with pytest.raises(ValueError, match="unit"):
        read_clip(path, unit="inch")


def test_retarget_uses_the_body_model_lengths(tmp_path):
    clip = read_clip(write_bvh(tmp_path / "a.bvh", still()))
    body = Anthropometry(1.8)
    kp = retarget(clip, 1.8)
    assert kp.shape == (3, 18, 3)

    def dist(a, b):
        return np.linalg.norm(kp[0, IDX[a]] - kp[0, IDX[b]])

    assert dist("r_shoulder", "l_shoulder") == pytest.approx(body.shoulder_width_m)
    assert dist("r_shoulder", "r_elbow") == pytest.approx(body.upper_arm_m)
    assert dist("l_elbow", "l_wrist") == pytest.approx(body.forearm_m)
    assert dist("r_hip", "l_hip") == pytest.approx(body.hip_width_m)
    # upright: neck straight above the hip midpoint, standing legs, feet on the floor
    hip_mid = 0.5 * (kp[0, IDX["r_hip"]] + kp[0, IDX["l_hip"]])
    np.testing.assert_allclose(kp[0, IDX["neck"]] - hip_mid, [0, 0, body.trunk_m], atol=1e-12)
    assert hip_mid[2] == pytest.approx(body.hip_height_m, abs=1e-3)  # feet 5 cm apart
    assert kp[0, IDX["r_ankle"], 2] == pytest.approx(body.ankle_height_m)
    # the forearms point forward (+x), the face looks forward
    np.testing.assert_allclose(
        kp[0, IDX["r_wrist"]] - kp[0, IDX["r_elbow"]], [body.forearm_m, 0, 0], atol=1e-12
    )
    assert kp[0, IDX["nose"], 0] > kp[0, IDX["r_ear"], 0]
    assert kp[0, IDX["l_eye"], 1] > kp[0, IDX["r_eye"], 1]
    assert set(np.array(COCO18)[SYNTHESIZED_MASK]) == set(SYNTHESIZED)


def test_a_lower_pelvis_bends_the_knees_forward(tmp_path):
    frames = [((0, 1000, 0), {}), ((0, 1000, 0), {}), ((0, 1000, 0), {}), ((0, 900, 0), {})]
    clip = read_clip(write_bvh(tmp_path / "a.bvh", frames, frame_time=0.1))  # 1 m/s
    body = Anthropometry(1.75)
    kp = retarget(clip, 1.75)
    scale = 1.75 / clip.stature_m
    drop = kp[0, IDX["r_hip"], 2] - kp[3, IDX["r_hip"], 2]
    assert drop == pytest.approx(0.1 * scale)
    for f in (0, 3):
        assert np.linalg.norm(kp[f, IDX["r_hip"]] - kp[f, IDX["r_knee"]]) == pytest.approx(
            body.thigh_m
        )
        assert np.linalg.norm(kp[f, IDX["r_knee"]] - kp[f, IDX["r_ankle"]]) == pytest.approx(
            body.shank_m
        )
    assert kp[3, IDX["r_knee"], 0] > kp[3, IDX["r_hip"], 0] + 0.05  # knees ahead
    assert kp[3, IDX["r_ankle"], 2] == pytest.approx(body.ankle_height_m)


@pytest.mark.parametrize(
    ("side", "facing"), [("+x", math.pi), ("-y", math.pi / 2), ("+y", -math.pi / 2)]
)
def test_place_faces_the_table_from_the_side(tmp_path, side, facing):
    frames = [((x, 1000, 0), {"hip": (0, 0, 30)}) for x in (0, 100, 200, 300)]
    clip = read_clip(write_bvh(tmp_path / "a.bvh", frames, frame_time=0.1))  # 1 m/s
    kp = retarget(clip, 1.7)
    placement = Placement(
        side=side, edge_m=1.3 if side == "+x" else (0.6 if side == "+y" else -0.6), floor_z_m=-0.75
    )
    placed = place(kp, 1.7, placement)
    assert math.cos(heading_rad(placed) - facing) == pytest.approx(1.0)
    pelvis = 0.5 * (placed[:, IDX["r_hip"]] + placed[:, IDX["l_hip"]])
    standoff = Anthropometry(1.7).radius_m("chest") + 0.02
    axis = 0 if side[1] == "x" else 1
    sign = 1 if side[0] == "+" else -1
    assert (sign * pelvis[:, axis]).min() == pytest.approx(sign * placement.edge_m + standoff)
    assert np.median(pelvis[:, 1 - axis]) == pytest.approx(0.0, abs=1e-12)
    assert placed[:, IDX["l_ankle"], 2] == pytest.approx(-0.75 + Anthropometry(1.7).ankle_height_m)
    shifted = place(
        kp,
        1.7,
        Placement(side=side, edge_m=placement.edge_m, offset_xy_m=(0.1, -0.2), floor_z_m=-0.75),
    )
    np.testing.assert_allclose(
        shifted[..., :2] - placed[..., :2],
        np.broadcast_to([0.1, -0.2], placed[..., :2].shape),
        atol=1e-12,
    )
    with pytest.raises(ValueError, match="side"):
        Placement(side="x")


def test_mirror_swaps_sides(tmp_path):
    kp = retarget(read_clip(write_bvh(tmp_path / "a.bvh", still())), 1.7)
    m = mirror_keypoints(kp)
    np.testing.assert_allclose(m[:, IDX["l_wrist"]], kp[:, IDX["r_wrist"]] * [1, -1, 1])
    np.testing.assert_allclose(mirror_keypoints(m), kp)


def test_plausibility_flags_fast_hands(tmp_path):
    clip = read_clip(write_bvh(tmp_path / "a.bvh", still()))
    rec = import_clip(clip, 1.75, Placement())
    checks = {c.name: c for c in plausibility(rec.t_s, rec.keypoints_m, 1.75, -0.75)}
    assert all(c.ok for c in checks.values())
    assert checks["shoulder width"].value == pytest.approx(Anthropometry(1.75).shoulder_width_m)
    kp = rec.keypoints_m.copy()
    kp[1, IDX["r_wrist"], 0] += 0.1  # 10 cm in 10 ms: 10 m/s
    checks = {c.name: c for c in plausibility(rec.t_s, kp, 1.75, -0.75)}
    assert not checks["hand speed, maximum"].ok
    assert checks["hand speed, maximum"].value == pytest.approx(10.0)


REFUSED = {
    # clip: (point, time span, fastest step) of the first run it cannot repair
    "PickPlaceCloseHuman/1.bvh": ("r_wrist", "4.11-4.15 s", "5.7 m/s"),
    "PickPlaceCloseHuman/2.bvh": ("r_elbow", "12.23-12.32 s", "12.1 m/s"),
    "PickPlaceCloseHuman/5.bvh": ("r_wrist", "3.52-3.61 s", "5.2 m/s"),
    "PickPlaceCloseHuman/6.bvh": ("r_wrist", "3.89-3.99 s", "5.1 m/s"),
}
"""The clips of ``shared/motions`` with an arm faster than 4 m/s for 0.05-0.3 s in a
smooth sweep (no jump away and back): motion, not a glitch, so refused."""


def _name(path):
    return f"{path.parent.name}/{path.name}"


def _real_clips():
    clips = sorted(ASSETS.rglob("*.bvh"))
    for folder in sorted(SHARED.glob("*")) if SHARED.is_dir() else ():
        clips += [c for c in sorted(folder.glob("*.bvh")) if _name(c) not in REFUSED][:2]
    return clips


@pytest.mark.skipif(not SHARED.is_dir(), reason="needs ../shared/motions")
def test_shared_clips_are_clean_or_refused_by_name():
    paths = sorted(SHARED.rglob("*.bvh"))
    assert len(paths) == 21
    refused = {}
    for path in paths:
        try:
            clip = read_clip(path)
        except ImplausibleMotionError as exc:
            refused[_name(path)] = str(exc)
            continue
        assert clip.repair.frames_repaired == 0, _name(path)  # no glitch anywhere
        assert clip.repair.max_speed_after_mps <= 3.3
    assert set(refused) == set(REFUSED)
    for name, (point, span, speed) in REFUSED.items():
        message = refused[name]
        assert message.startswith(str(SHARED / name) + ": implausible motion, cannot repair")
        assert f"{point} at {span} reaches {speed}" in message


@pytest.mark.parametrize("path", _real_clips(), ids=_name)
@pytest.mark.parametrize("height_m", [1.6, 1.9])
def test_real_clips_import_plausibly(path, height_m):
    """No clip-specific tuning: every clip, any stature, the same checks."""
    clip = read_clip(path)
    assert not clip.mirrored  # the elbows say the labels are right-handed
    assert 1.5 < clip.stature_m < 1.9
    rec = import_clip(clip, height_m, Placement())
    checks = plausibility(rec.t_s, rec.keypoints_m, height_m, -0.75)
    by_name = {c.name: c for c in checks}
    for name in ("shoulder width", "upper arm (right)", "forearm (left)", "standing eye height"):
        assert by_name[name].ok, by_name[name]
    assert by_name["hand speed, 99th percentile"].value < 5.0
    pelvis = 0.5 * (rec.keypoints_m[:, IDX["r_hip"]] + rec.keypoints_m[:, IDX["l_hip"]])
    assert pelvis[:, 0].min() > 1.3  # never inside the table
    assert np.isfinite(rec.keypoints_m).all()


# Vicon joint positions (mm, Vicon frame: z up) of frame 1100 of the recording that
# assets/motions/PickPlaceCloseHuman/0.bvh was converted from (the authors' 0.csv in
# JakobThumm/human-robot-animations, MIT); BVH frame 1104 (a few missing frames were
# dropped). The person had turned about 90 degrees from the calibration pose.
VICON_FRAME_1100_MM = {
    "pelvis": (281.193237, -571.157104, 185.921021),
    "neck": (304.854065, -547.448486, 514.157349),
    "head": (484.767883, -546.859558, 931.422668),
    "l_shoulder": (301.665161, -675.402527, 513.803772),
    "r_shoulder": (380.753082, -402.585083, 494.895111),
    "r_elbow": (480.769653, -123.340363, 566.621277),
    "r_wrist": (373.406403, 117.290916, 550.197876),
}


def _vicon_errors_mm(convention):
    clip = read_clip(
        ASSETS / "PickPlaceCloseHuman" / "0.bvh", convention=convention, mirror=False, repair=False
    )
    errors = {}
    for role, (x, y, z) in VICON_FRAME_1100_MM.items():
        expected = np.array([-y, x, z]) / 1000.0  # Vicon (x, y, z) -> BVH (x, z, -y) -> cell
        errors[role] = 1000.0 * np.linalg.norm(clip.positions_m[role][1104] - expected)
    return errors


def test_zxy_extrinsic_reproduces_the_vicon_positions():
    errors = _vicon_errors_mm("zxy-extrinsic")
    for role in ("pelvis", "neck", "head", "l_shoulder", "r_shoulder"):
        assert errors[role] < 12.0, (role, errors[role])
    # the fixed BVH upper arm (0.34 m) against Vicon segment origins 0.21-0.34 m apart
    assert errors["r_elbow"] < 40.0 and errors["r_wrist"] < 40.0
    standard = _vicon_errors_mm("channels")
    assert min(standard[r] for r in ("neck", "head", "l_shoulder", "r_shoulder")) > 300.0


def test_import_motion_strict_and_mirror(tmp_path, capsys):
    # 2.4 m/s of the whole body (under the 2.5 m/s body limit), performer 1.66 m
    fast = write_bvh(tmp_path / "fast.bvh", [((24.0 * k, 1000, 0), {}) for k in range(50)])
    out = tmp_path / "f.npz"
    argv = ["import-motion", str(fast), "--out", str(out), "--height", "2.3", "--json"]
    assert main(argv) == 0  # scaled to 2.3 m: 3.3 m/s hands, written, check failed
    report = json.loads(capsys.readouterr().out)
    p99 = {c["name"]: c for c in report["checks"]}["hand speed, 99th percentile"]
    assert not p99["ok"] and p99["value"] == pytest.approx(2.4 * 2.3 / (0.55 / 0.332))
    assert report["repair"]["frames_repaired"] == 0
    assert main([*argv, "--strict"]) == 1
    capsys.readouterr()
    assert main([*argv, "--mirror", "yes"]) == 0
    assert json.loads(capsys.readouterr().out)["mirrored_input"] is True
    # 10 m/s of the whole body is no person: refused, nothing written
    out.unlink()
    faster = write_bvh(tmp_path / "faster.bvh", [((100.0 * k, 1000, 0), {}) for k in range(5)])
    assert main(["import-motion", str(faster), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"{faster}: implausible motion, cannot repair: pelvis at 0.00-0.04 s" in err
    assert "reaches 10.0 m/s (human limit 2.5 m/s)" in err
    assert not out.exists()
