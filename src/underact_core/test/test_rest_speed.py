"""The controllers' rest-speed deadband: its derivation from the sensing, the at-rest branch
it widens, the default 0 that leaves every result as it was, and closed loops on measured
(quantised, filtered) velocities."""
import json
from dataclasses import replace
import math
from pathlib import Path

import numpy as np
import pytest

from underact_core.batch import Sensor, simulate_batch
from underact_core.closed_loop import simulate
from underact_core.conditions import THESIS
from underact_core.control_laws import (COLLOCATED, NONCOLLOCATED, OuterLoopGains, PartlyStableController,
                                        collocated_pfl_torque, noncollocated_pfl_torque)
from underact_core.errors import ParameterError
from underact_core.model import SIMULATION_ARM, joint_friction, mass_matrix
from underact_core.sensing import check_rest_speeds, low_pass_coefficient, rest_speed
from underact_core.switched_controller import SwitchedController

pytestmark = pytest.mark.unit

ORIGIN = (0.0, 0.0, 0.0, 0.0)
CASES = {"x1": (2.0, 0.0, 0.0, 0.0), "x2": (0.0, 0.0, 2.0, 0.0), "x3": (2.0, 0.0, 2.0, 0.0)}
# the board's encoders (underact_board_driver.encoders: 1072 and 1024 ppr, x4 quadrature)
RPC = (2.0 * math.pi / 4288.0, 2.0 * math.pi / 4096.0)
BOARD = Sensor(RPC, 0, 50.0)          # the driver's default 50 Hz filter
RESULTS = Path(__file__).resolve().parents[3] / "docs" / "results" / "thesis_table_4_2.json"


@pytest.mark.parametrize("rate,expected", [
    (1000.0, (0.39504, 0.41356)),      # board_driver.yaml: 1 kHz
    (2048.0, (0.42677, 0.44677)),      # board_driver_2048hz.yaml / _compact.yaml
    (100.0, (0.14020, 0.14677)),       # the thesis's 100 Hz loop
])
def test_deadband_of_the_board_encoders_is_one_count_through_the_filter(rate, expected):
    dt = 1.0 / rate
    got = tuple(rest_speed(r, 50.0, dt) for r in RPC)
    assert got == pytest.approx(expected, abs=1e-5)
    assert BOARD.rest_speeds(dt) == got
    # it is the estimate's reading after one count from rest, and below one count per time constant
    a = low_pass_coefficient(50.0, dt)
    assert got[1] == pytest.approx((1.0 - a) * RPC[1] / dt)
    assert all(g < r * 2.0 * math.pi * 50.0 for g, r in zip(got, RPC))


def test_a_single_count_reads_the_deadband_and_decays_below_it():
    dt = 1e-3
    reader = BOARD.reader(None, dt)
    deadband = BOARD.rest_speeds(dt)[1]
    reader((0.0, 0.0, 0.5 * RPC[1], 0.0))                 # first sample: speed 0
    v = [reader((0.0, 0.0, 1.5 * RPC[1], 0.0))[3]]          # one count
    v += [reader((0.0, 0.0, 1.5 * RPC[1], 0.0))[3] for _ in range(20)]   # then at rest
    assert v[0] == pytest.approx(deadband, rel=1e-12)
    assert all(0.0 < b < a for a, b in zip(v, v[1:]))     # never exactly 0, never above the count


def test_no_filter_and_exact_angles():
    assert rest_speed(RPC[0], 0.0, 1e-3) == pytest.approx(RPC[0] / 1e-3)
    assert rest_speed(0.0, 50.0, 1e-3) == 0.0


@pytest.mark.parametrize("dq2,expected_sign", [(0.05, 1.0), (-0.05, 1.0), (0.2, 1.0), (-0.2, -1.0)])
def test_slower_than_the_deadband_takes_the_rest_branch_faster_the_moving_one(dq2, expected_sign):
    p = SIMULATION_ARM
    _, f2 = joint_friction(p, 0.0, dq2, (0.0, 1.0), (0.0, 0.1))
    assert f2 == pytest.approx(p.fv2 * dq2 + p.fs2 * expected_sign)
    # the same on arrays, per arm
    _, f2a = joint_friction(p, np.zeros(2), np.array([dq2, 0.0]), (0.0, 1.0), (0.0, 0.1))
    assert f2a[0] == f2 and f2a[1] == p.fs2


