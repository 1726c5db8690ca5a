"""The hand-built serialized messages equal rclpy's serialization byte for byte, except
in alignment padding, where rclpy leaves whatever the buffer held and we write zeros."""
import math

import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from underact_ros.messages import joint_state as joint_state_message
from underact_ros import cdr

pytestmark = pytest.mark.unit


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


# --- the readers, and the writers of the graph's other messages ---------------------------

from hypothesis import given, settings, strategies as st  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402

from underact_core.interfaces import MessageError  # noqa: E402

_names = st.lists(st.text(st.characters(codec="utf-8", exclude_characters="\x00"), max_size=9), max_size=4)
_values = st.lists(st.floats(allow_nan=False), max_size=4)


def _message(stamp, frame, names, position, velocity, effort):
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 10**9)
    msg.header.frame_id = frame
    msg.name, msg.position, msg.velocity, msg.effort = names, position, velocity, effort
    return msg


@settings(max_examples=150, deadline=None)
@given(st.integers(0, 2**31 * 10**9 - 1), st.text(st.characters(codec="utf-8", exclude_characters="\x00"), max_size=6),
       _names, _values, _values, _values)
def test_any_joint_state_reads_back_as_rclpy_wrote_it_and_writes_as_rclpy_reads_it(stamp, frame, names, position,
                                                                                   velocity, effort):
    theirs = serialize_message(_message(stamp, frame, names, position, velocity, effort))
    assert cdr.read_joint_state(theirs) == (stamp, tuple(names), tuple(position), tuple(velocity), tuple(effort))
    ours = cdr.joint_state_of(stamp, names, position, velocity, effort, frame)
    back = deserialize_message(ours, JointState)
    assert ((back.header.stamp.sec, back.header.stamp.nanosec), back.header.frame_id, list(back.name),
            list(back.position), list(back.velocity), list(back.effort)) == \
        (divmod(stamp, 10**9), frame, names, position, velocity, effort)


def test_the_arms_own_layout_takes_the_one_struct_path_and_reads_the_same():
    data = cdr.joint_state(1_488_281_250, (2.0, -0.5, 1.25, 3.0), -1.41)
    assert cdr.read_joint_state(data) == (1_488_281_250, ("shoulder", "elbow"), (2.0, 1.25), (-0.5, 3.0), (-1.41, 0.0))
    # the same names with 3 positions must not be read by the fixed layout
    other = serialize_message(_message(5, "", ["shoulder", "elbow"], [1.0, 2.0, 3.0], [4.0, 5.0], [6.0, 7.0]))
    assert cdr.read_joint_state(other)[2] == (1.0, 2.0, 3.0)


@pytest.mark.parametrize("stamp,torque", [(0, 0.0), (1_488_281_250, -1.41), (7 * 10**9 + 1, math.inf)])
def test_clock_and_float64_bytes_are_what_rclpy_reads(stamp, torque):
    clock = Clock()
    clock.clock.sec, clock.clock.nanosec = divmod(stamp, 10**9)
    assert cdr.clock(stamp) == serialize_message(clock)
    assert cdr.read_float64(serialize_message(Float64(data=torque))) == torque
    assert deserialize_message(cdr.float64(torque), Float64).data == torque


@pytest.mark.parametrize("data,named", [
    (b"", "0 bytes"),
    (b"\x00\x00\x00\x00" + bytes(40), "encapsulation 0000"),        # big endian: not what we read
    (cdr.joint_state(5, (1.0, 2.0, 3.0, 4.0), 0.0)[:30], "cut short"),
    (cdr.joint_state_of(5, ["a"], [1.0, 2.0], [], [])[:-8], "cut short"),
])
def test_bytes_that_are_not_a_joint_state_are_a_message_error(data, named):
    with pytest.raises(MessageError, match=named):
        cdr.read_joint_state(data)


def test_a_short_float64_is_a_message_error():
    with pytest.raises(MessageError, match="Float64"):
        cdr.read_float64(b"\x00\x01\x00\x00\x00")
