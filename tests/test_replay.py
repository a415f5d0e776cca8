"""Recording file format, recorder and replay operator."""

import numpy as np
import pytest

from hri_env.config import ConfigError
from hri_env.human import (
    Anthropometry,
    KeypointRecorder,
    Pose,
    Recording,
    ReplayOperator,
    ScriptedOperator,
    load_recording,
    save_recording,
    synthesize_skeleton,
)
from hri_env.human.replay import FORMAT_VERSION, estimate_height_m
from hri_env.keypoints import COCO18

LAYOUT = {
    "object_positions_m": np.array([[0.55, -0.30, 0.025], [0.55, 0.30, 0.025]]),
    "standby_xy_m": np.array([2.6, 0.0]),
    "table_edge_x_m": 1.3,
    "floor_z_m": -0.75,
}


def _line_recording(path, t_s=(0.0, 1.0, 3.0)):
    """Every keypoint k at (k, 10 t, 0): linear in time, easy to check by hand."""
    t = np.array(t_s)
    kp = np.zeros((len(t), 18, 3))
    kp[:, :, 0] = np.arange(18)
    kp[:, :, 1] = 10 * t[:, None]
    save_recording(path, Recording(t, kp, np.ones((len(t), 18))))
    return t, kp


def test_round_trip_of_a_scripted_run(tmp_path):
    op = ScriptedOperator(**LAYOUT)
    op.reset(np.random.default_rng(3))
    recorder = KeypointRecorder(source="scripted replace_object seed 3", height_m=op.height_m)
    times = np.arange(0.0, 20.0, 1 / 30)
    for t in times:
        kp = op.keypoints_at(t)
        if t > 10:
            kp[[3, 4]] = np.nan  # a stretch with a missing elbow and wrist
        recorder.record(t, kp)
    path = tmp_path / "run.npz"
    recorder.save(path)

    replay = ReplayOperator(path)
    replay.reset(np.random.default_rng(0))
    assert replay.height_m == op.height_m
    assert replay.name == "replay:run.npz"
    for i, t in enumerate(times):
        assert np.array_equal(
            replay.keypoints_at(t), recorder.recording().keypoints_m[i], equal_nan=True
        )
    loaded = load_recording(path)
    assert loaded.source == "scripted replace_object seed 3"
    np.testing.assert_array_equal(loaded.confidence[-1], [1, 1, 1, 0, 0] + [1] * 13)
    # The write was atomic: only the target file is left in the folder.
    assert [p.name for p in tmp_path.iterdir()] == ["run.npz"]


def test_linear_interpolation_between_samples(tmp_path):
    path = tmp_path / "line.npz"
    _line_recording(path)
    replay = ReplayOperator(path)
    kp = replay.keypoints_at(2.0)  # half-way between the samples at 1 s and 3 s
    np.testing.assert_allclose(kp[:, 0], np.arange(18))
    np.testing.assert_allclose(kp[:, 1], 20.0)
    np.testing.assert_allclose(replay.keypoints_at(0.25)[:, 1], 2.5)


def test_a_missing_neighbour_makes_the_keypoint_missing(tmp_path):
    t = np.array([0.0, 1.0, 2.0])
    kp = np.zeros((3, 18, 3))
    kp[1, 5] = np.nan
    path = tmp_path / "gap.npz"
    save_recording(path, Recording(t, kp, np.ones((3, 18))))
    replay = ReplayOperator(path)
    for time in (0.5, 1.0, 1.5):
        row = replay.keypoints_at(time)
        assert np.isnan(row[5]).all()
        assert np.isfinite(np.delete(row, 5, axis=0)).all()
    # At a sample time the sample itself counts, even if the next one is missing.
    assert np.isfinite(replay.keypoints_at(0.0)).all()


def test_outside_the_recorded_range(tmp_path):
    path = tmp_path / "line.npz"
    _, kp = _line_recording(path, t_s=(5.0, 6.0, 8.0))
    # Time 0 maps to the first sample by default.
    np.testing.assert_array_equal(ReplayOperator(path).keypoints_at(0.0), kp[0])
    assert np.isnan(ReplayOperator(path).keypoints_at(3.5)).all()
    np.testing.assert_array_equal(ReplayOperator(path, outside="hold").keypoints_at(99.0), kp[-1])
    looped = ReplayOperator(path, loop=True)
    np.testing.assert_allclose(looped.keypoints_at(3.0 + 2.0), looped.keypoints_at(2.0))
    np.testing.assert_array_equal(looped.keypoints_at(3.0), kp[0])
    # An explicit start time: simulated 0 s is recording time 6 s.
    np.testing.assert_array_equal(ReplayOperator(path, start_s=6.0).keypoints_at(0.0), kp[1])
    with pytest.raises(ValueError, match="outside"):
        ReplayOperator(path, outside="wrap")
    with pytest.raises(ValueError, match="t_s"):
        ReplayOperator(path).keypoints_at(-0.1)


