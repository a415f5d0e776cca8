import dataclasses
import doctest
import warnings

import numpy as np
import pytest

from hri_env.geometry import CapsuleSet
from hri_env.keypoints import COCO18_INDEX
from hri_env.perception import sensor as sensor_module
from hri_env.perception.camera import CameraIntrinsics, PinholeCamera
from hri_env.perception.sensor import KeypointSensor, SensorConfig

# Camera at the origin looking along +x: image right is -y, image down is -z.
CAMERA = PinholeCamera(CameraIntrinsics.d435(), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0))
QUIET = dataclasses.replace(
    SensorConfig.nominal(),
    pixel_noise_px=0.0,
    depth_noise_per_m=0.0,
    confidence_model=False,
    dropout_probability=0.0,
)
"""Field of view and occlusion only: deterministic detections."""


def make_sensor(config: SensorConfig, seed: int = 0) -> KeypointSensor:
    sensor = KeypointSensor(config, CAMERA)
    sensor.reset(np.random.default_rng(seed))
    return sensor


def grid_keypoints(depth_m: float = 2.0) -> np.ndarray:
    """18 points spread over the middle of the image at one depth."""
    y = np.linspace(-0.4, 0.4, 6)
    z = np.linspace(-0.2, 0.2, 3)
    yy, zz = np.meshgrid(y, z)
    return np.column_stack((np.full(18, depth_m), yy.ravel(), zz.ravel()))


def spheres(centres, radii) -> CapsuleSet:
    centres = np.asarray(centres, dtype=float).reshape(-1, 3)
    return CapsuleSet(
        tuple(f"s{i}" for i in range(len(centres))),
        centres,
        centres.copy(),
        np.asarray(radii, float),
    )


# --- presets and validation ------------------------------------------------------------


def test_perfect_sensor_returns_true_keypoints_bit_for_bit():
    sensor = make_sensor(SensorConfig.perfect())
    kp = np.random.default_rng(1).uniform(-3, 3, (18, 3))  # many outside the field of view
    blocker = spheres([[1.0, 0, 0]], [5.0])  # occlusion is off
    frame = sensor.capture(0.5, kp, [blocker])
    np.testing.assert_array_equal(frame.positions_m, kp)
    assert frame.detected.all()
    np.testing.assert_array_equal(frame.confidence, 1.0)
    assert frame.t_capture_s == frame.t_available_s == 0.5
    assert sensor.pop_available(0.5) == [frame]


def test_nominal_preset_values():
    cfg = SensorConfig.nominal()
    assert cfg.frame_rate_hz == 30.0
    assert cfg.latency_s == pytest.approx(0.067)
    assert cfg.confidence_threshold == 0.6
    assert cfg.depth_sigma_m(2.0) == pytest.approx(0.04)  # 2 % of 2 m (FACTS 5)
    assert cfg.period_s == pytest.approx(1 / 30)
    assert len(cfg.base_confidence) == 18


@pytest.mark.parametrize(
    ("changes", "field"),
    [
        ({"latency_s": -0.01}, "latency_s"),
        ({"frame_rate_hz": 0.0}, "frame_rate_hz"),
        ({"confidence_threshold": 1.2}, "confidence_threshold"),
        ({"confidence_threshold": -0.1}, "confidence_threshold"),
        ({"dropout_probability": 2.0}, "dropout_probability"),
        ({"pixel_noise_px": float("nan")}, "pixel_noise_px"),
        ({"depth_noise_per_m": -1.0}, "depth_noise_per_m"),
        ({"base_confidence": (0.9,) * 17}, "base_confidence"),
        ({"base_confidence": (1.5,) * 18}, "base_confidence"),
        ({"occlusion": 1}, "occlusion"),
        ({"far_start_m": 0.0}, "far_start_m"),
        ({"border_confidence_factor": 1.1}, "border_confidence_factor"),
        ({"latency_s": "0.1"}, "latency_s"),
    ],
)
def test_invalid_config_names_the_field(changes, field):
    with pytest.raises(ValueError, match=f"SensorConfig.{field}"):
        dataclasses.replace(SensorConfig.nominal(), **changes)


