"""The partial feedback linearization laws and their outer loops (chapter III)."""
import math
import random
import re

import pytest

from underact_core.control_laws import (
    COLLOCATED, NONCOLLOCATED, THESIS_GAINS, OuterLoopGains, PartlyStableController,
    collocated_pfl_torque, joint_error, noncollocated_pfl_torque, pfl_torque)
from underact_core.model import PROTOTYPE_ARM, SIMULATION_ARM, ArmParameters, joint_accelerations
from underact_core.errors import ParameterError

pytestmark = pytest.mark.unit

# Friction on both joints, including the shoulder, so the h terms are fully exercised.
FRICTION_ARM = ArmParameters(fv1=0.011, fv2=0.006, fs1=0.017, fs2=0.004, coulomb_velocity_scale=0.05)
MODELS = {"simulation": SIMULATION_ARM, "prototype": PROTOTYPE_ARM, "friction_both_joints": FRICTION_ARM}


def random_cases(seed, n=500):
    rng = random.Random(seed)
    for _ in range(n):
        x = (rng.uniform(-math.pi, math.pi), rng.uniform(-6.0, 6.0),
             rng.uniform(-math.pi, math.pi), rng.uniform(-6.0, 6.0))
        yield x, rng.uniform(-200.0, 200.0)


@pytest.mark.parametrize("name", sorted(MODELS))
def test_collocated_law_makes_shoulder_acceleration_v1(name):
    p = MODELS[name]
    for x, v1 in random_cases(1):
        u = collocated_pfl_torque(p, x, v1)
        assert joint_accelerations(p, x, u)[0] == pytest.approx(v1, rel=1e-9, abs=1e-9)
        assert pfl_torque(COLLOCATED, p, x, v1) == u


@pytest.mark.parametrize("name", sorted(MODELS))
def test_noncollocated_law_makes_elbow_acceleration_v2(name):
    p = MODELS[name]
    for x, v2 in random_cases(2):
        u = noncollocated_pfl_torque(p, x, v2)
        assert joint_accelerations(p, x, u)[1] == pytest.approx(v2, rel=1e-9, abs=1e-9)
        assert pfl_torque(NONCOLLOCATED, p, x, v2) == u


def test_identity_fails_with_a_mismatched_controller_model():
    # Controller designed on the prototype, applied to the simulation arm: the identities break,
    # which shows the two tests above can fail.
    plant, wrong = SIMULATION_ARM, PROTOTYPE_ARM
    worst1 = worst2 = 0.0
    for x, v in random_cases(3, n=100):
        worst1 = max(worst1, abs(joint_accelerations(plant, x, collocated_pfl_torque(wrong, x, v))[0] - v))
        worst2 = max(worst2, abs(joint_accelerations(plant, x, noncollocated_pfl_torque(wrong, x, v))[1] - v))
    assert worst1 > 1.0 and worst2 > 1.0


def test_identity_fails_when_controller_ignores_friction():
    plant = FRICTION_ARM
    frictionless = ArmParameters(**dict(plant.as_dict(), fv1=0.0, fv2=0.0, fs1=0.0, fs2=0.0))
    x, v = (0.2, 1.0, 0.5, -1.0), 3.0
    assert abs(joint_accelerations(plant, x, collocated_pfl_torque(frictionless, x, v))[0] - v) > 1e-3
    assert abs(joint_accelerations(plant, x, noncollocated_pfl_torque(frictionless, x, v))[1] - v) > 1e-3


def test_pfl_torque_rejects_unknown_controller():
    for which in (0, 3, "1", None):
        with pytest.raises(ParameterError, match="controller"):
            pfl_torque(which, SIMULATION_ARM, (0, 0, 0, 0), 1.0)
        with pytest.raises(ParameterError, match="controller"):
            PartlyStableController(which, SIMULATION_ARM, OuterLoopGains(1.0, 1.0))


