"""The arm model: the one place the physics of the two-link underactuated arm lives.

Horizontal plane (no gravity), joint 1 (shoulder) driven, joint 2 (elbow) passive.
State x = (q1, dq1, q2, dq2).  Equations follow the thesis chapter II, with the misprints
of eqs. 2.7, 2.14, 2.15 and 2.21 corrected by deriving again from the Lagrangian (2.10):

    M(q) ddq + H(q, dq) + Fv dq + Fs sgn(dq) = (tau1, 0)

    theta1 = m1 r1^2 + m2 l1^2 + I1
    theta2 = m2 r2^2 + I2
    theta3 = m2 l1 r2

Everything here runs on plain floats, so that one control step costs microseconds.  The
same definitions serve N arms at once (underact_core.batch, through `integrate_batch`): the
smooth parts run on numpy arrays (`arraymath`: the same operations in the same order), and
the stick-slip step, whose control flow differs per arm, is numba's compilation of the very
float functions the scalar path runs (underact_core.jit).  Coulomb friction is the exact stick-slip law by default
(coulomb_velocity_scale = 0): `integrate` locates the friction events inside each step
(`stick_slip_step`, docs/friction.md).  coulomb_velocity_scale = eps > 0 selects the
regularised sign fs * tanh(dq / eps) with plain RK4 steps instead.  `joint_friction` and
`bias_torques` (what the controllers compensate) use the exact sign for a moving joint and
the value the caller gives for a joint at rest.
"""
from __future__ import annotations

import functools
import math
from dataclasses import asdict, dataclass, field, fields

import numpy as np

from . import arraymath as am
from .errors import ParameterError

_ndarray = np.ndarray   # one global lookup in the scalar hot path's type checks

State = tuple  # (q1, dq1, q2, dq2)


def _field(default: float, unit: str, description: str, positive: bool = False):
    """A model parameter: its default, unit and meaning, and whether it must be > 0 (else >= 0).
    The nodes' parameter tables (underact_ros.parameters.model_parameters) are built from this."""
    return field(default=default, metadata={"unit": unit, "description": description, "positive": positive})


def _check_fields(obj, what: str):
    for f in fields(obj):
        value = getattr(obj, f.name)
        if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
            raise ParameterError(f"{what} parameter {f.name} must be a finite number, got {value!r}")
    for f in fields(obj):
        value = getattr(obj, f.name)
        if f.metadata.get("positive") and value <= 0.0:
            raise ParameterError(f"{what} parameter {f.name} must be positive, got {value!r}")
        if not f.metadata.get("positive") and value < 0.0:
            raise ParameterError(f"{what} parameter {f.name} must not be negative, got {value!r}")


@dataclass(frozen=True)
class ArmParameters:
    """Geometric, inertial and friction parameters (SI units)."""

    m1: float = _field(0.12, "kg", "mass of link 1", positive=True)
    m2: float = _field(0.05, "kg", "mass of link 2", positive=True)
    l1: float = _field(0.1, "m", "length of link 1", positive=True)
    l2: float = _field(0.15, "m", "length of link 2", positive=True)
    r1: float = _field(0.0976, "m", "joint 1 to the centre of mass of link 1")
    r2: float = _field(0.09, "m", "joint 2 to the centre of mass of link 2")
    I1: float = _field(0.005, "kg m^2", "moment of inertia of link 1 about its centre of mass", positive=True)
    I2: float = _field(0.0002, "kg m^2", "moment of inertia of link 2 about its centre of mass", positive=True)
    fv1: float = _field(0.0, "N m s/rad", "viscous friction of joint 1")
    fv2: float = _field(0.006, "N m s/rad", "viscous friction of joint 2")
    fs1: float = _field(0.0, "N m", "Coulomb friction of joint 1")
    fs2: float = _field(0.004, "N m", "Coulomb friction of joint 2")
    coulomb_velocity_scale: float = _field(0.0, "rad/s", "0: exact stick-slip Coulomb friction; eps > 0: the "
                                           "regularised fs tanh(dq / eps)")

    def __post_init__(self):
        _check_fields(self, "arm")

    @property
    def theta1(self) -> float:
        return self.m1 * self.r1 ** 2 + self.m2 * self.l1 ** 2 + self.I1

    @property
    def theta2(self) -> float:
        return self.m2 * self.r2 ** 2 + self.I2

    @property
    def theta3(self) -> float:
        return self.m2 * self.l1 * self.r2

    def as_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_mapping(cls, values: dict, prefix: str = "") -> "ArmParameters":
        """Build from a mapping; keys not named like a field are ignored, missing ones default."""
        names = {f.name for f in fields(cls)}
        kwargs = {}
        for key, value in values.items():
            if key.startswith(prefix) and key[len(prefix):] in names:
                kwargs[key[len(prefix):]] = value
        return cls(**kwargs)


# Table 4.1 (simulation) and Table 5.1 (prototype: r2 = 0.075 m, I1 = 0.0003167 kg m^2).
SIMULATION_ARM = ArmParameters()
PROTOTYPE_ARM = ArmParameters(r2=0.075, I1=0.0003167)


def mass_matrix(p: ArmParameters, q2: float) -> tuple:
    """Entries (m11, m12, m22) of the symmetric inertia matrix M(q)."""
    c2 = np.cos(q2) if isinstance(q2, _ndarray) else math.cos(q2)
    t2 = p.theta2
    t3c = p.theta3 * c2
    return (p.theta1 + t2 + 2.0 * t3c, t2 + t3c, t2)


