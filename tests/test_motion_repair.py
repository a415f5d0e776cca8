"""Speed check and glitch repair of recorded motion: synthetic spikes, refusals, shipped clips."""

from pathlib import Path

import numpy as np
import pytest

from hri_env.human.motion_import import (
    ARM_POINT_SPEED_MAX_MPS,
    BODY_POINT_SPEED_MAX_MPS,
    DEFAULT_JOINTS,
    ImplausibleMotionError,
    point_speed_limit_mps,
    read_clip,
    repair_glitches,
)
from tests.test_motion_import import write_bvh

ASSETS = Path(__file__).resolve().parents[1] / "assets" / "motions"
DT = 0.01  # 100 Hz, as the clips


def smooth_motion(frames=200):
    """Every tracked point on its own slow loop: 0.1 m amplitude at 1 Hz (0.63 m/s peak)."""
    t = np.arange(frames) * DT
    out = {}
    for k, point in enumerate(DEFAULT_JOINTS):
        phase = 0.7 * k
        out[point] = np.stack(
            [
                0.1 * np.sin(2 * np.pi * t + phase),
                0.1 * np.cos(2 * np.pi * t + phase),
                1.0 + 0.05 * k + 0.02 * np.sin(np.pi * t),
            ],
            axis=1,
        )
    return out


def speeds(p):
    return np.linalg.norm(np.diff(p, axis=0), axis=1) / DT


def test_a_spike_is_repaired_back_to_the_original():
    clean = smooth_motion()
    spiked = {k: v.copy() for k, v in clean.items()}
    spiked["r_wrist"][50:55] += [0.15, 0.0, 0.05]  # 0.05 s off by 16 cm: a marker glitch
    original = {k: v.copy() for k, v in spiked.items()}
    fixed, report = repair_glitches(spiked, DT, source="spike.bvh")
    for k in spiked:
        np.testing.assert_array_equal(spiked[k], original[k])  # pure: the input is kept
    # linear across 0.06 s of a 1 Hz, 0.1 m loop: within a ω² h² / 8 = 1.8 mm
    error = np.linalg.norm(fixed["r_wrist"] - clean["r_wrist"], axis=1)
    assert error[50:55].max() < 2e-3
    assert error[:50].max() == 0.0 and error[55:].max() == 0.0
    for k in clean:
        if k != "r_wrist":
            np.testing.assert_array_equal(fixed[k], clean[k])
    assert [(r.point, r.first_frame, r.last_frame, r.frames) for r in report.repairs] == [
        ("r_wrist", 50, 54, 5)
    ]
    assert report.frames_repaired == 5 and report.points_repaired == ("r_wrist",)
    assert report.max_speed_before_point == "r_wrist"
    assert report.max_speed_before_mps == pytest.approx(np.hypot(0.15, 0.05) / DT, rel=0.05)
    assert report.max_speed_after_mps < 0.7
    assert report.max_speed_after_mps == pytest.approx(max(speeds(p).max() for p in fixed.values()))
    summary = report.summary()
    assert summary.startswith("1 glitch(es) repaired in 5 of 200 frames (r_wrist)")
    data = report.as_dict()
    assert data["glitches"] == [
        {
            "point": "r_wrist",
            "start_s": pytest.approx(0.5),
            "end_s": pytest.approx(0.54),
            "frames": 5,
            "speed_mps": pytest.approx(report.max_speed_before_mps),
        }
    ]


def test_a_clean_clip_is_left_alone():
    clean = smooth_motion()
    fixed, report = repair_glitches(clean, DT)
    for k in clean:
        np.testing.assert_array_equal(fixed[k], clean[k])
    assert report.repairs == () and report.frames_repaired == 0
    assert report.max_speed_before_mps == report.max_speed_after_mps < 0.7
    assert report.summary().startswith("no glitch: 0 of 200 frames repaired")


@pytest.mark.parametrize("length", [1, 4, 10])
def test_glitches_up_to_a_tenth_of_a_second_are_repaired(length):
    p = smooth_motion()
    p["l_elbow"][100 : 100 + length] -= [0.0, 0.3, 0.0]
    p["pelvis"][20:22] += [0.0, 0.0, 0.1]  # body points too, at their own limit
    fixed, report = repair_glitches(p, DT)
    assert {(r.point, r.frames) for r in report.repairs} == {("l_elbow", length), ("pelvis", 2)}
    for point, q in fixed.items():
        assert speeds(q).max() <= point_speed_limit_mps(point)


def test_a_longer_glitch_is_refused_with_where_and_how_fast():
    p = smooth_motion()
    p["l_elbow"][100:111] -= [0.0, 0.3, 0.0]  # 0.11 s: longer than a glitch
    with pytest.raises(ImplausibleMotionError) as caught:
        repair_glitches(p, DT, source="long.bvh")
    message = str(caught.value)
    assert message.startswith("long.bvh: implausible motion, cannot repair: l_elbow at 0.99-1.00 s")
    jump = speeds(p["l_elbow"])[99]
    assert 29.0 < jump < 31.0
    assert f"reaches {jump:.1f} m/s (human limit 4.0 m/s)" in message
    assert "not a glitch that comes back" in message and "(and 1 more)" in message