def test_usage_errors():
    sensor = KeypointSensor(SensorConfig.nominal(), CAMERA)
    with pytest.raises(RuntimeError, match="reset"):
        sensor.capture(0.0, grid_keypoints())
    with pytest.raises(TypeError, match="Generator"):
        sensor.reset(42)
    sensor.reset(np.random.default_rng(0))
    with pytest.raises(ValueError, match=r"\(18, 3\)"):
        sensor.capture(0.0, np.zeros((12, 3)))
    body = spheres(np.zeros((2, 3)), [0.1, 0.1])
    with pytest.raises(ValueError, match="one entry per occluder set"):
        sensor.capture(0.0, grid_keypoints(), [body], ignore=[None, None])
    with pytest.raises(ValueError, match="one index set per keypoint"):
        sensor.capture(0.0, grid_keypoints(), [body], ignore=[[(0,)] * 5])
    with pytest.raises(ValueError, match=r"ignore\[0\]\[3\]: capsule index 2 outside \[0, 2\)"):
        sensor.capture(0.0, grid_keypoints(), [body], ignore=[[()] * 3 + [(2,)] + [()] * 14])


def test_docstring_example_runs():
    assert doctest.testmod(sensor_module).failed == 0


# --- timing ----------------------------------------------------------------------------


def test_latency_queue_and_frame_clock():
    sensor = make_sensor(SensorConfig.nominal())
    period = sensor.period_s
    assert sensor.due(0.0)
    first = sensor.capture(0.0, grid_keypoints())
    assert first.t_available_s == pytest.approx(0.067)
    assert not sensor.due(0.5 * period)
    assert sensor.due(period)
    assert sensor.next_capture_s == pytest.approx(period)
    second = sensor.capture(period, grid_keypoints())
    assert sensor.pending == 2
    assert sensor.pop_available(0.066) == []
    assert sensor.pop_available(0.067) == [first]
    assert sensor.pop_available(1.0) == [second]
    assert sensor.pending == 0
    # Late or early captures take the nearest tick; the clock stays on multiples of the period.
    sensor.capture(2.4 * period, grid_keypoints())
    assert sensor.next_capture_s == pytest.approx(3 * period)
    sensor.capture(3 * period - 1e-6, grid_keypoints())
    assert sensor.next_capture_s == pytest.approx(4 * period)
    assert not sensor.due(3 * period + 0.01)
    sensor.reset(np.random.default_rng(0))
    assert sensor.pending == 0 and sensor.next_capture_s == 0.0


def test_determinism_same_seed_same_frames():
    occluder = spheres([[1.0, 0.1, 0.0]], [0.12])
    kp = grid_keypoints()
    runs = []
    for _ in range(2):
        sensor = make_sensor(SensorConfig.nominal(), seed=7)
        runs.append([sensor.capture(i / 30, kp + 0.01 * i, [occluder]) for i in range(20)])
    for a, b in zip(*runs, strict=True):
        np.testing.assert_array_equal(a.positions_m, b.positions_m)
        np.testing.assert_array_equal(a.confidence, b.confidence)
        np.testing.assert_array_equal(a.detected, b.detected)
    other = make_sensor(SensorConfig.nominal(), seed=8).capture(0.0, kp, [occluder])
    assert not np.array_equal(other.positions_m, runs[0][0].positions_m, equal_nan=True)


def test_switching_one_effect_off_keeps_the_others_random_numbers():
    kp = grid_keypoints()
    noisy = make_sensor(dataclasses.replace(QUIET, depth_noise_per_m=0.01, pixel_noise_px=2.0))
    depth_only = make_sensor(dataclasses.replace(QUIET, depth_noise_per_m=0.01))
    a = noisy.capture(0.0, kp)
    b = depth_only.capture(0.0, kp)
    depth_a = CAMERA.to_camera(a.positions_m)[:, 2]
    depth_b = CAMERA.to_camera(b.positions_m)[:, 2]
    np.testing.assert_allclose(depth_a, depth_b, atol=1e-12)


# --- field of view ---------------------------------------------------------------------


