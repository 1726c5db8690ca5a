"""The exact Coulomb law (stick-slip with event location), checked against MuJoCo's joint
frictionloss, and the closed loop's convergence with the physics step."""
import math

import mujoco
import numpy as np
import pytest

from underact_core.closed_loop import Rates, simulate
from underact_core.conditions import REALISTIC, THESIS
from underact_core.model import (PROTOTYPE_MOTOR, SIMULATION_ARM, ArmParameters, integrate, mass_matrix,
                                 stick_slip_mode)

pytestmark = pytest.mark.slow

ORIGIN = (0.0, 0.0, 0.0, 0.0)


def arm_mjcf(p: ArmParameters, timestep: float) -> str:
    """Table 4.1 as MJCF: two z-axis hinges in the horizontal plane, point-mass-plus-inertia
    links, Fv as joint damping and Fs as joint frictionloss, a torque motor on the shoulder."""
    tc = 2.0 * timestep   # the stiffest friction constraint MuJoCo accepts at this step
    return f"""<mujoco><option timestep="{timestep}" gravity="0 0 0" integrator="RK4"/>
<worldbody><body name="link1">
<joint name="shoulder" type="hinge" axis="0 0 1" damping="{p.fv1}" frictionloss="{p.fs1}" solreffriction="{tc} 1"/>
<inertial pos="{p.r1} 0 0" mass="{p.m1}" diaginertia="{p.I1} {p.I1} {p.I1}"/>
<body name="link2" pos="{p.l1} 0 0">
<joint name="elbow" type="hinge" axis="0 0 1" damping="{p.fv2}" frictionloss="{p.fs2}" solreffriction="{tc} 1"/>
<inertial pos="{p.r2} 0 0" mass="{p.m2}" diaginertia="{p.I2} {p.I2} {p.I2}"/>
</body></body></worldbody><actuator><motor joint="shoulder" gear="1"/></actuator></mujoco>"""


def run_mujoco(p, torque, duration, hold=1e-3, timestep=2e-5):
    model = mujoco.MjModel.from_xml_string(arm_mjcf(p, timestep))
    data = mujoco.MjData(model)
    n = round(hold / timestep)
    out = []
    for k in range(round(duration / hold)):
        data.ctrl[0] = torque(k * hold)
        for _ in range(n):
            mujoco.mj_step(model, data)
        out.append((data.qpos[0], data.qvel[0], data.qpos[1], data.qvel[1]))
    return np.array(out)


def run_ours(p, torque, duration, hold=1e-3, substeps=1):
    x, out = ORIGIN, []
    for k in range(round(duration / hold)):
        x = integrate(p, x, torque(k * hold), hold / substeps, substeps)
        out.append(x)
    return np.array(out)


# Open-loop torque profiles whose elbow sticks for part of the run and slips for the rest.
PROFILES = {
    # Table 4.1: a slow sine on the shoulder; the elbow sticks near the torque's zeros
    "sine, Table 4.1": (SIMULATION_ARM, lambda t: 0.04 * math.sin(math.pi * t), 4.0),
    # steps up and down, and Coulomb friction on the shoulder too (both joints stick)
    "steps, fs1 > 0": (ArmParameters(fs1=0.01, fv1=0.002),
                       lambda t: (0.06, 0.008, -0.05, 0.0, 0.03)[min(4, int(t / 0.6))], 3.0),
}


@pytest.mark.parametrize("name", sorted(PROFILES))
def test_stick_slip_matches_mujoco_frictionloss(name):
    p, torque, duration = PROFILES[name]
    ours = run_ours(p, torque, duration)
    ref = run_mujoco(p, torque, duration)
    stuck = ours[:, 3] == 0.0
    print(f"{name}: elbow at rest {stuck.mean():.0%} of the run; largest |q - q_mujoco|: shoulder "
          f"{np.abs(ours[:, 0] - ref[:, 0]).max():.1e}, elbow {np.abs(ours[:, 2] - ref[:, 2]).max():.1e} rad")
    # the profile exercises both phases: the elbow is at rest for a real share of the run,
    # and moves by more than a hundred times the agreement asked for below
    assert 0.15 < stuck.mean() < 0.85, stuck.mean()
    assert np.ptp(ours[:, 2]) > 0.005
    # while ours sticks, MuJoCo's elbow is (nearly) at rest too: its soft constraint creeps only
    assert np.abs(ref[stuck, 3]).max() < 2e-3
    # angles agree to 50 microradians over the whole run
    assert np.abs(ours[:, 0] - ref[:, 0]).max() < 5e-5
    assert np.abs(ours[:, 2] - ref[:, 2]).max() < 5e-5


