"""The FRI wire codec: protobuf messages in three dialects (1.x, 2.5, 2.7).

- FRI 1.x: a bare protobuf datagram with the 1.x messages (3x4
  ``Transformation``, ``commandedJointPosition`` in the monitor data).
- FRI 2.5: a bare datagram with the 2.x messages (``QuaternionTransformation``
  at the same field numbers, Cartesian poses, redundancy information).
- FRI 2.7: the 2.x messages framed as ``[uint32 LE length][protobuf][uint32 LE
  CRC-32 of the protobuf]`` (zlib's CRC-32), without ``endOfMessageData``.

Decoding checks what a KUKA client or controller checks and says what it saw:
the framing, the protobuf itself, every required field, the message
identifier, the nanopb size limits, and the fields that mark another dialect
(2.x fields in a 1.x message, ``commandedJointPosition`` in a 2.x one, a 3x4
matrix where a quaternion belongs, ``endOfMessageData`` in 2.7). Unknown fields
that mark no dialect are skipped, as protobuf does. Every failure is a
:class:`FriDecodeError`; no other exception leaves :meth:`FriCodec.decode_monitoring`
or :meth:`FriCodec.decode_command` for any input bytes.
"""

from __future__ import annotations

import struct
import zlib
from enum import StrEnum
from typing import Any

try:
    from google.protobuf.message import DecodeError, EncodeError, Message
    from google.protobuf.unknown_fields import UnknownFieldSet

    from hri_env.hardware.fri import messages_pb2 as pb
except ImportError as error:  # pragma: no cover - depends on the installed extras
    raise ImportError(
        "the FRI adapter needs protobuf: install the [hardware] extra "
        "(pip install -e '.[hardware]')"
    ) from error

MONITORING_MESSAGE_ID = 0x245142
"""``header.messageIdentifier`` of a monitoring message (controller -> client)."""

COMMAND_MESSAGE_ID = 0x34001
"""``header.messageIdentifier`` of a command message (client -> controller)."""

MAX_DATAGRAM_BYTES = 1500
"""The FRI buffers on both sides (one Ethernet MTU)."""

MAX_NAME_BYTES = 64
MAX_CARTESIAN_ELEMENTS = 6
MAX_TRANSFORMATIONS = 5
MAX_IO_VALUES = 10
MATRIX_ELEMENTS_1X = 12
"""A 1.x ``Transformation.matrix``: 3x4, row by row."""
QUATERNION_ELEMENTS_2X = 7
"""A 2.x ``QuaternionTransformation.element``: tx ty tz (mm), qw qx qy qz."""

_FRAME = struct.Struct("<I")
_FRAMING_BYTES = 2 * _FRAME.size


class Dialect(StrEnum):
    """The FRI protocol generation a codec speaks."""

    V1 = "1"
    V2_5 = "2.5"
    V2_7 = "2.7"

    @classmethod
    def parse(cls, value: str | Dialect) -> Dialect:
        """A dialect from ``"1"``, ``"1.x"``, ``"2.5"`` or ``"2.7"``.

        Raises:
            ValueError: for any other value.
        """
        if isinstance(value, Dialect):
            return value
        text = str(value).strip().lower()
        if text in ("1", "1.x", "1.0"):
            return cls.V1
        for dialect in cls:
            if text == dialect.value:
                return dialect
        raise ValueError(f"unknown FRI version {value!r}: expected 1, 2.5 or 2.7")

    @property
    def label(self) -> str:
        """Human-readable name with the framing, e.g. ``"FRI 2.7 (length + CRC-32 framing)"``."""
        framing = "length + CRC-32 framing" if self is Dialect.V2_7 else "bare datagram"
        name = "1.x" if self is Dialect.V1 else self.value
        return f"FRI {name} ({framing})"


class FriDecodeError(ValueError):
    """A datagram that is not a valid message of the expected dialect.

    Attributes:
        expected: What the decoder expected, e.g. ``"FRI 2.7 (length + CRC-32 framing)
            monitoring message"``.
        seen: What it saw instead.
    """

    def __init__(self, expected: str, seen: str) -> None:
        super().__init__(f"expected {expected}, saw {seen}")
        self.expected = expected
        self.seen = seen


