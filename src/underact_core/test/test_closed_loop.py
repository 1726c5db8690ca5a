"""The in-process switched closed loop: rates, the thesis test cases, single controllers."""
import math
import re

import pytest

from underact_core.cases import THESIS_CASES
from underact_core.closed_loop import STALL_TORQUE, Rates, simulate, steps_for
from underact_core.control_laws import COLLOCATED, NONCOLLOCATED
from underact_core.metrics import switching_figures
from underact_core.model import PROTOTYPE_MOTOR, SIMULATION_ARM, saturate
from underact_core.errors import ParameterError
from underact_core.switching import error_energies, thesis_rule

pytestmark = pytest.mark.unit

ORIGIN = (0.0, 0.0, 0.0, 0.0)


def assert_names(excinfo, *names):
    message = str(excinfo.value)
    for name in names:
        assert re.search(rf"\b{name}\b", message), message
    assert "\n" not in message


# ----------------------------------------------------------------------------------------
# Rates
# ----------------------------------------------------------------------------------------

def test_default_rates():
    r = Rates()
    assert (r.control_rate, r.physics_rate, r.substeps) == (100.0, 1000.0, 10)
    assert r.control_dt == 0.01 and r.physics_dt == 0.001
    assert Rates(control_rate=2048.0, physics_rate=2048.0).substeps == 1
    assert Rates(control_rate=50.0, physics_rate=2000.0).substeps == 40


@pytest.mark.parametrize("control,physics", [(100.0, 1050.0), (300.0, 1000.0), (100.0, 50.0), (100.0, 150.0)])
def test_rates_reject_physics_rate_not_an_integer_multiple(control, physics):
    with pytest.raises(ParameterError) as excinfo:
        Rates(control_rate=control, physics_rate=physics)
    assert_names(excinfo, "physics_rate", "control_rate")


@pytest.mark.parametrize("name", ["control_rate", "physics_rate"])
@pytest.mark.parametrize("value", [0.0, -100.0, math.nan, math.inf, True, "100", None])
def test_rates_reject_non_positive_or_non_numbers(name, value):
    with pytest.raises(ParameterError) as excinfo:
        Rates(**{name: value})
    assert_names(excinfo, name)


@pytest.mark.parametrize("duration", [0.0, -1.0, math.nan, math.inf])
def test_duration_must_be_positive(duration):
    with pytest.raises(ParameterError) as excinfo:
        steps_for(duration, 100.0)
    assert_names(excinfo, "duration")


def test_trajectory_layout():
    tr = simulate(SIMULATION_ARM, (0.5, 0.0, 0.0, 0.0), ORIGIN, 0.5, rates=Rates(100.0, 500.0))
    assert len(tr.x) == len(tr.t) == 51
    assert len(tr.command) == len(tr.applied) == len(tr.active) == len(tr.energies) == 50
    assert tr.t[0] == 0.0 and tr.t[-1] == 0.5 and tr.t[37] == 0.37
    assert tr.x[0] == (0.5, 0.0, 0.0, 0.0)
    # Each decision is eq. 3.37 on the sampled state; the switch count matches the record.
    for x, active, energies in zip(tr.x, tr.active, tr.energies):
        assert energies == error_energies(x, ORIGIN)
        assert active == thesis_rule(*energies)
    assert tr.switches == switching_figures(tr.t[:-1], tr.active)[0]


# ----------------------------------------------------------------------------------------
# The thesis test cases (chapter IV): 30 s, 100 Hz control, 1 kHz physics, target origin
# ----------------------------------------------------------------------------------------



@pytest.fixture(scope="module")
def thesis_runs():
    return {name: simulate(SIMULATION_ARM, x0, ORIGIN, 30.0, rates=Rates(100.0, 1000.0))
            for name, x0 in THESIS_CASES.items()}


@pytest.mark.parametrize("case", sorted(THESIS_CASES))
def test_thesis_case_ends_near_origin(thesis_runs, case):
    tr = thesis_runs[case]
    q1, _, q2, _ = tr.x[-1]
    print(f"{case}(0) = {list(THESIS_CASES[case])}: final q1 = {q1:+.4f} rad, q2 = {q2:+.4f} rad, "
          f"{tr.switches} switches, max |applied torque| = {max(map(abs, tr.applied)):.3f} N m")
    assert tr.t[-1] == pytest.approx(30.0, abs=1e-9)
    assert abs(q1) < 0.03 and abs(q2) < 0.03
    # Both controllers took part: the result is the switched scheme's, not one controller's.
    assert {COLLOCATED, NONCOLLOCATED} <= set(tr.active)


@pytest.mark.parametrize("case", sorted(THESIS_CASES))
def test_applied_torque_is_the_saturated_command(thesis_runs, case):
    tr = thesis_runs[case]
    assert max(abs(u) for u in tr.applied) <= STALL_TORQUE
    for command, applied in zip(tr.command, tr.applied):
        assert applied == saturate(command, STALL_TORQUE)