def coriolis_centripetal(p: ArmParameters, q2: float, dq1: float, dq2: float) -> tuple:
    """H(q, dq): the Coriolis and centripetal torques (h1, h2)."""
    t3s = p.theta3 * (np.sin(q2) if isinstance(q2, _ndarray) else math.sin(q2))
    return (-t3s * (2.0 * dq1 * dq2 + dq2 * dq2), t3s * dq1 * dq1)


def smooth_sign(v: float, scale: float) -> float:
    """sgn(v) regularised as tanh(v / scale); scale 0 is the exact sign (0 at 0)."""
    if isinstance(v, _ndarray):
        return am.tanh(v / scale) if scale > 0.0 else am.sign(v)
    if scale > 0.0:
        return math.tanh(v / scale)
    return (v > 0.0) - (v < 0.0)


def joint_friction(p: ArmParameters, dq1: float, dq2: float, rest_signs: tuple = (0.0, 0.0),
                   rest_speeds: tuple = (0.0, 0.0)) -> tuple:
    """Viscous plus Coulomb friction torques Fv dq + Fs sgn(dq), per joint.

    With the exact law (coulomb_velocity_scale 0) sgn(0) is set-valued; rest_signs gives the
    value to take for a joint at rest (default 0).  A controller that wants the joint to start
    moving passes the sign of the acceleration it commands: that is the friction the joint
    meets once it slips that way (see control_laws).

    rest_speeds (rad/s, per joint): a joint counts as at rest when |dq| <= its rest speed.
    0 (the default) is "exactly 0.0", what the plant's own stick-slip law produces; a
    controller that sees measured velocities passes the deadband of its sensing
    (sensing.rest_speed).  The regularised law (coulomb_velocity_scale > 0) has no rest
    branch and ignores both.
    """
    eps = p.coulomb_velocity_scale
    r1, r2 = rest_speeds
    if isinstance(dq1, _ndarray):   # N arms: the same choice per arm
        s1 = smooth_sign(dq1, eps) if eps > 0.0 else np.where(np.abs(dq1) > r1, am.sign(dq1), rest_signs[0])
        s2 = smooth_sign(dq2, eps) if eps > 0.0 else np.where(np.abs(dq2) > r2, am.sign(dq2), rest_signs[1])
    else:
        s1 = smooth_sign(dq1, eps) if (eps > 0.0 or abs(dq1) > r1) else rest_signs[0]
        s2 = smooth_sign(dq2, eps) if (eps > 0.0 or abs(dq2) > r2) else rest_signs[1]
    return (p.fv1 * dq1 + p.fs1 * s1, p.fv2 * dq2 + p.fs2 * s2)


def bias_torques(p: ArmParameters, x: State, rest_signs: tuple = (0.0, 0.0),
                 rest_speeds: tuple = (0.0, 0.0)) -> tuple:
    """h = H(q, dq) + friction: everything in the equations of motion but M ddq and tau
    (rest_signs, rest_speeds: joint_friction's)."""
    _, dq1, q2, dq2 = x
    h1, h2 = coriolis_centripetal(p, q2, dq1, dq2)
    f1, f2 = joint_friction(p, dq1, dq2, rest_signs, rest_speeds)
    return (h1 + f1, h2 + f2)


def joint_accelerations(p: ArmParameters, x: State, tau1: float) -> tuple:
    """ddq = M^-1 ((tau1, 0) - h): the forward dynamics."""
    m11, m12, m22 = mass_matrix(p, x[2])
    h1, h2 = bias_torques(p, x)
    det = m11 * m22 - m12 * m12
    r1 = tau1 - h1
    r2 = -h2
    return ((m22 * r1 - m12 * r2) / det, (m11 * r2 - m12 * r1) / det)


def state_derivative(p: ArmParameters, x: State, tau1: float) -> State:
    a1, a2 = joint_accelerations(p, x, tau1)
    return (x[1], a1, x[3], a2)


def forward_dynamics_generic(p: ArmParameters, x, tau1, cos, sin, tanh, eps: float) -> tuple:
    """state_derivative with the regularised Coulomb law fs tanh(dq / eps), written with the
    elementary functions passed in, so that other arithmetic can run the same physics: plain
    floats (math.cos, math.sin, math.tanh) give state_derivative of the arm with
    coulomb_velocity_scale = eps (the same operations in the same order), CasADi symbols
    (casadi.cos, ...) give the expression the trajectory optimiser (planning.py) builds on.

    The same M(q), H(q, dq) and friction as mass_matrix, coriolis_centripetal and
    joint_friction, from theta1..theta3, fv and fs of `p`; p.coulomb_velocity_scale is not
    read (eps is the law).  Returns (dq1, ddq1, dq2, ddq2).  eps must be > 0."""
    if not (isinstance(eps, (int, float)) and math.isfinite(eps) and eps > 0.0):
        raise ParameterError(f"friction velocity scale eps must be a positive number, got {eps!r}")
    _, dq1, q2, dq2 = x
    t2 = p.theta2
    t3c = p.theta3 * cos(q2)
    m11, m12, m22 = p.theta1 + t2 + 2.0 * t3c, t2 + t3c, t2
    t3s = p.theta3 * sin(q2)
    h1, h2 = -t3s * (2.0 * dq1 * dq2 + dq2 * dq2), t3s * dq1 * dq1
    f1 = p.fv1 * dq1 + p.fs1 * tanh(dq1 / eps)
    f2 = p.fv2 * dq2 + p.fs2 * tanh(dq2 / eps)
    b1, b2 = h1 + f1, h2 + f2
    det = m11 * m22 - m12 * m12
    r1 = tau1 - b1
    r2 = -b2
    return (dq1, (m22 * r1 - m12 * r2) / det, dq2, (m11 * r2 - m12 * r1) / det)