class FriEncodeError(ValueError):
    """A message that must not go on the wire (missing required fields, a size limit, ...)."""


def crc32(payload: bytes) -> int:
    """CRC-32 of ``payload`` as zlib computes it (unsigned)."""
    return zlib.crc32(payload) & 0xFFFFFFFF


def frame_2_7(payload: bytes) -> bytes:
    """``payload`` framed for FRI 2.7: LE length, the bytes, LE CRC-32."""
    return _FRAME.pack(len(payload)) + payload + _FRAME.pack(crc32(payload))


def _framed_payload(data: bytes) -> bytes | None:
    """The protobuf inside a well-formed FRI 2.7 frame, or None."""
    if len(data) < _FRAMING_BYTES:
        return None
    (length,) = _FRAME.unpack_from(data, 0)
    if length != len(data) - _FRAMING_BYTES:
        return None
    payload = data[4:-4]
    (checksum,) = _FRAME.unpack_from(data, len(data) - 4)
    return payload if checksum == crc32(payload) else None


_V2_MONITOR_FIELDS = {6: "externalForce", 9: "measuredCartesianPose",
                      10: "measuredRedundancyInformation"}  # fmt: skip
_V2_IPO_FIELDS = {2: "cartesianPose", 3: "redundancyInformation"}
_V2_COMMAND_FIELDS = {6: "cartesianPose", 7: "redundancyInformation"}
_V1_MONITOR_FIELDS = {3: "commandedJointPosition"}


def _unknown(message: Any, markers: dict[int, str]) -> list[str]:
    """Names of the dialect-marking fields that ``message`` holds as unknown fields."""
    unknown = UnknownFieldSet(message)  # iterable, though its stub only has __getitem__
    numbers = (unknown[i].field_number for i in range(len(unknown)))
    return [markers[number] for number in numbers if number in markers]


def _byte_length(text: str | bytes) -> int:
    """Length in bytes of a string field (protobuf hands out invalid UTF-8 as bytes)."""
    return len(text) if isinstance(text, bytes) else len(text.encode())


