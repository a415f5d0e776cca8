"""Keypoint datagrams: what a camera + pose-estimator process sends the deploy runner.

One UDP datagram per camera frame, COCO-18 keypoints in the *camera* frame
(x right, y down, z along the optical axis, metres), a confidence per keypoint,
the capture time (seconds, Unix epoch: ``time.time()`` of the host that took the
image) and a frame counter (uint32, +1 per frame). Two encodings, told apart by
their first byte:

- binary (308 bytes, little-endian): ``b"HKP1"``, ``uint32 frame``,
  ``float64 t_capture_s``, 18 x ``float32 (x, y, z, confidence)``, ``uint32``
  CRC-32 (zlib) of the 304 bytes before it;
- JSON (UTF-8, starts with ``{``): ``{"format": "hri-keypoints/1", "frame": N,
  "t_capture_s": T, "keypoints": [[x, y, z, c], ... 18 rows]}``; a row may be
  ``null``.

A keypoint counts as detected where its coordinates are finite and its
confidence is in (0, 1]; anything else in a row (NaN, inf, ``null``, confidence
0) marks that keypoint missing. A datagram that is not one of the two forms
(wrong size or magic, bad CRC, bad JSON, a non-finite capture time, a counter
out of range) raises :class:`KeypointDecodeError`: the receiver counts it and
the frame is missing. docs/hardware.md has the exact bytes.
"""

from __future__ import annotations

import json
import math
import socket
import struct
import time
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hri_env.keypoints import COCO18
from hri_env.perception.camera import PinholeCamera
from hri_env.perception.sensor import KeypointFrame
from hri_env.type_aliases import BoolArray, FloatArray

MAGIC = b"HKP1"
JSON_FORMAT = "hri-keypoints/1"
NUM_KEYPOINTS = len(COCO18)
_HEAD = struct.Struct("<4sId")
_BODY = struct.Struct(f"<{4 * NUM_KEYPOINTS}f")
_CRC = struct.Struct("<I")
BINARY_SIZE = _HEAD.size + _BODY.size + _CRC.size
"""308 bytes: 16 of header, 288 of keypoints, 4 of CRC."""
MAX_DATAGRAM_BYTES = 8192
_U32 = 1 << 32
_RESTART_BEHIND = 1000
"""A counter further back than this is a new sender (a restart), not a late frame."""


class KeypointDecodeError(ValueError):
    """A datagram that is not a keypoint frame; the text says what was expected and seen."""


@dataclass(frozen=True, eq=False)
class KeypointDatagram:
    """One decoded frame, in the camera frame.

    Attributes:
        frame: The sender's frame counter.
        t_capture_s: Capture time, seconds since the Unix epoch.
        positions_m: (18, 3) COCO-18 keypoints in the camera frame; NaN rows where missing.
        confidence: (18,) confidences; 0 where missing.
    """

    frame: int
    t_capture_s: float
    positions_m: FloatArray
    confidence: FloatArray

    @property
    def detected(self) -> BoolArray:
        """(18,) True where the keypoint was detected."""
        return np.isfinite(self.positions_m).all(axis=1) & (self.confidence > 0.0)

    def to_base(self, camera: PinholeCamera, t_capture_s: float | None = None) -> KeypointFrame:
        """The frame in the robot base frame (the camera's extrinsics), for the tracker.

        Args:
            camera: The calibrated camera pose.
            t_capture_s: Capture time on the caller's clock (default: the datagram's).
        """
        t = self.t_capture_s if t_capture_s is None else t_capture_s
        detected = self.detected
        base = camera.to_base(np.where(detected[:, None], self.positions_m, 0.0))
        base[~detected] = np.nan
        return KeypointFrame(t, t, base, np.where(detected, self.confidence, 0.0), detected)


def _check_counter(frame: object) -> int:
    if isinstance(frame, bool) or not isinstance(frame, int) or not 0 <= frame < _U32:
        raise KeypointDecodeError(f"expected a frame counter in 0..2^32-1, saw {frame!r}")
    return frame