def rk4_step(p: ArmParameters, x: State, tau1: float, dt: float) -> State:
    """One classical Runge-Kutta step with the torque held over the step."""
    k1 = state_derivative(p, x, tau1)
    h = 0.5 * dt
    k2 = state_derivative(p, tuple(xi + h * ki for xi, ki in zip(x, k1)), tau1)
    k3 = state_derivative(p, tuple(xi + h * ki for xi, ki in zip(x, k2)), tau1)
    k4 = state_derivative(p, tuple(xi + dt * ki for xi, ki in zip(x, k3)), tau1)
    s = dt / 6.0
    return tuple(xi + s * (a + 2.0 * b + 2.0 * c + d)
                 for xi, a, b, c, d in zip(x, k1, k2, k3, k4))


def integrate(p: ArmParameters, x: State, tau1: float, dt: float, substeps: int,
              motor: "DCMotor | None" = None) -> State:
    """Advance `substeps` steps of length dt with the command held (zero-order hold).

    Without a motor, tau1 is the shoulder torque, held.  With a motor (eqs. 5.5-5.6), tau1 is
    the torque asked for: the armature voltage that would give it at the present shoulder
    speed is computed once (clipped to the supply) and held, and the link torque
    n kt (V - ke n dq1) / Ra then falls with speed inside the period (back-EMF).

    Coulomb friction: with `coulomb_velocity_scale` > 0 the regularised tanh law and plain RK4
    steps; with 0 (the default) the exact stick-slip law of `stick_slip_step`.
    """
    if motor is None:
        drive = (tau1, 0.0)
    else:
        drive = motor_drive(motor, motor.voltage_for_torque(tau1, x[1]))
    return integrate_drive(p, x, drive, dt, substeps)


def motor_drive(motor: "DCMotor", voltage: float) -> tuple:
    """(a, b) of the shoulder torque a - b dq1 that the motor gives with its armature voltage
    held (eqs. 5.5-5.6: n kt (V - ke n dq1) / Ra)."""
    n_kt_ra = motor.gear_ratio * motor.kt / motor.Ra
    return (n_kt_ra * voltage, n_kt_ra * motor.ke * motor.gear_ratio)


def integrate_drive(p: ArmParameters, x: State, drive: tuple, dt: float, substeps: int) -> State:
    """Advance `substeps` steps of length dt with the shoulder torque a - b dq1 (drive = (a, b)):
    a held torque is (tau1, 0), a motor with its voltage held is motor_drive(motor, V); the
    back-EMF term acts inside each step.  What integrate() does after choosing the drive."""
    try:
        if p.coulomb_velocity_scale > 0.0:
            if drive[1] == 0.0:
                for _ in range(substeps):
                    x = rk4_step(p, x, drive[0], dt)
                return x
            for _ in range(substeps):
                x = _rk4_smooth_drive(p, x, drive, dt)
            return x
        k, (a, b) = _stick_slip_constants(p), drive     # once for all the substeps
        for _ in range(substeps):
            x = _stick_slip_step(k, x[0], x[1], x[2], x[3], a, b, dt)
        return x
    except (ValueError, OverflowError, ZeroDivisionError):
        # a diverged state (cos of an infinite angle, ...): say so with NaN, which the
        # callers check for (the plant stops with "state diverged"), never with a traceback
        return (math.nan, math.nan, math.nan, math.nan)


def _rk4_smooth_drive(p: ArmParameters, x: State, drive: tuple, dt: float) -> State:
    """RK4 with tanh friction and an affine drive torque a - b dq1 (the motor)."""
    a, b = drive

    def f(y):
        return state_derivative(p, y, a - b * y[1])
    k1 = f(x)
    h = 0.5 * dt
    k2 = f(tuple(xi + h * ki for xi, ki in zip(x, k1)))
    k3 = f(tuple(xi + h * ki for xi, ki in zip(x, k2)))
    k4 = f(tuple(xi + dt * ki for xi, ki in zip(x, k3)))
    s = dt / 6.0
    return tuple(xi + s * (w + 2.0 * y + 2.0 * z + v) for xi, w, y, z, v in zip(x, k1, k2, k3, k4))


# ----------------------------------------------------------------------------------------
# Exact Coulomb friction: stick-slip with event location
# ----------------------------------------------------------------------------------------
#
# The law (eq. 2.18 with sgn taken as the set-valued sign): a joint i with fs_i > 0 that
# moves feels fs_i sgn(dq_i); a joint at rest stays at rest as long as the friction torque
# needed to hold it, |f_i|, is at most fs_i, and slips in the direction of f_i otherwise.
#
# Between events the dynamics are smooth, so each smooth piece is integrated with RK4 with
# the joint's mode frozen: a sliding joint keeps the sign it started with, a stuck joint has
# dq_i = 0 and ddq_i = 0 exactly.  Two events end a piece: a sliding joint's velocity reaches
# zero (s_i dq_i = 0), or a stuck joint's needed friction reaches fs_i.  An event inside a step
# is located by regula falsi (Illinois) on the step length, re-integrating from the step's
# start, to EVENT_TIME_TOL; there the mode is chosen again and the rest of the step follows.
# The result is RK4-accurate on each piece, so it converges with the step instead of
# chattering like a fixed-step sign(), and no velocity scale has to be chosen.
# The mode is a function of the state alone (a joint with fs > 0 is stuck exactly when its
# velocity is exactly 0.0 and the needed friction is within fs), so integrate() stays a pure
# function of (state, command) and the plant node and simulate() agree step by step.

