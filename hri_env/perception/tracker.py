"""Keypoint tracker: a constant-velocity Kalman filter per keypoint, batched in numpy.

Each keypoint has a position and a velocity per axis; the axes are independent with the
same constant-velocity (white-acceleration) structure and an isotropic measurement
noise, so one 2 x 2 covariance per keypoint serves all three axes. The process noise
comes from filterpy's ``Q_discrete_white_noise``; the tests run
``filterpy.kalman.KalmanFilter`` per keypoint side by side (agreement to 1e-9).

Why batched: one ``filterpy.kalman.KalmanFilter`` per keypoint costs about 23 µs per
predict + update, so 18 keypoints cost about 410 µs per frame (12 keypoints: 270 µs),
above the 150 µs per-frame budget. The batched filter updates all 18 keypoints in about
50 µs and predicts them in about 15 µs (docs/perception.md gives the measurements).

Beyond the filter: measurements are gated by their Mahalanobis distance against a
chi-square threshold (3 degrees of freedom), a keypoint without measurements is
predicted with growing uncertainty and declared lost after a timeout, and a track whose
measurements are gated out several times in a row restarts at the new measurement.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Final

import numpy as np
from filterpy.common import Q_discrete_white_noise
from numpy.typing import NDArray

from hri_env.keypoints import COCO18
from hri_env.perception.sensor import KeypointFrame
from hri_env.type_aliases import BoolArray, FloatArray

CHI2_3DOF_999: Final[float] = 16.266
"""Chi-square quantile for 3 degrees of freedom at probability 0.999."""

_UNIT_Q: Final = Q_discrete_white_noise(dim=2, dt=1.0, var=1.0)
"""Process noise of the white-acceleration model for dt = 1 s and unit variance:
Q(dt, var) = var * _UNIT_Q * [[dt^4, dt^3], [dt^3, dt^2]]."""


@dataclass(frozen=True)
class TrackerConfig:
    """Parameters of the keypoint tracker.

    Attributes:
        accel_noise_std_mps2: Standard deviation of the white acceleration of the
            constant-velocity model. Human arm accelerations peak at 20-50 m/s^2 (FACTS 4);
            5 m/s^2 trades lag in such peaks for a velocity noise of about 0.25 m/s.
        min_measurement_std_m: Floor of the per-axis measurement standard deviation (the
            pose estimator's own error, which the depth noise model does not cover).
        default_measurement_std_m: Per-axis measurement standard deviation for frames that
            carry none.
        initial_velocity_std_mps: Velocity uncertainty of a new track (walking speed 1.6 m/s).
        gate_chi2: Measurements with a squared Mahalanobis distance above this are outliers
            (default: chi-square, 3 degrees of freedom, 0.999).
        reinit_after_rejections: A track whose measurements were gated out this many times
            in a row restarts at the latest one (the keypoint really moved).
        lost_timeout_s: A keypoint without an accepted measurement for longer is lost.
    """

    accel_noise_std_mps2: float = 5.0
    min_measurement_std_m: float = 0.02
    default_measurement_std_m: float = 0.04
    initial_velocity_std_mps: float = 1.6
    gate_chi2: float = CHI2_3DOF_999
    reinit_after_rejections: int = 3
    lost_timeout_s: float = 0.5

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == "reinit_after_rejections":
                ok = isinstance(value, int) and not isinstance(value, bool) and value >= 1
                if not ok:
                    raise ValueError(
                        f"TrackerConfig.{f.name} must be an integer >= 1, got {value!r}"
                    )
                continue
            ok = isinstance(value, int | float) and not isinstance(value, bool)
            if not ok or not math.isfinite(value) or value <= 0:
                raise ValueError(
                    f"TrackerConfig.{f.name} must be a finite number > 0, got {value!r}"
                )


@dataclass(frozen=True)
class TrackedKeypoints:
    """Filtered keypoints at one time, in the robot base frame.

    Attributes:
        t_s: The time the estimate refers to.
        positions_m: (K, 3) positions; NaN rows for keypoints not tracked (never seen or lost).
        velocities_mps: (K, 3) velocities; NaN where not tracked.
        position_std_m: (K,) per-axis position standard deviation; NaN where not tracked.
        velocity_std_mps: (K,) per-axis velocity standard deviation; NaN where not tracked.
        valid: (K,) True where the keypoint is tracked.
        age_s: (K,) time since the last accepted measurement (inf if never measured).
    """

    t_s: float
    positions_m: FloatArray
    velocities_mps: FloatArray
    position_std_m: FloatArray
    velocity_std_mps: FloatArray
    valid: BoolArray
    age_s: FloatArray


class KeypointTracker:
    """Constant-velocity Kalman filters for all keypoints at once.

    Args:
        config: Tracker parameters.
        num_keypoints: Number of keypoints per frame (18 for COCO-18).

    Example:
        >>> import numpy as np
        >>> from hri_env.perception.sensor import KeypointFrame
        >>> tracker = KeypointTracker(TrackerConfig(), num_keypoints=1)
        >>> for i in range(10):
        ...     t = i / 30
        ...     frame = KeypointFrame(t, t, np.array([[0.5 * t, 0.0, 1.0]]), np.ones(1),
        ...                           np.ones(1, bool), np.full(1, 0.02))
        ...     est = tracker.update(frame)
        >>> bool(est.valid[0]), round(float(est.velocities_mps[0, 0]), 1)
        (True, 0.5)
    """

    def __init__(self, config: TrackerConfig | None = None, num_keypoints: int = len(COCO18)):
        self.config = config if config is not None else TrackerConfig()
        if not isinstance(num_keypoints, int) or num_keypoints < 1:
            raise ValueError(f"num_keypoints must be a positive integer, got {num_keypoints!r}")
        self.num_keypoints = num_keypoints
        self._accel_var = self.config.accel_noise_std_mps2**2
        self._init_vel_var = self.config.initial_velocity_std_mps**2
        self._min_var = self.config.min_measurement_std_m**2
        self._default_var = max(self.config.default_measurement_std_m**2, self._min_var)
        self.reset()

    def reset(self) -> None:
        """Forget every track (a new episode)."""
        n = self.num_keypoints
        self._t: float | None = None
        # Positions and velocities in one array, so the Kalman correction of both is one
        # numpy call; _pos and _vel are views of it.
        self._state = np.zeros((2, n, 3))
        self._pos, self._vel = self._state
        self._p00 = np.zeros(n)  # position variance (per axis)
        self._p01 = np.zeros(n)  # position-velocity covariance
        self._p11 = np.zeros(n)  # velocity variance
        self._active = np.zeros(n, dtype=bool)
        self._last_measured_s = np.full(n, -np.inf)
        self._rejections = np.zeros(n, dtype=np.int64)

    @property
    def time_s(self) -> float | None:
        """Time of the filter state (the capture time of the last frame), None before any."""
        return self._t

    def process_noise(self, dt_s: float) -> tuple[float, float, float]:
        """Entries (q00, q01, q11) of the per-axis process noise over ``dt_s``.

        Equal to ``filterpy.common.Q_discrete_white_noise(2, dt_s, accel variance)``.
        """
        dt2 = dt_s * dt_s
        scale = self._accel_var
        return (
            scale * _UNIT_Q[0, 0] * dt2 * dt2,
            scale * _UNIT_Q[0, 1] * dt2 * dt_s,
            scale * _UNIT_Q[1, 1] * dt2,
        )

    def update(self, frame: KeypointFrame) -> TrackedKeypoints:
        """Fold in one frame (at its capture time) and return the estimate at that time.

        Args:
            frame: Detections; rows that are not detected or not finite are ignored.

        Returns:
            The filtered keypoints at ``frame.t_capture_s``.

        Raises:
            ValueError: Wrong array shapes, or a frame older than the filter state.
        """
        self.ingest(frame)
        return self.predict(frame.t_capture_s)

    def ingest(self, frame: KeypointFrame) -> None:
        """Fold in one frame (at its capture time) without building an estimate.

        :meth:`update` without its result: for callers that estimate at another time
        (:meth:`positions_at` after the latency), one estimate fewer per frame.

        Raises:
            ValueError: Wrong array shapes, or a frame older than the filter state.
        """
        n = self.num_keypoints
        z = np.asarray(frame.positions_m, dtype=float)
        if z.shape != (n, 3):
            raise ValueError(f"frame.positions_m must have shape ({n}, 3), got {z.shape}")
        t = float(frame.t_capture_s)
        if self._t is not None and not t >= self._t - 1e-12:
            raise ValueError(f"frames must arrive in capture order: got t={t} after t={self._t}")
        has = np.asarray(frame.detected, dtype=bool) & np.isfinite(z).all(axis=1)
        if not (has.any() or self._active.any()):
            # Nothing tracked and nothing to start: only the time moves. The state of
            # inactive tracks is never read; a restart overwrites all of it.
            self._t = t
            return
        if self._t is not None and t > self._t:
            self._predict_state(t - self._t)
        self._t = t

        r_var = self._measurement_variance(frame.measurement_std_m, n)
        cfg = self.config
        # Gate, then the Kalman update of every axis. Rows that are not updated get a zero
        # gain, which leaves their state exactly as it was.
        y = z - self._pos
        y[~has] = 0.0
        s = self._p00 + r_var
        d2 = (y * y).sum(axis=1) / s
        tracked = has & self._active
        within = d2 <= cfg.gate_chi2  # rows without a measurement have d2 = 0
        accept = tracked & within
        restart = has & ~self._active
        # Count consecutive rejections (frames without a measurement keep the count).
        self._rejections[accept] = 0
        if not within.all():
            reject = tracked & ~within
            self._rejections[reject] += 1
            restart |= reject & (self._rejections >= cfg.reinit_after_rejections)
        if accept.any():
            gain = np.where(accept, 1.0 / s, 0.0)
            gains = np.empty((2, n))  # written in place: np.stack costs ~10 us
            k0 = np.multiply(self._p00, gain, out=gains[0])
            k1 = np.multiply(self._p01, gain, out=gains[1])
            # x += K y for positions (k0) and velocities (k1) in one call.
            self._state += gains[:, :, None] * y
            # P = (I - K H) P, symmetric for this 2 x 2 structure.
            one_minus_k0 = 1.0 - k0
            self._p11 = self._p11 - k1 * self._p01
            self._p00 = one_minus_k0 * self._p00
            self._p01 = one_minus_k0 * self._p01
        if restart.any():
            self._pos[restart] = z[restart]
            self._vel[restart] = 0.0
            self._p00[restart] = r_var[restart]
            self._p01[restart] = 0.0
            self._p11[restart] = self._init_vel_var
            self._active |= restart
            self._rejections[restart] = 0
        self._last_measured_s[accept | restart] = t
        self._active &= t - self._last_measured_s <= cfg.lost_timeout_s

    def predict(self, t_s: float) -> TrackedKeypoints:
        """The estimate extrapolated to ``t_s`` (no measurement; the state is not changed).

        Use it to compensate the sensor latency: predict to the current time.

        Raises:
            ValueError: ``t_s`` is earlier than the filter state.
        """
        n = self.num_keypoints
        t_s = float(t_s)
        if self._t is None:
            nan3 = np.full((n, 3), np.nan)
            nan1 = np.full(n, np.nan)
            invalid = np.zeros(n, dtype=bool)
            return TrackedKeypoints(
                t_s, nan3, nan3.copy(), nan1, nan1.copy(), invalid, np.full(n, np.inf)
            )
        dt = t_s - self._t
        if dt < -1e-12:
            raise ValueError(f"cannot predict back in time: t_s={t_s} before t={self._t}")
        age = t_s - self._last_measured_s
        valid = self._active & (age <= self.config.lost_timeout_s)
        if dt > 0.0:
            q00, _, q11 = self.process_noise(dt)
            positions = self._pos + self._vel * dt
            p00 = self._p00 + dt * (2.0 * self._p01 + dt * self._p11) + q00
            p11 = self._p11 + q11
        else:
            positions, p00, p11 = self._pos, self._p00, self._p11
        rows = valid[:, None]
        return TrackedKeypoints(
            t_s=t_s,
            positions_m=np.where(rows, positions, np.nan),
            velocities_mps=np.where(rows, self._vel, np.nan),
            position_std_m=np.where(valid, np.sqrt(p00), np.nan),
            velocity_std_mps=np.where(valid, np.sqrt(p11), np.nan),
            valid=valid,
            age_s=age,
        )

    def positions_at(
        self, t_s: float, rows: NDArray[np.intp] | None = None
    ) -> tuple[FloatArray, FloatArray]:
        """Positions and velocities extrapolated to ``t_s`` (NaN where not tracked).

        The part of :meth:`predict` a controller needs, without the uncertainties.

        Args:
            t_s: Time of the estimate (not before the filter state).
            rows: Keypoints to return (e.g. the observed subset); all when None.

        Returns:
            ``(positions_m, velocities_mps)``, each (len(rows), 3), new arrays.

        Raises:
            ValueError: ``t_s`` is earlier than the filter state.
        """
        n = self.num_keypoints if rows is None else len(rows)
        if self._t is None:
            return np.full((n, 3), np.nan), np.full((n, 3), np.nan)
        t_s = float(t_s)
        dt = t_s - self._t
        if dt < -1e-12:
            raise ValueError(f"cannot predict back in time: t_s={t_s} before t={self._t}")
        if not self._active.any():  # nothing tracked (nobody in view for a while)
            return np.full((n, 3), np.nan), np.full((n, 3), np.nan)
        valid = self._active & (t_s - self._last_measured_s <= self.config.lost_timeout_s)
        positions = self._pos + self._vel * dt if dt > 0.0 else self._pos.copy()
        velocities = self._vel
        if rows is not None:
            positions, velocities, valid = positions[rows], velocities[rows], valid[rows]
        else:
            velocities = velocities.copy()
        if not valid.all():
            lost = ~valid
            positions[lost] = np.nan
            velocities[lost] = np.nan
        return positions, velocities

    def last_measured_s(self, rows: NDArray[np.intp] | None = None) -> FloatArray:
        """Per keypoint (of ``rows``; all when None), when it was last measured (-inf: never)."""
        times = self._last_measured_s if rows is None else self._last_measured_s[rows]
        return times.copy()

    def _predict_state(self, dt: float) -> None:
        """Advance every track by ``dt`` (x = F x, P = F P F^T + Q)."""
        q00, q01, q11 = self.process_noise(dt)
        self._pos += self._vel * dt
        self._p00 = self._p00 + dt * (2.0 * self._p01 + dt * self._p11) + q00
        self._p01 = self._p01 + dt * self._p11 + q01
        self._p11 = self._p11 + q11

    def _measurement_variance(self, std_m: FloatArray | None, n: int) -> FloatArray:
        """Per-keypoint measurement variance: the frame's, floored; the default when unknown."""
        if std_m is None:
            return np.full(n, self._default_var)
        std = np.asarray(std_m, dtype=float)
        if std.shape != (n,):
            raise ValueError(f"frame.measurement_std_m must have shape ({n},), got {std.shape}")
        return np.where(np.isfinite(std), np.maximum(std * std, self._min_var), self._default_var)
