"""The FRI wire codec: golden bytes written by hand from the schema, round trips, dialects, fuzz."""

import struct
import subprocess
import sys

import pytest

pytest.importorskip("google.protobuf")

from hypothesis import given, settings
from hypothesis import strategies as st

from hri_env.hardware.fri import messages_pb2 as pb
from hri_env.hardware.fri.codec import (
    COMMAND_MESSAGE_ID,
    MONITORING_MESSAGE_ID,
    Dialect,
    FriCodec,
    FriDecodeError,
    FriEncodeError,
    crc32,
    frame_2_7,
)
from hri_env.hardware.fri.fuzz import full_command, full_monitoring, fuzz_codecs

Q = [0.0, 0.5, -1.0, 0.0, 0.0, 0.0, 2.0]


def d(value: float) -> bytes:
    """A double as protobuf writes it: 8 bytes little-endian IEEE 754."""
    return struct.pack("<d", value)


# --- Hand-written wire bytes -------------------------------------------------------------
# Tag byte = field_number << 3 | wire_type (0 varint, 1 fixed64, 2 length-delimited).
# 0x34001 = 212993 as a varint: 0x81 0x80 0x0d; 0x245142 = 2380098: 0xc2 0xa2 0x91 0x01.
COMMAND_HEADER_SEQ0 = bytes([0x0A, 0x08, 0x08, 0x81, 0x80, 0x0D, 0x10, 0x00, 0x18, 0x00])
"""header (field 1, 8 bytes): messageIdentifier 0x34001, sequenceCounter 0 and
reflectedSequenceCounter 0, both required zeros written out."""

JOINT_VALUES_UNPACKED = b"".join(b"\x09" + d(v) for v in Q)
"""JointValues.value unpacked: tag 0x09 (field 1, fixed64) before each of the 7 doubles."""


def command_bytes_v2() -> bytes:
    joint_position = bytes([0x0A, 63]) + JOINT_VALUES_UNPACKED  # commandData.jointPosition
    command_data = bytes([0x12, 65]) + joint_position  # FRICommandMessage.commandData
    return COMMAND_HEADER_SEQ0 + command_data


def make_command(codec: FriCodec, seq: int = 0, reflected: int = 0, q=Q):
    message = codec.new_command()
    message.header.messageIdentifier = COMMAND_MESSAGE_ID
    message.header.sequenceCounter = seq
    message.header.reflectedSequenceCounter = reflected
    message.commandData.jointPosition.value.extend(q)
    return message


def test_golden_command_message_bare_2_5():
    codec = FriCodec("2.5")
    data = codec.encode(make_command(codec))
    assert data == command_bytes_v2()
    assert len(data) == 10 + 2 + 2 + 7 * 9


def test_golden_command_message_1x_is_the_same_bytes():
    codec = FriCodec("1")
    assert codec.encode(make_command(codec)) == command_bytes_v2()


def test_golden_command_message_framed_2_7():
    codec = FriCodec("2.7")
    payload = command_bytes_v2()
    expected = bytes([77, 0, 0, 0]) + payload + struct.pack("<I", crc32(payload))
    assert codec.encode(make_command(codec)) == expected
    assert len(payload) == 77


def test_crc32_is_the_standard_check_value():
    assert crc32(b"123456789") == 0xCBF43926


def test_golden_monitoring_message_1x_with_required_zero_fields():
    codec = FriCodec("1")
    message = codec.new_monitoring()
    message.header.messageIdentifier = MONITORING_MESSAGE_ID
    message.header.sequenceCounter = 300
    message.header.reflectedSequenceCounter = 0
    message.connectionInfo.sessionState = pb.IDLE
    message.connectionInfo.quality = pb.POOR
    message.connectionInfo.sendPeriod = 1
    message.connectionInfo.receiveMultiplier = 1
    header = bytes([0x0A, 10, 0x08, 0xC2, 0xA2, 0x91, 0x01, 0x10, 0xAC, 0x02, 0x18, 0x00])
    # connectionInfo (field 4): sessionState 0 and quality 0 written although zero.
    connection = bytes([0x22, 8, 0x08, 0x00, 0x10, 0x00, 0x18, 0x01, 0x20, 0x01])
    assert codec.encode(message) == header + connection
    decoded = codec.decode_monitoring(header + connection)
    assert decoded.connectionInfo.HasField("sessionState")
    assert decoded.header.sequenceCounter == 300


def test_golden_external_force_is_packed_in_2_7():
    codec = FriCodec("2.7")
    message = codec.new_monitoring()
    message.header.messageIdentifier = MONITORING_MESSAGE_ID
    message.header.sequenceCounter = 1
    message.header.reflectedSequenceCounter = 0
    force = [1.0, -2.0, 3.0, 0.0, 0.0, 0.5]
    message.monitorData.externalForce.element.extend(force)
    header = bytes([0x0A, 9, 0x08, 0xC2, 0xA2, 0x91, 0x01, 0x10, 0x01, 0x18, 0x00])
    packed = bytes([0x0A, 48]) + b"".join(d(v) for v in force)  # one tag, 48 bytes
    monitor = bytes([0x1A, 52, 0x32, 50]) + packed  # monitorData (3) { externalForce (6) }
    payload = header + monitor
    assert codec.encode(message) == struct.pack("<I", len(payload)) + payload + struct.pack(
        "<I", crc32(payload)
    )


