"""Simulated RGB-D keypoint sensor: a RealSense D435 with a 2D pose estimator (FACTS 5).

One capture turns the true COCO-18 keypoints into what the perception pipeline of the
method delivers: each keypoint is seen through the camera (field of view and depth
range), hidden by the robot's links or the person's own body, detected in the image with
pixel noise and a confidence, looked up in the depth image with distance-dependent depth
noise (or, just behind an occluding edge, with the depth of the occluder), dropped below
the confidence threshold, deprojected into the base frame and delivered after the
pipeline latency. ``SensorConfig.perfect()`` switches every effect off.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, fields
from typing import Final, TypeGuard

import numpy as np

from hri_env.geometry import CapsuleSet
from hri_env.keypoints import COCO18
from hri_env.perception.camera import PinholeCamera
from hri_env.perception.occlusion import IgnoreSets, Occlusion
from hri_env.type_aliases import BoolArray, FloatArray

NUM_KEYPOINTS: Final[int] = len(COCO18)

DEFAULT_BASE_CONFIDENCE: Final[dict[str, float]] = {
    "nose": 0.90,
    "neck": 0.90,
    "r_shoulder": 0.85,
    "r_elbow": 0.80,
    "r_wrist": 0.75,
    "l_shoulder": 0.85,
    "l_elbow": 0.80,
    "l_wrist": 0.75,
    "r_hip": 0.75,
    "r_knee": 0.75,
    "r_ankle": 0.70,
    "l_hip": 0.75,
    "l_knee": 0.75,
    "l_ankle": 0.70,
    "r_eye": 0.88,
    "l_eye": 0.88,
    "r_ear": 0.80,
    "l_ear": 0.80,
}
"""Confidence of a keypoint seen well (assumed, typical of OpenPose): head and trunk
points are found more reliably than the distal limb points."""

_BOOL_FIELDS: Final = ("field_of_view", "occlusion", "occluder_depth_at_edges", "confidence_model")
_NON_NEGATIVE_FIELDS: Final = (
    "latency_s",
    "failure_time_s",
    "pixel_noise_px",
    "depth_noise_per_m",
    "occlusion_margin_m",
    "edge_band_m",
    "confidence_noise_sd",
    "border_margin_px",
)
_UNIT_FIELDS: Final = (
    "border_confidence_factor",
    "far_confidence_factor",
    "dropout_probability",
    "confidence_threshold",
)


@dataclass(frozen=True)
class SensorConfig:
    """Parameters of the keypoint sensor; each effect can be switched off on its own.

    Attributes:
        frame_rate_hz: Capture rate (the D435 streams up to 90 fps, 30 typical).
        latency_s: Capture-to-availability delay (camera + pose estimator); 0 = none.
        pixel_noise_px: Standard deviation of the 2D keypoint position in the image.
        depth_noise_per_m: ``c`` of the depth noise ``sigma_z = c z^2`` (1/m); 0.01 gives
            0.04 m = 2 % of the distance at 2 m.
        field_of_view: Only keypoints inside the image and the depth range are seen.
        occlusion: Keypoints hidden by an occluder capsule are not seen.
        occlusion_margin_m: Length of the sight line next to the keypoint that is not
            tested, so that a surface the keypoint sits on does not hide it.
        occluder_depth_at_edges: A keypoint hidden only by the edge of occluders (the
            sight line within ``edge_band_m`` of their silhouette) is still detected in the
            image but takes the depth of the occluder instead of being dropped.
        edge_band_m: Width of that edge band.
        confidence_model: Model the estimator's confidence (else every seen keypoint
            has confidence 1).
        base_confidence: Confidence of each COCO-18 keypoint when seen well.
        confidence_noise_sd: Random spread of the confidence from frame to frame.
        border_margin_px: Width of the image border in which confidence falls off.
        border_confidence_factor: Confidence factor at the very edge of the image.
        far_start_m: Depth beyond which confidence falls off towards the camera's range.
        far_confidence_factor: Confidence factor at the camera's maximum depth.
        dropout_probability: Chance that a seen keypoint is missed anyway.
        confidence_threshold: Detections below this confidence are dropped (0.6 in the
            method); 0 keeps everything.
        failure_time_s: From this time on the sensor delivers no frame at all (a failed
            camera: a fault, not "nobody there"); None: it never fails.
    """

    frame_rate_hz: float = 30.0
    latency_s: float = 0.067
    pixel_noise_px: float = 2.0
    depth_noise_per_m: float = 0.01
    field_of_view: bool = True
    occlusion: bool = True
    occlusion_margin_m: float = 0.03
    occluder_depth_at_edges: bool = True
    edge_band_m: float = 0.02
    confidence_model: bool = True
    base_confidence: tuple[float, ...] = tuple(DEFAULT_BASE_CONFIDENCE[n] for n in COCO18)
    confidence_noise_sd: float = 0.05
    border_margin_px: float = 40.0
    border_confidence_factor: float = 0.7
    far_start_m: float = 2.0
    far_confidence_factor: float = 0.8
    dropout_probability: float = 0.02
    confidence_threshold: float = 0.6
    failure_time_s: float | None = None

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == "failure_time_s" and value is None:
                continue
            if f.name in _BOOL_FIELDS:
                if not isinstance(value, bool):
                    raise ValueError(f"SensorConfig.{f.name} must be True or False, got {value!r}")
            elif f.name == "base_confidence":
                ok = len(value) == NUM_KEYPOINTS and all(_in_unit(v) for v in value)
                if not ok:
                    raise ValueError(
                        f"SensorConfig.base_confidence must be {NUM_KEYPOINTS} numbers in [0, 1] "
                        f"(COCO-18 order), got {value!r}"
                    )
            elif not _is_real(value):
                raise ValueError(f"SensorConfig.{f.name} must be a finite number, got {value!r}")
        if self.frame_rate_hz <= 0:
            raise ValueError(f"SensorConfig.frame_rate_hz must be > 0, got {self.frame_rate_hz}")
        if self.far_start_m <= 0:
            raise ValueError(f"SensorConfig.far_start_m must be > 0, got {self.far_start_m}")
        for name in _NON_NEGATIVE_FIELDS:
            if getattr(self, name) is not None and getattr(self, name) < 0:
                raise ValueError(f"SensorConfig.{name} must be >= 0, got {getattr(self, name)}")
        for name in _UNIT_FIELDS:
            if not _in_unit(getattr(self, name)):
                raise ValueError(
                    f"SensorConfig.{name} must be within [0, 1], got {getattr(self, name)}"
                )

    @classmethod
    def nominal(cls) -> SensorConfig:
        """The D435 + pose estimator of the method, with the defaults above."""
        return cls()

    @classmethod
    def perfect(cls) -> SensorConfig:
        """Every effect off: exact keypoints, no latency, no dropout, no occlusion."""
        return cls(
            latency_s=0.0,
            pixel_noise_px=0.0,
            depth_noise_per_m=0.0,
            field_of_view=False,
            occlusion=False,
            occluder_depth_at_edges=False,
            confidence_model=False,
            dropout_probability=0.0,
            confidence_threshold=0.0,
        )

    @property
    def period_s(self) -> float:
        """Time between captures."""
        return 1.0 / self.frame_rate_hz

    def depth_sigma_m(self, depth_m: FloatArray | float) -> FloatArray:
        """Standard deviation of a depth reading, ``c z^2``."""
        depth = np.asarray(depth_m, dtype=float)
        return self.depth_noise_per_m * depth * depth


def _is_real(value: object) -> TypeGuard[int | float]:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def _in_unit(value: object) -> bool:
    return _is_real(value) and 0.0 <= value <= 1.0


@dataclass(frozen=True)
class KeypointFrame:
    """One frame of observed keypoints, in the robot base frame.

    Attributes:
        t_capture_s: When the image was taken (the time the positions refer to).
        t_available_s: When the frame reaches the controller (capture + latency).
        positions_m: (18, 3) COCO-18 keypoints; NaN rows where not detected.
        confidence: (18,) estimator confidence; 0 where the keypoint was not seen at all.
        detected: (18,) True where ``positions_m`` holds a measurement.
        measurement_std_m: (18,) per-axis standard deviation of each measurement, from the
            noise model at the measured depth (NaN where not detected); None when unknown.
    """

    t_capture_s: float
    t_available_s: float
    positions_m: FloatArray
    confidence: FloatArray
    detected: BoolArray
    measurement_std_m: FloatArray | None = None


def view_parameters(config: SensorConfig, camera: PinholeCamera) -> FloatArray:
    """A camera's row of the capture kernel's constants (``sensor_kernel.PARAMS``)."""
    from hri_env.perception.sensor_kernel import PARAMS  # numba: never loaded by a parser

    k = camera.intrinsics
    mean_focal_px = 0.5 * (k.fx_px + k.fy_px)
    margin = config.border_margin_px
    far_span_m = k.max_depth_m - config.far_start_m
    far_slope = (1.0 - config.far_confidence_factor) / far_span_m if far_span_m > 0 else 0.0
    values = {
        "fx_px": k.fx_px,
        "fy_px": k.fy_px,
        "cx_px": k.cx_px,
        "cy_px": k.cy_px,
        "width_px": float(k.width_px),
        "height_px": float(k.height_px),
        "min_depth_m": k.min_depth_m,
        "max_depth_m": k.max_depth_m,
        "field_of_view": float(config.field_of_view),
        "dropout_probability": config.dropout_probability,
        "confidence_model": float(config.confidence_model),
        "border_margin_px": margin,
        "border_slope": (1.0 - config.border_confidence_factor) / margin if margin > 0 else 0.0,
        "border_confidence_factor": config.border_confidence_factor,
        "far_slope": far_slope,
        "far_start_m": config.far_start_m,
        "far_offset": 1.0 + far_slope * config.far_start_m,
        "confidence_noise_sd": config.confidence_noise_sd,
        "confidence_threshold": config.confidence_threshold,
        # Scales of the standard normal draws: lateral offset per metre of depth (u, v)
        # and the depth noise coefficient.
        "noise_u": config.pixel_noise_px / k.fx_px,
        "noise_v": config.pixel_noise_px / k.fy_px,
        "noise_z": config.depth_noise_per_m,
        # Per-axis variance over z^2: a third of the depth's and two of the lateral's.
        "axial_sq_third": config.depth_noise_per_m**2 / 3.0,
        "lateral_sq_third": 2.0 * (config.pixel_noise_px / mean_focal_px) ** 2 / 3.0,
    }
    return np.array([float(values[name]) for name in PARAMS])


class KeypointSensor:
    """The camera + pose estimator: true keypoints in, delayed noisy detections out.

    Args:
        config: Sensor parameters.
        camera: The camera model and its pose.

    Example:
        >>> from hri_env.perception.camera import CameraIntrinsics, PinholeCamera
        >>> cam = PinholeCamera(CameraIntrinsics.d435(), (2.0, 0.0, 1.2), (0.0, 0.0, 0.8))
        >>> sensor = KeypointSensor(SensorConfig.perfect(), cam)
        >>> sensor.reset(np.random.default_rng(0))
        >>> frame = sensor.capture(0.0, np.zeros((18, 3)))
        >>> bool(frame.detected.all()), frame.t_available_s
        (True, 0.0)
    """

    def __init__(self, config: SensorConfig, camera: PinholeCamera) -> None:
        self.config = config
        self.camera = camera
        self._base_confidence = np.asarray(config.base_confidence, dtype=float)
        self._params = view_parameters(config, camera)[None]
        self._period_s = config.period_s
        self._rng: np.random.Generator | None = None
        self._queue: deque[KeypointFrame] = deque()
        self._next_capture_s = 0.0
        self._occlusion = Occlusion(
            camera.position_m,
            margin_m=config.occlusion_margin_m,
            edge_band_m=config.edge_band_m if config.occluder_depth_at_edges else None,
        )

    @property
    def period_s(self) -> float:
        """Time between captures."""
        return self.config.period_s

    @property
    def next_capture_s(self) -> float:
        """Time of the next capture on the frame clock (multiples of the period)."""
        return self._next_capture_s

    @property
    def next_available_s(self) -> float:
        """When the oldest frame not yet available becomes so (inf: none pending)."""
        return self._queue[0].t_available_s if self._queue else math.inf

    @property
    def pending(self) -> int:
        """Number of captured frames not yet available."""
        return len(self._queue)

    def reset(self, rng: np.random.Generator) -> None:
        """Start a new episode: empty the latency queue, restart the frame clock at 0.

        Args:
            rng: The only source of randomness of the sensor.
        """
        if not isinstance(rng, np.random.Generator):
            raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
        self._rng = rng
        self._queue.clear()
        self._next_capture_s = 0.0

    def due(self, t_s: float) -> bool:
        """Whether a capture is due at ``t_s`` (clock ticks at multiples of the period)."""
        return t_s >= self._next_capture_s - 1e-9

    def capture(
        self,
        t_s: float,
        true_keypoints_m: FloatArray,
        occluders: Sequence[CapsuleSet] = (),
        ignore: Sequence[IgnoreSets | None] | None = None,
    ) -> KeypointFrame:
        """Take one frame and queue it until it is available.

        Args:
            t_s: Capture time.
            true_keypoints_m: (18, 3) true COCO-18 keypoints in the base frame (NaN rows:
                keypoints that do not exist, never detected).
            occluders: Capsule sets that can hide keypoints (robot links, body parts).
                Capsules with NaN end points (absent parts) hide nothing.
            ignore: One entry per occluder set: None, or for each keypoint the indices (in
                that set) of the capsules that may not hide it, e.g. the body model's
                ``keypoint_parts``.

        Returns:
            The frame (also queued; see :meth:`pop_available`).

        Raises:
            RuntimeError: Before :meth:`reset`.
            ValueError: Bad keypoint shape, or ``ignore`` not matching ``occluders``.
        """
        rng = self._rng
        if rng is None:
            raise RuntimeError("KeypointSensor.capture called before reset(rng)")
        kp = np.asarray(true_keypoints_m, dtype=float)
        if kp.shape != (NUM_KEYPOINTS, 3):
            raise ValueError(f"true_keypoints_m must have shape (18, 3), got {kp.shape}")
        cfg = self.config
        cam = self.camera
        # The same draws every frame, whatever is switched off: switching one effect off
        # leaves the random numbers of the others unchanged.
        normals = rng.standard_normal((4, NUM_KEYPOINTS))
        uniforms = rng.random(NUM_KEYPOINTS)
        if cfg.failure_time_s is not None and t_s >= cfg.failure_time_s:
            return self._queue_frame(t_s, np.full((NUM_KEYPOINTS, 3), np.nan), None)

        from hri_env.perception import sensor_kernel  # numba: never loaded by a parser

        pc = (kp - cam.position_m) @ cam.rotation
        views = pc[None]
        z_safe = np.empty((1, NUM_KEYPOINTS))
        uv = np.empty((1, NUM_KEYPOINTS, 2))
        seen_views = np.empty((1, NUM_KEYPOINTS), dtype=np.bool_)
        sensor_kernel.project(views, self._params, z_safe, uv, seen_views)
        seen = seen_views[0]
        if not seen.any():  # nothing in view (or nobody there): nothing to detect
            return self._queue_frame(t_s, np.full((NUM_KEYPOINTS, 3), np.nan), seen)
        z = pc[:, 2]
        depth_read = z
        if cfg.occlusion and occluders:
            hidden, edge_rows, edge_depth = self._occlusion.hidden(kp, pc, occluders, ignore)
            seen &= ~hidden
            if edge_rows is not None:
                depth_read = z.copy()
                depth_read[edge_rows] = edge_depth
        detected = np.empty((1, NUM_KEYPOINTS), dtype=np.bool_)
        confidence = np.empty((1, NUM_KEYPOINTS))
        offset = np.empty((1, NUM_KEYPOINTS, 3))
        std = np.empty((1, NUM_KEYPOINTS))
        sensor_kernel.measure(
            views,
            z_safe,
            uv,
            depth_read[None],
            np.array([depth_read is not z]),
            seen_views,
            normals[None],
            uniforms[None],
            self._base_confidence[None],
            self._params,
            detected,
            confidence,
            offset,
            std,
        )
        # The noisy measurement, written as an offset from the true point (the same
        # algebra as deprojecting the noisy pixel at the noisy depth) so that a sensor
        # without noise returns the true keypoints bit for bit.
        positions = offset[0] @ cam.rotation.T
        positions += kp
        if not detected.all():
            positions[~detected[0]] = np.nan
        return self._queue_frame(t_s, positions, detected[0], confidence[0], std[0])

    def _queue_frame(
        self,
        t_s: float,
        positions: FloatArray,
        detected: BoolArray | None,
        confidence: FloatArray | None = None,
        std: FloatArray | None = None,
    ) -> KeypointFrame:
        """Queue a captured frame and move the frame clock on.

        ``detected`` None: a failed sensor's capture, which is not queued (no frame ever
        becomes available); ``confidence`` or ``std`` None: nothing detected.
        """
        t_capture_s = float(t_s)
        frame = KeypointFrame(
            t_capture_s=t_capture_s,
            t_available_s=t_capture_s + self.config.latency_s,
            positions_m=positions,
            confidence=np.zeros(NUM_KEYPOINTS) if confidence is None else confidence,
            detected=np.zeros(NUM_KEYPOINTS, dtype=bool) if detected is None else detected,
            measurement_std_m=np.full(NUM_KEYPOINTS, np.nan) if std is None else std,
        )
        if detected is not None:
            self._queue.append(frame)
        # This capture takes the clock tick nearest to it (callers may capture a little
        # early or late); the next one is due a period later.
        period = self._period_s
        self._next_capture_s = (round(t_capture_s / period) + 1) * period
        return frame

    def pop_available(self, t_s: float) -> list[KeypointFrame]:
        """Frames that have become available by ``t_s``, oldest first, removed from the queue."""
        out = []
        while self._queue and self._queue[0].t_available_s <= t_s + 1e-12:
            out.append(self._queue.popleft())
        return out