class FriCodec:
    """Encoder and decoder of FRI monitoring and command messages for one dialect.

    The message objects are the generated protobuf classes of the dialect
    (:attr:`monitoring_type`, :attr:`command_type`); both dialects name their
    fields alike, so code that reads ``message.ipoData.jointPosition.value``
    works with either.

    Args:
        dialect: The protocol generation, a :class:`Dialect` or its text.
    """

    def __init__(self, dialect: Dialect | str) -> None:
        self.dialect = Dialect.parse(dialect)
        self.is_v1 = self.dialect is Dialect.V1
        self.framed = self.dialect is Dialect.V2_7
        v1 = self.is_v1
        self.monitoring_type: type[Message] = (
            pb.FRIMonitoringMessageV1 if v1 else pb.FRIMonitoringMessage
        )
        self.command_type: type[Message] = pb.FRICommandMessageV1 if v1 else pb.FRICommandMessage

    # ------------------------------------------------------------- encoding

    def new_monitoring(self) -> Any:
        """An empty monitoring message of this dialect."""
        return self.monitoring_type()

    def new_command(self) -> Any:
        """An empty command message of this dialect."""
        return self.command_type()

    def encode(self, message: Any) -> bytes:
        """The datagram of a monitoring or command message of this dialect.

        Raises:
            FriEncodeError: for a message of another dialect or kind, a missing
                required field, a size limit, the wrong message identifier, or
                ``endOfMessageData`` in 2.7.
        """
        if isinstance(message, self.monitoring_type):
            kind, identifier = "monitoring", MONITORING_MESSAGE_ID
        elif isinstance(message, self.command_type):
            kind, identifier = "command", COMMAND_MESSAGE_ID
        else:
            raise FriEncodeError(
                f"{self.dialect.label} cannot encode a {type(message).__name__}: expected "
                f"{self.monitoring_type.__name__} or {self.command_type.__name__}"
            )
        problem = self._content_problem(message, kind, identifier, markers=False)
        if problem is not None:
            raise FriEncodeError(f"{self.dialect.label} {kind} message: {problem}")
        try:
            payload = message.SerializeToString()
        except EncodeError as error:  # pragma: no cover - _content_problem checks first
            raise FriEncodeError(str(error)) from None
        data = frame_2_7(payload) if self.framed else payload
        if len(data) > MAX_DATAGRAM_BYTES:
            raise FriEncodeError(
                f"{kind} message of {len(data)} bytes exceeds the {MAX_DATAGRAM_BYTES}-byte buffer"
            )
        return data

    # ------------------------------------------------------------- decoding

    def decode_monitoring(self, data: bytes) -> Any:
        """Decode a monitoring datagram (what the client receives).

        Raises:
            FriDecodeError: for anything but a valid monitoring message of this dialect.
        """
        return self._decode(data, self.monitoring_type(), "monitoring", MONITORING_MESSAGE_ID)

    def decode_command(self, data: bytes) -> Any:
        """Decode a command datagram (what the controller receives).

        Raises:
            FriDecodeError: for anything but a valid command message of this dialect.
        """
        return self._decode(data, self.command_type(), "command", COMMAND_MESSAGE_ID)

    def _decode(self, data: bytes, message: Any, kind: str, identifier: int) -> Any:
        expected = f"{self.dialect.label} {kind} message"
        if not isinstance(data, bytes | bytearray | memoryview):
            raise FriDecodeError(expected, f"a {type(data).__name__}, not bytes")
        data = bytes(data)
        if not data:
            raise FriDecodeError(expected, "an empty datagram")
        if len(data) > MAX_DATAGRAM_BYTES:
            raise FriDecodeError(
                expected, f"a datagram of {len(data)} bytes (buffers are {MAX_DATAGRAM_BYTES})"
            )
        framed = _framed_payload(data)
        if self.framed:
            if framed is None:
                raise FriDecodeError(expected, self._describe_unframed(data, kind))
            payload = framed
        else:
            if framed is not None:
                raise FriDecodeError(
                    expected,
                    f"FRI 2.7 framing (length {len(framed)} + CRC-32 0x{crc32(framed):08x}) "
                    f"around a {len(framed)}-byte protobuf",
                )
            payload = data
        try:
            message.ParseFromString(payload)
        except DecodeError as error:
            seen = f"bytes that are no protobuf message ({error})"
            raise FriDecodeError(expected, seen) from None
        problem = self._content_problem(message, kind, identifier)
        if problem is not None:
            raise FriDecodeError(expected, problem)
        return message

    def _describe_unframed(self, data: bytes, kind: str) -> str:
        """Why ``data`` is not an FRI 2.7 frame, naming a bare message when it is one."""
        try:
            bare = self.command_type() if kind == "command" else self.monitoring_type()
            bare.ParseFromString(data)
            bare_ok = bare.IsInitialized()
        except DecodeError:
            bare_ok = False
        hint = " (a bare FRI 1.x/2.5 datagram)" if bare_ok else ""
        if len(data) < _FRAMING_BYTES:
            return f"{len(data)} bytes, too short for the 8 bytes of framing{hint}"
        (length,) = _FRAME.unpack_from(data, 0)
        if length != len(data) - _FRAMING_BYTES:
            return (
                f"a length field of {length} in a datagram carrying "
                f"{len(data) - _FRAMING_BYTES} bytes between the framing{hint}"
            )
        (checksum,) = _FRAME.unpack_from(data, len(data) - 4)
        return f"CRC-32 0x{checksum:08x} where the payload's is 0x{crc32(data[4:-4]):08x}{hint}"

    # ------------------------------------------------------------- content

    def _content_problem(
        self, message: Any, kind: str, identifier: int, *, markers: bool = True
    ) -> str | None:
        """What makes a parsed (or to-be-sent) message invalid for this dialect, or None.

        ``markers=False`` skips the dialect markers, which only parsing can produce
        (they are unknown fields of the dialect's own message types).
        """
        if not message.IsInitialized():
            missing = ", ".join(message.FindInitializationErrors())
            return f"a message missing required fields: {missing}"
        seen_id = message.header.messageIdentifier
        if seen_id != identifier:
            other = {MONITORING_MESSAGE_ID: "monitoring", COMMAND_MESSAGE_ID: "command"}
            what = f" (a {other[seen_id]} message)" if seen_id in other else ""
            return f"messageIdentifier 0x{seen_id:x}{what}, not 0x{identifier:x}"
        if kind == "monitoring":
            found = self._monitoring_markers(message) if markers else None
            transformations = message.requestedTransformations
        else:
            found = self._command_markers(message) if markers else None
            transformations = message.commandData.commandedTransformations
        if found:
            return found
        if self.framed and message.HasField("endOfMessageData"):
            return "endOfMessageData (field 15), which FRI 2.7 does not have (a 2.5 message?)"
        return self._limits_problem(message, kind, transformations)

    def _monitoring_markers(self, message: Any) -> str | None:
        if self.is_v1:
            found = _unknown(message.monitorData, _V2_MONITOR_FIELDS)
            found += _unknown(message.ipoData, _V2_IPO_FIELDS)
            return f"FRI 2.x fields {', '.join(found)}" if found else None
        found = _unknown(message.monitorData, _V1_MONITOR_FIELDS)
        if found:
            return "the FRI 1.x field monitorData.commandedJointPosition"
        if self.dialect is Dialect.V2_5 and message.monitorData.HasField("externalForce"):
            return "the FRI 2.7 field monitorData.externalForce in a bare datagram"
        return None

    def _command_markers(self, message: Any) -> str | None:
        if self.is_v1:
            found = _unknown(message.commandData, _V2_COMMAND_FIELDS)
            return f"FRI 2.x fields commandData.{', '.join(found)}" if found else None
        return None

    def _limits_problem(self, message: Any, kind: str, transformations: Any) -> str | None:
        if len(transformations) > MAX_TRANSFORMATIONS:
            return f"{len(transformations)} transformations (at most {MAX_TRANSFORMATIONS})"
        size = MATRIX_ELEMENTS_1X if self.is_v1 else QUATERNION_ELEMENTS_2X
        for transformation in transformations:
            values = transformation.matrix if self.is_v1 else transformation.element
            if len(values) != size:
                return self._transformation_problem(len(values), size)
            if _byte_length(transformation.name) > MAX_NAME_BYTES:
                return f"a transformation name longer than {MAX_NAME_BYTES} bytes"
        if kind == "monitoring":
            vectors = [message.monitorData.externalForce] if not self.is_v1 else []
            io_values = message.monitorData.readIORequest
            poses = [] if self.is_v1 else [
                (message.monitorData, "measuredCartesianPose"), (message.ipoData, "cartesianPose")
            ]  # fmt: skip
        else:
            data = message.commandData
            vectors = [data.cartesianWrenchFeedForward]
            io_values = data.writeIORequest
            poses = [] if self.is_v1 else [(data, "cartesianPose")]
        for vector in vectors:
            if len(vector.element) > MAX_CARTESIAN_ELEMENTS:
                return f"a CartesianVector of {len(vector.element)} elements (at most 6)"
        if len(io_values) > MAX_IO_VALUES:
            return f"{len(io_values)} I/O values (at most {MAX_IO_VALUES})"
        for io_value in io_values:
            if _byte_length(io_value.name) > MAX_NAME_BYTES:
                return f"an I/O name longer than {MAX_NAME_BYTES} bytes"
        for holder, name in poses:
            if holder.HasField(name):
                count = len(getattr(holder, name).element)
                if count != QUATERNION_ELEMENTS_2X:
                    return self._transformation_problem(count, QUATERNION_ELEMENTS_2X)
        return None

    def _transformation_problem(self, count: int, size: int) -> str:
        if count == QUATERNION_ELEMENTS_2X and self.is_v1:
            return "a 7-element FRI 2.x QuaternionTransformation where 1.x has a 3x4 matrix"
        if count == MATRIX_ELEMENTS_1X and not self.is_v1:
            return "a 12-element FRI 1.x 3x4 Transformation where 2.x has a quaternion pose"
        return f"a transformation of {count} elements (expected {size})"
