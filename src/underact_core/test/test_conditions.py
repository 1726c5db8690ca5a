"""The named condition sets, their YAML twins for the nodes, and the improved switching rule's
bound under `realistic`."""
import os
import re

import pytest
import yaml

from underact_core.cases import PROTOTYPE_CASES, THESIS_CASES
from underact_core.closed_loop import simulate
from underact_core.conditions import CONDITION_SETS, REALISTIC, THESIS, condition_set
from underact_core.control_laws import COLLOCATED, NONCOLLOCATED, PROTOTYPE_GAINS, OuterLoopGains, pd_gains
from underact_core.errors import ParameterError
from underact_core.metrics import both_joints_settling_time
from underact_core.model import PROTOTYPE_ARM, PROTOTYPE_MOTOR, SIMULATION_ARM
from underact_core.switching import IMPROVED_SWITCHING, SWITCHING_RULES, Supervisor, SwitchingConfig

pytestmark = pytest.mark.slow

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


@pytest.mark.parametrize("name", ["terminal_radius", "terminal_shoulder_radius", "velocity_weight1", "velocity_weight2",
                                  "hysteresis_scale_to_noncollocated"])
def test_new_switching_fields_reject_negative_values(name):
    with pytest.raises(ParameterError) as excinfo:
        SwitchingConfig(**{name: -1.0})
    assert re.search(rf"\b{name}\b", str(excinfo.value))


def test_terminal_exit_ratio_below_one_is_rejected():
    with pytest.raises(ParameterError) as excinfo:
        SwitchingConfig(terminal_exit_ratio=0.5)
    assert "terminal_exit_ratio" in str(excinfo.value)


def _supervisor_on(active, config):
    sup = Supervisor(config)
    sup.active, sup.last_switch_time = active, 0.0
    return sup


def test_asymmetric_hysteresis_enters_controller_2_at_the_smaller_ratio_and_leaves_it_at_the_larger():
    """Ratio 2, scale 0.25: leave 1 for 2 once E2 >= 1.5 E1, leave 2 for 1 only once E1 > 3 E2."""
    config = SwitchingConfig(hysteresis_ratio=2.0, hysteresis_scale_to_noncollocated=0.25)
    xd = (0.0, 0.0, 0.0, 0.0)
    e2_is_1_6_e1 = (0.1, 0.0, 0.016 ** 0.5, 0.0)     # E1 = 0.01, E2 = 0.016
    e2_is_1_4_e1 = (0.1, 0.0, 0.014 ** 0.5, 0.0)
    e1_is_1_6_e2 = (0.016 ** 0.5, 0.0, 0.1, 0.0)
    e1_is_3_2_e2 = (0.032 ** 0.5, 0.0, 0.1, 0.0)
    assert _supervisor_on(COLLOCATED, config).select(0.01, e2_is_1_6_e1, xd) == NONCOLLOCATED
    assert _supervisor_on(COLLOCATED, config).select(0.01, e2_is_1_4_e1, xd) == COLLOCATED
    assert _supervisor_on(NONCOLLOCATED, config).select(0.01, e1_is_1_6_e2, xd) == NONCOLLOCATED
    assert _supervisor_on(NONCOLLOCATED, config).select(0.01, e1_is_3_2_e2, xd) == COLLOCATED
    # symmetric ratio 2 (the previous improved rule) keeps controller 1 at E2 = 1.6 E1
    symmetric = SwitchingConfig(hysteresis_ratio=2.0)
    assert _supervisor_on(COLLOCATED, symmetric).select(0.01, e2_is_1_6_e1, xd) == COLLOCATED


def test_the_scale_leaves_eq_3_37_unchanged_without_hysteresis():
    thesis, scaled = Supervisor(SwitchingConfig()), Supervisor(SwitchingConfig(hysteresis_scale_to_noncollocated=0.25))
    xd = (0.0, 0.0, 0.0, 0.0)
    states = [(0.1 * k, 0.01 * k, 0.3 - 0.05 * k, 0.0) for k in range(8)]
    assert [thesis.select(0.01 * i, x, xd) for i, x in enumerate(states)] == \
           [scaled.select(0.01 * i, x, xd) for i, x in enumerate(states)]


def _both_joints_settled(tr, xd):
    return both_joints_settling_time(tr.t, tr.x, xd)


