"""``motions:DIR`` operator, ``hri-env import-motion`` and the ``synthesized`` recording array."""

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from hri_env.bench.runner import BenchmarkConfig
from hri_env.cli import main
from hri_env.config import ConfigError
from hri_env.human import Anthropometry, Recording, load_recording, make_operator, save_recording
from hri_env.human.motion_import import SYNTHESIZED, SYNTHESIZED_MASK
from hri_env.human.motions import MotionOperator, palindrome
from hri_env.keypoints import COCO18, COCO18_INDEX
from tests.test_motion_import import write_bvh

IDX = COCO18_INDEX
ASSETS = Path(__file__).resolve().parents[1] / "assets" / "motions"
FOLDER = ASSETS / "PickPlaceCloseHuman"
LAYOUT = {"table_edge_x_m": 1.3, "table_y_range_m": (-0.6, 0.6), "floor_z_m": -0.75}
TIMES = np.arange(0.0, 30.0, 1 / 30)


def trajectory(op, seed, times=TIMES):
    op.reset(np.random.default_rng(seed))
    return np.stack([op.keypoints_at(t) for t in times])


@pytest.fixture(scope="module")
def op():
    return make_operator(f"motions:{FOLDER}", **LAYOUT)


def test_make_operator_resolves_motions(op):
    assert isinstance(op, MotionOperator)
    assert op.name == "motions:PickPlaceCloseHuman"
    assert len(op.clips) == 2
    with pytest.raises(RuntimeError, match="reset"):
        MotionOperator(FOLDER).keypoints_at(0.0)


def test_same_seed_same_episode_bit_for_bit(op):
    a = trajectory(op, 7)
    b = trajectory(op, 7)
    np.testing.assert_array_equal(a, b)


def test_one_draw_from_the_env_generator(op):
    rng = np.random.default_rng(3)
    op.reset(rng)
    reference = np.random.default_rng(3)
    reference.integers(2**63)
    assert rng.integers(1000) == reference.integers(1000)


def test_episodes_are_randomized_within_their_ranges(op):
    episodes = []
    for seed in range(16):
        op.reset(np.random.default_rng(seed))
        episodes.append(dict(op.episode))
        assert 1.55 <= op.height_m <= 1.95
        assert 0.8 <= op.episode["speed_warp"] <= 1.25
        assert abs(op.episode["yaw_rad"]) <= np.radians(15) + 1e-12
    assert {e["clip"] for e in episodes} == {"0.bvh", "4.bvh"}
    assert {e["mirrored"] for e in episodes} == {True, False}
    assert len({round(e["start_s"], 6) for e in episodes}) == 16


def test_the_loop_has_no_jump_and_stays_out_of_the_table(op):
    for seed in range(4):
        kp = trajectory(op, seed, np.arange(0.0, 120.0, 1 / 30))
        assert np.isfinite(kp).all()
        steps = np.linalg.norm(np.diff(kp, axis=0), axis=2)
        assert steps.max() < 6.0 / 30  # under 6 m/s for every keypoint, wrap included
        pelvis = 0.5 * (kp[:, IDX["r_hip"]] + kp[:, IDX["l_hip"]])
        assert pelvis[:, 0].min() >= 1.3 + Anthropometry(op.height_m).radius_m("chest") - 1e-9
        feet = kp[:, [IDX["r_ankle"], IDX["l_ankle"]], 2]
        np.testing.assert_allclose(feet, -0.75 + Anthropometry(op.height_m).ankle_height_m)


def test_palindrome_ends_where_it_starts():
    t = np.array([0.0, 0.1, 0.3])
    kp = np.arange(3.0)[:, None, None] * np.ones((3, 18, 3))
    times, samples = palindrome(t, kp)
    np.testing.assert_allclose(times, [0.0, 0.1, 0.3, 0.5, 0.6])
    np.testing.assert_array_equal(samples[:, 0, 0], [0, 1, 2, 1, 0])


def test_bad_folders_are_refused(tmp_path):
    with pytest.raises(ValueError, match="not a folder"):
        make_operator(f"motions:{tmp_path / 'none'}", **LAYOUT)
    with pytest.raises(ValueError, match=r"no \.bvh clip"):
        make_operator(f"motions:{tmp_path}", **LAYOUT)
    with pytest.raises(ValueError, match=r"no \.bvh clip"):
        BenchmarkConfig(operator=f"motions:{tmp_path}")
    assert BenchmarkConfig(operator=f"motions:{FOLDER}").operator.startswith("motions:")


def test_env_accepts_motions_operator():
    env = gym.make("hri_env/IiwaCell-v3", cycles=1, operator=f"motions:{FOLDER}").unwrapped
    env.reset(seed=0)
    assert env.operator.name == "motions:PickPlaceCloseHuman"
    for _ in range(5):
        env.step(2)
    assert np.isfinite(env.last_frame.true_keypoints_m).all()
    env.close()


def test_synthesized_round_trips_and_is_validated(tmp_path):
    t = np.array([0.0, 1.0])
    kp = np.zeros((2, 18, 3))
    rec = Recording(t, kp, np.ones((2, 18)), synthesized=SYNTHESIZED_MASK.copy())
    save_recording(tmp_path / "a.npz", rec)
    loaded = load_recording(tmp_path / "a.npz")
    assert [COCO18[k] for k in np.flatnonzero(loaded.synthesized)] == list(SYNTHESIZED)
    plain = Recording(t, kp, np.ones((2, 18)))
    assert not plain.synthesized.any()
    arrays = rec.arrays()
    arrays["synthesized"] = np.zeros(17, dtype=bool)
    np.savez(tmp_path / "bad.npz", **arrays)
    with pytest.raises(ConfigError, match="synthesized"):
        load_recording(tmp_path / "bad.npz")


