import dataclasses
import doctest
import warnings

import numpy as np
import pytest
from filterpy.common import Q_discrete_white_noise
from filterpy.kalman import KalmanFilter

from hri_env.perception import tracker as tracker_module
from hri_env.perception.camera import CameraIntrinsics, PinholeCamera
from hri_env.perception.sensor import KeypointFrame, KeypointSensor, SensorConfig
from hri_env.perception.tracker import CHI2_3DOF_999, KeypointTracker, TrackerConfig

DT = 1 / 30


def frame(t, positions, detected=None, std=0.02):
    positions = np.asarray(positions, dtype=float)
    n = len(positions)
    detected = np.ones(n, dtype=bool) if detected is None else np.asarray(detected)
    positions = np.where(detected[:, None], positions, np.nan)
    std = None if std is None else np.broadcast_to(np.asarray(std, dtype=float), (n,)).copy()
    return KeypointFrame(t, t + 0.067, positions, np.ones(n), detected, std)


def constant_velocity_run(
    tracker, n_frames, v=(0.8, -0.3, 0.1), noise_m=0.02, seed=0, p0=(0, 0, 1)
):
    rng = np.random.default_rng(seed)
    v = np.asarray(v)
    est = None
    for i in range(n_frames):
        t = i * DT
        true = np.asarray(p0) + v * t
        est = tracker.update(frame(t, [true + rng.normal(0, noise_m, 3)], std=noise_m))
    return est, np.asarray(p0) + v * (n_frames - 1) * DT


# --- the filterpy reference ------------------------------------------------------------


class FilterpyReference:
    """The tracker's logic, with one filterpy KalmanFilter (state x vx y vy z vz) per keypoint."""

    def __init__(self, cfg: TrackerConfig, n: int):
        self.cfg, self.n = cfg, n
        self.filters = [None] * n
        self.last = [-np.inf] * n
        self.rejections = [0] * n
        self.t = None
        self.gated = 0
        self.restarts = 0

    def start(self, i, z, r):
        kf = KalmanFilter(dim_x=6, dim_z=3)
        kf.x = np.array([z[0], 0, z[1], 0, z[2], 0], dtype=float)
        kf.P = np.kron(np.eye(3), np.diag([r, self.cfg.initial_velocity_std_mps**2]))
        kf.H = np.zeros((3, 6))
        kf.H[0, 0] = kf.H[1, 2] = kf.H[2, 4] = 1.0
        self.filters[i] = kf
        self.rejections[i] = 0
        self.last[i] = self.t

    def update(self, fr: KeypointFrame):
        cfg = self.cfg
        dt = 0.0 if self.t is None else fr.t_capture_s - self.t
        self.t = fr.t_capture_s
        var = cfg.accel_noise_std_mps2**2
        f = np.kron(np.eye(3), np.array([[1.0, dt], [0.0, 1.0]]))
        q = Q_discrete_white_noise(dim=2, dt=max(dt, 1e-9), var=var, block_size=3)
        for i in range(self.n):
            kf = self.filters[i]
            if kf is not None and dt > 0:
                kf.predict(F=f, Q=q)
            z = fr.positions_m[i]
            if not (fr.detected[i] and np.isfinite(z).all()):
                continue
            std = fr.measurement_std_m[i]
            r = max(std**2, cfg.min_measurement_std_m**2) if np.isfinite(std) else None
            r = cfg.default_measurement_std_m**2 if r is None else r
            if kf is None:
                self.start(i, z, r)
                continue
            r_matrix = np.eye(3) * r
            y = z - kf.H @ kf.x
            d2 = y @ np.linalg.solve(kf.H @ kf.P @ kf.H.T + r_matrix, y)
            if d2 <= cfg.gate_chi2:
                kf.update(z, R=r_matrix)
                self.rejections[i] = 0
                self.last[i] = self.t
            else:
                self.gated += 1
                self.rejections[i] += 1
                if self.rejections[i] >= cfg.reinit_after_rejections:
                    self.restarts += 1
                    self.start(i, z, r)
        for i in range(self.n):
            if self.filters[i] is not None and self.t - self.last[i] > cfg.lost_timeout_s:
                self.filters[i] = None