EVENT_TIME_TOL = 1e-12   # s; event location tolerance inside one step
MAX_EVENTS_PER_STEP = 16


def _stick_slip_constants(p) -> tuple:
    """(theta1, theta2, theta3, fv1, fv2, fs1, fs2): what the stick-slip step reads of an arm."""
    return (p.theta1, p.theta2, p.theta3, p.fv1, p.fv2, p.fs1, p.fs2)


# The functions from here to _stick_slip_arms are the plant's inner loop.  They take plain
# floats and bools and are written in the part of Python that numba compiles: the scalar
# path (integrate, the plant node, simulate()) runs them as they are, and the batch path
# (integrate_batch) runs numba's compilation of this same code (underact_core.jit), so there
# is one definition of the physics and each arm of a batch is the scalar result to the bit.
# k is _stick_slip_constants(p); (a, b) the drive, tau1 = a - b dq1; (c1, c2) the Coulomb
# torques of sliding joints (fs_i s_i); (s1, s2) whether each joint is stuck.

def _mode_accelerations(k, q2, dq1, dq2, a, b, c1, c2, s1, s2) -> tuple:
    """(ddq1, ddq2, f1, f2): accelerations, and the friction torques that stuck joints need."""
    t1, t2, t3, fv1, fv2 = k[0], k[1], k[2], k[3], k[4]
    t3c = t3 * math.cos(q2)
    m11, m12, m22 = t1 + t2 + 2.0 * t3c, t2 + t3c, t2
    t3s = t3 * math.sin(q2)
    h1, h2 = -t3s * (2.0 * dq1 * dq2 + dq2 * dq2), t3s * dq1 * dq1
    r1 = a - b * dq1 - h1 - fv1 * dq1
    r2 = -h2 - fv2 * dq2
    if not s1 and not s2:
        r1 -= c1
        r2 -= c2
        det = m11 * m22 - m12 * m12
        return ((m22 * r1 - m12 * r2) / det, (m11 * r2 - m12 * r1) / det, 0.0, 0.0)
    if s2 and not s1:
        a1 = (r1 - c1) / m11
        return (a1, 0.0, 0.0, r2 - m12 * a1)
    if s1 and not s2:
        a2 = (r2 - c2) / m22
        return (0.0, a2, r1 - m12 * a2, 0.0)
    return (0.0, 0.0, r1, r2)


def _mode_derivative(k, q2, dq1, dq2, a, b, c1, c2, s1, s2) -> tuple:
    """(ddq1, ddq2) with the mode frozen: _mode_accelerations without the needed friction,
    written out with local constants (RK4 calls it four times a step)."""
    t1, t2, t3, fv1, fv2 = k[0], k[1], k[2], k[3], k[4]
    t3c = t3 * math.cos(q2)
    m11 = t1 + t2 + 2.0 * t3c
    m12 = t2 + t3c
    t3s = t3 * math.sin(q2)
    r1 = a - b * dq1 + t3s * (2.0 * dq1 * dq2 + dq2 * dq2) - fv1 * dq1
    r2 = -t3s * dq1 * dq1 - fv2 * dq2
    if not s1 and not s2:
        r1 -= c1
        r2 -= c2
        det = m11 * t2 - m12 * m12
        return ((t2 * r1 - m12 * r2) / det, (m11 * r2 - m12 * r1) / det)
    if s2 and not s1:
        return ((r1 - c1) / m11, 0.0)
    if s1 and not s2:
        return (0.0, (r2 - c2) / t2)
    return (0.0, 0.0)


def _rk4_mode(k, q1, v1, q2, v2, a, b, c1, c2, s1, s2, dt) -> State:
    """One RK4 step of length dt with the mode frozen."""
    h = 0.5 * dt
    a11, a12 = _mode_derivative(k, q2, v1, v2, a, b, c1, c2, s1, s2)
    w2 = 0.0 if s2 else v2
    y1, y3 = v1 + h * a11, v2 + h * a12
    a21, a22 = _mode_derivative(k, q2 + h * w2, y1, y3, a, b, c1, c2, s1, s2)
    k2q1, k2q2 = 0.0 if s1 else y1, 0.0 if s2 else y3
    y1, y3 = v1 + h * a21, v2 + h * a22
    a31, a32 = _mode_derivative(k, q2 + h * k2q2, y1, y3, a, b, c1, c2, s1, s2)
    k3q1, k3q2 = 0.0 if s1 else y1, 0.0 if s2 else y3
    y1, y3 = v1 + dt * a31, v2 + dt * a32
    a41, a42 = _mode_derivative(k, q2 + dt * k3q2, y1, y3, a, b, c1, c2, s1, s2)
    k4q1, k4q2 = 0.0 if s1 else y1, 0.0 if s2 else y3
    w1 = 0.0 if s1 else v1
    s = dt / 6.0
    return (q1 + s * (w1 + 2.0 * k2q1 + 2.0 * k3q1 + k4q1),
            0.0 if s1 else v1 + s * (a11 + 2.0 * a21 + 2.0 * a31 + a41),
            q2 + s * (w2 + 2.0 * k2q2 + 2.0 * k3q2 + k4q2),
            0.0 if s2 else v2 + s * (a12 + 2.0 * a22 + 2.0 * a32 + a42))


