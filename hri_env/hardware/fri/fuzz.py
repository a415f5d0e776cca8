"""Fuzzing the FRI codec: random and mutated datagrams must give only its own clean error.

The seeds are full messages of each dialect (every field of the schema set), so
mutations reach every decoder path: framing, protobuf parsing, required
fields, identifiers, dialect markers and size limits.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hri_env.hardware.fri import messages_pb2 as pb
from hri_env.hardware.fri.codec import (
    COMMAND_MESSAGE_ID,
    MONITORING_MESSAGE_ID,
    Dialect,
    FriCodec,
    FriDecodeError,
    frame_2_7,
)

JOINTS = 7


def _values(target: Any, values: list[float]) -> None:
    target.value.extend(values)


def _pose(target: Any, codec: FriCodec, name: str) -> None:
    target.name = name
    if codec.is_v1:
        target.matrix.extend([1.0, 0.0, 0.0, 0.5, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.75])
    else:
        target.element.extend([500.0, 0.0, 750.0, 0.0, 1.0, 0.0, 0.0])
    target.timestamp.sec = 12
    target.timestamp.nanosec = 345


def full_monitoring(codec: FriCodec, sequence: int = 7) -> Any:
    """A monitoring message of ``codec``'s dialect with every field of the schema set."""
    q = [0.1 * (i + 1) for i in range(JOINTS)]
    message = codec.new_monitoring()
    message.header.messageIdentifier = MONITORING_MESSAGE_ID
    message.header.sequenceCounter = sequence
    message.header.reflectedSequenceCounter = 0
    info = message.robotInfo
    info.numberOfJoints = JOINTS
    info.safetyState = pb.NORMAL_OPERATION
    info.driveState.extend([pb.ACTIVE] * JOINTS)
    info.operationMode = pb.AUTOMATIC_MODE
    info.controlMode = pb.POSITION_CONTROLMODE
    monitor = message.monitorData
    _values(monitor.measuredJointPosition, q)
    _values(monitor.measuredTorque, [1.5] * JOINTS)
    _values(monitor.commandedTorque, [1.5] * JOINTS)
    _values(monitor.externalTorque, [0.0] * JOINTS)
    io_value = monitor.readIORequest.add()
    io_value.name = "Input1"
    io_value.type = pb.BOOLEAN
    io_value.direction = pb.INPUT
    io_value.digitalValue = 1
    monitor.timestamp.sec = 12
    monitor.timestamp.nanosec = 345
    if codec.is_v1:
        _values(monitor.commandedJointPosition, q)
    else:
        if codec.dialect is Dialect.V2_7:
            monitor.externalForce.element.extend([0.0] * 6)
        _pose(monitor.measuredCartesianPose, codec, "flange")
        monitor.measuredRedundancyInformation.strategy = pb.E1
        monitor.measuredRedundancyInformation.value = q[2]
    connection = message.connectionInfo
    connection.sessionState = pb.COMMANDING_ACTIVE
    connection.quality = pb.EXCELLENT
    connection.sendPeriod = 1
    connection.receiveMultiplier = 1
    ipo = message.ipoData
    _values(ipo.jointPosition, q)
    ipo.clientCommandMode = pb.POSITION
    ipo.overlayType = pb.JOINT
    ipo.trackingPerformance = 1.0
    if not codec.is_v1:
        _pose(ipo.cartesianPose, codec, "flange")
        ipo.redundancyInformation.strategy = pb.E1
        ipo.redundancyInformation.value = q[2]
    _pose(message.requestedTransformations.add(), codec, "tool")
    if not codec.framed:
        message.endOfMessageData.messageLength = 0
        message.endOfMessageData.messageChecksum.crc32 = 0
    return message


