"""The arm model against an independent Lagrangian derivation, and its invariants.

The reference dynamics are derived here from scratch with sympy: centre-of-mass positions
in the plane, kinetic energy of two rigid bodies, Euler-Lagrange equations.  Nothing in
this derivation uses the theta parameters of model.py, so a misprint copied into the model
(e.g. theta2 = m1 r2^2 + I2 as printed in eq. 2.7) shows up as a mismatch.
"""
import math
import random
import re

import numpy as np
import pytest
import sympy as sp

from underact_core.model import (
    PROTOTYPE_ARM, PROTOTYPE_MOTOR, SIMULATION_ARM, ArmParameters, DCMotor, ParameterError,
    bias_torques, coriolis_centripetal, joint_accelerations, joint_friction, kinetic_energy,
    mass_matrix, rk4_step, smooth_sign, integrate)

pytestmark = pytest.mark.slow

PARAMETER_SETS = {"simulation": SIMULATION_ARM, "prototype": PROTOTYPE_ARM}


# ----------------------------------------------------------------------------------------
# Independent derivation
# ----------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def lagrangian_model():
    """Callables M(params, q2), H(params, q2, dq1, dq2), ddq(params, x, tau), K(params, x).

    Derived from the Lagrangian of two rigid links in the horizontal plane; friction
    Fv dq + Fs tanh(dq / eps) is added as a generalised force.
    """
    t = sp.symbols("t")
    m1, m2, l1, r1, r2, I1, I2 = sp.symbols("m1 m2 l1 r1 r2 I1 I2", positive=True)
    fv1, fv2, fs1, fs2, eps, tau = sp.symbols("fv1 fv2 fs1 fs2 eps tau", real=True)
    q1f, q2f = sp.Function("q1")(t), sp.Function("q2")(t)

    # Centres of mass: link 1's at r1 along link 1; link 2's at l1 along link 1 plus r2
    # along link 2, whose absolute angle is q1 + q2.
    c1 = sp.Matrix([r1 * sp.cos(q1f), r1 * sp.sin(q1f)])
    c2 = sp.Matrix([l1 * sp.cos(q1f) + r2 * sp.cos(q1f + q2f),
                    l1 * sp.sin(q1f) + r2 * sp.sin(q1f + q2f)])
    w1 = q1f.diff(t)
    w2 = q1f.diff(t) + q2f.diff(t)
    v1, v2 = c1.diff(t), c2.diff(t)
    kinetic = (sp.Rational(1, 2) * m1 * v1.dot(v1) + sp.Rational(1, 2) * I1 * w1 ** 2
               + sp.Rational(1, 2) * m2 * v2.dot(v2) + sp.Rational(1, 2) * I2 * w2 ** 2)
    lagrangian = kinetic  # horizontal plane: no potential energy

    euler_lagrange = [sp.diff(lagrangian.diff(qi.diff(t)), t) - lagrangian.diff(qi)
                      for qi in (q1f, q2f)]

    q1, q2, dq1, dq2, ddq1, ddq2 = sp.symbols("q1 q2 dq1 dq2 ddq1 ddq2", real=True)
    plain = [(q1f.diff(t, 2), ddq1), (q2f.diff(t, 2), ddq2),
             (q1f.diff(t), dq1), (q2f.diff(t), dq2), (q1f, q1), (q2f, q2)]
    eqs = sp.Matrix([sp.expand(e.subs(plain)) for e in euler_lagrange])
    ddq = sp.Matrix([ddq1, ddq2])
    M = eqs.jacobian(ddq).applyfunc(sp.simplify)
    H = (eqs - M * ddq).applyfunc(sp.simplify)
    assert sp.simplify(H.diff(ddq1)) == sp.zeros(2, 1) and sp.simplify(H.diff(ddq2)) == sp.zeros(2, 1)
    # eps > 0: the regularised tanh law; eps = 0: the exact sign (the stick-slip law's value
    # for a moving joint, which is what these states are)
    def coulomb(v):
        return sp.Piecewise((sp.tanh(v / eps), eps > 0), (sp.Piecewise((1, v > 0), (-1, v < 0), (0, True)), True))
    friction = sp.Matrix([fv1 * dq1 + fs1 * coulomb(dq1), fv2 * dq2 + fs2 * coulomb(dq2)])
    forward = M.LUsolve(sp.Matrix([tau, 0]) - H - friction)
    kin_plain = sp.simplify(kinetic.subs(plain))

    inertial = (m1, m2, l1, r1, r2, I1, I2)
    fric = (fv1, fv2, fs1, fs2, eps)
    f_M = sp.lambdify(inertial + (q1, q2), M.tolist(), "math")
    f_H = sp.lambdify(inertial + (q1, q2, dq1, dq2), list(H), "math")
    f_ddq = sp.lambdify(inertial + fric + (q1, dq1, q2, dq2, tau), list(forward), "math")
    f_K = sp.lambdify(inertial + (q1, dq1, q2, dq2), kin_plain, "math")

    def inert(p):
        return (p.m1, p.m2, p.l1, p.r1, p.r2, p.I1, p.I2)

    def fr(p):
        return (p.fv1, p.fv2, p.fs1, p.fs2, p.coulomb_velocity_scale)

    return {
        "M": lambda p, q2v: np.array(f_M(*inert(p), 0.0, q2v), dtype=float),
        "H": lambda p, q2v, a, b: np.array(f_H(*inert(p), 0.0, q2v, a, b), dtype=float).ravel(),
        "ddq": lambda p, x, u: np.array(f_ddq(*inert(p), *fr(p), *x, u), dtype=float).ravel(),
        "K": lambda p, x: float(f_K(*inert(p), *x)),
    }