def _mode_at(k, q1, v1, q2, v2, a, b) -> tuple:
    """(s1, s2, c1, c2): the consistent mode at a state.

    A joint with fs > 0 and velocity exactly 0 is held if the friction it needs is within fs;
    of the joints that cannot be held, the one needing most (relative to its fs) is released
    first, sliding in the direction of its needed friction, and the rest are tested again.
    """
    fs1, fs2 = k[5], k[6]
    s1 = fs1 > 0.0 and v1 == 0.0
    s2 = fs2 > 0.0 and v2 == 0.0
    c1 = fs1 * ((v1 > 0.0) - (v1 < 0.0))
    c2 = fs2 * ((v2 > 0.0) - (v2 < 0.0))
    while s1 or s2:
        f = _mode_accelerations(k, q2, v1, v2, a, b, c1, c2, s1, s2)
        e1 = abs(f[2]) / fs1 if s1 else 0.0
        e2 = abs(f[3]) / fs2 if s2 else 0.0
        if e1 >= e2:
            if e1 <= 1.0:
                break
            s1 = False
            c1 = math.copysign(fs1, f[2])
        else:
            if e2 <= 1.0:
                break
            s2 = False
            c2 = math.copysign(fs2, f[3])
    return s1, s2, c1, c2


def _event_margin(k, q1, v1, q2, v2, a, b, c1, c2, s1, s2) -> float:
    """Smallest event function over the joints with dry friction: negative once an event has
    passed (a stuck joint: (fs - |needed friction|) / fs; a sliding one: its velocity along
    its sliding direction)."""
    fs1, fs2 = k[5], k[6]
    g = math.inf
    need_f1, need_f2, needed = 0.0, 0.0, False
    if fs1 > 0.0:
        if s1:
            f = _mode_accelerations(k, q2, v1, v2, a, b, c1, c2, s1, s2)
            need_f1, need_f2, needed = f[2], f[3], True
            gi = (fs1 - abs(need_f1)) / fs1
        else:
            gi = v1 * (1.0 if c1 > 0.0 else -1.0)
        if gi < g:
            g = gi
    if fs2 > 0.0:
        if s2:
            if not needed:
                f = _mode_accelerations(k, q2, v1, v2, a, b, c1, c2, s1, s2)
                need_f2 = f[3]
            gi = (fs2 - abs(need_f2)) / fs2
        else:
            gi = v2 * (1.0 if c2 > 0.0 else -1.0)
        if gi < g:
            g = gi
    return g


def _stick_slip_step(k, q1, v1, q2, v2, a, b, dt) -> State:
    """stick_slip_step on floats."""
    fs1, fs2 = k[5], k[6]
    remaining = dt
    for _ in range(MAX_EVENTS_PER_STEP):
        s1, s2, c1, c2 = _mode_at(k, q1, v1, q2, v2, a, b)
        y = _rk4_mode(k, q1, v1, q2, v2, a, b, c1, c2, s1, s2, remaining)
        g_hi = _event_margin(k, y[0], y[1], y[2], y[3], a, b, c1, c2, s1, s2)
        if g_hi >= 0.0:
            return y
        # Locate the first event in (0, remaining] by regula falsi (Illinois variant).
        lo, g_lo = 0.0, _event_margin(k, q1, v1, q2, v2, a, b, c1, c2, s1, s2)
        hi, y_hi = remaining, y
        if g_lo < 0.0:      # the mode chosen at x is already violated (numerical edge): bisect from 0
            g_lo = 0.0
        side = 0
        while hi - lo > EVENT_TIME_TOL:
            t = hi - g_hi * (hi - lo) / (g_hi - g_lo) if g_hi != g_lo else 0.5 * (lo + hi)
            if not lo < t < hi:
                t = 0.5 * (lo + hi)
            yt = _rk4_mode(k, q1, v1, q2, v2, a, b, c1, c2, s1, s2, t)
            gt = _event_margin(k, yt[0], yt[1], yt[2], yt[3], a, b, c1, c2, s1, s2)
            if gt < 0.0:
                hi, g_hi, y_hi = t, gt, yt
                if side == -1:
                    g_lo *= 0.5
                side = -1
            else:
                lo, g_lo = t, gt
                if side == 1:
                    g_hi *= 0.5
                side = 1
        # Continue from the event's far side (where the event has just happened): a sliding
        # joint whose velocity crossed zero is set to rest exactly; a stuck joint whose needed
        # friction passed fs is released by _mode_at.
        q1, v1, q2, v2 = y_hi
        if fs1 > 0.0 and not s1 and v1 * c1 <= 0.0:
            v1 = 0.0
        if fs2 > 0.0 and not s2 and v2 * c2 <= 0.0:
            v2 = 0.0
        remaining -= hi
        if remaining <= 0.0:
            return (q1, v1, q2, v2)
    s1, s2, c1, c2 = _mode_at(k, q1, v1, q2, v2, a, b)
    return _rk4_mode(k, q1, v1, q2, v2, a, b, c1, c2, s1, s2, remaining)


_arm_range = range    # numba.prange in the compiled kernel (underact_core.jit)


