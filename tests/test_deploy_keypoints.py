"""Keypoint datagrams: golden bytes, round trips, malformed frames, the UDP receiver."""

from __future__ import annotations

import json
import struct
import threading
import time
import zlib
from pathlib import Path

import numpy as np
import pytest

from hri_env.hardware.keypoint_stream import (
    BINARY_SIZE,
    KeypointDecodeError,
    KeypointReceiver,
    KeypointSender,
    decode,
    encode_binary,
    encode_json,
    read_recording,
    replay_datagrams,
)
from hri_env.hardware.sim_source import SimulatedOperator, stream_simulated
from hri_env.perception.sensor import KeypointFrame
from hri_env.sim.cell_sim import sensor_camera


def _frame(seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    positions = rng.uniform(-1.0, 3.0, (18, 3)).astype(np.float32).astype(np.float64)
    confidence = rng.uniform(0.1, 1.0, 18).astype(np.float32).astype(np.float64)
    positions[5] = np.nan
    confidence[5] = 0.0
    return positions, confidence


def test_binary_golden_bytes():
    positions = np.zeros((18, 3))
    positions[0] = (0.5, -0.25, 2.0)
    confidence = np.zeros(18)
    confidence[0] = 0.75
    data = encode_binary(7, 1.5, positions, confidence)
    assert len(data) == BINARY_SIZE == 308
    head = b"HKP1" + (7).to_bytes(4, "little") + struct.pack("<d", 1.5)
    first = struct.pack("<4f", 0.5, -0.25, 2.0, 0.75)
    assert data[:16] == head
    assert data[16:32] == first
    assert data[32:304] == bytes(272)  # 17 rows of zeros (confidence 0: missing)
    assert data[304:] == zlib.crc32(data[:304]).to_bytes(4, "little")
    decoded = decode(data)
    assert decoded.frame == 7 and decoded.t_capture_s == 1.5
    assert decoded.detected.tolist() == [True] + [False] * 17
    assert np.isnan(decoded.positions_m[1:]).all()


@pytest.mark.parametrize("encode", [encode_binary, encode_json])
def test_round_trip(encode):
    positions, confidence = _frame()
    decoded = decode(encode(123456, 1.7e9 + 0.25, positions, confidence))
    assert decoded.frame == 123456
    assert decoded.t_capture_s == 1.7e9 + 0.25
    assert decoded.detected.sum() == 17 and not decoded.detected[5]
    ok = decoded.detected
    np.testing.assert_allclose(decoded.positions_m[ok], positions[ok], atol=1e-6)
    np.testing.assert_allclose(decoded.confidence[ok], confidence[ok], atol=1e-6)


def test_json_null_and_nan_rows_are_missing():
    positions, confidence = _frame()
    document = json.loads(encode_json(1, 2.0, positions, confidence))
    assert document["keypoints"][5] is None
    document["keypoints"][3] = [float("nan"), 0.0, 1.0, 0.9]  # json allows NaN literals
    document["keypoints"][4] = [0.0, 0.0, 1.0, 1.5]  # confidence beyond 1
    decoded = decode(json.dumps(document).encode())
    assert decoded.detected.sum() == 15
    assert not decoded.detected[[3, 4, 5]].any()


@pytest.mark.parametrize(
    ("data", "expected"),
    [
        (b"", "non-empty"),
        (b"XXXX" + bytes(304), "magic"),
        (b"HKP1" + bytes(100), "308 bytes"),
        (b"{not json", "invalid JSON"),
        (b'{"format": "other"}', "format"),
        (b'{"format":"hri-keypoints/1","frame":-1,"t_capture_s":0,"keypoints":[]}', "counter"),
        (b'{"format":"hri-keypoints/1","frame":1,"t_capture_s":"x","keypoints":[]}', "number"),
        (b'{"format":"hri-keypoints/1","frame":1,"t_capture_s":0,"keypoints":[]}', "18 keypoint"),
        (
            b'{"format":"hri-keypoints/1","frame":1,"t_capture_s":0,"keypoints":['
            + b",".join([b"[1,2]"] * 18)
            + b"]}",
            "row 0",
        ),
    ],
)
def test_malformed_datagrams_raise_clean_errors(data, expected):
    with pytest.raises(KeypointDecodeError, match=expected):
        decode(data)


def test_binary_corruption_and_nan_time():
    positions, confidence = _frame()
    data = bytearray(encode_binary(1, 2.0, positions, confidence))
    data[40] ^= 0x10
    with pytest.raises(KeypointDecodeError, match="CRC-32"):
        decode(bytes(data))
    with pytest.raises(KeypointDecodeError, match="finite capture time"):
        decode(encode_binary(1, float("nan"), positions, confidence))


def test_fuzzed_datagrams_never_escape():
    rng = np.random.default_rng(3)
    positions, confidence = _frame()
    seeds = [
        encode_binary(1, 2.0, positions, confidence),
        encode_json(1, 2.0, positions, confidence),
    ]
    for i in range(3000):
        data = bytearray(seeds[i % 2])
        for _ in range(rng.integers(1, 4)):
            data[rng.integers(len(data))] = rng.integers(256)
        if i % 7 == 0:
            data = data[: rng.integers(len(data))]
        try:
            decoded = decode(bytes(data))
        except KeypointDecodeError:
            continue
        assert np.isfinite(decoded.positions_m[decoded.detected]).all()


def _send_all(receiver: KeypointReceiver, datagrams: list[bytes]) -> None:
    with KeypointSender(receiver.address, sensor_camera_for_tests()) as sender:
        for data in datagrams:
            sender.send_bytes(data)


def sensor_camera_for_tests():
    from hri_env.cell import load_cell

    return sensor_camera(load_cell())


def _drain(receiver: KeypointReceiver) -> list[int]:
    frames = []
    while (got := receiver.receive(0.2)) is not None:
        frames.append(got.datagram.frame)
    return frames


def test_receiver_drops_duplicates_reordered_malformed_and_stale():
    positions, confidence = _frame()
    now = time.time()
    fresh = [encode_binary(k, now, positions, confidence) for k in range(6)]
    datagrams = [
        fresh[0],
        fresh[0],  # duplicate
        fresh[2],
        fresh[1],  # late (reordered)
        b"garbage",
        encode_binary(3, now - 5.0, positions, confidence),  # stale: 5 s old
        encode_json(4, now, positions, confidence),
        fresh[5],
    ]
    with KeypointReceiver(max_age_s=1.0) as receiver:
        _send_all(receiver, datagrams)
        assert _drain(receiver) == [0, 2, 4, 5]
        stats = receiver.stats
        assert (stats.datagrams, stats.accepted) == (8, 4)
        assert (stats.duplicates, stats.reordered, stats.malformed, stats.stale) == (1, 1, 1, 1)
        assert "magic" in stats.errors[0]


def test_receiver_accepts_a_restarted_sender():
    positions, confidence = _frame()
    now = time.time()
    with KeypointReceiver() as receiver:
        _send_all(
            receiver, [encode_binary(k, now, positions, confidence) for k in (5000, 5001, 0, 1)]
        )
        assert _drain(receiver) == [5000, 5001, 0, 1]
        assert receiver.stats.restarts == 1


def test_receiver_times_out():
    with KeypointReceiver() as receiver:
        start = time.monotonic()
        assert receiver.receive(0.05) is None
        assert 0.04 <= time.monotonic() - start < 1.0


def test_sender_frame_is_the_base_frame_through_the_extrinsics():
    camera = sensor_camera_for_tests()
    base = np.tile([0.8, 0.1, 1.0], (18, 1)) + np.arange(18)[:, None] * 0.01
    detected = np.ones(18, bool)
    detected[2] = False
    frame = KeypointFrame(
        0.0, 0.0, np.where(detected[:, None], base, np.nan), np.full(18, 0.8), detected
    )
    with KeypointReceiver() as receiver, KeypointSender(receiver.address, camera) as sender:
        sender.send(frame, time.time())
        got = receiver.receive(1.0)
    assert got is not None
    back = got.datagram.to_base(camera)
    assert back.detected.tolist() == detected.tolist()
    np.testing.assert_allclose(back.positions_m[detected], base[detected], atol=1e-5)  # float32


def test_simulated_stream_over_udp(tmp_path, paper_cell):
    source = SimulatedOperator(paper_cell, "replace_object", seed=1, sensor="perfect")
    stop = threading.Event()
    receiver = KeypointReceiver(max_age_s=5.0)  # read after the stream ends
    with receiver, KeypointSender(receiver.address, source.camera) as sender:
        start = time.time()
        sent = stream_simulated(source, sender, start, 0.3, stop=stop)
        frames = []
        while (got := receiver.receive(0.1)) is not None:
            frames.append(got)
    assert 8 <= sent <= 11  # 30 Hz for 0.3 s
    assert [f.datagram.frame for f in frames] == list(range(sent))
    # Captured on the camera's frame clock (as the simulation does), whenever the loop ran.
    ticks = [f.datagram.t_capture_s - start for f in frames]
    np.testing.assert_allclose(ticks, np.arange(sent) / 30.0, atol=1e-5)
    first = frames[0].datagram
    t = first.t_capture_s - start
    true = source.keypoints_at(t)
    np.testing.assert_allclose(first.to_base(source.camera).positions_m, true, atol=1e-5)
    # A recording replays at fresh times with fresh counters.
    path = tmp_path / "rec.jsonl"
    path.write_text(
        "\n".join(
            encode_json(
                f.datagram.frame,
                f.datagram.t_capture_s,
                f.datagram.positions_m,
                f.datagram.confidence,
            ).decode()
            for f in frames
        )
    )
    replayed = list(replay_datagrams(read_recording(path), 100.0))
    assert [decode(d).frame for _, d in replayed] == list(range(sent))
    assert replayed[0][0] == 100.0
    assert decode(replayed[1][1]).t_capture_s == pytest.approx(
        100.0 + (frames[1].datagram.t_capture_s - first.t_capture_s)
    )


def test_simulated_frames_go_out_when_they_become_available(paper_cell):
    """Capture + the sensor's latency, as the simulation makes them available (not polled)."""
    source = SimulatedOperator(paper_cell, "replace_object", seed=1, sensor="nominal")
    latency_s = source.sensor.config.latency_s
    receiver = KeypointReceiver(max_age_s=5.0)
    with receiver, KeypointSender(receiver.address, source.camera) as sender:
        start = time.time()
        thread = threading.Thread(
            target=stream_simulated,
            args=(source, sender, start, 1.0),
            kwargs={"stop": threading.Event()},
        )
        thread.start()
        ages = []
        while (got := receiver.receive(0.3)) is not None:
            ages.append(got.age_s)
        thread.join()
    assert len(ages) >= 25
    assert latency_s <= np.median(ages) < latency_s + 0.002  # polled every 5 ms: +2.5 ms


def test_the_simulated_camera_was_streaming_before_the_start(paper_cell):
    """The frames captured before t = 0 that arrive after it, then the sensor's, draw for draw."""
    source = SimulatedOperator(paper_cell, "replace_object", seed=3, sensor="nominal")
    early = source.frames_before_start(None)
    period_s = 1.0 / 30.0
    np.testing.assert_allclose([f.t_capture_s for f in early], [-2 * period_s, -period_s])
    assert all(f.t_available_s >= 0.0 for f in early)
    assert early[0].t_available_s - 2 * period_s < 0.0  # the one before was delivered before 0
    twin = SimulatedOperator(paper_cell, "replace_object", seed=3, sensor="nominal")
    for k in range(5):  # the frames from 0 on: those of a source without the early ones
        source.capture(k * period_s, None)
        twin.capture(k * period_s, None)
    for a, b in zip(source.sensor.pop_available(1.0), twin.sensor.pop_available(1.0), strict=True):
        np.testing.assert_array_equal(a.positions_m, b.positions_m)
    perfect = SimulatedOperator(paper_cell, "replace_object", seed=3, sensor="perfect")
    assert perfect.frames_before_start(None) == []  # no latency: the frame of 0 is there at 0


def test_the_simulated_source_plans_its_operator_before_streaming(paper_cell):
    # A visit planned on the frame path held a frame back 30-70 ms (a 135 ms gap once,
    # past the 100 ms missing-frame watchdog); the source plans the run's visits first.
    source = SimulatedOperator(paper_cell, "replace_object", seed=0, sensor="perfect")
    source.plan_ahead(40.0)
    planned = source.operator.visits
    assert len(planned) >= 1
    for k in range(40 * 30):
        source.keypoints_at(k / 30.0)
    assert source.operator.visits == planned
    clips = Path(__file__).resolve().parents[1] / "assets" / "motions" / "PickPlaceCloseHuman"
    recorded = SimulatedOperator(paper_cell, f"motions:{clips}")
    recorded.plan_ahead(40.0)  # nothing to plan: a no-op