def test_field_of_view_and_depth_range():
    sensor = make_sensor(dataclasses.replace(QUIET, occlusion=False))
    kp = grid_keypoints()
    kp[0] = [0.2, 0.0, 0.0]  # closer than 0.3 m
    kp[1] = [3.2, 0.0, 0.0]  # beyond 3 m
    kp[2] = [-1.0, 0.0, 0.0]  # behind the camera
    kp[3] = [1.0, 2.0, 0.0]  # outside the horizontal field of view (about 43.5 deg)
    kp[4] = [1.0, 0.0, 0.7]  # outside the vertical field of view (29 deg)
    kp[5] = [1.0, 0.9, 0.0]  # inside (42 deg)
    kp[6] = np.nan
    frame = sensor.capture(0.0, kp)
    expected = np.ones(18, dtype=bool)
    expected[[0, 1, 2, 3, 4, 6]] = False
    np.testing.assert_array_equal(frame.detected, expected)
    assert np.isnan(frame.positions_m[~expected]).all()
    np.testing.assert_allclose(frame.positions_m[expected], kp[expected], atol=1e-12)
    np.testing.assert_array_equal(frame.confidence[~expected], 0.0)


def test_nan_keypoints_never_crash_or_warn():
    sensor = make_sensor(SensorConfig.nominal())
    kp = grid_keypoints()
    kp[[0, 5]] = np.nan
    kp[7, 1] = np.nan
    body = spheres([[1.0, 0, 0], [np.nan] * 3], [0.05, 0.1])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        frame = sensor.capture(0.0, kp, [body])
    assert not frame.detected[[0, 5, 7]].any()
    assert np.isfinite(frame.positions_m[frame.detected]).all()


# --- noise -----------------------------------------------------------------------------


def test_depth_and_pixel_noise_statistics():
    cfg = dataclasses.replace(QUIET, occlusion=False, depth_noise_per_m=0.01, pixel_noise_px=2.0)
    sensor = make_sensor(cfg, seed=3)
    kp = np.tile([[2.0, 0.0, 0.0]], (18, 1))
    errors = np.array([CAMERA.to_camera(sensor.capture(0.0, kp).positions_m) for _ in range(400)])
    errors = errors.reshape(-1, 3) - CAMERA.to_camera(kp[0])
    n = len(errors)  # 7200 samples: the standard deviation is within about 2.5 % (3 sigma)
    assert np.std(errors[:, 2]) == pytest.approx(0.04, rel=0.03)
    assert abs(np.mean(errors[:, 2])) < 3 * 0.04 / np.sqrt(n)
    lateral = 2.0 * 2.0 / CAMERA.intrinsics.fx_px  # sigma_px * z / f
    assert np.std(errors[:, 0]) == pytest.approx(lateral, rel=0.05)  # slightly more from depth
    frame = sensor.capture(0.0, kp)
    z = CAMERA.to_camera(frame.positions_m)[:, 2]
    f = 0.5 * (CAMERA.intrinsics.fx_px + CAMERA.intrinsics.fy_px)
    expected = np.sqrt(((0.01 * z**2) ** 2 + 2 * (2.0 * z / f) ** 2) / 3)
    np.testing.assert_allclose(frame.measurement_std_m, expected)


def test_dropout_rate():
    sensor = make_sensor(dataclasses.replace(QUIET, occlusion=False, dropout_probability=0.3))
    detected = np.array([sensor.capture(0.0, grid_keypoints()).detected for _ in range(300)])
    missed = 1.0 - detected.mean()
    assert missed == pytest.approx(0.3, abs=3 * np.sqrt(0.3 * 0.7 / detected.size))


# --- confidence ------------------------------------------------------------------------


def test_confidence_falls_at_border_and_far_and_threshold_drops():
    cfg = dataclasses.replace(
        QUIET, occlusion=False, confidence_model=True, confidence_noise_sd=0.0
    )
    sensor = make_sensor(cfg)
    k = CAMERA.intrinsics
    kp = grid_keypoints()
    wrist = COCO18_INDEX["r_wrist"]
    nose = COCO18_INDEX["nose"]
    # The wrist 10 px from the left image edge at 2 m depth: u = 10 -> y = (cx - 10) z / fx.
    kp[wrist] = [2.0, (k.cx_px - 10.0) * 2.0 / k.fx_px, 0.0]
    kp[nose] = [2.5, 0.0, 0.0]  # in the middle of the image, 2.5 m away
    frame = sensor.capture(0.0, kp)
    border = 0.7 + 0.3 * 10.0 / 40.0
    assert frame.confidence[wrist] == pytest.approx(0.75 * border)  # 0.58 < 0.6
    assert not frame.detected[wrist]
    assert frame.confidence[nose] == pytest.approx(0.9 * (1 - 0.2 * 0.5 / 1.0))  # 0.81
    assert frame.detected[nose]
    neck = COCO18_INDEX["neck"]
    assert frame.confidence[neck] == pytest.approx(0.9)  # well inside, at 2 m


