"""Serialized (CDR, little endian) messages of the graph's topics, built and read with struct.

rclpy converts a message between its C and Python forms on every publish and every take,
and for a JointState that costs tens of microseconds each way: most of a graph node's time
per sample.  The nodes of the control path (plant, controllers, supervisor) and the
realtime process's side thread publish these bytes as they are (rclpy publishes bytes as a
serialized message), subscribe raw, and read the bytes here; the in-process recorder stores
the same bytes.  The layouts are those of rosidl's XCDR1 (encapsulation 00 01 00 00;
alignment relative to the data after it; a sequence of doubles aligns to 8 only when it
has elements), and are tested byte for byte against rclpy.serialization.
"""
from __future__ import annotations

import struct

from underact_core.interfaces import JOINT_NAMES, MessageError

ENCAPSULATION = b"\x00\x01\x00\x00"
_FLOAT64 = struct.Struct("<d")


def float64(value: float) -> bytes:
    """std_msgs/Float64."""
    return ENCAPSULATION + _FLOAT64.pack(value)


def _string(text: str, offset: int) -> tuple:
    """A CDR string at data offset `offset` (uint32 length with NUL, bytes, NUL), padded so
    the next uint32 is aligned; returns (bytes, new offset)."""
    raw = text.encode() + b"\x00"
    out = struct.pack("<I", len(raw)) + raw
    end = offset + len(out)
    pad = (-end) % 4
    return out + b"\x00" * pad, end + pad


def _joint_state_layout(names):
    """The bytes between the stamp and the position sequence, and what alignment follows."""
    # header: stamp (8 bytes at offset 0), frame_id ""
    frame, offset = _string("", 8)
    body = frame + struct.pack("<I", len(names))
    offset += 4
    for name in names:
        s, offset = _string(name, offset)
        body += s
    return body, offset


_NAMES_BODY, _AFTER_NAMES = _joint_state_layout(JOINT_NAMES)


def _joint_state_struct(offset: int) -> struct.Struct:
    """position, velocity, effort: 3 x (uint32 count 2, align 8, 2 doubles)."""
    fmt = "<"
    for _ in range(3):
        fmt += "I"
        offset += 4
        pad = (-offset) % 8
        fmt += "x" * pad
        offset += pad + 16
        fmt += "dd"
    return struct.Struct(fmt)


_VALUES = _joint_state_struct(_AFTER_NAMES)
_STAMP = struct.Struct("<iI")


def _stamp(stamp_ns: int) -> bytes:
    """builtin_interfaces/Time (sec, nanosec) of a time in ns."""
    return _STAMP.pack(*divmod(int(stamp_ns), 1_000_000_000))


def joint_state(stamp_ns: int, x, effort1: float) -> bytes:
    """sensor_msgs/JointState of the arm: names (shoulder, elbow), position (q1, q2),
    velocity (dq1, dq2), effort (effort1, 0); header.stamp = stamp_ns, frame_id empty."""
    return (ENCAPSULATION + _stamp(stamp_ns) + _NAMES_BODY
            + _VALUES.pack(2, x[0], x[2], 2, x[1], x[3], 2, effort1, 0.0))


def clock(stamp_ns: int) -> bytes:
    """rosgraph_msgs/Clock."""
    return ENCAPSULATION + _stamp(stamp_ns)


def _align(offset: int, size: int) -> int:
    return offset + (-offset) % size


def joint_state_of(stamp_ns: int, names, position, velocity, effort, frame_id: str = "") -> bytes:
    """Any sensor_msgs/JointState."""
    frame, offset = _string(frame_id, 8)
    out = [_stamp(stamp_ns), frame]
    out.append(struct.pack("<I", len(names)))
    offset += 4
    for name in names:
        raw, offset = _string(name, offset)
        out.append(raw)
    for values in (position, velocity, effort):
        offset = _align(offset, 4)      # _string padded already; an array's end may not be
        out.append(struct.pack("<I", len(values)))
        offset += 4
        if values:
            pad = (-offset) % 8
            out.append(b"\x00" * pad + struct.pack(f"<{len(values)}d", *values))
            offset += pad + 8 * len(values)
    return ENCAPSULATION + b"".join(out)


_U32 = struct.Struct("<I")


def read_float64(data) -> float:
    """The value of a serialized std_msgs/Float64 (MessageError if it is not one)."""
    if len(data) < 12 or data[:2] != ENCAPSULATION[:2]:
        raise MessageError(_not_cdr(data, "Float64"))
    return _FLOAT64.unpack_from(data, 4)[0]


def _not_cdr(data, what):
    return (f"not a little-endian CDR {what} ({len(data)} bytes"
            + (f", encapsulation {bytes(data[:2]).hex()})" if len(data) >= 2 else ")"))


def read_joint_state(data) -> tuple:
    """(stamp_ns, names, position, velocity, effort) of a serialized sensor_msgs/JointState;
    names a tuple of str, the arrays tuples of float.  MessageError if the bytes are not one.
    The arm's own layout (names shoulder, elbow; 2 values each: joint_states and the
    controllers' commands) is read with one struct call."""
    if len(data) < 4 + 8 or data[:2] != ENCAPSULATION[:2]:
        raise MessageError(_not_cdr(data, "JointState"))
    try:
        sec, nanosec = _STAMP.unpack_from(data, 4)
        stamp = sec * 1_000_000_000 + nanosec
        if data[12:12 + len(_NAMES_BODY)] == _NAMES_BODY and len(data) >= 4 + _AFTER_NAMES + _VALUES.size:
            n1, p1, p2, n2, v1, v2, n3, e1, e2 = _VALUES.unpack_from(data, 4 + _AFTER_NAMES)
            if n1 == n2 == n3 == 2:
                return stamp, JOINT_NAMES, (p1, p2), (v1, v2), (e1, e2)
        body = memoryview(data)[4:]
        offset = 8
        strings = []
        (count,) = _U32.unpack_from(body, offset)           # frame_id, then the names
        offset += 4 + count
        offset = _align(offset, 4)
        (names,) = _U32.unpack_from(body, offset)
        offset += 4
        for _ in range(names):
            offset = _align(offset, 4)
            (length,) = _U32.unpack_from(body, offset)
            offset += 4
            if length == 0 or offset + length > len(body):
                raise struct.error("a name")
            strings.append(bytes(body[offset:offset + length - 1]).decode())
            offset += length
        arrays = []
        for _ in range(3):
            offset = _align(offset, 4)
            (count,) = _U32.unpack_from(body, offset)
            offset += 4
            if count:
                offset = _align(offset, 8)
            if offset + 8 * count > len(body):
                raise struct.error("an array")
            arrays.append(struct.unpack_from(f"<{count}d", body, offset))
            offset += 8 * count
    except struct.error:
        raise MessageError(f"a serialized JointState cut short ({len(data)} bytes)") from None
    except UnicodeDecodeError:
        raise MessageError("a serialized JointState with a name that is not UTF-8") from None
    return (stamp, tuple(strings), *arrays)
