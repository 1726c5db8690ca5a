"""The optimal-control baseline's planner (underact_core.planning) and the generic forward
dynamics it builds on (model.forward_dynamics_generic)."""
import math
import random
from dataclasses import replace

import numpy as np
import pytest

from underact_core.errors import ParameterError
from underact_core.model import (PROTOTYPE_MOTOR, SIMULATION_ARM, forward_dynamics_generic, rk4_step,
                                 state_derivative)
from underact_core.planning import Plan, PlanConfig, PlanningError, plan_point_to_point

pytestmark = pytest.mark.unit

X3 = (2.0, 0.0, 2.0, 0.0)
ORIGIN = (0.0, 0.0, 0.0, 0.0)
REALISTIC_PLAN = PlanConfig(motor=PROTOTYPE_MOTOR)


@pytest.fixture(scope="module")
def x3_plan():
    return plan_point_to_point(SIMULATION_ARM, X3, ORIGIN, REALISTIC_PLAN)


@pytest.mark.parametrize("eps", [0.05, 0.003])
def test_generic_dynamics_on_floats_is_state_derivative(eps):
    arm = replace(SIMULATION_ARM, coulomb_velocity_scale=eps, fv1=0.002, fs1=0.01)
    rng = random.Random(3)
    for _ in range(500):
        x = tuple(rng.uniform(-6.0, 6.0) for _ in range(4))
        u = rng.uniform(-2.0, 2.0)
        assert forward_dynamics_generic(arm, x, u, math.cos, math.sin, math.tanh, eps) == state_derivative(arm, x, u)


def test_generic_dynamics_needs_a_positive_scale():
    with pytest.raises(ParameterError, match="eps"):
        forward_dynamics_generic(SIMULATION_ARM, ORIGIN, 0.0, math.cos, math.sin, math.tanh, 0.0)


def test_casadi_dynamics_equal_the_float_ones():
    from underact_core.planning import casadi_dynamics
    f = casadi_dynamics(SIMULATION_ARM, 0.05)
    x, u = (0.3, -1.2, 1.1, 2.5), 0.4
    want = forward_dynamics_generic(SIMULATION_ARM, x, u, math.cos, math.sin, math.tanh, 0.05)
    assert np.allclose(np.array(f(x, u)).ravel(), want, rtol=1e-13, atol=1e-13)


def test_plan_keeps_the_limits_and_the_boundary_states(x3_plan):
    p, c, m = x3_plan, REALISTIC_PLAN, PROTOTYPE_MOTOR
    assert p.x.shape == (2 * c.intervals + 1, 4) and p.t.shape == p.u.shape == (2 * c.intervals + 1,)
    assert tuple(p.x[0]) == X3 and tuple(p.x[-1]) == ORIGIN and p.u[-1] == 0.0
    assert p.state_at(0.0) == X3 and p.state_at(p.duration + 1.0) == ORIGIN and p.torque_at(p.duration + 1.0) == 0.0
    assert np.all(np.abs(p.u) <= c.limit_margin * c.torque_limit + 1e-6)
    volts = p.u * m.Ra / (m.gear_ratio * m.kt) + m.ke * m.gear_ratio * p.x[:, 1]
    assert np.all(np.abs(volts) <= c.limit_margin * m.supply_voltage + 1e-6)
    # between the collocation points too (the interpolants)
    for t in np.linspace(0.0, p.duration, 400):
        u, dq1 = p.torque_at(t), p.state_at(t)[1]
        assert abs(u) <= c.torque_limit
        assert abs(u * m.Ra / (m.gear_ratio * m.kt) + m.ke * m.gear_ratio * dq1) <= m.supply_voltage
    assert c.min_duration < p.duration < 3.0


def test_plan_is_a_motion_of_the_smooth_model(x3_plan):
    """Open loop, the planned torque on the smoothed model (RK4, 0.1 ms) ends near the goal."""
    p = x3_plan
    arm = replace(SIMULATION_ARM, coulomb_velocity_scale=p.config.friction_scale)
    x, dt = X3, 1e-4
    for k in range(int(round(p.duration / dt))):
        x = rk4_step(arm, x, p.torque_at((k + 0.5) * dt), dt)
        if k % 500 == 0:
            assert np.allclose(x, p.state_at((k + 1) * dt), atol=0.02)
    assert max(abs(v) for v in x) < 0.02


def test_plan_save_load_round_trip(tmp_path, x3_plan):
    path = tmp_path / "x3.npz"
    x3_plan.save(path)
    back = Plan.load(path)
    for name in ("t", "x", "u", "dx"):
        assert np.array_equal(getattr(back, name), getattr(x3_plan, name))
    assert back.x0 == x3_plan.x0 and back.x_goal == x3_plan.x_goal
    assert back.model == x3_plan.model and back.config == x3_plan.config
    assert back.state_at(0.1) == x3_plan.state_at(0.1) and back.torque_at(0.1) == x3_plan.torque_at(0.1)
    meta = back.metadata()
    assert all(isinstance(k, str) and isinstance(v, str) for k, v in meta.items())
    assert float(meta["plan.duration_s"]) == pytest.approx(x3_plan.duration, rel=1e-5)


def test_plan_load_errors_are_one_line(tmp_path):
    with pytest.raises(PlanningError, match="does not exist") as e:
        Plan.load(tmp_path / "missing.npz")
    assert "\n" not in str(e.value)
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a plan at all")
    with pytest.raises(PlanningError, match="is not a plan") as e:
        Plan.load(bad)
    assert "\n" not in str(e.value)
    other = tmp_path / "other.npz"
    np.savez(other, t=np.arange(3.0))
    with pytest.raises(PlanningError, match="is not a plan"):
        Plan.load(other)


@pytest.mark.parametrize("kwargs, word", [
    ({"torque_limit": 0.0}, "torque_limit"), ({"torque_limit": float("nan")}, "torque_limit"),
    ({"intervals": 2}, "intervals"), ({"intervals": 10.5}, "intervals"), ({"friction_scale": -1.0}, "friction_scale"),
    ({"max_duration": 0.01}, "min_duration"), ({"limit_margin": 1.5}, "limit_margin"),
    ({"effort_weight": -0.1}, "effort_weight"), ({"motor": "12 V"}, "motor"), ({"intervals": True}, "intervals"),
])
def test_bad_config_is_a_one_line_parameter_error(kwargs, word):
    with pytest.raises(ParameterError, match=word) as e:
        PlanConfig(**kwargs)
    assert "\n" not in str(e.value)


@pytest.mark.parametrize("x0, goal, word", [
    ((1.0, 0.0, 0.0), ORIGIN, "x0"), ((float("nan"), 0, 0, 0), ORIGIN, "x0"), (X3, (0.0, 1.0, 0.0, 0.0), "at rest"),
    (X3, "origin", "x_goal"), ((0.0, 60.0, 0.0, 0.0), ORIGIN, "back-EMF"),
])
def test_bad_states_are_planning_errors(x0, goal, word):
    with pytest.raises(PlanningError, match=word) as e:
        plan_point_to_point(SIMULATION_ARM, x0, goal, REALISTIC_PLAN)
    assert "\n" not in str(e.value)


def test_an_impossible_plan_is_a_planning_error():
    # 2 rad of shoulder in at most 0.06 s with 0.05 N m cannot be done
    config = PlanConfig(torque_limit=0.05, max_duration=0.06, min_duration=0.05, max_iterations=200)
    with pytest.raises(PlanningError, match="IPOPT found no plan") as e:
        plan_point_to_point(SIMULATION_ARM, X3, ORIGIN, config)
    assert "\n" not in str(e.value)