def random_states(seed, n, q_range=math.pi, dq_range=8.0):
    rng = random.Random(seed)
    for _ in range(n):
        yield (rng.uniform(-q_range, q_range), rng.uniform(-dq_range, dq_range),
               rng.uniform(-q_range, q_range), rng.uniform(-dq_range, dq_range))


def assert_vector_close(actual, expected, rel=1e-12):
    actual = np.asarray(actual, dtype=float)
    expected = np.asarray(expected, dtype=float)
    scale = float(np.max(np.abs(expected)))
    assert scale > 0.0
    err = float(np.max(np.abs(actual - expected)))
    assert err <= rel * scale, f"{actual} vs {expected}: relative error {err / scale:.3e}"


# A parameter set with friction on both joints, so the friction terms of joint 1 are tested too.
FRICTION_ARM = ArmParameters(fv1=0.011, fv2=0.006, fs1=0.017, fs2=0.004, coulomb_velocity_scale=0.05)
ALL_SETS = dict(PARAMETER_SETS, friction_both_joints=FRICTION_ARM)


@pytest.mark.parametrize("name", sorted(ALL_SETS))
def test_mass_matrix_matches_lagrangian(lagrangian_model, name):
    p = ALL_SETS[name]
    for q2 in np.linspace(-2 * math.pi, 2 * math.pi, 97):
        m11, m12, m22 = mass_matrix(p, float(q2))
        reference = lagrangian_model["M"](p, float(q2))
        # The derivation gives both off-diagonal entries; the model has one (symmetry).
        assert reference[0, 1] == pytest.approx(reference[1, 0], rel=1e-14)
        assert_vector_close([m11, m12, m12, m22], reference.ravel())


@pytest.mark.parametrize("name", sorted(ALL_SETS))
def test_coriolis_and_forward_dynamics_match_lagrangian(lagrangian_model, name):
    p = ALL_SETS[name]
    rng = random.Random(7)
    for x in random_states(seed=sorted(ALL_SETS).index(name), n=400):
        _, dq1, q2, dq2 = x
        assert_vector_close(coriolis_centripetal(p, q2, dq1, dq2), lagrangian_model["H"](p, q2, dq1, dq2))
        tau = rng.uniform(-2.0, 2.0)
        assert_vector_close(joint_accelerations(p, x, tau), lagrangian_model["ddq"](p, x, tau))
        assert kinetic_energy(p, x) == pytest.approx(lagrangian_model["K"](p, x), rel=1e-12)


def test_forward_dynamics_near_zero_velocity_matches_lagrangian(lagrangian_model):
    # Inside the Coulomb smoothing region (|dq| ~ eps) where tanh is far from +-1.
    p = FRICTION_ARM
    for x in random_states(seed=3, n=200, dq_range=3 * p.coulomb_velocity_scale):
        assert_vector_close(joint_accelerations(p, x, 0.05), lagrangian_model["ddq"](p, x, 0.05))


