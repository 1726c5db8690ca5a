"""Message definitions as rosbag2 stores them: complete, each dependency once, decodable."""
import pytest
from mcap_ros2._dynamic import generate_dynamic

from underact_bag.msgdefs import (DELIMITER, DefinitionError, field_type_names, first_field_is_header,
                                  full_definition, read_definition)

pytestmark = pytest.mark.unit


def test_joint_state_definition_is_its_msg_file_then_each_nested_type_once():
    text = full_definition("sensor_msgs/msg/JointState")
    own = read_definition("sensor_msgs/msg/JointState")
    assert text.startswith(own)
    assert "# This is a message that holds data" in text  # comments kept, as rosbag2 keeps them
    for dep in ("std_msgs/Header", "builtin_interfaces/Time"):
        assert text.count(f"\n{DELIMITER}\nMSG: {dep}\n") == 1
    assert text.count(DELIMITER) == 2
    # the Header section carries Header's own text, Time's section Time's
    header_part = text.split("MSG: std_msgs/Header\n", 1)[1].split(DELIMITER, 1)[0]
    assert "string frame_id" in header_part
    assert "uint32 nanosec" in text.split("MSG: builtin_interfaces/Time\n", 1)[1]


def test_an_independent_decoder_rebuilds_the_type_from_the_text_alone():
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = 12, 345
    msg.header.frame_id = "base"
    msg.name = ["shoulder", "elbow"]
    msg.position = [0.25, -1.5]
    msg.velocity = [3.0, 4.0]
    msg.effort = [0.125, 0.0]
    decode = generate_dynamic("sensor_msgs/msg/JointState", full_definition("sensor_msgs/msg/JointState"))
    out = decode["sensor_msgs/msg/JointState"](serialize_message(msg))
    assert (out.header.stamp.sec, out.header.stamp.nanosec, out.header.frame_id) == (12, 345, "base")
    assert list(out.name) == ["shoulder", "elbow"]
    assert list(out.position) == [0.25, -1.5] and list(out.velocity) == [3.0, 4.0]
    assert list(out.effort) == [0.125, 0.0]


def test_field_types_skip_comments_constants_primitives_and_reduce_arrays_and_bounds():
    text = """# geometry_msgs/Point not a field
int32 MODE_A=1
uint8 MODE_B = 2
string<=10 short_name
Header header
Other[] others   # same package
pkg_b/Thing[3] fixed
pkg_b/msg/Thing[<=4] bounded
float64[] values
int32 default_value 5
"""
    assert field_type_names(text, "pkg_a") == ["std_msgs/Header", "pkg_a/Other", "pkg_b/Thing", "pkg_b/msg/Thing"]


def test_nested_dependencies_are_expanded_depth_first_and_shared_ones_once():
    files = {"p/A": "p/B b\np/C c\n", "p/B": "p/C c\nint32 x\n", "p/C": "float64 y\n"}
    text = full_definition("p/msg/A", reader=lambda name: files[name.replace("/msg/", "/")])
    parts = text.split(f"\n{DELIMITER}\n")
    assert parts[0] == files["p/A"]
    assert parts[1] == "MSG: p/B\n" + files["p/B"]
    assert parts[2] == "MSG: p/C\n" + files["p/C"]
    assert len(parts) == 3


def test_header_detection_reads_the_first_field():
    assert first_field_is_header("sensor_msgs/msg/JointState")
    assert not first_field_is_header("std_msgs/msg/Float64")
    assert not first_field_is_header("rosgraph_msgs/msg/Clock")
    assert first_field_is_header("p/msg/X", reader=lambda n: "# c\nint32 K=3\nstd_msgs/Header header\n")


def test_missing_types_name_what_is_missing():
    with pytest.raises(DefinitionError, match="no_such_pkg"):
        full_definition("no_such_pkg/msg/Thing")
    with pytest.raises(DefinitionError, match="NoSuchType"):
        full_definition("std_msgs/msg/NoSuchType")
    with pytest.raises(DefinitionError, match="pkg/msg/Type"):
        full_definition("JointState")