def _stick_slip_arms(constants, x, drive, dt, substeps, out):
    """`substeps` stick-slip steps of every arm: constants (7, N) (_stick_slip_constants per
    arm), x (4, N) the states, drive (2, N); the new states into out (4, N).  An arm whose
    state is not finite is all NaN (as integrate() says it) and is not integrated."""
    for i in _arm_range(x.shape[1]):
        q1, v1, q2, v2 = float(x[0, i]), float(x[1, i]), float(x[2, i]), float(x[3, i])
        if not (math.isfinite(q1) and math.isfinite(v1) and math.isfinite(q2) and math.isfinite(v2)):
            out[0, i], out[1, i], out[2, i], out[3, i] = math.nan, math.nan, math.nan, math.nan
            continue
        k = (float(constants[0, i]), float(constants[1, i]), float(constants[2, i]), float(constants[3, i]),
             float(constants[4, i]), float(constants[5, i]), float(constants[6, i]))
        a, b = float(drive[0, i]), float(drive[1, i])
        for _ in range(substeps):
            q1, v1, q2, v2 = _stick_slip_step(k, q1, v1, q2, v2, a, b, dt)
        out[0, i], out[1, i], out[2, i], out[3, i] = q1, v1, q2, v2


STICK_SLIP_FUNCTIONS = ("_mode_accelerations", "_mode_derivative", "_rk4_mode", "_mode_at", "_event_margin",
                        "_stick_slip_step", "_stick_slip_arms")


def stick_slip_mode(p: ArmParameters, x: State, drive: tuple = (0.0, 0.0)) -> tuple:
    """The consistent mode at state x: ((stuck1, stuck2), (coulomb1, coulomb2)); see _mode_at."""
    s1, s2, c1, c2 = _mode_at(_stick_slip_constants(p), x[0], x[1], x[2], x[3], drive[0], drive[1])
    return (s1, s2), (c1, c2)


def stick_slip_step(p: ArmParameters, x: State, drive: tuple, dt: float) -> State:
    """One step of length dt under the stick-slip law; drive = (a, b): tau1 = a - b dq1."""
    return _stick_slip_step(_stick_slip_constants(p), x[0], x[1], x[2], x[3], drive[0], drive[1], dt)


# ----------------------------------------------------------------------------------------
# N arms at once
# ----------------------------------------------------------------------------------------
#
# A batch state is a tuple of four arrays (q1, dq1, q2, dq2), each of shape (N,), so that
# x[1] is the shoulder speed of every arm, as it is of the one arm of a tuple of floats.
# The smooth-friction physics (rk4_step, the motor, what the controllers use) runs on such
# tuples unchanged (arraymath).  The stick-slip step differs per arm in control flow (its
# mode, whether a step holds an event, how many regula falsi iterations locate it), so the
# batch runs it arm by arm: _stick_slip_arms over the float functions above, compiled by
# numba (underact_core.jit).  Each arm takes exactly the scalar step's operations, so its
# result is the scalar result to the bit.


class BatchArm:
    """Plant parameters of N arms (arrays of shape (N,)), for a batch whose arms differ.

    Built from N ArmParameters; theta1..theta3 are each arm's own scalar property values,
    so a batch of one repeated arm gives exactly that arm's numbers.  The Coulomb law
    (coulomb_velocity_scale) must be the same for every arm of a batch.
    """

    FIELDS = ("m1", "m2", "l1", "l2", "r1", "r2", "I1", "I2", "fv1", "fv2", "fs1", "fs2")

    def __init__(self, arms):
        arms = list(arms)
        if not arms:
            raise ParameterError("a batch needs at least one arm")
        eps = {a.coulomb_velocity_scale for a in arms}
        if len(eps) != 1:
            raise ParameterError("arm parameter coulomb_velocity_scale must be the same for every arm of a batch")
        self.coulomb_velocity_scale = eps.pop()
        for name in self.FIELDS:
            setattr(self, name, np.array([getattr(a, name) for a in arms], dtype=np.float64))
        for name in ("theta1", "theta2", "theta3"):
            setattr(self, name, np.array([getattr(a, name) for a in arms], dtype=np.float64))
        self.n = len(arms)
        self.constants = None     # _batch_constants, made on first use

    def take(self, index) -> "BatchArm":
        sub = object.__new__(BatchArm)
        sub.constants = None
        sub.coulomb_velocity_scale = self.coulomb_velocity_scale
        for name in self.FIELDS + ("theta1", "theta2", "theta3"):
            setattr(sub, name, getattr(self, name)[index])
        sub.n = len(sub.theta1)
        return sub


def _take(values, index):
    """The arms `index` of a tuple of per-arm arrays (floats are shared by all arms)."""
    return tuple(v[index] if isinstance(v, np.ndarray) else v for v in values)


def _take_arm(p, index):
    return p.take(index) if isinstance(p, BatchArm) else p


def _batch_constants(p, n: int) -> np.ndarray:
    """_stick_slip_constants of N arms as a (7, N) array (made once per plant and size)."""
    if isinstance(p, BatchArm):
        if p.constants is None:
            p.constants = np.stack([np.asarray(v, dtype=np.float64) for v in _stick_slip_constants(p)])
        return p.constants
    return _shared_constants(p, n)


@functools.lru_cache(maxsize=16)
def _shared_constants(p: ArmParameters, n: int) -> np.ndarray:
    c = np.repeat(np.array(_stick_slip_constants(p), dtype=np.float64)[:, None], n, axis=1)
    c.flags.writeable = False
    return c


