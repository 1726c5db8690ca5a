"""What a set parameter changes on a running controller or supervisor (runtime_parameters.py),
the rule the graph's nodes and the realtime control process share."""
import pytest

from underact_control.runtime_parameters import desired_after, gains_after, switching_after
from underact_core.control_laws import OuterLoopGains
from underact_core.errors import ParameterError
from underact_core.switching import IMPROVED_SWITCHING, SwitchingConfig

pytestmark = pytest.mark.unit


def test_a_gain_set_changes_that_gain_only():
    g = OuterLoopGains(49.0, 14.0, ki=3.0, integral_limit=0.2)
    assert gains_after(g, [("kp", 60)]) == OuterLoopGains(60.0, 14.0, ki=3.0, integral_limit=0.2)
    assert gains_after(g, [("kv", 9.0), ("integral_stuck_speed", 0.01)]) == \
        OuterLoopGains(49.0, 9.0, ki=3.0, integral_limit=0.2, integral_stuck_speed=0.01)
    assert gains_after(g, [("desired_state", [0.0] * 4), ("use_sim_time", False)]) is g


@pytest.mark.parametrize("name, value, reason", [
    ("kp", -1.0, "kp"), ("kv", float("nan"), "kv"), ("ki", "fast", "ki"), ("kp", True, "kp")])
def test_a_bad_gain_is_refused_with_its_name(name, value, reason):
    with pytest.raises(ParameterError, match=reason):
        gains_after(OuterLoopGains(49.0, 14.0), [(name, value)])


def test_a_switching_field_set_replaces_the_presets_value_and_keeps_the_rest():
    c = switching_after(IMPROVED_SWITCHING, [("terminal_radius", 0.0065)])
    assert c.terminal_radius == 0.0065
    assert c.velocity_weight2 == IMPROVED_SWITCHING.velocity_weight2 != 1.0
    assert switching_after(IMPROVED_SWITCHING, [("kp", 1.0)]) is IMPROVED_SWITCHING
    with pytest.raises(ParameterError, match="terminal_exit_ratio"):
        switching_after(SwitchingConfig(), [("terminal_exit_ratio", 0.5)])


def test_desired_state_is_four_finite_numbers_or_refused():
    assert desired_after([("kp", 1.0)]) is None
    assert desired_after([("desired_state", [1, 0, -1, 0])]) == (1.0, 0.0, -1.0, 0.0)
    for bad in ([1.0, 2.0], [0.0, 0.0, float("inf"), 0.0], "home"):
        with pytest.raises(ParameterError, match="desired_state"):
            desired_after([("desired_state", bad)])
