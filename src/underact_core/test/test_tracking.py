"""The trajectory controller (underact_core.tracking): TVLQR along an optimal plan on the
exact stick-slip plant, in simulate() and in the batch, replanning, bad input."""
import math
import time
from dataclasses import replace

import numpy as np
import pytest

from underact_core.batch import simulate_batch
from underact_core.closed_loop import simulate
from underact_core.conditions import REALISTIC, THESIS
from underact_core.errors import ParameterError
from underact_core.metrics import both_joints_settling_time
from underact_core.model import PROTOTYPE_ARM, SIMULATION_ARM, BatchArm
from underact_core.planning import PlanConfig, PlanningError, plan_point_to_point
from underact_core.switched_controller import ControlOutput
from underact_core.tracking import TRACKING, TrackingConfig, TrajectoryController

pytestmark = pytest.mark.slow

X3 = (2.0, 0.0, 2.0, 0.0)
ORIGIN = (0.0, 0.0, 0.0, 0.0)
REALISTIC_PLAN = PlanConfig(motor=REALISTIC.motor)


@pytest.fixture(scope="module")
def x3_plan():
    return plan_point_to_point(SIMULATION_ARM, X3, ORIGIN, REALISTIC_PLAN)


def test_tvlqr_settles_x3_on_the_stick_slip_plant_under_realistic():
    control = TrajectoryController(SIMULATION_ARM, 100.0, ORIGIN, REALISTIC_PLAN)
    tr = simulate(SIMULATION_ARM, X3, ORIGIN, 5.0, control=control, **REALISTIC.simulate_kwargs())
    assert SIMULATION_ARM.coulomb_velocity_scale == 0.0          # the exact stick-slip law
    settling = both_joints_settling_time(tr.t, tr.x, ORIGIN)
    assert settling is not None and settling <= 3.0
    assert max(abs(tr.x[-1][0]), abs(tr.x[-1][2])) <= 0.005
    assert max(abs(u) for u in tr.applied) <= REALISTIC.torque_limit
    assert set(tr.active) == {TRACKING} and tr.switches == 0
    assert control.plan is not None and control.plan.x0 == X3


def test_tracking_follows_the_plan_and_replans_the_rest_under_thesis():
    """x1 under `thesis`, the prototype arm's xd3: within 5 mrad, by replanning if need be."""
    for arm, x0, xd, rate in ((SIMULATION_ARM, (2.0, 0.0, 0.0, 0.0), ORIGIN, 100.0),
                              (PROTOTYPE_ARM, ORIGIN, (1.0, 0.0, -1.0, 0.0), 1000.0)):
        control = TrajectoryController(arm, rate, xd, PlanConfig())
        tr = simulate(arm, x0, xd, 3.0, control=control, **THESIS.simulate_kwargs(rate))
        assert max(abs(tr.x[-1][0] - xd[0]), abs(tr.x[-1][2] - xd[2])) <= 0.005
        assert control.replans <= control.tracking.max_replans


def test_model_error_is_corrected_by_replanning(x3_plan):
    """A plant 10 % heavier at the elbow than the model: the first plan's end is off, the
    replans at rest bring it within 5 mrad; without replans it stays off."""
    plant = replace(SIMULATION_ARM, m2=0.055)
    off = TrajectoryController(SIMULATION_ARM, 100.0, ORIGIN, REALISTIC_PLAN, plan=x3_plan,
                               tracking=TrackingConfig(max_replans=0))
    tr = simulate(plant, X3, ORIGIN, 5.0, control=off, **REALISTIC.simulate_kwargs())
    assert max(abs(tr.x[-1][0]), abs(tr.x[-1][2])) > 0.01
    on = TrajectoryController(SIMULATION_ARM, 100.0, ORIGIN, REALISTIC_PLAN, plan=x3_plan)
    tr = simulate(plant, X3, ORIGIN, 5.0, control=on, **REALISTIC.simulate_kwargs())
    assert 1 <= on.replans <= on.tracking.max_replans
    assert max(abs(tr.x[-1][0]), abs(tr.x[-1][2])) <= 0.005
    assert on.plan is not x3_plan


def test_batch_equals_scalar_simulate_for_each_arm(x3_plan):
    plants = [SIMULATION_ARM, replace(SIMULATION_ARM, m2=0.055), replace(SIMULATION_ARM, fs2=0.005, I1=0.0045)]
    x0 = np.array([X3, X3, X3])
    tracking = TrackingConfig(max_replans=0)      # on arrays the controller does not replan
    batch = simulate_batch(BatchArm(plants), x0, ORIGIN, 2.0, record=True, control=TrajectoryController(
        SIMULATION_ARM, 100.0, ORIGIN, REALISTIC_PLAN, plan=x3_plan, tracking=tracking), **REALISTIC.simulate_kwargs())
    for i, plant in enumerate(plants):
        control = TrajectoryController(SIMULATION_ARM, 100.0, ORIGIN, REALISTIC_PLAN, plan=x3_plan, tracking=tracking)
        tr = simulate(plant, X3, ORIGIN, 2.0, control=control, **REALISTIC.simulate_kwargs())
        assert np.array_equal(np.array(tr.x), batch.states[i])
    assert batch.final_error[0] <= 0.005 and np.all(batch.switches == 0)