def full_command(codec: FriCodec, sequence: int = 3) -> Any:
    """A command message of ``codec``'s dialect with every field of the schema set."""
    message = codec.new_command()
    message.header.messageIdentifier = COMMAND_MESSAGE_ID
    message.header.sequenceCounter = sequence
    message.header.reflectedSequenceCounter = 7
    data = message.commandData
    _values(data.jointPosition, [0.1 * (i + 1) for i in range(JOINTS)])
    data.cartesianWrenchFeedForward.element.extend([0.0] * 6)
    _values(data.jointTorque, [0.0] * JOINTS)
    _pose(data.commandedTransformations.add(), codec, "tool")
    io_value = data.writeIORequest.add()
    io_value.name = "Output1"
    io_value.type = pb.ANALOG
    io_value.direction = pb.OUTPUT
    io_value.analogValue = 0.5
    if not codec.is_v1:
        _pose(data.cartesianPose, codec, "flange")
        data.redundancyInformation.strategy = pb.E1
        data.redundancyInformation.value = 0.3
    if not codec.framed:
        message.endOfMessageData.messageLength = 0
    return message


@dataclass
class FuzzReport:
    """Outcome of a fuzz run.

    Attributes:
        datagrams: Datagrams decoded.
        decoded: How many decoded to a valid message (harmless mutations).
        rejected: How many gave :class:`FriDecodeError`.
        reasons: Rejections counted by the first words of what was seen.
        failures: Inputs that raised anything else (must stay empty), with the error.
    """

    datagrams: int = 0
    decoded: int = 0
    rejected: int = 0
    reasons: Counter[str] = field(default_factory=Counter)
    failures: list[tuple[bytes, str]] = field(default_factory=list)


def _mutate(seed: bytes, rng: np.random.Generator) -> bytes:
    """One random mutation of ``seed``: bit flips, byte changes, cuts, insertions, splices."""
    data = bytearray(seed)
    kind = int(rng.integers(6))
    if kind == 0:  # flip 1-4 bits
        for _ in range(int(rng.integers(1, 5))):
            i = int(rng.integers(len(data)))
            data[i] ^= 1 << int(rng.integers(8))
    elif kind == 1:  # overwrite 1-8 bytes
        for _ in range(int(rng.integers(1, 9))):
            data[int(rng.integers(len(data)))] = int(rng.integers(256))
    elif kind == 2:  # truncate
        del data[int(rng.integers(len(data))) :]
    elif kind == 3:  # insert random bytes
        i = int(rng.integers(len(data) + 1))
        data[i:i] = rng.bytes(int(rng.integers(1, 16)))
    elif kind == 4:  # delete a run
        i = int(rng.integers(len(data)))
        del data[i : i + int(rng.integers(1, 16))]
    else:  # duplicate a run (repeated fields, overlong messages)
        i = int(rng.integers(len(data)))
        chunk = data[i : i + int(rng.integers(1, 64))]
        data[i:i] = chunk
    return bytes(data)


def fuzz_codecs(count: int, seed: int = 0, progress: Any = None) -> FuzzReport:
    """Decode ``count`` random and mutated datagrams with every dialect's codec.

    A quarter are random bytes (0-1500 long, sometimes inside a valid 2.7
    frame); the rest mutate full messages of all three dialects, so every codec
    also sees the others' datagrams.

    Args:
        count: Datagrams in total.
        seed: Seed of the generator (the run is reproducible).
        progress: Optional callable given the number of datagrams done so far
            (called every 10,000).
    """
    rng = np.random.default_rng(seed)
    codecs = [FriCodec(d) for d in Dialect]
    seeds = [
        codec.encode(build(codec)) for codec in codecs for build in (full_monitoring, full_command)
    ]
    report = FuzzReport()
    for index in range(count):
        choice = int(rng.integers(8))
        if choice < 2:
            data = rng.bytes(int(rng.integers(0, 1501)))
            if choice == 1:
                data = frame_2_7(data[:1492])
        else:
            data = _mutate(seeds[int(rng.integers(len(seeds)))], rng)
        codec = codecs[index % 3]
        decode = codec.decode_monitoring if index % 2 == 0 else codec.decode_command
        report.datagrams += 1
        try:
            decode(data)
        except FriDecodeError as error:
            report.rejected += 1
            report.reasons[" ".join(error.seen.split()[:3])] += 1
        except Exception as error:
            report.failures.append((data, f"{type(error).__name__}: {error}"))
        else:
            report.decoded += 1
        if progress is not None and (index + 1) % 10_000 == 0:
            progress(index + 1)
    return report