def test_decoder_accepts_packed_joint_values_and_unpacked_cartesian_vectors():
    codec = FriCodec("2.5")
    packed_joints = bytes([0x0A, 56]) + b"".join(d(v) for v in Q)  # JointValues.value packed
    joint_position = bytes([0x0A, 58]) + packed_joints
    data = COMMAND_HEADER_SEQ0 + bytes([0x12, 60]) + joint_position
    assert list(codec.decode_command(data).commandData.jointPosition.value) == Q
    wrench = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
    unpacked = b"".join(b"\x09" + d(v) for v in wrench)  # CartesianVector.element unpacked
    data = COMMAND_HEADER_SEQ0 + bytes([0x12, 56, 0x12, 54]) + unpacked
    decoded = codec.decode_command(data)
    assert list(decoded.commandData.cartesianWrenchFeedForward.element) == wrench


def test_unknown_fields_that_mark_no_dialect_are_skipped():
    codec = FriCodec("2.5")
    extra = bytes([0xF8, 0x01, 0x05])  # field 31, varint 5: in no FRI version
    decoded = codec.decode_command(command_bytes_v2() + extra)
    assert list(decoded.commandData.jointPosition.value) == Q


# --- Round trips ---------------------------------------------------------------------------

finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
uint32 = st.integers(0, 2**32 - 1)


@settings(max_examples=200, deadline=None)
@given(
    dialect=st.sampled_from(list(Dialect)),
    seq=uint32,
    reflected=uint32,
    q=st.lists(finite, min_size=7, max_size=7),
    state=st.integers(0, 4),
    quality=st.integers(0, 3),
)
def test_monitoring_round_trip(dialect, seq, reflected, q, state, quality):
    codec = FriCodec(dialect)
    message = full_monitoring(codec, sequence=seq)
    message.header.reflectedSequenceCounter = reflected
    del message.monitorData.measuredJointPosition.value[:]
    message.monitorData.measuredJointPosition.value.extend(q)
    message.connectionInfo.sessionState = state
    message.connectionInfo.quality = quality
    decoded = codec.decode_monitoring(codec.encode(message))
    assert decoded == message
    assert list(decoded.monitorData.measuredJointPosition.value) == q


@settings(max_examples=200, deadline=None)
@given(
    dialect=st.sampled_from(list(Dialect)),
    seq=uint32,
    reflected=uint32,
    q=st.lists(finite, min_size=7, max_size=7),
)
def test_command_round_trip(dialect, seq, reflected, q):
    codec = FriCodec(dialect)
    message = make_command(codec, seq, reflected, q)
    decoded = codec.decode_command(codec.encode(message))
    assert decoded == message
    assert decoded.header.reflectedSequenceCounter == reflected


@pytest.mark.parametrize("dialect", list(Dialect))
def test_full_messages_round_trip_and_fit_the_buffer(dialect):
    codec = FriCodec(dialect)
    for message, decode in (
        (full_monitoring(codec), codec.decode_monitoring),
        (full_command(codec), codec.decode_command),
    ):
        data = codec.encode(message)
        assert len(data) <= 1500
        assert decode(data) == message


# --- Dialects and errors -------------------------------------------------------------------


def test_a_1x_monitoring_message_is_refused_by_2_5_naming_the_field():
    v1 = FriCodec("1")
    data = v1.encode(full_monitoring(v1))
    pattern = r"1\.x field monitorData\.commandedJointPosition"
    with pytest.raises(FriDecodeError, match=pattern) as e:
        FriCodec("2.5").decode_monitoring(data)
    assert "FRI 2.5 (bare datagram) monitoring message" in e.value.expected


def test_a_2_5_monitoring_message_is_refused_by_1x_naming_the_fields():
    v25 = FriCodec("2.5")
    with pytest.raises(FriDecodeError, match=r"2\.x fields measuredCartesianPose"):
        FriCodec("1").decode_monitoring(v25.encode(full_monitoring(v25)))


def test_a_2x_command_is_refused_by_1x():
    v25 = FriCodec("2.5")
    with pytest.raises(FriDecodeError, match=r"2.x fields commandData.cartesianPose"):
        FriCodec("1").decode_command(v25.encode(full_command(v25)))


def test_a_quaternion_in_a_1x_transformation_is_named():
    v1 = FriCodec("1")
    message = make_command(v1)
    transformation = message.commandData.commandedTransformations.add()
    transformation.name = "tool"
    transformation.matrix.extend([0.0] * 7)
    with pytest.raises(FriEncodeError, match=r"7-element FRI 2\.x QuaternionTransformation"):
        v1.encode(message)


def test_a_framed_datagram_is_refused_by_a_bare_dialect():
    v27 = FriCodec("2.7")
    data = v27.encode(make_command(v27))
    for dialect in ("1", "2.5"):
        with pytest.raises(FriDecodeError, match=r"saw FRI 2\.7 framing"):
            FriCodec(dialect).decode_command(data)


