"""Episode videos: the camera projection, the overlay's pixels, the frame cap, real files."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest
from PIL import Image

from hri_env.cell import load_cell
from hri_env.robot.command import Regime
from hri_env.sim import render
from hri_env.sim.cell_sim import CellSimulation, SimulationConfig
from hri_env.sim.video import (
    PAIR_RGB,
    VIOLATION_RGB,
    EpisodeVideo,
    FrameOverlay,
    draw_overlay,
    missing_video_support,
    overview_projection,
    project_px,
)
from hri_env.sim.world import BulletWorld

CLI = Path(sys.executable).with_name("hri-env")


def near(pixels: np.ndarray, rgb: tuple[int, int, int], tolerance: int = 30) -> np.ndarray:
    return np.abs(pixels.astype(int) - np.array(rgb)).max(axis=-1) <= tolerance


def test_projection_is_the_one_pybullet_renders_with():
    world = BulletWorld.from_cell(load_cell())
    try:
        client = world.client
        view = client.computeViewMatrix(render.OVERVIEW_EYE_M, render.OVERVIEW_TARGET_M, (0, 0, 1))
        projection = client.computeProjectionMatrixFOV(
            render.OVERVIEW_VERTICAL_FOV_DEG, 320 / 240, render.NEAR_M, render.FAR_M
        )
    finally:
        world.close()
    expected = np.array(projection).reshape(4, 4).T @ np.array(view).reshape(4, 4).T
    assert np.allclose(overview_projection(320, 240), expected, atol=1e-5)


def test_projection_by_hand():
    # the camera looks at its target: it lands in the image centre; behind the eye: NaN
    target = np.array(render.OVERVIEW_TARGET_M)
    eye = np.array(render.OVERVIEW_EYE_M)
    centre, behind = project_px(np.stack([target, eye + (eye - target)]), 320, 240)
    assert centre == pytest.approx((160.0, 120.0), abs=1e-6)
    assert np.isnan(behind).all()
    # a point above the target (world z up) is higher in the image (smaller y)
    (x, y) = project_px(target + np.array([0.0, 0.0, 0.3]), 320, 240)[0]
    assert y < 120.0 and abs(x - 160.0) < 40.0


def overlay(**kwargs) -> FrameOverlay:
    target = np.array(render.OVERVIEW_TARGET_M)
    points = np.stack([target - np.array([0.0, 0.4, 0.0]), target + np.array([0.0, 0.4, 0.0])])
    defaults = {
        "t_s": 1.5,
        "regime": "full",
        "pair": ("nose", "ee"),
        "pair_points_m": points,
        "distance_m": 0.8,
    }
    return FrameOverlay(**{**defaults, **kwargs})


def test_overlay_draws_the_pair_and_a_red_border_only_in_violation():
    grey = np.full((240, 320, 3), 128, np.uint8)
    calm = draw_overlay(grey, overlay())
    alarm = draw_overlay(grey, overlay(violation=True))
    # the pair's line passes through the midpoint of its projected ends
    (x0, y0), (x1, y1) = project_px(overlay().pair_points_m, 320, 240)
    mx, my = round((x0 + x1) / 2), round((y0 + y1) / 2)
    assert near(calm[my - 2 : my + 3, mx - 2 : mx + 3], PAIR_RGB).any()
    # the border: red all round in violation, untouched grey otherwise
    for image, border in ((alarm, True), (calm, False)):
        edge = np.concatenate([image[0], image[-1], image[:, 0], image[:, -1]])
        assert near(edge, VIOLATION_RGB).all() == border
        assert near(edge, (128, 128, 128), 0).all() != border
    # text in the top-left corner (time, regime, pair) changes pixels there
    assert (calm[:30, :120] != 128).any()
    assert np.array_equal(grey, np.full((240, 320, 3), 128, np.uint8))  # input untouched


def test_nobody_tracked_gives_no_pair():
    sim = CellSimulation(load_cell(), SimulationConfig(cycles=1, operator="none"))
    frame = sim.reset(np.random.default_rng(0))
    seen = FrameOverlay.of(sim.step(Regime.FULL), "full")
    assert seen.pair is None and seen.pair_points_m is None and math.isnan(seen.distance_m)
    assert frame.robot_keypoints_m.shape == (9, 3)


def test_frames_are_capped_and_still_span_the_episode(tmp_path):
    cell = load_cell()
    sim = CellSimulation(cell, SimulationConfig(cycles=1, sensor="perfect"))
    frame = sim.reset(np.random.default_rng(2))
    with EpisodeVideo(cell, size=(64, 48), stride=1, max_frames=4) as video:
        times = []
        for _ in range(20):
            frame = sim.step(Regime.FULL)
            times.append(frame.t_s)
            video.add(
                frame, sim.body.capsules(frame.true_keypoints_m), FrameOverlay.of(frame, "full")
            )
        # kept 0..3, then halved at 4, 8 and 16: frames 0, 8, 16 at stride 8, 9 renders
        assert video.times_s == [times[0], times[8], times[16]]
        assert (video.stride, video.rendered) == (8, 9)
        assert video.frames[0].shape == (48, 64, 3)
        assert video.playback_fps == pytest.approx(30.0 / 8)
        mp4 = video.save(tmp_path / "run.mp4")
    frames = iio.imread(mp4, index=None, plugin="FFMPEG")
    assert frames.shape == (3, 48, 64, 3)
    assert [p.name for p in tmp_path.iterdir()] == ["run.mp4"]  # no temporary file left


def test_bad_video_settings_are_refused():
    cell = load_cell()
    with pytest.raises(ValueError, match="even integer"):
        EpisodeVideo(cell, size=(321, 240))
    with pytest.raises(ValueError, match="stride must be an integer >= 1"):
        EpisodeVideo(cell, stride=0)
    assert "must end in .gif or .mp4" in missing_video_support("run.avi")
    assert missing_video_support("run.GIF") is None


def test_simulate_writes_a_gif_with_violation_frames(tmp_path):
    gif = tmp_path / "run.gif"
    out = subprocess.run(
        [str(CLI), "simulate", "--cycles", "1", "--seed", "0", "--json", "--video", str(gif),
         "--video-size", "160x120", "--video-stride", "2"],
        capture_output=True, text=True, timeout=300, check=False,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    document = json.loads(out.stdout)  # stdout stays one JSON object while rendering
    assert document["video"] == str(gif) and document["violations"] >= 1
    with Image.open(gif) as image:
        assert image.size == (160, 120)
        # the first frame and one per simulated frame after it, every 2nd of them kept
        assert image.n_frames == math.ceil((document["frames"] + 1) / 2)
    frames = iio.imread(gif, index=None)
    borders = [
        near(np.concatenate([f[0, :, :3], f[-1, :, :3]]), VIOLATION_RGB).mean() for f in frames
    ]
    red = sum(b > 0.9 for b in borders)
    # frames of the judge's violation (0.5 s of 7.7 s at seed 0) have the red border
    assert 0 < red < len(frames) / 2


def test_simulate_refuses_a_video_it_cannot_write(tmp_path, capsys):
    from hri_env.commands import simulate

    parser = __import__("argparse").ArgumentParser()
    simulate.add_arguments(parser)
    args = parser.parse_args(["--cycles", "1", "--video", str(tmp_path / "run.avi")])
    assert simulate.run(args) == 2
    assert "must end in .gif or .mp4" in capsys.readouterr().err
    assert not list(tmp_path.iterdir())


NO_VIDEO_EXTRA = """
import sys

class BlockVideo:  # imageio and Pillow unimportable, as without the [video] extra
    def find_spec(self, name, path=None, target=None):
        if name.split('.')[0] in ('imageio', 'imageio_ffmpeg', 'PIL'):
            raise ImportError(f'{name} is blocked for this test')
        return None

sys.meta_path.insert(0, BlockVideo())
from hri_env.cli import main
sys.exit(main(sys.argv[1:]))
"""


def test_without_the_video_extra_the_commands_say_what_to_install(tmp_path):
    for argv in (
        ["simulate", "--cycles", "1", "--video", str(tmp_path / "run.gif")],
        ["benchmark", "--policies", "full", "--seeds", "1", "--cycles", "1", "--videos",
         "--out", str(tmp_path / "out")],
    ):  # fmt: skip
        out = subprocess.run(
            [sys.executable, "-c", NO_VIDEO_EXTRA, *argv],
            capture_output=True, text=True, timeout=120, check=False,
        )  # fmt: skip
        assert out.returncode == 2, out.stderr
        assert "needs the package 'imageio': pip install 'hri_env[video]'" in out.stderr
        assert "Traceback" not in out.stderr
    assert not list(tmp_path.iterdir())