# The improved rule under `realistic`, on the thesis cases and the prototype cases at 1 kHz.
CASES = {
    **{case: (SIMULATION_ARM, THESIS_CASES[case], ORIGIN, 30.0, 100.0, {}) for case in ("x1", "x2", "x3")},
    **{case: (PROTOTYPE_ARM, ORIGIN, PROTOTYPE_CASES[case], 20.0, 1000.0, pd_gains(PROTOTYPE_GAINS))
       for case in ("xd2", "xd3")},
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_improved_rule_under_realistic_ends_within_5_mrad_with_5x_fewer_switches(case):
    plant, x0, xd, duration, rate, gains = CASES[case]
    runs = {rule: simulate(plant, x0, xd, duration, switching=SWITCHING_RULES[rule], **gains,
                           **REALISTIC.simulate_kwargs(rate)) for rule in ("thesis", "improved")}
    im = runs["improved"]
    final = max(abs(im.x[-1][0] - xd[0]), abs(im.x[-1][2] - xd[2]))
    settled = {rule: _both_joints_settled(tr, xd) for rule, tr in runs.items()}
    print(f"{case}: improved {final:.4f} rad, {im.switches} switches, settled {settled['improved']} s; "
          f"thesis rule {runs['thesis'].switches} switches, settled {settled['thesis']} s")
    assert final <= 0.005
    assert 5 * im.switches <= runs["thesis"].switches
    # settling (+-0.05 rad, both joints) no slower than eq. 3.37 (x_d1 at 1 kHz is the case it misses,
    # docs/friction.md section 6, and is not in CASES)
    assert settled["improved"] is not None and (settled["thesis"] is None or settled["improved"] <= settled["thesis"])


def test_model_error_x1_sticks_without_and_converges_with_an_integral_on_controller_2():
    """Table 4.1 arm, controllers on Table 5.1, x1 under `realistic`, improved rule: with PD the elbow
    stays stuck outside 0.05 rad; with an integral on controller 2's elbow error (ki 225, clamp
    0.2 rad s) both joints end within 5 mrad (docs/friction.md section 6)."""
    x0 = THESIS_CASES["x1"]
    runs = {}
    for name, gains2 in (("pd", OuterLoopGains(225.0, 30.0)),
                         ("pid", OuterLoopGains(225.0, 30.0, ki=225.0, integral_limit=0.2))):
        tr = simulate(SIMULATION_ARM, x0, ORIGIN, 30.0, controller_model=PROTOTYPE_ARM, switching=IMPROVED_SWITCHING,
                      gains2=gains2, **REALISTIC.simulate_kwargs(100.0))
        runs[name] = max(abs(tr.x[-1][0]), abs(tr.x[-1][2]))
    print(f"model error x1: PD {runs['pd']:.4f} rad, integral on controller 2 {runs['pid']:.4f} rad")
    assert runs["pd"] > 0.05
    assert runs["pid"] <= 0.005


BREAKAWAY_GAINS2 = OuterLoopGains(225.0, 30.0, ki=225.0, integral_limit=0.2, integral_stuck_speed=0.01,
                                  integral_deadband=0.004)


@pytest.mark.parametrize("model_error", [False, True])
def test_the_breakaway_integral_on_controller_2_brings_x1_home_with_and_without_model_error(model_error):
    """Improved rule, x1 under `realistic`, controller 2 with the breakaway integral (it builds up
    only while the elbow is at rest outside 4 mrad): within 5 mrad, 5x fewer switches than
    eq. 3.37 on PD, and settled no later, with the controllers on Table 5.1 and without
    (docs/friction.md section 6).  The plain integral settles the exact case at 6.9 s."""
    x0 = THESIS_CASES["x1"]
    model = PROTOTYPE_ARM if model_error else None
    thesis = simulate(SIMULATION_ARM, x0, ORIGIN, 30.0, controller_model=model, switching=SWITCHING_RULES["thesis"],
                      **REALISTIC.simulate_kwargs(100.0))
    tr = simulate(SIMULATION_ARM, x0, ORIGIN, 30.0, controller_model=model, switching=IMPROVED_SWITCHING,
                  gains2=BREAKAWAY_GAINS2, **REALISTIC.simulate_kwargs(100.0))
    final = max(abs(tr.x[-1][0]), abs(tr.x[-1][2]))
    settled, settled_thesis = _both_joints_settled(tr, ORIGIN), _both_joints_settled(thesis, ORIGIN)
    print(f"x1, model error {model_error}: {final:.4f} rad, {tr.switches} switches, settled {settled} s; "
          f"eq. 3.37 {thesis.switches} switches, settled {settled_thesis} s")
    assert final <= 0.005
    assert 5 * tr.switches <= thesis.switches
    assert settled is not None and (settled_thesis is None or settled <= settled_thesis)