def integrate_batch(p, x, tau1, dt: float, substeps: int, motor: "DCMotor | None" = None) -> tuple:
    """integrate() for N arms: x a tuple of four arrays of shape (N,), tau1 one array (or a
    float for all); p an ArmParameters (all arms alike) or a BatchArm.  Each arm's result is
    integrate()'s for that arm to the bit.  An arm whose state is not finite (diverged) is
    all NaN, as integrate() says it, and is not integrated further."""
    x = tuple(np.asarray(v, dtype=np.float64) for v in x)
    n = len(x[0])
    tau1 = np.broadcast_to(np.asarray(tau1, dtype=np.float64), (n,))
    with np.errstate(all="ignore"):
        if motor is None:
            drive = (tau1, 0.0)
        else:
            n_kt_ra = motor.gear_ratio * motor.kt / motor.Ra
            drive = (n_kt_ra * motor.voltage_for_torque(tau1, x[1]), n_kt_ra * motor.ke * motor.gear_ratio)
        if p.coulomb_velocity_scale == 0.0:
            # the stick-slip kernel, which leaves a diverged arm NaN by itself
            from .jit import stick_slip_arms
            out = np.empty((4, n))
            stick_slip_arms()(_batch_constants(p, n), np.stack(x),
                              np.stack([np.broadcast_to(np.asarray(d, dtype=np.float64), (n,)) for d in drive]),
                              float(dt), int(substeps), out)
            bad = ~np.isfinite(out).all(axis=0)
            if bad.any():
                out[:, bad] = np.nan
            return tuple(out)
    finite = np.isfinite(x[0]) & np.isfinite(x[1]) & np.isfinite(x[2]) & np.isfinite(x[3])
    if not finite.all():
        idx = np.flatnonzero(finite)
        out = tuple(np.full(n, np.nan) for _ in range(4))
        if idx.size:
            sub = integrate_batch(_take_arm(p, idx), _take(x, idx), tau1[idx], dt, substeps, motor)
            for o, s in zip(out, sub):
                o[idx] = s
        return out
    with np.errstate(all="ignore"):
        for _ in range(substeps):
            x = rk4_step(p, x, tau1, dt) if motor is None else _rk4_smooth_drive(p, x, drive, dt)
        x = tuple(np.asarray(v, dtype=np.float64) for v in x)
        bad = ~(np.isfinite(x[0]) & np.isfinite(x[1]) & np.isfinite(x[2]) & np.isfinite(x[3]))
        if bad.any():
            x = tuple(np.where(bad, np.nan, v) for v in x)
    return x


# ----------------------------------------------------------------------------------------
# The equations of motion, linear in the base parameters (identification)
# ----------------------------------------------------------------------------------------
#
# M(q) ddq + H(q, dq) + Fv dq + Fs sgn(dq) = (tau1, 0) is linear in seven numbers, the base
# parameters: theta1, theta2, theta3 (the only combinations of m1, m2, l1, r1, r2, I1, I2 the
# motion depends on: l2 does not enter at all) and the four friction coefficients.  Row i of
# the regressor times the base parameters is the torque balance of joint i:
#
#   shoulder: tau1 = theta1 ddq1 + theta2 (ddq1 + ddq2)
#                    + theta3 (cos q2 (2 ddq1 + ddq2) - sin q2 (2 dq1 dq2 + dq2^2))
#                    + fv1 dq1 + fs1 sgn(dq1)
#   elbow:       0 = theta2 (ddq1 + ddq2) + theta3 (cos q2 ddq1 + sin q2 dq1^2)
#                    + fv2 dq2 + fs2 sgn(dq2)
#
# The same M and H as mass_matrix and coriolis_centripetal (a test checks Y p against them).

BASE_PARAMETERS = ("theta1", "theta2", "theta3", "fv1", "fs1", "fv2", "fs2")
BASE_PARAMETER_UNITS = ("kg m^2", "kg m^2", "kg m^2", "N m s/rad", "N m", "N m s/rad", "N m")


def base_parameters(p: ArmParameters) -> tuple:
    """The arm's base parameters, in the order of BASE_PARAMETERS."""
    return (p.theta1, p.theta2, p.theta3, p.fv1, p.fs1, p.fv2, p.fs2)


def regressor_rows(q2, dq1, dq2, ddq1, ddq2, sign1=None, sign2=None) -> tuple:
    """(Y1, Y2): the shoulder's and the elbow's rows of the equations of motion, each a tuple
    of seven coefficients of BASE_PARAMETERS, so that Y1 . p = tau1 and Y2 . p = 0.

    Floats or numpy arrays (one row per element).  sign1, sign2: the sign the Coulomb
    friction of each joint takes (default sgn(dq), 0 at rest: a joint at rest holds with any
    friction in [-fs, fs], so its row is not an equation of the base parameters)."""
    arrays = isinstance(q2, _ndarray)
    c = np.cos(q2) if arrays else math.cos(q2)
    s = np.sin(q2) if arrays else math.sin(q2)
    if sign1 is None:
        sign1 = am.sign(dq1)
    if sign2 is None:
        sign2 = am.sign(dq2)
    zero = np.zeros_like(q2) if arrays else 0.0
    both = ddq1 + ddq2
    y1 = (ddq1, both, c * (2.0 * ddq1 + ddq2) - s * (2.0 * dq1 * dq2 + dq2 * dq2), dq1, sign1 + zero, zero, zero)
    y2 = (zero, both, c * ddq1 + s * dq1 * dq1, zero, zero, dq2, sign2 + zero)
    return y1, y2