def test_regularised_tanh_differs_from_mujoco_where_stick_slip_agrees():
    """The check above can fail: a regularised tanh law (eps 0.02) is off by far more."""
    p, torque, duration = PROFILES["sine, Table 4.1"]
    tanh = ArmParameters(coulomb_velocity_scale=0.02)
    ref = run_mujoco(p, torque, duration)
    assert np.abs(run_ours(tanh, torque, duration, substeps=1)[:, 2] - ref[:, 2]).max() > 1e-3


def holding_torque_limit(p, q2):
    """Largest shoulder torque (at rest) that leaves a resting elbow stuck: |m12 tau / m11| = fs2."""
    m11, m12, _ = mass_matrix(p, q2)
    return p.fs2 * m11 / m12


def test_a_resting_elbow_stays_exactly_at_rest_while_the_needed_friction_is_within_fs():
    p = SIMULATION_ARM
    limit = holding_torque_limit(p, 0.3)
    x = (0.0, 0.0, 0.3, 0.0)
    y = integrate(p, x, 0.98 * limit, 1e-3, 50)
    assert y[3] == 0.0 and y[2] == 0.3          # stuck: exactly, not approximately
    assert y[1] > 0.0                           # the shoulder moved meanwhile
    assert stick_slip_mode(p, x, (0.98 * limit, 0.0))[0] == (False, True)


def test_a_resting_elbow_slips_the_right_way_just_above_fs():
    p = SIMULATION_ARM
    limit = holding_torque_limit(p, 0.3)
    for sign in (1.0, -1.0):
        y = integrate(p, (0.0, 0.0, 0.3, 0.0), sign * 1.05 * limit, 1e-3, 20)
        # shoulder accelerates with the torque; the elbow lags behind (opposite sign of motion)
        assert math.copysign(1.0, y[3]) == -sign and abs(y[3]) > 0.0


def test_a_sliding_elbow_comes_to_rest_and_stays():
    p = SIMULATION_ARM
    x = (0.0, 0.0, 0.0, 0.5)
    x = integrate(p, x, 0.0, 1e-3, 2000)
    assert x[3] == 0.0
    # it stopped where the energy ran out: Coulomb plus viscous deceleration, a short slide
    assert 0.0 < x[2] < 0.5 * 0.5 / 1.0


def test_motor_back_emf_takes_torque_away_at_speed():
    p = SIMULATION_ARM
    m = PROTOTYPE_MOTOR
    fast = (0.0, 30.0, 0.0, 0.0)   # two thirds of the free-run speed, 12 V / (ke n) = 44.8 rad/s
    ask = 1.0
    v = m.voltage_for_torque(ask, fast[1])
    assert v == m.supply_voltage                    # at 30 rad/s the supply cannot give 1 N m
    got = m.link_torque(v, fast[1])
    n = m.gear_ratio
    assert got == pytest.approx(n * m.kt * (12.0 - m.ke * n * 30.0) / m.Ra)
    assert got < 0.5 * ask
    no_motor = integrate(p, fast, ask, 1e-3, 10)
    with_motor = integrate(p, fast, ask, 1e-3, 10, m)
    assert with_motor[1] < no_motor[1] - 0.5


@pytest.mark.parametrize("conditions", [THESIS, REALISTIC], ids=["thesis", "realistic"])
def test_closed_loop_converges_with_the_physics_step(conditions):
    """x3, 30 s: the final errors at 1 and 2 kHz physics agree to 1 mrad (the tanh law at
    eps 0.001 in place of the exact stick-slip law moves them by 10 mrad between 1 and 10 kHz)."""
    finals = []
    for physics in (1000.0, 2000.0):
        kw = conditions.simulate_kwargs()
        kw["rates"] = Rates(100.0, physics)
        tr = simulate(SIMULATION_ARM, (2.0, 0.0, 2.0, 0.0), ORIGIN, 30.0, **kw)
        finals.append((abs(tr.x[-1][0]), abs(tr.x[-1][2])))
    assert max(abs(a - b) for a, b in zip(*finals)) < 1e-3


@pytest.mark.parametrize("scale", [0.0, 0.02], ids=["stick-slip", "tanh"])
def test_a_diverged_state_becomes_nan_not_an_exception(scale):
    p = ArmParameters(coulomb_velocity_scale=scale)
    y = integrate(p, (0.0, 1e308, math.inf, 1e308), 1.0, 1e-3, 2)
    assert all(math.isnan(v) for v in y)