def test_saturation_is_exercised_by_the_thesis_cases(thesis_runs):
    # Otherwise the check above would pass trivially.
    assert max(abs(u) for u in thesis_runs["x2"].command) > STALL_TORQUE
    assert max(abs(u) for u in thesis_runs["x2"].applied) == STALL_TORQUE


def test_lower_torque_limit_is_respected():
    limit = 0.3
    tr = simulate(SIMULATION_ARM, THESIS_CASES["x3"], ORIGIN, 2.0, torque_limit=limit)
    assert max(abs(u) for u in tr.command) > limit
    assert max(abs(u) for u in tr.applied) == limit


def test_stall_torque_is_the_printed_figure():
    assert STALL_TORQUE == 1.41
    # The motor constants give a little less (1.34 N m); Table 5.2 prints both.
    assert PROTOTYPE_MOTOR.link_torque(12.0, 0.0) < STALL_TORQUE


# ----------------------------------------------------------------------------------------
# Single-controller checks (section 4.x): 5 s each
# ----------------------------------------------------------------------------------------

@pytest.mark.parametrize("x0", [(2.0, 0.0, 0.0, 0.0), (3.0, 0.0, -1.0, 0.0)])
def test_controller1_alone_brings_shoulder_to_target(x0):
    tr = simulate(SIMULATION_ARM, x0, ORIGIN, 5.0, only_controller=COLLOCATED)
    q1 = tr.x[-1][0]
    print(f"controller 1 alone from {list(x0)}: q1 = {q1:+.2e} rad, q2 = {tr.x[-1][2]:+.3f} rad after 5 s")
    assert abs(q1) < 0.01
    assert set(tr.active) == {COLLOCATED}
    assert tr.switches == 0
    assert max(abs(u) for u in tr.applied) <= STALL_TORQUE


@pytest.mark.parametrize("x0", [(-1.0, 0.0, 1.0, 0.0), (-1.0, 0.0, 2.0, 0.0)])
def test_controller2_alone_brings_elbow_to_target(x0):
    tr = simulate(SIMULATION_ARM, x0, ORIGIN, 5.0, only_controller=NONCOLLOCATED)
    q2 = tr.x[-1][2]
    print(f"controller 2 alone from {list(x0)}: q2 = {q2:+.2e} rad, q1 = {tr.x[-1][0]:+.2f} rad after 5 s")
    assert abs(q2) < 0.01
    assert set(tr.active) == {NONCOLLOCATED}
    assert max(abs(u) for u in tr.applied) <= STALL_TORQUE
    # The shoulder is left to drift: controller 2 alone does not regulate q1.
    assert abs(tr.x[-1][0]) > 1.0


@pytest.mark.parametrize("bad", [3, -1, "1", 1.5, True])
def test_unknown_only_controller_is_rejected(bad):
    with pytest.raises(ParameterError) as excinfo:
        simulate(SIMULATION_ARM, ORIGIN, ORIGIN, 0.1, only_controller=bad)
    assert_names(excinfo, "only_controller")


def test_only_controller_none_or_zero_lets_the_supervisor_choose():
    a = simulate(SIMULATION_ARM, THESIS_CASES["x3"], ORIGIN, 0.5)
    b = simulate(SIMULATION_ARM, THESIS_CASES["x3"], ORIGIN, 0.5, only_controller=0)
    assert a.x == b.x and a.active == b.active
    assert {COLLOCATED, NONCOLLOCATED} <= set(a.active)


@pytest.mark.parametrize("x0", [(2, 0, 0, 0), (0, 0, 2, 0), (2, 0, 2, 0)])
def test_clamped_pid_outer_loop_beats_the_thesis_pd(x0):
    """Beyond the thesis: ki = kp with the default anti-windup clamp ends below 0.01 rad and
    below the thesis PD (thesis Table 4.2: 0.01-0.015 rad), with fewer switches."""
    from underact_core.control_laws import DEFAULT_INTEGRAL_LIMIT, OuterLoopGains
    pd = simulate(SIMULATION_ARM, x0, (0, 0, 0, 0), 30.0, Rates(100.0, 1000.0))
    pid = simulate(SIMULATION_ARM, x0, (0, 0, 0, 0), 30.0, Rates(100.0, 1000.0),
                   gains1=OuterLoopGains(49.0, 14.0, 49.0, DEFAULT_INTEGRAL_LIMIT),
                   gains2=OuterLoopGains(225.0, 30.0, 225.0, DEFAULT_INTEGRAL_LIMIT))
    final = lambda tr: max(abs(tr.x[-1][0]), abs(tr.x[-1][2]))  # noqa: E731
    print(f"{x0}: PD {final(pd):.4f} rad / {pd.switches} switches, PID {final(pid):.4f} rad / {pid.switches}")
    assert final(pid) < 0.01 and final(pid) < final(pd)
    assert pid.switches < pd.switches