def test_joint_error_picks_the_linearized_joint():
    x, xd = (0.5, -0.25, 0.75, 0.125), (1.0, 0.5, -0.25, 0.0)
    assert joint_error(COLLOCATED, x, xd) == (0.5, 0.75)
    assert joint_error(NONCOLLOCATED, x, xd) == (-1.0, -0.125)


def test_thesis_gains_are_critically_damped():
    for which, wn in ((COLLOCATED, 7.0), (NONCOLLOCATED, 15.0)):
        kp, kv = THESIS_GAINS[which]
        assert kp == wn ** 2 and kv == 2 * wn


# ----------------------------------------------------------------------------------------
# Outer loops
# ----------------------------------------------------------------------------------------

X = (0.5, -0.25, 0.75, 0.125)
XD = (1.0, 0.5, -0.25, 0.0)


def test_pd_outer_loop_controller1():
    c = PartlyStableController(COLLOCATED, SIMULATION_ARM, OuterLoopGains(kp=49.0, kv=14.0))
    # e = 0.5, de = 0.75: v = 14 * 0.75 + 49 * 0.5 = 35
    assert c.auxiliary_input(X, XD, 0.01) == 35.0
    assert c.auxiliary_input(X, XD, 0.01, ddq_desired=2.0) == 37.0
    assert c.integral == 0.0
    assert c.torque(X, XD, 0.01) == collocated_pfl_torque(SIMULATION_ARM, X, 35.0)


def test_pd_outer_loop_controller2():
    c = PartlyStableController(NONCOLLOCATED, SIMULATION_ARM, OuterLoopGains(kp=225.0, kv=30.0))
    # e = -1, de = -0.125: v = 30 * -0.125 + 225 * -1 = -228.75
    assert c.auxiliary_input(X, XD, 0.01) == -228.75
    assert c.torque(X, XD, 0.01) == noncollocated_pfl_torque(SIMULATION_ARM, X, -228.75)