def test_comparison_catches_the_printed_theta2_misprint(lagrangian_model, monkeypatch):
    # Eq. 2.7 as printed: theta2 = m1 r2^2 + I2.  The derivation must reject it.
    monkeypatch.setattr(ArmParameters, "theta2", property(lambda p: p.m1 * p.r2 ** 2 + p.I2))
    p = SIMULATION_ARM
    with pytest.raises(AssertionError):
        assert_vector_close(mass_matrix(p, 0.4)[2:], lagrangian_model["M"](p, 0.4)[1, 1:])
    x = (0.1, 1.0, 0.4, -2.0)
    with pytest.raises(AssertionError):
        assert_vector_close(joint_accelerations(p, x, 0.3), lagrangian_model["ddq"](p, x, 0.3))


def test_inertial_parameters_are_the_corrected_ones():
    p = SIMULATION_ARM
    assert p.theta1 == pytest.approx(0.12 * 0.0976 ** 2 + 0.05 * 0.1 ** 2 + 0.005, rel=1e-15)
    assert p.theta2 == pytest.approx(0.05 * 0.09 ** 2 + 0.0002, rel=1e-15)   # m2, not m1 (eq. 2.7)
    assert p.theta3 == pytest.approx(0.05 * 0.1 * 0.09, rel=1e-15)
    assert PROTOTYPE_ARM.r2 == 0.075 and PROTOTYPE_ARM.I1 == 0.0003167


@pytest.mark.parametrize("name", sorted(PARAMETER_SETS))
def test_mass_matrix_positive_definite_on_fine_grid(name):
    p = PARAMETER_SETS[name]
    smallest = math.inf
    for q2 in np.linspace(-math.pi, math.pi, 4001):
        m11, m12, m22 = mass_matrix(p, float(q2))
        eig = np.linalg.eigvalsh(np.array([[m11, m12], [m12, m22]]))
        smallest = min(smallest, float(eig[0]))
        assert eig[0] > 0.0, f"M not positive definite at q2 = {q2}: eigenvalues {eig}"
        assert m11 * m22 - m12 * m12 > 0.0
    print(f"{name}: smallest eigenvalue of M over q2 in [-pi, pi]: {smallest:.3e} kg m^2")


def test_strong_inertial_coupling_holds_for_both_sets():
    # Controller 2 divides by m12 = theta2 + theta3 cos q2: never zero when theta2 > theta3.
    for p in PARAMETER_SETS.values():
        assert p.theta2 > p.theta3
        assert min(mass_matrix(p, float(q2))[1] for q2 in np.linspace(-math.pi, math.pi, 721)) > 0.0


# ----------------------------------------------------------------------------------------
# Integration
# ----------------------------------------------------------------------------------------

FRICTIONLESS = {name: ArmParameters(**dict(p.as_dict(), fv1=0.0, fv2=0.0, fs1=0.0, fs2=0.0))
                for name, p in PARAMETER_SETS.items()}


@pytest.mark.parametrize("name", sorted(FRICTIONLESS))
@pytest.mark.parametrize("x0", [(0.0, 3.0, 0.0, -2.0), (0.4, -5.0, 2.5, 6.0), (-1.0, 1.0, 1.2, 0.0)])
def test_rk4_conserves_kinetic_energy_without_friction(name, x0):
    p = FRICTIONLESS[name]
    dt = 1e-3
    x = x0
    k0 = kinetic_energy(p, x)
    worst = 0.0
    for _ in range(10_000):  # 10 s at 1 kHz
        x = rk4_step(p, x, 0.0, dt)
        worst = max(worst, abs(kinetic_energy(p, x) - k0) / k0)
    print(f"{name} from {x0}: largest relative energy drift over 10 s {worst:.2e}")
    assert worst < 1e-6, f"relative energy drift {worst:.2e}"
    # The elbow really moved relative to the shoulder: the test exercised the q2 dependence.
    assert abs(x[2] - x0[2]) > 0.1


def test_friction_dissipates_energy():
    # The counterpart of the conservation test: with the thesis friction the energy falls.
    p = SIMULATION_ARM
    x = (0.0, 3.0, 0.0, -2.0)
    k0 = kinetic_energy(p, x)
    previous = k0
    for _ in range(2000):
        x = integrate(p, x, 0.0, 1e-3, 1)       # the default, stick-slip Coulomb law
        k = kinetic_energy(p, x)
        assert k <= previous * (1 + 1e-12)
        previous = k
    assert previous < 0.99 * k0
    assert x[3] == 0.0                          # the elbow has come to rest against its friction


