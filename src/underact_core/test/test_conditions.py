"""The named condition sets, their YAML twins for the nodes, and the improved switching rule's
bound under `realistic`."""
import os
import re

import pytest
import yaml

from underact_core.closed_loop import simulate
from underact_core.conditions import CONDITION_SETS, REALISTIC, THESIS, condition_set
from underact_core.control_laws import OuterLoopGains
from underact_core.model import PROTOTYPE_ARM, PROTOTYPE_MOTOR, SIMULATION_ARM
from underact_core.errors import ParameterError
from underact_core.switching import IMPROVED_SWITCHING, SWITCHING_RULES, SwitchingConfig

CONFIG = os.path.join(os.path.dirname(__file__), "..", "..", "..", "config")
ORIGIN = (0.0, 0.0, 0.0, 0.0)


def test_thesis_set_is_chapter_iv_as_stated():
    assert THESIS.control_rate == 100.0          # 0.01 s sampling
    assert THESIS.torque_limit <= 0.0            # no actuator limit
    assert THESIS.motor is None


def test_realistic_set_has_the_stall_limit_and_the_table_5_2_motor():
    assert REALISTIC.torque_limit == 1.41
    assert REALISTIC.motor == PROTOTYPE_MOTOR


@pytest.mark.parametrize("name", sorted(CONDITION_SETS))
def test_the_nodes_yaml_says_what_conditions_py_says(name):
    with open(os.path.join(CONFIG, f"conditions_{name}.yaml")) as f:
        doc = yaml.safe_load(f)
    plant = doc["plant_simulator"]["ros__parameters"]
    assert plant == CONDITION_SETS[name].plant_parameters()
    for which in ("controller1", "controller2"):
        assert doc[which]["ros__parameters"]["control_rate"] == CONDITION_SETS[name].control_rate


def test_unknown_condition_set_is_one_line_naming_it():
    with pytest.raises(ParameterError) as excinfo:
        condition_set("lab")
    message = str(excinfo.value)
    assert "'lab'" in message and "thesis" in message and "realistic" in message and "\n" not in message


def test_realistic_limits_the_torque_the_thesis_set_does_not():
    x3 = (2.0, 0.0, 2.0, 0.0)
    th = simulate(SIMULATION_ARM, x3, ORIGIN, 1.0, **THESIS.simulate_kwargs())
    re_ = simulate(SIMULATION_ARM, x3, ORIGIN, 1.0, **REALISTIC.simulate_kwargs())
    assert max(map(abs, th.applied)) > 3.0           # the thesis set applies the 4.3 N m peak as is
    assert max(map(abs, re_.applied)) <= 1.41        # the motor gives at most the stall torque


def test_thesis_rule_is_the_default_and_the_improved_rule_one_parameter_away():
    assert SWITCHING_RULES["thesis"] == SwitchingConfig()
    assert SWITCHING_RULES["improved"] is IMPROVED_SWITCHING != SwitchingConfig()


@pytest.mark.parametrize("name", ["terminal_radius", "terminal_shoulder_radius", "velocity_weight1", "velocity_weight2"])
def test_new_switching_fields_reject_negative_values(name):
    with pytest.raises(ParameterError) as excinfo:
        SwitchingConfig(**{name: -1.0})
    assert re.search(rf"\b{name}\b", str(excinfo.value))


def test_terminal_exit_ratio_below_one_is_rejected():
    with pytest.raises(ParameterError) as excinfo:
        SwitchingConfig(terminal_exit_ratio=0.5)
    assert "terminal_exit_ratio" in str(excinfo.value)


# The improved rule under `realistic`, on the thesis cases and the prototype cases at 1 kHz.
PROTOTYPE_GAINS = {"gains1": OuterLoopGains(196.0, 28.0), "gains2": OuterLoopGains(2500.0, 100.0)}
CASES = {
    "x1": (SIMULATION_ARM, (2.0, 0.0, 0.0, 0.0), ORIGIN, 30.0, 100.0, {}),
    "x2": (SIMULATION_ARM, (0.0, 0.0, 2.0, 0.0), ORIGIN, 30.0, 100.0, {}),
    "x3": (SIMULATION_ARM, (2.0, 0.0, 2.0, 0.0), ORIGIN, 30.0, 100.0, {}),
    "xd2": (PROTOTYPE_ARM, ORIGIN, (0.0, 0.0, 1.5, 0.0), 20.0, 1000.0, PROTOTYPE_GAINS),
    "xd3": (PROTOTYPE_ARM, ORIGIN, (1.0, 0.0, -1.0, 0.0), 20.0, 1000.0, PROTOTYPE_GAINS),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_improved_rule_under_realistic_ends_within_5_mrad_with_5x_fewer_switches(case):
    plant, x0, xd, duration, rate, gains = CASES[case]
    runs = {rule: simulate(plant, x0, xd, duration, switching=SWITCHING_RULES[rule], **gains,
                           **REALISTIC.simulate_kwargs(rate)) for rule in ("thesis", "improved")}
    im = runs["improved"]
    final = max(abs(im.x[-1][0] - xd[0]), abs(im.x[-1][2] - xd[2]))
    print(f"{case}: improved {final:.4f} rad, {im.switches} switches; thesis rule {runs['thesis'].switches}")
    assert final <= 0.005
    assert 5 * im.switches <= runs["thesis"].switches