def test_the_deadband_reaches_the_pfl_laws():
    p = SIMULATION_ARM
    x = (0.1, 0.0, 0.2, -0.05)            # the elbow creeps against the commanded acceleration
    moving = noncollocated_pfl_torque(p, x, 3.0)
    rest = noncollocated_pfl_torque(p, x, 3.0, rest_speeds=(0.0, 0.1))
    # at rest the elbow is compensated for +fs2 (the commanded way) instead of -fs2 (its creep):
    # h2 grows by 2 fs2, and u = ... - (m11 / m12) h2
    m11, m12, _ = mass_matrix(p, x[2])
    assert rest - moving == pytest.approx(-(m11 / m12) * 2.0 * p.fs2, rel=1e-9)
    shoulder_friction = replace(p, fs1=0.01)      # Table 4.1 has none on the shoulder
    x1 = (0.1, 0.03, 0.2, 0.0)
    rest1 = collocated_pfl_torque(shoulder_friction, x1, -2.0, rest_speeds=(0.05, 0.0))
    moving1 = collocated_pfl_torque(shoulder_friction, x1, -2.0)
    assert rest1 - moving1 == pytest.approx(-2.0 * 0.01, rel=1e-9)    # h1: +fs1 -> -fs1


def test_default_zero_is_the_exact_test_and_the_stored_results_hold():
    kw = THESIS.simulate_kwargs()
    a = simulate(SIMULATION_ARM, CASES["x1"], ORIGIN, 30.0, **kw)
    b = simulate(SIMULATION_ARM, CASES["x1"], ORIGIN, 30.0, rest_speed=0.0, **kw)
    assert a.x == b.x and a.command == b.command and a.switches == b.switches
    stored = next(r for r in json.loads(RESULTS.read_text())["cases"]
                  if (r["case"], r["outer_loop"], r["conditions"]) == ("x1", "pd", "thesis"))["figures"]
    assert abs(a.x[-1][0]) == stored["joints"]["shoulder"]["final_error"]
    assert abs(a.x[-1][2]) == stored["joints"]["elbow"]["final_error"]
    assert a.switches == stored["switches"]


def test_batch_equals_scalar_with_a_deadband_and_board_sensing():
    kw = THESIS.simulate_kwargs()
    x0 = np.array([CASES["x1"], CASES["x3"]])
    speeds = BOARD.rest_speeds(0.01)
    r = simulate_batch(SIMULATION_ARM, x0, ORIGIN, 5.0, sensor=BOARD, rest_speed=speeds, record=True, **kw)
    for i, x in enumerate(x0):
        tr = simulate(SIMULATION_ARM, x, ORIGIN, 5.0, sensor=BOARD, rest_speed=speeds, **kw)
        assert np.array_equal(r.states[i], np.array(tr.x))
        assert r.switches[i] == tr.switches


@pytest.mark.parametrize("bad", [-0.1, math.nan, math.inf, "fast", (0.1,), (0.1, 0.2, 0.3), (0.1, -1.0), True])
def test_bad_rest_speeds_are_one_line_parameter_errors(bad):
    for make in (lambda: check_rest_speeds(bad),
                 lambda: PartlyStableController(COLLOCATED, SIMULATION_ARM, OuterLoopGains(49.0, 14.0), rest_speed=bad),
                 lambda: SwitchedController(SIMULATION_ARM, rest_speed=bad)):
        with pytest.raises(ParameterError) as e:
            make()
        assert "rest_speed" in str(e.value) and "\n" not in str(e.value)
    with pytest.raises(ParameterError, match="dt"):
        rest_speed(RPC[0], 50.0, 0.0)
    with pytest.raises(ParameterError, match="cutoff_hz"):
        rest_speed(RPC[0], -1.0, 1e-3)


def test_one_number_is_both_joints_and_controller2_may_have_its_own():
    assert check_rest_speeds(0.2) == (0.2, 0.2)
    c = SwitchedController(SIMULATION_ARM, rest_speed=(0.1, 0.2), rest_speed2=0.3)
    assert c.controllers[COLLOCATED].rest_speed == (0.1, 0.2)
    assert c.controllers[NONCOLLOCATED].rest_speed == (0.3, 0.3)


def worse_final(tr):
    return max(abs(tr.x[-1][0]), abs(tr.x[-1][2]))


@pytest.mark.parametrize("case", sorted(CASES))
def test_on_board_sensing_the_derived_deadband_ends_better_than_zero(case):
    """x1..x3, `thesis`, eq. 3.37, 30 s at 100 Hz, through the encoders and the 50 Hz filter:
    measured (docs/friction.md, "Measured velocities") worse-joint finals 0.0235 / 0.0304 /
    0.0257 rad with deadband 0 against 0.0014 / 0.0028 / 0.0066 with the derived one."""
    kw = THESIS.simulate_kwargs()
    zero = simulate(SIMULATION_ARM, CASES[case], ORIGIN, 30.0, sensor=BOARD, **kw)
    derived = simulate(SIMULATION_ARM, CASES[case], ORIGIN, 30.0, sensor=BOARD,
                       rest_speed=BOARD.rest_speeds(0.01), **kw)
    assert worse_final(zero) > 0.015
    assert worse_final(derived) < 0.01
    assert worse_final(derived) < 0.5 * worse_final(zero)
    assert derived.switches < zero.switches