def test_rk4_is_fourth_order():
    # Frictionless: the tanh Coulomb term is stiff near zero speed and would mask the order.
    p = FRICTIONLESS["simulation"]
    x0 = (0.3, 2.0, -0.5, -1.0)

    def run(dt):
        x = x0
        for _ in range(int(round(1.0 / dt))):
            x = rk4_step(p, x, 0.0, dt)
        return np.array(x)

    reference = run(1e-4)
    err_coarse = np.max(np.abs(run(0.025) - reference))
    err_fine = np.max(np.abs(run(0.0125) - reference))
    assert 14.0 < err_coarse / err_fine < 18.0  # halving the step divides the error by 2^4


# ----------------------------------------------------------------------------------------
# Coulomb friction
# ----------------------------------------------------------------------------------------

def test_coulomb_scale_zero_gives_exact_sign():
    p = ArmParameters(fv1=0.0, fv2=0.0, fs1=0.3, fs2=0.004, coulomb_velocity_scale=0.0)
    for v in (-2.0, -1e-9, -1e-300, 1e-300, 1e-9, 5.0):
        assert smooth_sign(v, 0.0) == math.copysign(1.0, v)
        assert joint_friction(p, v, v) == (0.3 * math.copysign(1.0, v), 0.004 * math.copysign(1.0, v))
    assert smooth_sign(0.0, 0.0) == 0.0
    assert joint_friction(p, 0.0, 0.0) == (0.0, 0.0)


def test_coulomb_smoothing_is_tanh():
    p = ArmParameters(fv1=0.1, fv2=0.006, fs1=0.3, fs2=0.004, coulomb_velocity_scale=0.02)
    for v in (-0.05, -0.01, 0.0, 0.003, 0.02, 1.0):
        f1, f2 = joint_friction(p, v, -v)
        assert f1 == pytest.approx(0.1 * v + 0.3 * math.tanh(v / 0.02), rel=1e-15, abs=1e-18)
        assert f2 == pytest.approx(0.006 * -v + 0.004 * math.tanh(-v / 0.02), rel=1e-15, abs=1e-18)


def test_bias_torques_are_coriolis_plus_friction():
    p = FRICTION_ARM
    for x in random_states(11, 50):
        h = coriolis_centripetal(p, x[2], x[1], x[3])
        f = joint_friction(p, x[1], x[3])
        assert bias_torques(p, x) == pytest.approx((h[0] + f[0], h[1] + f[1]), rel=1e-15)


# ----------------------------------------------------------------------------------------
# Parameter validation
# ----------------------------------------------------------------------------------------

def assert_names(excinfo, name):
    message = str(excinfo.value)
    assert re.search(rf"\b{re.escape(name)}\b", message), message
    assert "\n" not in message


ARM_POSITIVE = ("m1", "m2", "l1", "l2", "I1", "I2")
ARM_NON_NEGATIVE = ("r1", "r2", "fv1", "fv2", "fs1", "fs2", "coulomb_velocity_scale")
ARM_FIELDS = ARM_POSITIVE + ARM_NON_NEGATIVE


@pytest.mark.parametrize("name", ARM_POSITIVE)
@pytest.mark.parametrize("value", [0.0, -0.1, 0])
def test_arm_rejects_non_positive_mass_inertia_length(name, value):
    with pytest.raises(ParameterError) as excinfo:
        ArmParameters(**{name: value})
    assert_names(excinfo, name)


@pytest.mark.parametrize("name", ARM_NON_NEGATIVE)
def test_arm_rejects_negative_distance_or_friction(name):
    with pytest.raises(ParameterError) as excinfo:
        ArmParameters(**{name: -1e-6})
    assert_names(excinfo, name)


@pytest.mark.parametrize("name", ARM_NON_NEGATIVE)
def test_arm_accepts_zero_distance_or_friction(name):
    assert getattr(ArmParameters(**{name: 0.0}), name) == 0.0


@pytest.mark.parametrize("name", ARM_FIELDS)
@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf, True, False, "0.1", None])
def test_arm_rejects_non_numbers(name, value):
    with pytest.raises(ParameterError) as excinfo:
        ArmParameters(**{name: value})
    assert_names(excinfo, name)


