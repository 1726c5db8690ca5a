"""Serialized (CDR, little endian) messages of the loop's topics, built with struct.

The loop's side thread publishes these bytes as they are (rclpy publishes bytes as a
serialized message) and the in-process recorder stores the same bytes, so each message
is serialized once, without building a Python message object.  The layouts are those of
rosidl's XCDR1 (encapsulation 00 01 00 00; alignment relative to the data after it), and
are tested byte for byte against rclpy.serialization.serialize_message.
"""
from __future__ import annotations

import struct

from underact_core.interfaces import JOINT_NAMES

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


def joint_state(stamp_ns: int, x, effort1: float) -> bytes:
    """sensor_msgs/JointState of the arm: names (shoulder, elbow), position (q1, q2),
    velocity (dq1, dq2), effort (effort1, 0); header.stamp = stamp_ns, frame_id empty."""
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    return (ENCAPSULATION + _STAMP.pack(sec, nanosec) + _NAMES_BODY
            + _VALUES.pack(2, x[0], x[2], 2, x[1], x[3], 2, effort1, 0.0))