def base_parameters_realizable(theta1: float, theta2: float, theta3: float) -> str:
    """'' if an arm of positive masses, lengths and inertias has these thetas, else why not.

    Such an arm exists exactly when theta1, theta2 > 0, theta3 >= 0 and theta1 theta2 > theta3^2
    (M(q) positive definite at every q2: det M = theta1 theta2 - theta3^2 cos^2 q2)."""
    for name, value in (("theta1", theta1), ("theta2", theta2)):
        if not (math.isfinite(value) and value > 0.0):
            return f"{name} = {value:.6g} is not positive"
    if not (math.isfinite(theta3) and theta3 >= 0.0):
        return f"theta3 = {theta3:.6g} is negative (r2 would point away from link 2)"
    if theta1 * theta2 <= theta3 * theta3:
        return (f"theta1 theta2 = {theta1 * theta2:.6g} is not above theta3^2 = {theta3 * theta3:.6g}: "
                f"M(q) would not be positive definite")
    return ""


def arm_with_base_parameters(base, template: ArmParameters = PROTOTYPE_ARM) -> ArmParameters:
    """An ArmParameters whose base parameters (BASE_PARAMETERS order) are `base`.

    Only the base parameters are meaningful: every arm with the same seven numbers moves the
    same.  The masses and lengths are chosen to be consistent with them: m1, l1, l2 and the
    Coulomb law of `template` are kept; m2 is the template's when that leaves I2 > 0 and
    I1 > 0 (else the geometric mean of the range that does); then r2 = theta3 / (m2 l1),
    I2 = theta2 - m2 r2^2, and theta1 - m2 l1^2 is split into m1 r1^2 + I1 with the
    template's r1 if I1 stays positive (else half and half).  ParameterError (naming the
    parameter) if no arm has these numbers or a friction is negative."""
    t1, t2, t3, fv1, fs1, fv2, fs2 = (float(v) for v in base)
    why = base_parameters_realizable(t1, t2, t3)
    if why:
        raise ParameterError(f"no arm has these base parameters: {why}")
    l1, m1 = template.l1, template.m1
    low, high = t3 * t3 / (t2 * l1 * l1), t1 / (l1 * l1)     # I2 > 0 needs m2 > low, I1 > 0 m2 < high
    m2 = template.m2
    if not (low * 1.01 < m2 < high * 0.99):
        m2 = math.sqrt(low * high) if low > 0.0 else 0.5 * high
    r2 = t3 / (m2 * l1)
    i2 = t2 - m2 * r2 * r2
    rest = t1 - m2 * l1 * l1
    r1 = template.r1
    i1 = rest - m1 * r1 * r1
    if not i1 > 0.01 * rest:
        r1 = math.sqrt(0.5 * rest / m1)
        i1 = rest - m1 * r1 * r1
    return ArmParameters(m1=m1, m2=m2, l1=l1, l2=template.l2, r1=r1, r2=r2, I1=i1, I2=i2,
                         fv1=fv1, fv2=fv2, fs1=fs1, fs2=fs2,
                         coulomb_velocity_scale=template.coulomb_velocity_scale)


def kinetic_energy(p: ArmParameters, x: State) -> float:
    """K = 1/2 dq^T M(q) dq (eq. 2.9); the whole energy, since the plane is horizontal."""
    _, dq1, q2, dq2 = x
    m11, m12, m22 = mass_matrix(p, q2)
    return 0.5 * (m11 * dq1 * dq1 + 2.0 * m12 * dq1 * dq2 + m22 * dq2 * dq2)


def saturate(value: float, limit: float) -> float:
    """Clip to [-limit, limit]; a non-positive or infinite limit means no saturation."""
    if limit > 0.0 and math.isfinite(limit):
        return am.clip(value, -limit, limit)
    return value


@dataclass(frozen=True)
class DCMotor:
    """Armature-controlled geared DC motor of Table 5.2, inductance neglected (eqs. 5.5-5.6).

    Torque at the link: tau1 = n kt (V - ke n dq1) / Ra.
    """

    Ra: float = _field(2.4, "ohm", "armature resistance", positive=True)
    La: float = _field(0.01, "H", "armature inductance (neglected by eqs. 5.5-5.6)")
    kt: float = _field(4e-3, "N m/A", "torque constant", positive=True)
    ke: float = _field(4e-3, "V s/rad", "back-EMF constant", positive=True)
    Jm: float = _field(0.056e-6, "kg m^2", "rotor inertia")
    Bm: float = _field(1.6e-6, "N m s/rad", "rotor viscous friction")
    gear_ratio: float = _field(67.0, "", "gear ratio n", positive=True)
    supply_voltage: float = _field(12.0, "V", "supply voltage", positive=True)

    def __post_init__(self):
        _check_fields(self, "motor")

    def link_torque(self, voltage: float, dq1: float) -> float:
        n = self.gear_ratio
        return n * self.kt * (voltage - self.ke * n * dq1) / self.Ra

    def voltage_for_torque(self, tau1: float, dq1: float) -> float:
        """The armature voltage that gives tau1 at the link at speed dq1, clipped to the supply."""
        n = self.gear_ratio
        v = tau1 * self.Ra / (n * self.kt) + self.ke * n * dq1
        return am.clip(v, -self.supply_voltage, self.supply_voltage)

    def as_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_mapping(cls, values: dict, prefix: str = "") -> "DCMotor":
        names = {f.name for f in fields(cls)}
        kwargs = {k[len(prefix):]: v for k, v in values.items()
                  if k.startswith(prefix) and k[len(prefix):] in names}
        return cls(**kwargs)


PROTOTYPE_MOTOR = DCMotor()