def _clean(frame: int, t_capture_s: float, rows: np.ndarray) -> KeypointDatagram:
    """Rows (18, 4) -> a datagram with missing keypoints marked; checks the time."""
    if not math.isfinite(t_capture_s):
        raise KeypointDecodeError(f"expected a finite capture time, saw {t_capture_s!r}")
    positions = rows[:, :3].astype(np.float64)
    confidence = rows[:, 3].astype(np.float64)
    ok = np.isfinite(positions).all(axis=1) & (confidence > 0.0) & (confidence <= 1.0)
    positions[~ok] = np.nan
    confidence = np.where(ok, confidence, 0.0)
    return KeypointDatagram(frame, float(t_capture_s), positions, confidence)


def encode_binary(
    frame: int, t_capture_s: float, positions_m: FloatArray, confidence: FloatArray
) -> bytes:
    """The 308-byte binary datagram (missing keypoints: NaN coordinates, confidence 0)."""
    rows = _rows(positions_m, confidence)
    payload = _HEAD.pack(MAGIC, _check_counter(frame), float(t_capture_s)) + _BODY.pack(
        *rows.astype(np.float32).ravel().tolist()
    )
    return payload + _CRC.pack(zlib.crc32(payload))


def encode_json(
    frame: int, t_capture_s: float, positions_m: FloatArray, confidence: FloatArray
) -> bytes:
    """The JSON datagram (missing keypoints as ``null`` rows)."""
    rows = _rows(positions_m, confidence)
    keypoints = [
        [round(float(v), 6) for v in row] if np.isfinite(row).all() and row[3] > 0 else None
        for row in rows
    ]
    document = {
        "format": JSON_FORMAT,
        "frame": _check_counter(frame),
        "t_capture_s": float(t_capture_s),
        "keypoints": keypoints,
    }
    return json.dumps(document, separators=(",", ":")).encode()


def _rows(positions_m: FloatArray, confidence: FloatArray) -> np.ndarray:
    positions = np.asarray(positions_m, dtype=np.float64)
    conf = np.asarray(confidence, dtype=np.float64)
    if positions.shape != (NUM_KEYPOINTS, 3) or conf.shape != (NUM_KEYPOINTS,):
        raise ValueError(
            f"expected (18, 3) positions and (18,) confidences, got {positions.shape}, {conf.shape}"
        )
    return np.column_stack((positions, conf))


def decode(data: bytes) -> KeypointDatagram:
    """A binary or JSON datagram -> :class:`KeypointDatagram`.

    Raises:
        KeypointDecodeError: for anything that is not a keypoint frame.
    """
    if not isinstance(data, bytes | bytearray) or not data:
        raise KeypointDecodeError("expected a non-empty datagram, saw nothing")
    if data[:1] == b"{":
        return _decode_json(bytes(data))
    if data[:4] != MAGIC:
        raise KeypointDecodeError(
            f"expected magic {MAGIC!r} or a JSON object, saw {bytes(data[:4])!r}"
        )
    if len(data) != BINARY_SIZE:
        raise KeypointDecodeError(f"expected {BINARY_SIZE} bytes, saw {len(data)}")
    (crc,) = _CRC.unpack_from(data, BINARY_SIZE - _CRC.size)
    actual = zlib.crc32(data[: BINARY_SIZE - _CRC.size])
    if crc != actual:
        raise KeypointDecodeError(f"expected CRC-32 0x{actual:08x}, saw 0x{crc:08x}")
    _, frame, t_capture_s = _HEAD.unpack_from(data, 0)
    rows = np.array(_BODY.unpack_from(data, _HEAD.size), dtype=np.float64)
    return _clean(frame, t_capture_s, rows.reshape(NUM_KEYPOINTS, 4))