@pytest.mark.parametrize("which", [COLLOCATED, NONCOLLOCATED])
def test_closed_inner_loop_follows_the_pd_law(which):
    # Controller torque on a matching plant: the linearized joint's acceleration is Kv de + Kp e.
    p = FRICTION_ARM
    kp, kv = THESIS_GAINS[which]
    c = PartlyStableController(which, p, OuterLoopGains(kp, kv))
    i = 0 if which == COLLOCATED else 2
    rng = random.Random(which)
    for _ in range(200):
        x = tuple(rng.uniform(-2, 2) for _ in range(4))
        xd = tuple(rng.uniform(-2, 2) for _ in range(4))
        expected = kv * (xd[i + 1] - x[i + 1]) + kp * (xd[i] - x[i])
        acc = joint_accelerations(p, x, c.torque(x, xd, 0.01))[i // 2]
        assert acc == pytest.approx(expected, rel=1e-9, abs=1e-9)


def test_pid_integrates_error_times_dt():
    gains = OuterLoopGains(kp=4.0, kv=2.0, ki=8.0, integral_limit=10.0)
    c = PartlyStableController(COLLOCATED, SIMULATION_ARM, gains)
    dt = 0.25
    errors = [0.5, 1.0, -0.25, 0.75]
    integral = 0.0
    for e in errors:
        x = (-e, 0.0, 0.0, 0.0)          # q1_d = 0: e = -q1; de = 0
        v = c.auxiliary_input(x, (0.0, 0.0, 0.0, 0.0), dt)
        # Left-rectangle rule: the sample's v uses the integral up to the previous sample.
        assert v == pytest.approx(4.0 * e + 8.0 * integral, rel=1e-15)
        integral += e * dt
        assert c.integral == pytest.approx(integral, rel=1e-15)
    assert c.integral == pytest.approx(0.25 * 2.0, rel=1e-15)
    c.reset()
    assert c.integral == 0.0


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_pid_integral_is_clamped_at_the_limit(sign):
    gains = OuterLoopGains(kp=0.0, kv=0.0, ki=1.0, integral_limit=0.05)
    c = PartlyStableController(NONCOLLOCATED, SIMULATION_ARM, gains)
    x = (0.0, 0.0, -sign * 1.0, 0.0)      # e2 = sign * 1 rad
    xd = (0.0, 0.0, 0.0, 0.0)
    history = []
    for _ in range(20):
        c.auxiliary_input(x, xd, 0.01)
        history.append(c.integral)
    assert history[:4] == pytest.approx([sign * 0.01 * k for k in range(1, 5)], rel=1e-12)
    assert max(abs(h) for h in history) == 0.05
    assert history[-1] == sign * 0.05
    assert c.auxiliary_input(x, xd, 0.01) == sign * 0.05   # ki * limit, no more
    # Anti-windup: no hidden excess; reversing the error unwinds from the limit at once.
    c.auxiliary_input((0.0, 0.0, sign * 1.0, 0.0), xd, 0.01)
    assert c.integral == pytest.approx(sign * 0.04, rel=1e-12)


def test_pd_does_not_accumulate_integral():
    c = PartlyStableController(COLLOCATED, SIMULATION_ARM, OuterLoopGains(kp=1.0, kv=1.0, ki=0.0))
    for _ in range(10):
        c.auxiliary_input((1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0), 0.01)
    assert c.integral == 0.0


def test_the_breakaway_integral_builds_up_only_at_rest_away_from_the_target_and_holds_while_moving():
    gains = OuterLoopGains(kp=0.0, kv=0.0, ki=1.0, integral_limit=1.0, integral_stuck_speed=0.01,
                           integral_deadband=0.004)
    c = PartlyStableController(NONCOLLOCATED, SIMULATION_ARM, gains)
    xd = (0.0, 0.0, 0.0, 0.0)
    stuck = (0.0, 0.0, -0.05, 0.0)               # e2 = 0.05 rad, at rest
    for _ in range(3):
        c.auxiliary_input(stuck, xd, 0.01)
    assert c.integral == pytest.approx(3 * 0.05 * 0.01, rel=1e-12)
    held = c.integral
    moving = (0.0, 0.0, -0.04, -0.5)             # broken loose: dq2 = -0.5 rad/s
    assert c.auxiliary_input(moving, xd, 0.01) == pytest.approx(held, rel=1e-12)   # still pushes
    assert c.integral == held                    # and does not grow while the joint moves
    inside = (0.0, 0.0, -0.003, 0.0)             # at rest within the deadband
    c.auxiliary_input(inside, xd, 0.01)
    assert c.integral == held
    across = (0.0, 0.0, 0.02, 0.0)               # the joint went past its target and stuck there
    assert c.auxiliary_input(across, xd, 0.01) == 0.0    # the push of the other side is dropped first
    assert c.integral == pytest.approx(-0.02 * 0.01, rel=1e-12)


def test_the_plain_integral_is_the_default_and_builds_up_while_the_joint_moves():
    c = PartlyStableController(NONCOLLOCATED, SIMULATION_ARM, OuterLoopGains(kp=0.0, kv=0.0, ki=1.0,
                                                                             integral_limit=1.0))
    c.auxiliary_input((0.0, 0.0, -0.04, -0.5), (0.0, 0.0, 0.0, 0.0), 0.01)
    assert c.integral == pytest.approx(0.04 * 0.01, rel=1e-12)


@pytest.mark.parametrize("name", ["kp", "kv", "ki", "integral_limit", "integral_stuck_speed", "integral_deadband"])
@pytest.mark.parametrize("value", [-1.0, math.nan, math.inf, True, "1", None])
def test_invalid_gains_raise_parameter_error_naming_them(name, value):
    kwargs = dict(kp=1.0, kv=1.0, ki=0.0, integral_limit=0.5)
    kwargs[name] = value
    with pytest.raises(ParameterError) as excinfo:
        OuterLoopGains(**kwargs)
    assert re.search(rf"\b{name}\b", str(excinfo.value)), str(excinfo.value)
    assert "\n" not in str(excinfo.value)