def test_fast_motion_is_refused_not_smoothed():
    p = smooth_motion()
    # 0.3 s over the 4 m/s arm limit (4.5 m/s): no glitch, so refused, not smoothed
    p["r_wrist"][100:] += np.clip(np.arange(100)[:, None], 0, 30) * [0.045, 0, 0]
    with pytest.raises(ImplausibleMotionError, match=r"longer than a 0\.10 s glitch"):
        repair_glitches(p, DT)
    q = smooth_motion()
    q["r_wrist"][100:] += np.clip(np.arange(100)[:, None], 0, 5) * [0.05, 0, 0]
    moved = np.linalg.norm(q["r_wrist"][105] - q["r_wrist"][100])
    assert 0.2 < moved < 0.25
    with pytest.raises(ImplausibleMotionError, match=rf"r_wrist at 1\.00-1\.05 s.* {moved:.2f} m"):
        repair_glitches(q, DT)  # 5 m/s for 0.05 s, and it stays there


def test_a_glitch_at_the_start_has_no_good_side():
    p = smooth_motion()
    p["head"][:3] += [0.2, 0.0, 0.0]
    with pytest.raises(ImplausibleMotionError, match=r"head at 0\.02-0\.03 s.*clip's ends"):
        repair_glitches(p, DT)


def test_limits_per_point_kind():
    assert ARM_POINT_SPEED_MAX_MPS == 4.0 and BODY_POINT_SPEED_MAX_MPS == 2.5
    assert [point_speed_limit_mps(k) for k in DEFAULT_JOINTS] == [2.5, 2.5, 2.5] + [
        2.5,
        4.0,
        4.0,
    ] * 2
    p = smooth_motion()
    p["pelvis"] = np.arange(200)[:, None] * [0.024, 0, 0]  # 2.4 m/s walk
    repair_glitches(p, DT)
    p["pelvis"] = np.arange(200)[:, None] * [0.026, 0, 0]  # 2.6 m/s: running
    with pytest.raises(ImplausibleMotionError, match=r"pelvis at 0\.00-1\.99 s"):
        repair_glitches(p, DT)


def test_the_glitch_length_follows_the_frame_rate():
    p = smooth_motion(100)
    p["r_wrist"][40:45] += [0.3, 0, 0]
    _, report = repair_glitches(p, 0.02)  # 50 Hz: 5 frames are 0.1 s
    assert report.repairs[0].frames == 5
    p["r_wrist"][45] += [0.3, 0, 0]
    with pytest.raises(ImplausibleMotionError):
        repair_glitches(p, 0.02)


def test_read_clip_repairs_a_glitch_of_the_file(tmp_path):
    def frames(spike):
        out = []
        for k in range(60):
            y = 1000.0 + (150.0 if spike and 30 <= k < 33 else 0.0)  # 15 cm up for 30 ms
            out.append(((5.0 * k, y, 0.0), {"right_forearm": (0.0, 0.5 * k, 0.0)}))
        return out

    clean = read_clip(write_bvh(tmp_path / "clean.bvh", frames(False)))
    clip = read_clip(write_bvh(tmp_path / "spike.bvh", frames(True)))
    assert clean.repair.frames_repaired == 0
    report = clip.repair
    assert set(report.points_repaired) == set(DEFAULT_JOINTS)  # the root moves them all
    assert report.frames_repaired == 3
    raw = read_clip(tmp_path / "spike.bvh", repair=False)
    assert raw.repair is None
    fastest = max(speeds(p).max() for p in raw.positions_m.values())
    assert 15.0 <= fastest < 15.5
    assert report.max_speed_before_mps == pytest.approx(fastest)
    assert report.max_speed_after_mps == pytest.approx(clean.repair.max_speed_after_mps)
    assert report.max_speed_after_mps < 0.8
    for point, p in clean.positions_m.items():  # the root moves in a straight line
        atol = 1e-4 if point == "r_wrist" else 1e-9  # the right forearm turns 0.5 deg a frame
        np.testing.assert_allclose(clip.positions_m[point], p, rtol=0, atol=atol)
    assert raw.positions_m["head"][31, 2] - clean.positions_m["head"][31, 2] == pytest.approx(0.15)


@pytest.mark.parametrize(
    ("name", "fastest_mps", "point"),
    [
        ("HumanRobotHandover/1.bvh", 1.26, "l_wrist"),
        ("PickPlaceCloseHuman/0.bvh", 3.28, "r_wrist"),
        ("PickPlaceCloseHuman/4.bvh", 2.95, "l_wrist"),
    ],
)
def test_shipped_clips_are_within_the_limits_with_nothing_to_repair(name, fastest_mps, point):
    clip = read_clip(ASSETS / name)
    report = clip.repair
    assert report.frames_repaired == 0  # no glitch in the shipped clips
    assert report.max_speed_after_mps == pytest.approx(fastest_mps, abs=0.01)
    assert report.max_speed_after_point == point
    for role, p in clip.positions_m.items():
        steps = np.linalg.norm(np.diff(p, axis=0), axis=1) / clip.frame_time_s
        assert steps.max() <= point_speed_limit_mps(role), role