def _decode_json(data: bytes) -> KeypointDatagram:
    try:
        document = json.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as error:
        raise KeypointDecodeError(
            f"expected a JSON keypoint frame, saw invalid JSON ({error})"
        ) from None
    if not isinstance(document, dict) or document.get("format") != JSON_FORMAT:
        raise KeypointDecodeError(f'expected "format": "{JSON_FORMAT}"')
    frame = _check_counter(document.get("frame"))
    t_capture_s = document.get("t_capture_s")
    if isinstance(t_capture_s, bool) or not isinstance(t_capture_s, int | float):
        raise KeypointDecodeError(f"expected a number t_capture_s, saw {t_capture_s!r}")
    keypoints = document.get("keypoints")
    if not isinstance(keypoints, list) or len(keypoints) != NUM_KEYPOINTS:
        size = len(keypoints) if isinstance(keypoints, list) else type(keypoints).__name__
        raise KeypointDecodeError(f"expected 18 keypoint rows, saw {size}")
    rows = np.full((NUM_KEYPOINTS, 4), np.nan)
    for i, row in enumerate(keypoints):
        if row is None:
            continue
        numeric = isinstance(row, list) and len(row) == 4
        if not numeric or not all(
            isinstance(v, int | float) and not isinstance(v, bool) for v in row
        ):
            raise KeypointDecodeError(
                f"expected keypoint row {i} as [x, y, z, c] or null, saw {row!r}"
            )
        rows[i] = row
    return _clean(frame, float(t_capture_s), rows)


# ---------------------------------------------------------------- receiver


@dataclass
class ReceiverStats:
    """What the receiver saw (each datagram counts once)."""

    datagrams: int = 0
    accepted: int = 0
    malformed: int = 0
    duplicates: int = 0
    reordered: int = 0
    stale: int = 0
    restarts: int = 0
    errors: list[str] = field(default_factory=list)


@dataclass(frozen=True, eq=False)
class Received:
    """An accepted frame and when it arrived (``time.time()``, seconds)."""

    datagram: KeypointDatagram
    t_received_s: float
    received_ns: int
    """``time.perf_counter_ns()`` at arrival (for latency measurements)."""

    @property
    def age_s(self) -> float:
        """Capture to arrival."""
        return self.t_received_s - self.datagram.t_capture_s


class KeypointReceiver:
    """A UDP socket that yields fresh keypoint frames and drops the rest.

    Dropped: malformed datagrams, a frame counter not newer than the last accepted
    (duplicates, late frames of a reordered stream; a counter more than 1000 back
    is a restarted sender and accepted), frames older than ``max_age_s`` on arrival.

    Args:
        address: (host, port) to listen on (port 0: any free one).
        max_age_s: Oldest capture accepted (arrival minus capture time).
    """

    def __init__(
        self,
        address: tuple[str, int] = ("127.0.0.1", 0),
        *,
        max_age_s: float = 0.2,
    ) -> None:
        if not (math.isfinite(max_age_s) and max_age_s > 0.0):
            raise ValueError(f"max_age_s must be > 0, got {max_age_s}")
        self.max_age_s = max_age_s
        self.stats = ReceiverStats()
        self._socket = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._socket.bind(address)
        self._last_frame: int | None = None

    @property
    def address(self) -> tuple[str, int]:
        """(host, port) the receiver listens on."""
        host, port = self._socket.getsockname()[:2]
        return host, port

    def fileno(self) -> int:
        """The socket's descriptor (for ``select``)."""
        return self._socket.fileno()

    def receive(self, timeout_s: float) -> Received | None:
        """The next accepted frame within ``timeout_s`` (0: only what is queued), else None."""
        deadline = time.monotonic() + timeout_s
        while True:
            remaining = deadline - time.monotonic()
            self._socket.settimeout(max(remaining, 0.0))  # 0: what is queued, no wait
            try:
                data = self._socket.recv(MAX_DATAGRAM_BYTES)
            except (TimeoutError, BlockingIOError):
                return None
            received_ns = time.perf_counter_ns()
            now = time.time()
            accepted = self.accept(data, now, received_ns)
            if accepted is not None:
                return accepted

    def accept(self, data: bytes, t_received_s: float, received_ns: int = 0) -> Received | None:
        """Decode and filter one datagram (what :meth:`receive` does per datagram)."""
        stats = self.stats
        stats.datagrams += 1
        try:
            datagram = decode(data)
        except KeypointDecodeError as error:
            stats.malformed += 1
            if len(stats.errors) < 20:
                stats.errors.append(str(error))
            return None
        if self._last_frame is not None:
            behind = (self._last_frame - datagram.frame) % _U32
            if behind == 0:
                stats.duplicates += 1
                return None
            if behind < _RESTART_BEHIND:
                stats.reordered += 1
                return None
            if behind < _U32 // 2:
                stats.restarts += 1
        if t_received_s - datagram.t_capture_s > self.max_age_s:
            stats.stale += 1
            return None
        self._last_frame = datagram.frame
        stats.accepted += 1
        return Received(datagram, t_received_s, received_ns)

    def close(self) -> None:
        """Close the socket."""
        self._socket.close()

    def __enter__(self) -> KeypointReceiver:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# ---------------------------------------------------------------- sender