def test_import_motion_writes_a_replayable_recording(tmp_path, capsys):
    out, plot = tmp_path / "m.npz", tmp_path / "m.png"
    argv = ["import-motion", str(FOLDER / "4.bvh"), "--out", str(out), "--height", "1.8"]
    assert main([*argv, "--plot", str(plot), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["height_m"] == 1.8 and report["synthesized"] == list(SYNTHESIZED)
    assert all(c["ok"] for c in report["checks"])
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rec = load_recording(out)
    assert rec.height_m == 1.8 and rec.synthesized.sum() == len(SYNTHESIZED)
    assert len(rec.t_s) == report["frames"]
    replay = make_operator(out)
    np.testing.assert_array_equal(replay.keypoints_at(0.0), rec.keypoints_m[0])


def test_import_motion_side_offset_and_yaw(tmp_path, capsys):
    base = ["import-motion", str(FOLDER / "4.bvh"), "--height", "1.7"]
    assert main([*base, "--out", str(tmp_path / "a.npz")]) == 0
    assert main([*base, "--out", str(tmp_path / "b.npz"), "--offset", "0.2,-0.1"]) == 0
    assert main([*base, "--out", str(tmp_path / "c.npz"), "--side=-y", "--yaw", "10"]) == 0
    capsys.readouterr()
    a, b, c = (load_recording(tmp_path / f"{n}.npz").keypoints_m for n in "abc")
    np.testing.assert_allclose(
        b[..., :2] - a[..., :2], np.broadcast_to([0.2, -0.1], a[..., :2].shape), atol=1e-9
    )
    pelvis_c = 0.5 * (c[:, IDX["r_hip"]] + c[:, IDX["l_hip"]])
    assert pelvis_c[:, 1].max() <= -0.6 - Anthropometry(1.7).radius_m("chest") + 1e-9


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["missing.bvh", "--out", "x.npz"], "file not found"),
        (["{folder}/4.bvh", "--out", "x.npz", "--height", "3"], "height_m"),
        (["{folder}/4.bvh", "--out", "x.npz", "--offset", "1"], "two numbers"),
    ],
)
def test_import_motion_bad_input_exits_2(tmp_path, capsys, argv, message):
    argv = [
        a.replace("{folder}", str(FOLDER)).replace("x.npz", str(tmp_path / "x.npz")) for a in argv
    ]
    if "--offset" in argv:  # argparse rejects it
        with pytest.raises(SystemExit):
            main(["import-motion", *argv])
    else:
        assert main(["import-motion", *argv]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "x.npz").exists()


def _sway(spike=False, jump=False):
    """A hand-made clip: 2 s of slow swaying, the root 15 cm up for 30 ms (spike) or
    thrown 30 cm sideways for good (jump)."""
    frames = []
    for k in range(200):
        x = 100.0 * np.sin(k / 50.0) + (300.0 if jump and k >= 100 else 0.0)
        y = 1000.0 + (150.0 if spike and 100 <= k < 103 else 0.0)
        frames.append(((x, y, 0.0), {"right_forearm": (0.0, 20.0 * np.sin(k / 40.0), 0.0)}))
    return frames


def test_the_operator_plays_repaired_clips_and_leaves_out_the_rest(tmp_path):
    write_bvh(tmp_path / "a.bvh", _sway(spike=True))
    write_bvh(tmp_path / "b.bvh", _sway(jump=True))
    with pytest.warns(UserWarning, match=r"left out: .*b\.bvh: implausible motion, cannot repair"):
        op = make_operator(f"motions:{tmp_path}", **LAYOUT)
    assert [c.name for c in op.clips] == ["a.bvh"] and list(op.rejected) == ["b.bvh"]
    assert "pelvis at 0.99-1.00 s reaches 29.9 m/s (human limit 2.5 m/s)" in op.rejected["b.bvh"]
    assert op.clips[0].repair.frames_repaired == 3
    for seed in range(3):  # the spike is gone from every episode: 15 cm in 10 ms was 15 m/s
        kp = trajectory(op, seed, np.arange(0.0, 6.0, 0.01))
        steps = np.linalg.norm(np.diff(kp, axis=0), axis=2) / 0.01
        assert steps.max() < 2.0
    (tmp_path / "a.bvh").unlink()
    with pytest.warns(UserWarning), pytest.raises(ValueError, match="no plausible clip"):
        make_operator(f"motions:{tmp_path}", **LAYOUT)


def test_the_shipped_clips_need_no_repair(op):
    assert op.rejected == {}
    assert [c.repair.frames_repaired for c in op.clips] == [0, 0]


def test_import_motion_reports_the_repair(tmp_path, capsys):
    clip = write_bvh(tmp_path / "spike.bvh", _sway(spike=True))
    out = tmp_path / "s.npz"
    assert main(["import-motion", str(clip), "--out", str(out), "--json"]) == 0
    repair = json.loads(capsys.readouterr().out)["repair"]
    assert repair["frames_repaired"] == 3 and len(repair["points_repaired"]) == 9
    assert repair["max_speed_before_mps"] > 15.0 and repair["max_speed_after_mps"] < 1.0
    assert main(["import-motion", str(clip), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "repair: 9 glitch(es) repaired in 3 of 200 frames" in text
    assert "  head 1.00-1.02 s (3 frames, 15.0 m/s): interpolated" in text
    assert main(["import-motion", str(FOLDER / "4.bvh"), "--out", str(out)]) == 0
    assert "repair: no glitch: 0 of 1020 frames repaired; fastest point 2.95 m/s" in (
        capsys.readouterr().out
    )