# --- occlusion -------------------------------------------------------------------------


def test_occlusion_by_a_capsule_and_its_exceptions():
    sensor = make_sensor(QUIET)
    kp = grid_keypoints()
    target = kp[7]  # (2, y, z): sight line along it
    blocker = spheres([0.5 * target], [0.05])  # half-way along the sight line of keypoint 7
    # A sphere just behind keypoint 7 that holds it 2.5 cm deep: only the margin saves it.
    toucher = spheres([target * (1 + 0.05 / np.linalg.norm(target))], [0.075])
    frame = sensor.capture(0.0, kp, [blocker])
    assert not frame.detected[7]
    assert frame.detected.sum() == 17
    # The same capsule listed as keypoint 7's own part does not hide it.
    own = [(0,) if i == 7 else () for i in range(18)]
    assert sensor.capture(0.0, kp, [blocker], ignore=[own]).detected.all()
    # A capsule that only touches the keypoint within the margin does not hide it.
    assert sensor.capture(0.0, kp, [toucher]).detected[7]
    strict = make_sensor(dataclasses.replace(QUIET, occlusion_margin_m=0.0))
    assert not strict.capture(0.0, kp, [toucher]).detected[7]
    # Absent parts (NaN) hide nothing; occlusion off ignores occluders.
    absent = spheres([[np.nan] * 3], [0.05])
    assert sensor.capture(0.0, kp, [absent, blocker], ignore=[None, own]).detected.all()
    assert (
        make_sensor(dataclasses.replace(QUIET, occlusion=False))
        .capture(0.0, kp, [blocker])
        .detected.all()
    )


def test_keypoint_behind_an_edge_takes_the_occluder_depth():
    kp = grid_keypoints()
    kp[:, 1] -= 0.5  # keep the other sight lines away from the sphere
    kp[0] = [2.0, 0.0, 0.0]  # on the optical axis
    # Sphere of radius 0.1 whose surface reaches 1 cm over the sight line (edge band 2 cm).
    edge = spheres([[1.0, 0.09, 0.0]], [0.1])
    sensor = make_sensor(QUIET)
    frame = sensor.capture(0.0, kp, [edge])
    assert frame.detected[0]
    entry = 1.0 - np.sqrt(0.1**2 - 0.09**2)  # where the sight line enters the sphere
    np.testing.assert_allclose(frame.positions_m[0], [entry, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(frame.positions_m[1:], kp[1:], atol=1e-12)
    # With the option off the keypoint is dropped; deep behind an occluder it is dropped too.
    off = make_sensor(dataclasses.replace(QUIET, occluder_depth_at_edges=False))
    assert not off.capture(0.0, kp, [edge]).detected[0]
    deep = spheres([[1.0, 0.05, 0.0]], [0.1])
    assert not sensor.capture(0.0, kp, [deep]).detected[0]


def test_nothing_in_view_draws_the_same_random_numbers():
    sensor = make_sensor(SensorConfig.nominal(), seed=4)
    behind = np.tile([[-2.0, 0.0, 0.0]], (18, 1))  # behind the camera
    frame = sensor.capture(0.0, behind, [spheres([[1.0, 0, 0]], [0.1])])
    assert not frame.detected.any() and np.isnan(frame.positions_m).all()
    np.testing.assert_array_equal(frame.confidence, 0.0)
    assert np.isnan(frame.measurement_std_m).all() and sensor.pending == 1
    reference = np.random.default_rng(4)
    reference.standard_normal((4, 18))
    reference.random(18)
    assert sensor._rng.bit_generator.state == reference.bit_generator.state