def test_a_bare_datagram_is_refused_by_2_7_and_recognised():
    with pytest.raises(FriDecodeError, match=r"a bare FRI 1.x/2.5 datagram") as e:
        FriCodec("2.7").decode_command(command_bytes_v2())
    assert "FRI 2.7 (length + CRC-32 framing) command message" in str(e.value)


def test_a_bad_crc_is_named_with_both_values():
    data = bytearray(FriCodec("2.7").encode(make_command(FriCodec("2.7"))))
    data[-1] ^= 0xFF
    with pytest.raises(FriDecodeError, match=r"CRC-32 0x[0-9a-f]{8} where the payload's is 0x"):
        FriCodec("2.7").decode_command(bytes(data))


def test_end_of_message_data_is_refused_in_2_7():
    v25, v27 = FriCodec("2.5"), FriCodec("2.7")
    data = frame_2_7(v25.encode(full_command(v25)))
    with pytest.raises(FriDecodeError, match=r"endOfMessageData"):
        v27.decode_command(data)
    message = make_command(v27)
    message.endOfMessageData.messageLength = 0
    with pytest.raises(FriEncodeError, match=r"endOfMessageData"):
        v27.encode(message)


def test_wrong_identifier_and_missing_required_fields():
    codec = FriCodec("2.5")
    with pytest.raises(FriDecodeError, match=r"messageIdentifier 0x34001 \(a command message\)"):
        codec.decode_monitoring(command_bytes_v2())
    # header with messageIdentifier only: sequence counters missing
    with pytest.raises(FriDecodeError, match=r"missing required fields: header\.sequenceCounter"):
        codec.decode_command(bytes([0x0A, 0x04, 0x08, 0x81, 0x80, 0x0D]))
    with pytest.raises(FriDecodeError, match=r"missing required fields: header"):
        codec.decode_command(bytes([0x12, 0x00]))
    with pytest.raises(FriDecodeError, match=r"an empty datagram"):
        codec.decode_command(b"")
    with pytest.raises(FriDecodeError, match=r"1501 bytes"):
        codec.decode_command(b"\x00" * 1501)


def test_encoding_refuses_incomplete_and_foreign_messages():
    v25 = FriCodec("2.5")
    message = v25.new_command()
    with pytest.raises(FriEncodeError, match=r"missing required fields"):
        v25.encode(message)
    with pytest.raises(FriEncodeError, match=r"cannot encode a FRICommandMessageV1"):
        v25.encode(make_command(FriCodec("1")))


def test_dialect_parse():
    assert Dialect.parse("1.x") is Dialect.V1
    assert Dialect.parse("2.7") is Dialect.V2_7
    with pytest.raises(ValueError, match=r"expected 1, 2\.5 or 2\.7"):
        Dialect.parse("3")


# --- Fuzz ----------------------------------------------------------------------------------


def test_fuzz_100k_datagrams_give_only_the_codecs_own_error():
    report = fuzz_codecs(100_000, seed=12)
    assert report.failures == []
    assert report.datagrams == 100_000
    assert report.rejected + report.decoded == report.datagrams
    # the mutations reach the deep checks, not only the parser
    reasons = " | ".join(report.reasons)
    for reason in ("messageIdentifier", "FRI 2.7 framing", "a length field", "FRI 2.x fields"):
        assert reason in reasons


# --- The core without protobuf -------------------------------------------------------------

SCRIPT = """
import sys

class BlockProtobuf:
    def find_spec(self, name, path=None, target=None):
        if name.split('.')[0] == 'google':
            raise ImportError(f'{name} is blocked for this test')
        return None

sys.meta_path.insert(0, BlockProtobuf())
import hri_env, hri_env.hardware, hri_env.cli
hri_env.cli.build_parser()
try:
    import hri_env.hardware.fri.codec
except ImportError as error:
    assert '[hardware] extra' in str(error), error
else:
    raise AssertionError('codec imported without protobuf')
print('ok')
"""


def test_core_and_cli_import_without_protobuf():
    out = subprocess.run(
        [sys.executable, "-c", SCRIPT], capture_output=True, text=True, timeout=120, check=False
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok"


def test_quality_meter_thresholds_by_hand():
    from hri_env.hardware.fri.quality import QualityMeter

    meter = QualityMeter(100)
    assert meter.quality == pb.POOR and meter.bad == 100
    for _ in range(69):
        meter.record(True)
    assert meter.bad == 31 and meter.quality == pb.POOR
    meter.record(True)
    assert meter.bad == 30 and meter.quality == pb.FAIR
    for _ in range(20):
        meter.record(True)
    assert meter.bad == 10 and meter.quality == pb.GOOD
    for _ in range(8):
        meter.record(True)
    assert meter.bad == 2 and meter.quality == pb.EXCELLENT
    meter.record(False)
    assert meter.bad == 2 and meter.quality == pb.EXCELLENT  # a bad one in, a bad one out
    meter.record(True)
    assert meter.bad == 1