def test_height_is_estimated_when_the_file_does_not_say(tmp_path):
    body = Anthropometry(1.83)
    kp = synthesize_skeleton(np.stack([Pose().as_vector()] * 3), body)
    assert estimate_height_m(kp) == pytest.approx(1.83)
    path = tmp_path / "person.npz"
    save_recording(path, Recording(np.array([0.0, 0.1, 0.2]), kp, np.ones((3, 18))))
    assert ReplayOperator(path).height_m == pytest.approx(1.83)
    assert estimate_height_m(np.full((2, 18, 3), np.nan)) == 1.75


def _write(path, **arrays):
    base = Recording(np.array([0.0, 0.1]), np.zeros((2, 18, 3)), np.ones((2, 18))).arrays()
    base.update(arrays)
    base = {k: v for k, v in base.items() if v is not None}
    np.savez(path, **base)
    return path


@pytest.mark.parametrize(
    ("arrays", "key", "message"),
    [
        ({"keypoints_m": np.zeros((2, 12, 3))}, "keypoints_m", r"shape \(2, 18, 3\)"),
        ({"t_s": np.array([0.0, 0.0])}, "t_s", "strictly increasing"),
        ({"t_s": np.array([0.2, 0.1])}, "t_s", "strictly increasing"),
        ({"confidence": None}, "confidence", "missing array"),
        ({"format_version": np.array(FORMAT_VERSION + 1)}, "format_version", "unsupported version"),
        ({"keypoint_names": np.array(COCO18[::-1])}, "keypoint_names", "COCO-18"),
        ({"frame": np.array("camera")}, "frame", "robot_base"),
        ({"confidence": np.full((2, 18), 1.5)}, "confidence", r"\[0, 1\]"),
        ({"keypoints_m": np.full((2, 18, 3), np.inf)}, "keypoints_m", "infinity"),
        ({"t_s": np.array(["a", "b"])}, "t_s", "real numbers"),
    ],
)
def test_malformed_files_give_clear_errors(tmp_path, arrays, key, message):
    path = _write(tmp_path / "bad.npz", **arrays)
    with pytest.raises(ConfigError, match=message) as info:
        ReplayOperator(path)
    assert info.value.key == key
    assert "bad.npz" in str(info.value)


def test_unreadable_files(tmp_path):
    with pytest.raises(ConfigError, match="file not found"):
        load_recording(tmp_path / "nothing.npz")
    text = tmp_path / "notes.npz"
    text.write_text("not a zip")
    with pytest.raises(ConfigError, match=r"notes\.npz.*not a readable NPZ"):
        load_recording(text)
    single = tmp_path / "array.npy"
    np.save(single, np.zeros(3))
    with pytest.raises(ConfigError, match="not an NPZ archive"):
        load_recording(single)


def test_recorder_validates_samples(tmp_path):
    recorder = KeypointRecorder()
    with pytest.raises(ValueError, match="nothing recorded"):
        recorder.save(tmp_path / "empty.npz")
    recorder.record(0.0, np.zeros((18, 3)))
    with pytest.raises(ValueError, match="increase"):
        recorder.record(0.0, np.zeros((18, 3)))
    with pytest.raises(ValueError, match=r"\(18, 3\)"):
        recorder.record(1.0, np.zeros((17, 3)))
    with pytest.raises(ValueError, match="confidence"):
        recorder.record(1.0, np.zeros((18, 3)), confidence=np.full(18, 2.0))
    recorder.record(1.0, np.zeros((18, 3)), confidence=np.full(18, 0.7))
    assert len(recorder) == 2
    np.testing.assert_array_equal(recorder.recording().confidence[1], 0.7)


def test_save_replaces_an_existing_file(tmp_path):
    path = tmp_path / "sub" / "rec.npz"
    first = KeypointRecorder()
    first.record(0.0, np.zeros((18, 3)))
    first.save(path)
    second = KeypointRecorder()
    second.record(0.0, np.ones((18, 3)))
    second.record(0.5, np.ones((18, 3)))
    second.save(path)
    assert len(load_recording(path).t_s) == 2
    assert [p.name for p in path.parent.iterdir()] == ["rec.npz"]