def test_set_reference_replans_from_the_state_it_sees(x3_plan):
    control = TrajectoryController(SIMULATION_ARM, 100.0, ORIGIN, REALISTIC_PLAN, plan=x3_plan)
    assert control.plan is x3_plan
    out = control.step(0, X3)
    assert isinstance(out, ControlOutput) and out.active == TRACKING and out.u1 == out.u2 == out.command
    assert math.isnan(out.energies[0]) and math.isnan(out.energies[1])
    assert control.step(0, (0.0, 0.0, 0.0, 0.0)) is out          # a stamp seen again: the cached output
    control.set_reference(ORIGIN)                                  # the goal in use: no change
    assert control.plan is x3_plan
    here = (1.9, 0.1, 1.95, -0.2)
    goal = (1.0, 0.0, 0.5, 0.0)
    control.set_reference(goal)
    assert control.reference == goal and control.plan is None
    control.step(10_000_000, here)
    assert control.plan.x0 == here and control.plan.x_goal == goal
    # prepare keeps a plan made for the reference
    assert control.prepare((0.0, 0.0, 0.0, 0.0)) is control.plan


def test_prepare_plans_now_and_time_zero_is_the_next_step():
    control = TrajectoryController(SIMULATION_ARM, 100.0, ORIGIN, REALISTIC_PLAN)
    assert control.plan is None
    plan = control.prepare(X3)
    assert control.plan is plan and plan.x0 == X3
    first = control.step(5_000_000_000, X3)          # the clock starts at 5 s: the plan's time 0
    again = TrajectoryController(SIMULATION_ARM, 100.0, ORIGIN, REALISTIC_PLAN, plan=plan).step(0, X3)
    assert first.command == again.command


def test_background_planning_holds_the_pose_until_the_plan_is_ready():
    control = TrajectoryController(SIMULATION_ARM, 100.0, ORIGIN, REALISTIC_PLAN, background=True)
    try:
        x = (0.5, 0.0, 0.3, 0.0)
        out = control.step(0, x)
        assert control.plan is None and out.command == 0.0         # at rest on the pose it holds
        assert control.step(1, (0.6, 0.0, 0.3, 0.0)).command < 0.0   # pushed back to the held q1
        deadline = time.monotonic() + 60.0
        stamp = 2
        while control.plan is None and time.monotonic() < deadline:
            time.sleep(0.01)
            control.step(stamp, x)
            stamp += 1
        assert control.plan is not None and control.plan.x0 == x
    finally:
        control.close()


def test_background_planning_failure_is_noted_and_the_pose_held():
    config = PlanConfig(torque_limit=0.05, max_duration=0.06, min_duration=0.05, max_iterations=100)
    control = TrajectoryController(SIMULATION_ARM, 100.0, ORIGIN, config, background=True)
    try:
        stamp, deadline = 0, time.monotonic() + 60.0
        while not control.planning_error and time.monotonic() < deadline:
            control.step(stamp, X3)
            stamp += 1
            time.sleep(0.01)
        assert "IPOPT found no plan" in control.planning_error and control.plan is None
        assert control.step(stamp, X3).command == 0.0
    finally:
        control.close()


def test_synchronous_planning_failure_raises():
    config = PlanConfig(torque_limit=0.05, max_duration=0.06, min_duration=0.05, max_iterations=100)
    with pytest.raises(PlanningError):
        TrajectoryController(SIMULATION_ARM, 100.0, ORIGIN, config).step(0, X3)


@pytest.mark.parametrize("kwargs, word", [
    ({"control_rate": 0.0}, "control_rate"), ({"x_desired": (0.0, 0.0)}, "desired_state"),
    ({"x_desired": (0.0, 0.0, float("inf"), 0.0)}, "desired_state"), ({"plan_config": {}}, "plan_config"),
    ({"plan": "x3.npz"}, "plan"), ({"tracking": TrackingConfig}, "tracking"),
])
def test_bad_controller_input_is_a_one_line_parameter_error(kwargs, word):
    with pytest.raises(ParameterError, match=word) as e:
        TrajectoryController(SIMULATION_ARM, **kwargs)
    assert "\n" not in str(e.value)


@pytest.mark.parametrize("kwargs", [{"angle": 0.0}, {"tail": -1.0}, {"max_replans": 1.5}, {"rest_speed": math.nan}])
def test_bad_tracking_config_is_a_parameter_error(kwargs):
    with pytest.raises(ParameterError):
        TrackingConfig(**kwargs)


def test_simulate_checks_the_controllers_reference():
    control = TrajectoryController(SIMULATION_ARM, 100.0, ORIGIN, REALISTIC_PLAN)
    with pytest.raises(ParameterError, match="reference"):
        simulate(SIMULATION_ARM, X3, (1.0, 0.0, 0.0, 0.0), 1.0, control=control)
    with pytest.raises(ParameterError, match="control"):
        simulate(SIMULATION_ARM, X3, ORIGIN, 1.0, control=object())
