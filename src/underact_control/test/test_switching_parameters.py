"""The supervisor's switching rule from its parameters, on a real rclpy node: eq. 3.37 with
the brakes as given, the improved preset as it is, and the preset with a field given in
place of its own (terminal_radius for the board's encoders)."""
from dataclasses import replace

import pytest

from underact_core.errors import ParameterError
from underact_core.switching import IMPROVED_SWITCHING, SwitchingConfig

pytestmark = pytest.mark.unit


@pytest.fixture
def node_with():
    pytest.importorskip("rclpy")
    from rclpy.parameter import Parameter
    from underact_ros.spin import private_context_nodes
    made = []
    with private_context_nodes() as make:
        def with_values(**values):
            made.append(make(f"supervisor_params_{len(made)}",
                             parameter_overrides=[Parameter(k, value=v) for k, v in values.items()]))
            return made[-1]
        yield with_values


def config_of(node):
    from underact_control.supervisor_node import switching_config_from_parameters
    return switching_config_from_parameters(node)


def test_the_thesis_rule_takes_the_brakes_as_given(node_with):
    assert config_of(node_with()) == SwitchingConfig()
    assert config_of(node_with(hysteresis_ratio=1.5, terminal_radius=0.01)) == SwitchingConfig(
        hysteresis_ratio=1.5, terminal_radius=0.01)


def test_the_improved_rule_is_its_preset_with_each_field_given_in_place_of_its_own(node_with):
    node = node_with(switching_rule="improved")
    assert config_of(node) == IMPROVED_SWITCHING
    # the parameters say what is in force (ros2 param get), not the declared defaults
    assert node.get_parameter("terminal_radius").value == IMPROVED_SWITCHING.terminal_radius == 0.004
    assert node.get_parameter("velocity_weight2").value == IMPROVED_SWITCHING.velocity_weight2 != 1.0
    node = node_with(switching_rule="improved", terminal_radius=0.0065)
    board = config_of(node)
    assert board == replace(IMPROVED_SWITCHING, terminal_radius=0.0065)
    assert board.velocity_weight2 == IMPROVED_SWITCHING.velocity_weight2 != 1.0     # the rest is the preset's
    assert node.get_parameter("terminal_radius").value == 0.0065
    # read again from those parameters, the rule is the same
    assert config_of(node_with(**{name: node.get_parameter(name).value
                                  for name in ("switching_rule", "terminal_radius", "velocity_weight2")})) == board
    with pytest.raises(ParameterError, match="terminal_radius"):
        config_of(node_with(switching_rule="improved", terminal_radius=-0.001))
