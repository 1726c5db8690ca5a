"""Parameter tables: what a row accepts and refuses, the rows of the model's dataclasses, and
a table declared on a real rclpy node (descriptors as describe_parameters returns them, sets
refused with the row's one-line reason)."""
import array
import math

import pytest

from underact_core.errors import ParameterError
from underact_core.model import ArmParameters, DCMotor
from underact_ros.parameters import Param, declare_parameters, model_parameters

pytestmark = pytest.mark.unit


@pytest.mark.parametrize("row, good, expected", [
    (Param("rate", 100.0, "Hz", low=0.0, low_open=True), 5, 5.0),
    (Param("count", 3, "n", low=0), 4.0, 4),
    (Param("mode", "a", "m", choices=("a", "b")), "b", "b"),
    (Param("flag", False, "f"), True, True),
    (Param("x", (0.0, 0.0), "v", kind="float_list", length=2), [1, 2.5], (1.0, 2.5)),
    (Param("limit", 1.0, "N m", low=0.0, finite=False), math.inf, math.inf),
    (Param("names", [], "t", kind="string_list"), None, []),
])
def test_a_row_accepts_and_normalises_what_it_allows(row, good, expected):
    value = row.check(good)
    assert value == expected and type(value) is type(expected)


@pytest.mark.parametrize("row, bad, words", [
    (Param("rate", 100.0, "Hz", low=0.0, low_open=True), 0.0, "parameter rate must be a finite number > 0, got 0.0"),
    (Param("rate", 100.0, "Hz", low=0.0, low_open=True), "fast", "parameter rate must be a finite number > 0"),
    (Param("ratio", 0.5, "", low=0.0, high=1.0), 1.5, "parameter ratio must be a finite number >= 0 and <= 1"),
    (Param("count", 3, "n", low=1), 2.5, "parameter count must be a whole number >= 1, got 2.5"),
    (Param("count", 3, "n", low=1), True, "parameter count must be a whole number"),
    (Param("mode", "a", "m", choices=("a", "b")), "c", "parameter mode must be one of ['a', 'b'], got 'c'"),
    (Param("x", (0.0, 0.0), "v", kind="float_list", length=2), [1.0], "must be a list of 2 finite numbers"),
    (Param("x", (0.0, 0.0), "v", kind="float_list", length=2), [1.0, math.nan], "must be a list of 2 finite"),
    # a set through the parameter service gives an array: shown as the list the user typed
    (Param("x", (0.0, 0.0), "v", kind="float_list", length=2), array.array("d", [1.0]),
     "parameter x must be a list of 2 finite numbers, got [1.0]"),
    (Param("limit", 1.0, "N m", low=0.0), math.inf, "parameter limit must be a finite number >= 0"),
    (Param("port", "p", "", nonempty=True), "", "parameter port must be a non-empty string"),
])
def test_a_row_refuses_what_it_does_not_allow_in_one_line_naming_the_parameter(row, bad, words):
    with pytest.raises(ParameterError) as excinfo:
        row.check(bad)
    assert words in str(excinfo.value) and "\n" not in str(excinfo.value)


def test_the_arm_and_motor_rows_come_from_the_models_fields():
    rows = {r.name: r for r in model_parameters("arm", ArmParameters())}
    assert sorted(rows) == sorted(f"arm.{name}" for name in ArmParameters().as_dict())
    assert rows["arm.m1"].description == "mass of link 1 (kg)" and rows["arm.m1"].default == 0.12
    with pytest.raises(ParameterError):
        rows["arm.m1"].check(0.0)           # a mass must be positive ...
    assert rows["arm.r1"].check(0.0) == 0.0  # ... a distance may be 0
    # the model's own check agrees with the rows on every field
    for name, row in rows.items():
        field = name.split(".", 1)[1]
        for value in (0.0, -1.0):
            try:
                row.check(value)
                row_ok = True
            except ParameterError:
                row_ok = False
            try:
                ArmParameters(**{field: value})
                model_ok = True
            except ParameterError:
                model_ok = False
            assert row_ok == model_ok, (name, value)
    motor = {r.name: r for r in model_parameters("motor", DCMotor())}
    assert motor["motor.Ra"].description == "armature resistance (ohm)"


@pytest.fixture
def ros_node():
    pytest.importorskip("rclpy")
    from underact_ros.spin import private_context_nodes
    with private_context_nodes() as make:
        yield make


TABLE = (
    Param("rate", 100.0, "control rate, Hz", low=0.0, low_open=True),
    Param("mode", "lockstep", "how time runs", choices=("lockstep", "realtime")),
    Param("x0", (0.0, 0.0, 0.0, 0.0), "initial state", kind="float_list", length=4),
    Param("topics", [], "what to record", kind="string_list"),
)


def test_a_declared_table_is_described_and_refuses_a_set_out_of_bounds(ros_node):
    from rclpy.parameter import Parameter
    node = ros_node("table_node")
    values = declare_parameters(node, TABLE)
    assert values == {"rate": 100.0, "mode": "lockstep", "x0": (0.0, 0.0, 0.0, 0.0), "topics": []}
    d = node.describe_parameter("rate")
    assert d.description == "control rate, Hz" and d.additional_constraints == "a finite number > 0"
    assert node.describe_parameter("mode").additional_constraints == "one of ['lockstep', 'realtime']"
    refused = node.set_parameters([Parameter("rate", value=-1.0)])[0]
    assert not refused.successful and refused.reason == "parameter rate must be a finite number > 0, got -1.0"
    assert node.get_parameter("rate").value == 100.0
    refused = node.set_parameters([Parameter("x0", value=[1.0])])[0]
    assert not refused.successful and refused.reason == "parameter x0 must be a list of 4 finite numbers, got [1.0]"
    assert node.set_parameters([Parameter("rate", value=250)])[0].successful     # dynamic typing: an int is a rate
    assert node.get_parameter("rate").value == 250


def test_once_the_node_runs_only_a_runtime_row_may_be_set(ros_node):
    """A node that would not apply a set must not answer 'successful' (mark_running)."""
    from rclpy.parameter import Parameter
    from underact_ros.parameters import mark_running
    node = ros_node("running_table_node")
    declare_parameters(node, TABLE + (Param("gain", 1.0, "a tunable gain", low=0.0, runtime=True),))
    assert node.set_parameters([Parameter("rate", value=200.0)])[0].successful     # still being set up
    mark_running(node)
    refused = node.set_parameters([Parameter("rate", value=300.0)])[0]
    assert not refused.successful and refused.reason == "rate cannot change while running"
    assert node.get_parameter("rate").value == 200.0
    assert node.set_parameters([Parameter("gain", value=2.0)])[0].successful
    refused = node.set_parameters([Parameter("gain", value=-2.0)])[0]       # a runtime row keeps its bounds
    assert not refused.successful and "gain must be a finite number >= 0" in refused.reason
    assert node.get_parameter("gain").value == 2.0


def test_a_bad_value_at_start_is_a_parameter_error_naming_the_parameter(ros_node):
    from rclpy.parameter import Parameter
    node = ros_node("bad_table_node", parameter_overrides=[Parameter("mode", value="warp")])
    with pytest.raises(ParameterError, match=r"^parameter mode must be one of \['lockstep', 'realtime'\], got 'warp'$"):
        declare_parameters(node, TABLE)
