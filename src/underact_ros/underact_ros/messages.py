"""JointState messages <-> (stamp in ns, state x = (q1, dq1, q2, dq2)).

A message is either rclpy's object or its serialized bytes (a raw subscription; cdr.py)."""
from __future__ import annotations

import importlib

from underact_core.errors import ParameterError

from underact_core.interfaces import JOINT_NAMES, MessageError, stamp_to_ns, state_from_arrays

from . import cdr


def joint_state(stamp_ns: int, x, effort1: float, names=JOINT_NAMES):
    from sensor_msgs.msg import JointState
    msg = JointState()
    msg.header.stamp.sec = stamp_ns // 1_000_000_000
    msg.header.stamp.nanosec = stamp_ns % 1_000_000_000
    msg.name = list(names)
    msg.position = [float(x[0]), float(x[2])]
    msg.velocity = [float(x[1]), float(x[3])]
    msg.effort = [float(effort1), 0.0]
    return msg


def state_of(msg) -> tuple:
    """(stamp_ns, x) from a JointState or its serialized bytes, or MessageError."""
    if isinstance(msg, bytes):
        stamp, names, position, velocity, _ = cdr.read_joint_state(msg)
        return stamp, state_from_arrays(names, position, velocity)
    return stamp_to_ns(msg.header.stamp), state_from_arrays(msg.name, msg.position, msg.velocity)


def accepted_state(node, msg, topic: str = "joint_states"):
    """(stamp_ns, x) of a JointState, or None after a warning that says what is wrong."""
    try:
        return state_of(msg)
    except MessageError as exc:
        node.get_logger().warning(f"{topic} rejected: {exc}")
        return None


def message_class(type_name: str):
    """The Python class of 'pkg/msg/Type' (ParameterError if not installed)."""
    try:
        package, sub, name = type_name.split("/")
        return getattr(importlib.import_module(f"{package}.{sub}"), name)
    except (ValueError, ImportError, AttributeError):
        raise ParameterError(f"message type {type_name!r} is not installed (expected pkg/msg/Type)")