class KeypointSender:
    """Sends keypoint frames to a receiver, as a camera + pose-estimator process would.

    Args:
        target: (host, port) of the receiver.
        camera: The camera pose (base-frame frames are sent in its frame).
        encoding: ``"binary"`` or ``"json"``.
    """

    def __init__(
        self, target: tuple[str, int], camera: PinholeCamera, *, encoding: str = "binary"
    ) -> None:
        if encoding not in ("binary", "json"):
            raise ValueError(f"encoding must be 'binary' or 'json', got {encoding!r}")
        self.target = target
        self.camera = camera
        self._encode = encode_binary if encoding == "binary" else encode_json
        self._socket = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._socket.bind(("127.0.0.1", 0))
        self.frame = 0
        self.sent = 0

    def datagram(self, frame: KeypointFrame, t_capture_s: float) -> bytes:
        """The datagram of a base-frame sensor frame captured at ``t_capture_s`` (epoch s)."""
        detected = np.asarray(frame.detected, dtype=bool)
        positions = self.camera.to_camera(np.where(detected[:, None], frame.positions_m, 0.0))
        positions[~detected] = np.nan
        confidence = np.where(detected, np.clip(frame.confidence, 1e-6, 1.0), 0.0)
        data = self._encode(self.frame, t_capture_s, positions, confidence)
        self.frame = (self.frame + 1) % _U32
        return data

    def send_bytes(self, data: bytes) -> None:
        """Send one datagram (ignoring a refused port: nobody listening yet)."""
        try:
            self._socket.sendto(data, self.target)
            self.sent += 1
        except ConnectionRefusedError:
            return

    def send(self, frame: KeypointFrame, t_capture_s: float) -> bytes:
        """Encode and send a frame; returns the datagram."""
        data = self.datagram(frame, t_capture_s)
        self.send_bytes(data)
        return data

    def close(self) -> None:
        """Close the socket."""
        self._socket.close()

    def __enter__(self) -> KeypointSender:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def read_recording(path: str | Path) -> list[tuple[float, bytes]]:
    """A keypoint recording: JSON lines, each a JSON datagram; (capture time, datagram) each.

    Raises:
        ValueError: for a line that is not a keypoint frame (with its line number).
    """
    frames = []
    for number, line in enumerate(Path(path).read_text().splitlines(), start=1):
        if not line.strip():
            continue
        data = line.encode()
        try:
            frames.append((decode(data).t_capture_s, data))
        except KeypointDecodeError as error:
            raise ValueError(f"{path}:{number}: {error}") from None
    if not frames:
        raise ValueError(f"{path}: no keypoint frames")
    return frames


def replay_datagrams(
    recording: list[tuple[float, bytes]], start_s: float, loop: bool = False
) -> Iterator[tuple[float, bytes]]:
    """(send time, datagram) of a recording replayed from ``start_s`` (epoch s), fresh times.

    Each frame keeps its offset from the first; its capture time and counter are
    rewritten so that the receiver sees a live stream. With ``loop`` it repeats.
    """
    first = recording[0][0]
    span = (
        recording[-1][0]
        - first
        + (recording[1][0] - recording[0][0] if len(recording) > 1 else 0.1)
    )
    counter, base = 0, start_s
    while True:
        for t, data in recording:
            datagram = decode(data)
            t_send = base + (t - first)
            yield t_send, encode_json(counter, t_send, datagram.positions_m, datagram.confidence)
            counter = (counter + 1) % _U32
        if not loop:
            return
        base += span
