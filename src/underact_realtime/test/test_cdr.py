"""The hand-built serialized messages equal rclpy's serialization byte for byte, except
in alignment padding, where rclpy leaves whatever the buffer held and we write zeros."""
import math

import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from underact_ros.messages import joint_state as joint_state_message
from underact_realtime import cdr


@pytest.mark.parametrize("value", [0.0, -1.41, 1e-300, math.pi, -0.0])
def test_float64_bytes_equal_rclpy(value):
    assert cdr.float64(value) == serialize_message(Float64(data=value))


@pytest.mark.parametrize("stamp,x,effort", [(0, (0.0, 0.0, 0.0, 0.0), 0.0),
                                            (1_488_281_250, (2.0, -0.5, 1.25, 3.0), -1.41),
                                            (123 * 10**9 + 999_999_999, (1e-9, 1e9, -7.5, 0.25), 0.75)])
def test_joint_state_bytes_equal_rclpy_and_read_back(stamp, x, effort):
    data = cdr.joint_state(stamp, x, effort)
    theirs = serialize_message(joint_state_message(stamp, x, effort))
    assert len(data) == len(theirs)
    differ = [i for i, (a, b) in enumerate(zip(data, theirs)) if a != b]
    assert all(data[i] == 0 for i in differ)                 # only padding may differ
    msg = deserialize_message(data, JointState)
    assert list(msg.name) == ["shoulder", "elbow"]
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == divmod(stamp, 10**9)
    assert list(msg.position) == [x[0], x[2]] and list(msg.velocity) == [x[1], x[3]]
    assert list(msg.effort) == [effort, 0.0]