def test_batched_tracker_matches_filterpy_per_keypoint():
    rng = np.random.default_rng(42)
    cfg = TrackerConfig(lost_timeout_s=0.2)
    n = 8
    tracker = KeypointTracker(cfg, n)
    reference = FilterpyReference(cfg, n)
    true = rng.uniform(-1, 1, (n, 3))
    vel = rng.normal(0, 0.5, (n, 3))
    t = 0.0
    lost = 0
    for step in range(200):
        t += DT * rng.uniform(0.5, 1.5)  # jittered frame times
        vel += rng.normal(0, 0.3, (n, 3))
        true = true + vel * DT
        z = true + rng.normal(0, 0.02, (n, 3))
        outliers = rng.random(n) < 0.05
        z[outliers] += rng.normal(0, 0.5, (int(outliers.sum()), 3))
        detected = rng.random(n) > 0.2
        detected[: 3 if (step // 40) % 2 else 0] = False  # long gaps: loss and recovery
        std = rng.uniform(0.005, 0.05, n)
        std[rng.random(n) < 0.1] = np.nan
        fr = KeypointFrame(t, t, np.where(detected[:, None], z, np.nan), np.ones(n), detected, std)
        before = [f is not None for f in reference.filters]
        est = tracker.update(fr)
        reference.update(fr)
        after = [f is not None for f in reference.filters]
        lost += sum(b and not a for a, b in zip(after, before, strict=True))
        np.testing.assert_array_equal(est.valid, after)
        for i in np.flatnonzero(after):
            kf = reference.filters[i]
            np.testing.assert_allclose(est.positions_m[i], kf.x[[0, 2, 4]], rtol=0, atol=1e-9)
            np.testing.assert_allclose(est.velocities_mps[i], kf.x[[1, 3, 5]], rtol=0, atol=1e-9)
            np.testing.assert_allclose(est.position_std_m[i] ** 2, kf.P[0, 0], rtol=1e-9, atol=0)
            np.testing.assert_allclose(np.diag(kf.P)[[0, 2, 4]], kf.P[0, 0], rtol=1e-12)
            np.testing.assert_allclose(est.velocity_std_mps[i] ** 2, kf.P[1, 1], rtol=1e-9, atol=0)
        assert np.isnan(est.positions_m[~est.valid]).all()
    # The sequence exercised every branch.
    assert reference.gated > 50 and reference.restarts > 0 and lost > 0


def test_process_noise_is_filterpys():
    tracker = KeypointTracker(TrackerConfig(accel_noise_std_mps2=7.0))
    for dt in (0.001, DT, 0.1, 0.7):
        q = Q_discrete_white_noise(dim=2, dt=dt, var=49.0)
        np.testing.assert_allclose(
            tracker.process_noise(dt), [q[0, 0], q[0, 1], q[1, 1]], rtol=1e-14
        )


def test_default_gate_is_the_chi_square_quantile():
    chi2 = pytest.importorskip("scipy.stats").chi2
    assert chi2.ppf(0.999, 3) == pytest.approx(CHI2_3DOF_999, abs=1e-3)
    assert TrackerConfig().gate_chi2 == CHI2_3DOF_999


# --- behaviour -------------------------------------------------------------------------


def test_converges_to_a_constant_velocity_target():
    tracker = KeypointTracker(TrackerConfig(), num_keypoints=1)
    est, true = constant_velocity_run(tracker, 90, noise_m=0.002)  # 3 s, precise measurements
    np.testing.assert_allclose(est.velocities_mps[0], [0.8, -0.3, 0.1], atol=0.1)
    np.testing.assert_allclose(est.positions_m[0], true, atol=0.01)
    assert est.valid[0] and est.age_s[0] == 0.0
    # Prediction extrapolates along the velocity (latency compensation).
    ahead = tracker.predict(est.t_s + 0.1)
    np.testing.assert_allclose(
        ahead.positions_m[0] - est.positions_m[0], 0.1 * est.velocities_mps[0]
    )
    assert ahead.age_s[0] == pytest.approx(0.1)


def test_reported_uncertainty_matches_the_errors():
    # Motion that follows the model (piecewise constant white acceleration, the process
    # behind Q_discrete_white_noise) and noise as stated: normalized errors have unit RMS.
    rng = np.random.default_rng(3)
    cfg = TrackerConfig()
    tracker = KeypointTracker(cfg, num_keypoints=1)
    true, v = np.zeros(3), np.zeros(3)
    pos_err, vel_err = [], []
    for i in range(1500):
        if i:
            a = rng.normal(0, cfg.accel_noise_std_mps2, 3)
            true = true + v * DT + 0.5 * a * DT**2
            v = v + a * DT
        est = tracker.update(frame(i * DT, [true + rng.normal(0, 0.02, 3)], std=0.02))
        if i >= 60:
            pos_err.append((est.positions_m[0] - true) / est.position_std_m[0])
            vel_err.append((est.velocities_mps[0] - v) / est.velocity_std_mps[0])
    assert np.sqrt(np.mean(np.square(pos_err))) == pytest.approx(1.0, abs=0.1)
    assert np.sqrt(np.mean(np.square(vel_err))) == pytest.approx(1.0, abs=0.1)
    assert est.position_std_m[0] < 0.02  # better than one measurement


def test_uncertainty_grows_during_a_dropout_and_shrinks_on_return():
    tracker = KeypointTracker(TrackerConfig(), num_keypoints=1)
    est, _ = constant_velocity_run(tracker, 60)
    stds = [est.position_std_m[0]]
    t0 = est.t_s
    for i in range(1, 10):  # 0.3 s without detections
        est = tracker.update(frame(t0 + i * DT, [[np.nan] * 3], detected=[False]))
        stds.append(est.position_std_m[0])
        assert est.valid[0]
    assert np.all(np.diff(stds) > 0)
    assert all(
        np.diff([tracker.predict(est.t_s + dt).position_std_m[0] for dt in (0, 0.05, 0.1)]) > 0
    )
    truth = np.array([0.0, 0.0, 1.0]) + np.array([0.8, -0.3, 0.1]) * (t0 + 10 * DT)
    est = tracker.update(frame(t0 + 10 * DT, [truth]))
    assert est.position_std_m[0] < stds[-1]
    np.testing.assert_allclose(est.positions_m[0], truth, atol=0.03)


def test_an_outlier_is_gated_and_a_real_jump_restarts_the_track():
    cfg = TrackerConfig()
    tracker = KeypointTracker(cfg, num_keypoints=1)
    est, _ = constant_velocity_run(tracker, 60, v=(0, 0, 0), noise_m=0.01, p0=(0.5, 0, 1))
    t = est.t_s
    jump = np.array([[1.0, 0.0, 1.0]])  # 0.5 m away
    for k in (1, 2):
        prior = tracker.predict(t + k * DT)
        est = tracker.update(frame(t + k * DT, jump, std=0.01))
        # Gated out: the estimate is the prediction, as if nothing had been measured.
        np.testing.assert_array_equal(est.positions_m, prior.positions_m)
        np.testing.assert_array_equal(est.position_std_m, prior.position_std_m)
        assert est.age_s[0] == pytest.approx(k * DT)
    # The third consecutive rejection is taken as a real move: the track restarts there.
    est = tracker.update(frame(t + 3 * DT, jump, std=0.01))
    np.testing.assert_array_equal(est.positions_m[0], jump[0])
    np.testing.assert_array_equal(est.velocities_mps[0], 0.0)
    assert est.velocity_std_mps[0] == pytest.approx(cfg.initial_velocity_std_mps)


def test_lost_after_timeout_and_recovered_on_reappearance():
    cfg = TrackerConfig(lost_timeout_s=0.3)
    tracker = KeypointTracker(cfg, num_keypoints=2)
    tracker.update(frame(0.0, [[0, 0, 1], [1, 0, 1]]))
    est = tracker.update(frame(0.3, [[0, 0, 1], [1, 0, 1]], detected=[True, False]))
    assert est.valid.all()  # exactly at the timeout: still tracked
    assert tracker.predict(0.3 + 1e-6).valid.tolist() == [True, False]
    est = tracker.update(frame(0.31, [[0, 0, 1], [1, 0, 1]], detected=[True, False]))
    assert est.valid.tolist() == [True, False]
    assert np.isnan(est.positions_m[1]).all() and np.isnan(est.velocities_mps[1]).all()
    assert np.isnan(est.position_std_m[1])
    assert est.age_s[1] == pytest.approx(0.31)
    est = tracker.update(frame(0.5, [[0, 0, 1], [2, 0, 1]]))
    assert est.valid.all()
    np.testing.assert_array_equal(est.positions_m[1], [2, 0, 1])
    np.testing.assert_array_equal(est.velocities_mps[1], 0.0)


def test_never_seen_keypoints_and_empty_tracker():
    tracker = KeypointTracker()
    est = tracker.predict(1.0)
    assert not est.valid.any() and np.isnan(est.positions_m).all() and np.isinf(est.age_s).all()
    assert tracker.time_s is None
    kp = np.zeros((18, 3))
    detected = np.zeros(18, dtype=bool)
    detected[0] = True
    est = tracker.update(frame(0.0, kp, detected))
    assert est.valid.tolist() == [True] + [False] * 17
    assert np.isinf(est.age_s[1:]).all()


def test_nan_inputs_never_reach_valid_outputs():
    tracker = KeypointTracker(num_keypoints=3)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        tracker.update(frame(0.0, [[0, 0, 1], [1, 0, 1], [2, 0, 1]]))
        # Detected but NaN positions (a buggy source), and a NaN noise estimate.
        bad = KeypointFrame(
            DT,
            DT,
            np.array([[np.nan, 0, 1], [1.01, 0, 1], [np.inf, 0, 1]]),
            np.ones(3),
            np.ones(3, dtype=bool),
            np.array([0.02, np.nan, 0.02]),
        )
        est = tracker.update(bad)
        later = tracker.predict(2 * DT)
    for e in (est, later):
        assert e.valid.all()
        assert np.isfinite(e.positions_m).all() and np.isfinite(e.velocities_mps).all()
        assert np.isfinite(e.position_std_m).all()
    assert est.positions_m[1, 0] > 1.0  # the finite measurement was used
    assert est.age_s[0] == pytest.approx(DT) and est.age_s[1] == 0.0


def test_missing_noise_estimate_uses_the_default():
    tracker = KeypointTracker(TrackerConfig(default_measurement_std_m=0.05), num_keypoints=1)
    est = tracker.update(frame(0.0, [[0, 0, 1]], std=None))
    assert est.position_std_m[0] == pytest.approx(0.05)
    est = tracker.update(frame(DT, [[0, 0, 1]], std=0.001))  # floored at 0.02
    tracker2 = KeypointTracker(TrackerConfig(default_measurement_std_m=0.05), num_keypoints=1)
    tracker2.update(frame(0.0, [[0, 0, 1]], std=None))
    est2 = tracker2.update(frame(DT, [[0, 0, 1]], std=0.02))
    assert est.position_std_m[0] == est2.position_std_m[0]


def test_determinism_and_reset():
    def run(tracker):
        rng = np.random.default_rng(5)
        out = []
        for i in range(60):
            det = rng.random(18) > 0.3
            out.append(tracker.update(frame(i * DT, rng.normal(0, 0.05, (18, 3)), det)))
        return out

    tracker = KeypointTracker()
    first = run(tracker)
    tracker.reset()
    second = run(tracker)
    third = run(KeypointTracker())
    for a, b, c in zip(first, second, third, strict=True):
        for name in ("positions_m", "velocities_mps", "position_std_m", "valid", "age_s"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
            np.testing.assert_array_equal(getattr(a, name), getattr(c, name))


def test_filter_reduces_sensor_noise_end_to_end():
    camera = PinholeCamera(CameraIntrinsics.d435(), (2.5, 0.0, 1.5), (0.0, 0.0, 1.0))
    cfg = dataclasses.replace(SensorConfig.nominal(), dropout_probability=0.05)
    sensor = KeypointSensor(cfg, camera)
    sensor.reset(np.random.default_rng(11))
    tracker = KeypointTracker()
    base = np.random.default_rng(12).uniform(-0.3, 0.3, (18, 3)) + np.array([0.3, 0.0, 1.0])
    velocity = np.array([0.3, 0.2, 0.0])
    raw, filtered, stale, predicted = [], [], [], []
    for i in range(120):
        t = i * DT
        truth = base + velocity * t
        for fr in sensor.pop_available(t):
            est = tracker.update(fr)
            if fr.t_capture_s > 1.0:
                ok = fr.detected & est.valid
                past = base + velocity * fr.t_capture_s
                raw.append(fr.positions_m[ok] - past[ok])
                filtered.append(est.positions_m[ok] - past[ok])
                stale.append(fr.positions_m[ok] - truth[ok])
                predicted.append(tracker.predict(t).positions_m[ok] - truth[ok])
        sensor.capture(t, truth)

    def rms(errors):
        return np.sqrt(np.mean(np.concatenate(errors) ** 2))

    assert rms(filtered) < 0.9 * rms(raw)  # filtering removes noise
    assert rms(predicted) < 0.9 * rms(stale)  # prediction makes up for the latency


# --- errors ----------------------------------------------------------------------------


def test_usage_errors():
    tracker = KeypointTracker(num_keypoints=1)
    tracker.update(frame(1.0, [[0, 0, 1]]))
    with pytest.raises(ValueError, match="capture order"):
        tracker.update(frame(0.5, [[0, 0, 1]]))
    with pytest.raises(ValueError, match="back in time"):
        tracker.predict(0.9)
    with pytest.raises(ValueError, match=r"shape \(1, 3\)"):
        tracker.update(frame(2.0, [[0, 0, 1], [0, 0, 1]]))
    with pytest.raises(ValueError, match=r"measurement_std_m must have shape \(1,\)"):
        tracker.update(
            KeypointFrame(2.0, 2.0, np.zeros((1, 3)), np.ones(1), np.ones(1, bool), np.ones(2))
        )
    with pytest.raises(ValueError, match="num_keypoints"):
        KeypointTracker(num_keypoints=0)


@pytest.mark.parametrize(
    ("changes", "field"),
    [
        ({"accel_noise_std_mps2": 0.0}, "accel_noise_std_mps2"),
        ({"lost_timeout_s": -1.0}, "lost_timeout_s"),
        ({"gate_chi2": float("inf")}, "gate_chi2"),
        ({"reinit_after_rejections": 0}, "reinit_after_rejections"),
        ({"reinit_after_rejections": 2.5}, "reinit_after_rejections"),
        ({"min_measurement_std_m": "0.02"}, "min_measurement_std_m"),
    ],
)
def test_invalid_config_names_the_field(changes, field):
    with pytest.raises(ValueError, match=f"TrackerConfig.{field}"):
        TrackerConfig(**changes)


def test_docstring_example_runs():
    assert doctest.testmod(tracker_module).failed == 0


def test_ingest_and_positions_at_match_update_and_predict_bit_for_bit():
    rng = np.random.default_rng(11)
    rows = np.array([0, 1, 2, 3, 5, 14, 17])
    full, lean = KeypointTracker(), KeypointTracker()
    for i in range(90):
        detected = rng.random(18) > (0.9 if 30 <= i < 50 else 0.2)  # a long dropout too
        jump = 0.5 if i == 60 else 0.0  # gated out, then restarted
        fr = frame(i * DT, rng.normal(0, 0.02, (18, 3)) + jump, detected)
        full.update(fr)
        lean.ingest(fr)
        t_now = i * DT + 0.067
        est = full.predict(t_now)
        positions, velocities = lean.positions_at(t_now)
        np.testing.assert_array_equal(positions, est.positions_m)
        np.testing.assert_array_equal(velocities, est.velocities_mps)
        sub_positions, sub_velocities = lean.positions_at(t_now, rows)
        np.testing.assert_array_equal(sub_positions, est.positions_m[rows])
        np.testing.assert_array_equal(sub_velocities, est.velocities_mps[rows])


def test_positions_at_before_any_frame_and_back_in_time():
    tracker = KeypointTracker(num_keypoints=2)
    positions, velocities = tracker.positions_at(0.5, np.array([1]))
    assert positions.shape == velocities.shape == (1, 3) and np.isnan(positions).all()
    tracker.ingest(frame(1.0, [[0, 0, 1], [1, 0, 1]]))
    positions, _ = tracker.positions_at(1.0)
    positions[:] = 99.0  # the caller owns the arrays
    np.testing.assert_array_equal(tracker.positions_at(1.0)[0], [[0, 0, 1], [1, 0, 1]])
    with pytest.raises(ValueError, match="back in time"):
        tracker.positions_at(0.9)


def test_frames_without_detections_or_tracks_only_move_the_time():
    tracker, reference = KeypointTracker(num_keypoints=2), KeypointTracker(num_keypoints=2)
    empty = [frame(i * DT, [[0, 0, 1], [1, 0, 1]], detected=[False, False]) for i in range(5)]
    for fr in empty:
        tracker.ingest(fr)
    assert tracker.time_s == empty[-1].t_capture_s
    with pytest.raises(ValueError, match="capture order"):
        tracker.ingest(empty[0])
    first = frame(5 * DT, [[0, 0, 1], [1, 0, 1]])
    est, ref = tracker.update(first), reference.update(first)
    for name in ("positions_m", "velocities_mps", "position_std_m", "valid"):
        np.testing.assert_array_equal(getattr(est, name), getattr(ref, name))
