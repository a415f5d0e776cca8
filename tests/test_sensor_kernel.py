"""The compiled capture: the numpy formulation's digits, view by view."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hri_env.geometry import CapsuleSet
from hri_env.perception import sensor_kernel
from hri_env.perception.camera import CameraIntrinsics, PinholeCamera
from hri_env.perception.sensor import KeypointSensor, SensorConfig, view_parameters

CAMERA = PinholeCamera(CameraIntrinsics.d435(), (2.0, 0.0, 1.2), (0.0, 0.0, 0.8))


def numpy_capture(sensor: KeypointSensor, kp, normals, uniforms, hidden):
    """The capture's arithmetic as numpy array calls (the formulation before the kernel).

    ``hidden``: (18,) keypoints the occluders hide (no occluder edges).
    """
    cfg, k = sensor.config, CAMERA.intrinsics
    focal, centre = np.array([k.fx_px, k.fy_px]), np.array([k.cx_px, k.cy_px])
    size = np.array([float(k.width_px), float(k.height_px)])
    pc = (kp - CAMERA.position_m) @ CAMERA.rotation
    z = pc[:, 2]
    z_safe = z if z.all() else np.where(z != 0.0, z, 1.0)
    uv = pc[:, :2] / z_safe[:, None] * focal + centre
    if cfg.field_of_view:
        seen = (z >= k.min_depth_m) & (z <= k.max_depth_m)
        seen &= ((uv >= 0.0) & (uv < size)).all(axis=1)
    else:
        seen = np.isfinite(z)
    seen &= ~hidden
    seen &= uniforms >= cfg.dropout_probability
    if cfg.confidence_model:
        confidence = np.asarray(cfg.base_confidence, dtype=float)
        if cfg.border_margin_px > 0:
            ramp = np.minimum(uv, size - uv).min(axis=1)
            ramp = np.minimum(np.maximum(ramp, 0.0), cfg.border_margin_px)
            slope = (1.0 - cfg.border_confidence_factor) / cfg.border_margin_px
            confidence = (ramp * slope + cfg.border_confidence_factor) * confidence
        far_slope = (1.0 - cfg.far_confidence_factor) / (k.max_depth_m - cfg.far_start_m)
        far = np.minimum(np.maximum(z, cfg.far_start_m), k.max_depth_m)
        confidence = ((1.0 + far_slope * cfg.far_start_m) - far * far_slope) * confidence
        confidence = normals[3] * cfg.confidence_noise_sd + confidence
        confidence = np.minimum(np.maximum(confidence, 0.0), 1.0)
        confidence[~seen] = 0.0
        detected = seen & (confidence >= cfg.confidence_threshold)
    else:
        confidence = seen.astype(float)
        detected = seen if cfg.confidence_threshold <= 1.0 else np.zeros_like(seen)
    scale = np.array(
        [[cfg.pixel_noise_px / k.fx_px], [cfg.pixel_noise_px / k.fy_px], [cfg.depth_noise_per_m]]
    )
    noise = normals[:3] * scale
    dz = z * z * noise[2]
    z_read = z + dz
    dz /= z_safe
    offset = pc * dz[:, None]
    offset[:, :2] += noise[:2].T * z_read[:, None]
    positions = offset @ CAMERA.rotation.T + kp
    mean_focal = 0.5 * (k.fx_px + k.fy_px)
    lateral = 2.0 * (cfg.pixel_noise_px / mean_focal) ** 2 / 3.0
    std = np.sqrt(z_read * z_read * (cfg.depth_noise_per_m**2 / 3.0) + lateral) * z_read
    positions[~detected] = np.nan
    std[~detected] = np.nan
    return positions, detected, confidence, std


def random_keypoints(rng: np.random.Generator, i: int) -> np.ndarray:
    kp = rng.normal(size=(18, 3)) * 0.7 + np.array([0.6, 0.0, 0.6])
    if i % 5 == 0:
        kp[rng.integers(0, 18)] = np.nan  # an absent keypoint
    if i % 9 == 0:
        kp[4] = CAMERA.position_m + CAMERA.rotation[:, 0]  # depth 0 in the camera
    return kp


@pytest.mark.parametrize("field_of_view", [True, False])
@pytest.mark.parametrize("confidence_model", [True, False])
@pytest.mark.parametrize("border_margin_px", [0.0, 40.0])
def test_a_capture_has_the_digits_of_the_numpy_formulation(
    field_of_view, confidence_model, border_margin_px
):
    config = dataclasses.replace(
        SensorConfig(),
        field_of_view=field_of_view,
        confidence_model=confidence_model,
        border_margin_px=border_margin_px,
        occluder_depth_at_edges=False,
    )
    sensor = KeypointSensor(config, CAMERA)
    sensor.reset(np.random.default_rng(7))
    draws = np.random.default_rng(7)
    rng = np.random.default_rng(1)
    occluder = CapsuleSet(("a",), np.array([[1.4, 0.0, 0.9]]), np.array([[1.4, 0.3, 0.9]]), [0.1])
    compared = 0
    for i in range(400):
        kp = random_keypoints(rng, i)
        occluders = [occluder] if i % 2 else []
        frame = sensor.capture(i / 30.0, kp, occluders)
        normals, uniforms = draws.standard_normal((4, 18)), draws.random(18)
        pc = (kp - CAMERA.position_m) @ CAMERA.rotation
        hidden = np.zeros(18, dtype=bool)
        if occluders:
            hidden, _, _ = sensor._occlusion.hidden(kp, pc, occluders, None)
        if frame.measurement_std_m is None:  # nothing in view
            assert not frame.detected.any()
            continue
        positions, detected, confidence, std = numpy_capture(sensor, kp, normals, uniforms, hidden)
        for got, expected in zip(
            (frame.positions_m, frame.detected, frame.confidence, frame.measurement_std_m),
            (positions, detected, confidence, std),
            strict=True,
        ):
            assert got.tobytes() == expected.tobytes()
        compared += 1
    assert compared > 100


def test_views_stacked_are_each_view_alone():
    """The leading view axis (cells or cameras): a batch of views is each view's call."""
    rng = np.random.default_rng(3)
    configs = [
        SensorConfig(),
        SensorConfig.perfect(),
        dataclasses.replace(SensorConfig(), dropout_probability=0.5),
    ]
    params = np.stack([view_parameters(c, CAMERA) for c in configs])
    base = np.stack([np.asarray(c.base_confidence, dtype=float) for c in configs])
    views = len(configs)
    pc = np.stack(
        [(random_keypoints(rng, i) - CAMERA.position_m) @ CAMERA.rotation for i in range(views)]
    )
    normals, uniforms = rng.standard_normal((views, 4, 18)), rng.random((views, 18))
    edge = np.array([False, True, False])
    depth = pc[:, :, 2] + np.where(edge[:, None], 0.05, 0.0)

    def run(index):
        z_safe, uv = np.empty((len(index), 18)), np.empty((len(index), 18, 2))
        seen = np.empty((len(index), 18), dtype=bool)
        sensor_kernel.project(pc[index], params[index], z_safe, uv, seen)
        out = (
            np.empty((len(index), 18), dtype=bool),
            np.empty((len(index), 18)),
            np.empty((len(index), 18, 3)),
            np.empty((len(index), 18)),
        )
        sensor_kernel.measure(
            pc[index],
            z_safe,
            uv,
            depth[index],
            edge[index],
            seen,
            normals[index],
            uniforms[index],
            base[index],
            params[index],
            *out,
        )
        return (z_safe, uv, seen, *out)

    together = run(np.arange(views))
    for v in range(views):
        alone = run(np.array([v]))
        for a, b in zip(together, alone, strict=True):
            assert a[v].tobytes() == b[0].tobytes()
