"""Messages to YAML as `ros2 topic echo` prints them, and YAML to messages as `ros2 topic pub`
reads them; one-line errors naming the field."""
import pytest
from rcl_interfaces.msg import ParameterType
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from underact_cli.msgyaml import MessageTypeError, echo_text, get_message, message_from_yaml
from underact_cli.param import nested, parameter_value, python_value
from underact_cli.topic import rate_figures
from underact_cli.bag import format_duration, format_size

pytestmark = pytest.mark.unit


def test_a_joint_state_prints_as_ros2_topic_echo_prints_it():
    msg = JointState(name=["shoulder", "elbow"], position=[1.0, -1.5], velocity=[0.25, 0.0])
    msg.header.stamp.sec, msg.header.stamp.nanosec = 12, 500
    assert echo_text(msg) == (
        "header:\n  stamp:\n    sec: 12\n    nanosec: 500\n  frame_id: ''\n"
        "name:\n- shoulder\n- elbow\nposition:\n- 1.0\n- -1.5\nvelocity:\n- 0.25\n- 0.0\neffort: []\n")
    assert echo_text(msg, field="header.stamp") == "sec: 12\nnanosec: 500\n"
    assert echo_text(msg, field="position") == "- 1.0\n- -1.5\n"
    assert echo_text(Float64(data=1e-10), field="data") == "1.0e-10\n"
    assert echo_text(Float64(data=0.1)) == "data: 0.1\n"
    long = JointState(position=[float(k) for k in range(200)])
    assert echo_text(long, field="position", truncate_length=3) == "- 0.0\n- 1.0\n- 2.0\n- '...'\n"
    with pytest.raises(MessageTypeError, match="invalid field 'header.nope'"):
        echo_text(msg, field="header.nope")


def test_yaml_values_fill_a_message_with_ints_widened_to_floats():
    msg = message_from_yaml("sensor_msgs/msg/JointState", "{name: [shoulder, elbow], position: [1, -1], "
                                                          "header: {stamp: {sec: 3}}}")
    assert msg.name == ["shoulder", "elbow"] and list(msg.position) == [1.0, -1.0] and msg.header.stamp.sec == 3
    assert message_from_yaml("std_msgs/Float64", "{data: 2}").data == 2.0    # pkg/Type is accepted too
    for text, words in (("{datum: 1}", "has no field 'datum'"), ("{data: hello}", "field data: expected a number"),
                        ("{data: [1", "not valid YAML")):
        with pytest.raises(MessageTypeError, match=words):
            message_from_yaml("std_msgs/msg/Float64", text)
    with pytest.raises(MessageTypeError, match="not installed"):
        get_message("nope_msgs/msg/Thing")
    with pytest.raises(MessageTypeError, match="invalid"):
        get_message("just_a_name")


def test_parameter_values_are_typed_as_ros2_param_types_them():
    assert parameter_value("1.5").type == ParameterType.PARAMETER_DOUBLE
    assert parameter_value("3").type == ParameterType.PARAMETER_INTEGER
    assert parameter_value("true").type == ParameterType.PARAMETER_BOOL
    assert parameter_value("text").string_value == "text"
    value = parameter_value("[0.5, 0, -1, 0]")
    assert value.type == ParameterType.PARAMETER_DOUBLE_ARRAY and list(value.double_array_value) == [0.5, 0.0, -1.0, 0.0]
    assert python_value(value) == ("Double values are:", [0.5, 0.0, -1.0, 0.0])
    assert nested({"arm.m1": 1.0, "arm.m2": 2.0, "kp": 3.0}) == {"arm": {"m1": 1.0, "m2": 2.0}, "kp": 3.0}


def test_rate_and_bag_figures():
    rate, low, high, std, window = rate_figures([0.0, 0.01, 0.02, 0.04])
    assert rate == pytest.approx(75.0) and low == pytest.approx(0.01) and high == pytest.approx(0.02) and window == 4
    assert rate_figures([1.0]) is None
    assert format_size(500) == "500 B" and format_size(17510) == "17.1 KiB" and format_size(3 * 2**20) == "3.0 MiB"
    assert format_duration(9_500_000_001) == "9.500000001s"