def test_arm_from_mapping_validates_and_uses_prefix():
    p = ArmParameters.from_mapping({"arm.m1": 0.2, "arm.unrelated": 1, "m2": 9.0}, prefix="arm.")
    assert p.m1 == 0.2 and p.m2 == SIMULATION_ARM.m2
    with pytest.raises(ParameterError) as excinfo:
        ArmParameters.from_mapping({"arm.I2": -1.0}, prefix="arm.")
    assert_names(excinfo, "I2")


def test_parameter_error_is_a_value_error():
    assert issubclass(ParameterError, ValueError)


MOTOR_POSITIVE = ("Ra", "kt", "ke", "gear_ratio", "supply_voltage")
MOTOR_NON_NEGATIVE = ("La", "Jm", "Bm")


@pytest.mark.parametrize("name", MOTOR_POSITIVE)
@pytest.mark.parametrize("value", [0.0, -2.0])
def test_motor_rejects_non_positive(name, value):
    with pytest.raises(ParameterError) as excinfo:
        DCMotor(**{name: value})
    assert_names(excinfo, name)


@pytest.mark.parametrize("name", MOTOR_NON_NEGATIVE)
def test_motor_rejects_negative(name):
    with pytest.raises(ParameterError) as excinfo:
        DCMotor(**{name: -1e-9})
    assert_names(excinfo, name)
    assert getattr(DCMotor(**{name: 0.0}), name) == 0.0


@pytest.mark.parametrize("name", MOTOR_POSITIVE + MOTOR_NON_NEGATIVE)
@pytest.mark.parametrize("value", [math.nan, math.inf, True, "12"])
def test_motor_rejects_non_numbers(name, value):
    with pytest.raises(ParameterError) as excinfo:
        DCMotor(**{name: value})
    assert_names(excinfo, name)


# ----------------------------------------------------------------------------------------
# Motor
# ----------------------------------------------------------------------------------------

def test_motor_stall_torque_at_supply_voltage():
    m = PROTOTYPE_MOTOR
    expected = 67.0 * 4e-3 * 12.0 / 2.4   # n kt V / Ra = 1.34 N m
    assert m.link_torque(12.0, 0.0) == pytest.approx(expected, rel=1e-15)
    assert m.link_torque(-12.0, 0.0) == pytest.approx(-expected, rel=1e-15)


def test_motor_back_emf_cancels_torque_at_free_speed():
    m = PROTOTYPE_MOTOR
    free_speed = 12.0 / (m.ke * m.gear_ratio)   # link rad/s where V = ke n dq1
    assert m.link_torque(12.0, free_speed) == pytest.approx(0.0, abs=1e-14)
    assert m.link_torque(12.0, 0.5 * free_speed) == pytest.approx(0.5 * m.link_torque(12.0, 0.0), rel=1e-12)


def test_voltage_for_torque_inverts_link_torque_when_not_clipped():
    m = PROTOTYPE_MOTOR
    rng = random.Random(5)
    checked = 0
    for _ in range(500):
        tau, w = rng.uniform(-1.5, 1.5), rng.uniform(-30.0, 30.0)
        v = m.voltage_for_torque(tau, w)
        unclipped = tau * m.Ra / (m.gear_ratio * m.kt) + m.ke * m.gear_ratio * w
        if abs(unclipped) < m.supply_voltage:
            assert v == pytest.approx(unclipped, rel=1e-12)
            assert m.link_torque(v, w) == pytest.approx(tau, rel=1e-12, abs=1e-14)
            checked += 1
    assert checked > 100


def test_voltage_for_torque_clips_to_supply():
    m = PROTOTYPE_MOTOR
    for tau, w in ((1.4, 0.0), (-1.4, 0.0), (0.5, 30.0), (-0.5, -30.0), (100.0, -3.0)):
        v = m.voltage_for_torque(tau, w)
        assert abs(v) == m.supply_voltage
        assert math.copysign(1.0, v) == math.copysign(1.0, tau * m.Ra / (m.gear_ratio * m.kt)
                                                       + m.ke * m.gear_ratio * w)
        # The torque actually available is the supply's, less than the one asked for.
        assert abs(m.link_torque(v, w)) < abs(tau) or math.copysign(1, m.link_torque(v, w)) != math.copysign(1, tau)
    small = DCMotor(supply_voltage=6.0)
    assert small.voltage_for_torque(1.0, 0.0) == 6.0
    assert small.link_torque(small.voltage_for_torque(1.0, 0.0), 0.0) == pytest.approx(0.67, rel=1e-12)
