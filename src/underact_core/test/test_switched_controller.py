"""SwitchedController: the one control law of a sample, checked against the loop it replaced."""
import math
import os

import pytest
import yaml

from underact_core.closed_loop import STALL_TORQUE, Rates, simulate, steps_for
from underact_core.control_laws import (COLLOCATED, NONCOLLOCATED, PROTOTYPE_GAINS, OuterLoopGains,
                                        PartlyStableController, pd_gains)
from underact_core.interfaces import sample_time_ns
from underact_core.model import PROTOTYPE_ARM, SIMULATION_ARM, integrate, saturate
from underact_core.errors import ParameterError
from underact_core.switched_controller import SwitchedController
from underact_core.switching import Supervisor, SwitchingConfig

pytestmark = pytest.mark.unit

# The closed loop written out step by step, without SwitchedController: both controllers, then
# the supervisor, then the chosen output.  SwitchedController must give the same trajectory to
# the bit.


def old_loop(plant, x0, x_desired, duration, rates=Rates(), controller_model=None,
             gains1=OuterLoopGains(49.0, 14.0), gains2=OuterLoopGains(225.0, 30.0),
             switching=SwitchingConfig(), torque_limit=STALL_TORQUE, only_controller=None):
    model = controller_model if controller_model is not None else plant
    c1 = PartlyStableController(COLLOCATED, model, gains1)
    c2 = PartlyStableController(NONCOLLOCATED, model, gains2)
    sup = Supervisor(switching)
    n = steps_for(duration, rates.control_rate)
    x, xd = tuple(float(v) for v in x0), tuple(float(v) for v in x_desired)
    out = {"x": [], "command": [], "applied": [], "active": [], "energies": []}
    for k in range(n):
        t = sample_time_ns(k, rates.control_rate) * 1e-9
        u1 = c1.torque(x, xd, rates.control_dt)
        u2 = c2.torque(x, xd, rates.control_dt)
        active = only_controller or sup.select(t, x, xd)
        u = u1 if active == COLLOCATED else u2
        tau = saturate(u, torque_limit)
        out["x"].append(list(x))
        out["command"].append(u)
        out["applied"].append(tau)
        out["active"].append(active)
        out["energies"].append(sup.energies)
        x = integrate(plant, x, tau, rates.physics_dt, rates.substeps)
    out["x"].append(list(x))
    out["switches"] = sup.switches
    return out


CASES = {
    "x3_pd": dict(plant=SIMULATION_ARM, x0=(2, 0, 2, 0), x_desired=(0, 0, 0, 0), duration=3.0),
    "x2_pid_hysteresis_dwell_model_error": dict(
        plant=SIMULATION_ARM, x0=(0, 0, 2, 0), x_desired=(0, 0, 0, 0), duration=3.0, controller_model=PROTOTYPE_ARM,
        gains1=OuterLoopGains(49.0, 14.0, 49.0), gains2=OuterLoopGains(225.0, 30.0, 225.0),
        switching=SwitchingConfig(0.2, 0.001, 0.02)),
    "xd3_prototype_2048hz": dict(
        plant=PROTOTYPE_ARM, x0=(0, 0, 0, 0), x_desired=(1, 0, -1, 0), duration=0.5, rates=Rates(2048.0, 2048.0),
        **pd_gains(PROTOTYPE_GAINS)),
    "x1_only_controller_2": dict(plant=SIMULATION_ARM, x0=(2, 0, 0, 0), x_desired=(0, 0, 0, 0), duration=1.0,
                                 only_controller=2),
}


def same(a, b):
    return a == b or (isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b))


@pytest.mark.parametrize("case", sorted(CASES))
def test_simulate_through_switched_controller_is_bit_identical_to_the_old_loop(case):
    before = old_loop(**CASES[case])
    now = simulate(**CASES[case])
    assert [list(x) for x in now.x] == before["x"]
    assert now.command == before["command"]
    assert now.applied == before["applied"]
    assert now.active == before["active"]
    assert all(same(a, b) for e, eb in zip(now.energies, before["energies"]) for a, b in zip(e, eb))
    assert now.switches == before["switches"]


def test_a_repeated_stamp_is_answered_from_the_cache_without_stepping_the_integral():
    c = SwitchedController(SIMULATION_ARM, OuterLoopGains(49.0, 14.0, 49.0), OuterLoopGains(225.0, 30.0, 225.0),
                           control_rate=1000.0)
    first = c.step(0, (1.0, 0.0, 0.5, 0.0))
    integrals = [c.controllers[w].integral for w in (1, 2)]
    again = c.step(0, (1.0, 0.0, 0.5, 0.0))
    assert again is first
    assert [c.controllers[w].integral for w in (1, 2)] == integrals
    nxt = c.step(1_000_000, (1.0, 0.0, 0.5, 0.0))
    assert nxt.u1 != first.u1 and c.controllers[1].integral != integrals[0]


def test_outputs_decision_and_energies_of_one_sample():
    c = SwitchedController(SIMULATION_ARM, x_desired=(0.0, 0.0, 0.0, 0.0))
    out = c.step(0, (2.0, 0.0, 0.1, 0.0))      # E1 = 4 > E2 = 0.01: controller 1
    assert out.active == 1 and out.command == out.u1 and out.u1 != out.u2
    assert out.energies == pytest.approx((4.0, 0.01))
    out = c.step(10_000_000, (0.1, 0.0, 2.0, 0.0))
    assert out.active == 2 and out.command == out.u2 and c.switches == 1


def test_reference_and_gain_changes_apply_from_the_next_sample():
    c = SwitchedController(SIMULATION_ARM)
    x = (0.5, 0.0, 0.2, 0.0)
    a = c.step(0, x)
    c.set_reference((1.0, 0.0, 0.0, 0.0))
    b = c.step(1, x)
    c.set_gains(1, OuterLoopGains(100.0, 14.0))
    d = c.step(2, x)
    assert a.u1 != b.u1 != d.u1
    assert b.energies[0] == pytest.approx(0.25)


def test_a_non_finite_output_is_replaced_by_the_last_finite_command():
    c = SwitchedController(SIMULATION_ARM, only_controller=1)
    good = c.step(0, (0.5, 0.0, 0.2, 0.0))
    bad = c.step(1, (0.5, math.inf, 0.2, 0.0))
    assert bad.replaced and bad.command == good.command


@pytest.mark.parametrize("kwargs,text", [({"control_rate": 0.0}, "control_rate"),
                                         ({"only_controller": 3}, "only_controller"),
                                         ({"x_desired": (1.0, 2.0)}, "desired_state")])
def test_bad_construction_is_a_parameter_error_naming_it(kwargs, text):
    with pytest.raises(ParameterError, match=text):
        SwitchedController(SIMULATION_ARM, **kwargs)


CONFIG = os.path.join(os.path.dirname(__file__), "..", "..", "..", "config")


def test_the_prototype_gains_file_holds_the_prototype_gains():
    """config/gains_prototype.yaml (the nodes' params file) says what control_laws.PROTOTYPE_GAINS
    says: critically damped, wn 14 and 50 rad/s."""
    with open(os.path.join(CONFIG, "gains_prototype.yaml")) as f:
        doc = yaml.safe_load(f)
    assert {which: tuple(doc[f"controller{which}"]["ros__parameters"][k] for k in ("kp", "kv"))
            for which in (COLLOCATED, NONCOLLOCATED)} == PROTOTYPE_GAINS
    assert PROTOTYPE_GAINS == {COLLOCATED: (14.0 ** 2, 2 * 14.0), NONCOLLOCATED: (50.0 ** 2, 2 * 50.0)}
