"""The arm model: the one place the physics of the two-link underactuated arm lives.

Horizontal plane (no gravity), joint 1 (shoulder) driven, joint 2 (elbow) passive.
State x = (q1, dq1, q2, dq2).  Equations follow the thesis chapter II, with the misprints
of eqs. 2.7, 2.14, 2.15 and 2.21 corrected by deriving again from the Lagrangian (2.10):

    M(q) ddq + H(q, dq) + Fv dq + Fs sgn(dq) = (tau1, 0)

    theta1 = m1 r1^2 + m2 l1^2 + I1
    theta2 = m2 r2^2 + I2
    theta3 = m2 l1 r2

Everything here runs on plain floats, so that one control step costs microseconds, and the
same definitions run on numpy arrays of N arms at once (`arraymath`: the scalar code is the
batch code with N = 1, the same operations in the same order; `integrate_batch` is the
per-arm-masked driver of the same steps, used by underact_core.batch).  Coulomb friction is the exact stick-slip law by default
(coulomb_velocity_scale = 0): `integrate` locates the friction events inside each step
(`stick_slip_step`, docs/friction.md).  coulomb_velocity_scale = eps > 0 selects the
regularised sign fs * tanh(dq / eps) with plain RK4 steps instead.  `joint_friction` and
`bias_torques` (what the controllers compensate) use the exact sign for a moving joint and
the value the caller gives for a joint at rest.
"""
from __future__ import annotations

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


def joint_friction(p: ArmParameters, dq1: float, dq2: float, rest_signs: tuple = (0.0, 0.0)) -> tuple:
    """Viscous plus Coulomb friction torques Fv dq + Fs sgn(dq), per joint.

    With the exact law (coulomb_velocity_scale 0) sgn(0) is set-valued; rest_signs gives the
    value to take for a joint at rest (default 0).  A controller that wants the joint to start
    moving passes the sign of the acceleration it commands: that is the friction the joint
    meets once it slips that way (see control_laws).
    """
    eps = p.coulomb_velocity_scale
    if isinstance(dq1, _ndarray):   # N arms: the same choice per arm
        s1 = smooth_sign(dq1, eps) if eps > 0.0 else np.where(dq1 != 0.0, am.sign(dq1), rest_signs[0])
        s2 = smooth_sign(dq2, eps) if eps > 0.0 else np.where(dq2 != 0.0, am.sign(dq2), rest_signs[1])
    else:
        s1 = smooth_sign(dq1, eps) if (dq1 != 0.0 or eps > 0.0) else rest_signs[0]
        s2 = smooth_sign(dq2, eps) if (dq2 != 0.0 or eps > 0.0) else rest_signs[1]
    return (p.fv1 * dq1 + p.fs1 * s1, p.fv2 * dq2 + p.fs2 * s2)


def bias_torques(p: ArmParameters, x: State, rest_signs: tuple = (0.0, 0.0)) -> tuple:
    """h = H(q, dq) + friction: everything in the equations of motion but M ddq and tau."""
    _, dq1, q2, dq2 = x
    h1, h2 = coriolis_centripetal(p, q2, dq1, dq2)
    f1, f2 = joint_friction(p, dq1, dq2, rest_signs)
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
        n_kt_ra = motor.gear_ratio * motor.kt / motor.Ra
        drive = (n_kt_ra * motor.voltage_for_torque(tau1, x[1]), n_kt_ra * motor.ke * motor.gear_ratio)
    try:
        if p.coulomb_velocity_scale > 0.0:
            if drive[1] == 0.0:
                for _ in range(substeps):
                    x = rk4_step(p, x, tau1, dt)
                return x
            for _ in range(substeps):
                x = _rk4_smooth_drive(p, x, drive, dt)
            return x
        for _ in range(substeps):
            x = stick_slip_step(p, x, drive, dt)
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


def _mode_accelerations(p: ArmParameters, x: State, drive: tuple, coulomb: tuple, stuck: tuple) -> tuple:
    """(ddq1, ddq2, f1, f2): accelerations, and the friction torques that stuck joints need.

    coulomb = the Coulomb torques of sliding joints (fs_i s_i); stuck = (bool, bool).
    """
    _, dq1, q2, dq2 = x
    m11, m12, m22 = mass_matrix(p, q2)
    h1, h2 = coriolis_centripetal(p, q2, dq1, dq2)
    r1 = drive[0] - drive[1] * dq1 - h1 - p.fv1 * dq1
    r2 = -h2 - p.fv2 * dq2
    s1, s2 = stuck
    if not s1 and not s2:
        r1 -= coulomb[0]
        r2 -= coulomb[1]
        det = m11 * m22 - m12 * m12
        return ((m22 * r1 - m12 * r2) / det, (m11 * r2 - m12 * r1) / det, 0.0, 0.0)
    if s2 and not s1:
        a1 = (r1 - coulomb[0]) / m11
        return (a1, 0.0, 0.0, r2 - m12 * a1)
    if s1 and not s2:
        a2 = (r2 - coulomb[1]) / m22
        return (0.0, a2, r1 - m12 * a2, 0.0)
    return (0.0, 0.0, r1, r2)


def _rk4_mode(p: ArmParameters, x: State, drive: tuple, coulomb: tuple, stuck: tuple, dt: float) -> State:
    """One RK4 step with the mode frozen.  The same equations as _mode_accelerations, written
    out with local constants: this is the plant's inner loop."""
    a, b = drive
    c1, c2 = coulomb
    s1, s2 = stuck
    t1, t2, t3 = p.theta1, p.theta2, p.theta3
    fv1, fv2 = p.fv1, p.fv2
    if isinstance(x[2], _ndarray):
        cos, sin = np.cos, np.sin
    else:
        cos, sin = math.cos, math.sin

    def f(q2, dq1, dq2):
        cq, sq = cos(q2), sin(q2)
        t3c = t3 * cq
        m11 = t1 + t2 + 2.0 * t3c
        m12 = t2 + t3c
        t3s = t3 * sq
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

    q1, v1, q2, v2 = x
    h = 0.5 * dt
    a11, a12 = f(q2, v1, v2)
    w1 = 0.0 if s1 else v1
    w2 = 0.0 if s2 else v2
    k1 = (w1, a11, w2, a12)
    y1, y3 = v1 + h * a11, v2 + h * a12
    a21, a22 = f(q2 + h * k1[2], y1, y3)
    k2 = (0.0 if s1 else y1, a21, 0.0 if s2 else y3, a22)
    y1, y3 = v1 + h * a21, v2 + h * a22
    a31, a32 = f(q2 + h * k2[2], y1, y3)
    k3 = (0.0 if s1 else y1, a31, 0.0 if s2 else y3, a32)
    y1, y3 = v1 + dt * a31, v2 + dt * a32
    a41, a42 = f(q2 + dt * k3[2], y1, y3)
    k4 = (0.0 if s1 else y1, a41, 0.0 if s2 else y3, a42)
    s = dt / 6.0
    return (q1 + s * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]),
            0.0 if s1 else v1 + s * (a11 + 2.0 * a21 + 2.0 * a31 + a41),
            q2 + s * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2]),
            0.0 if s2 else v2 + s * (a12 + 2.0 * a22 + 2.0 * a32 + a42))


def stick_slip_mode(p: ArmParameters, x: State, drive: tuple = (0.0, 0.0)) -> tuple:
    """The consistent mode at state x: (stuck, coulomb) per joint.

    A joint with fs > 0 and velocity exactly 0 is held if the friction it needs is within fs;
    of the joints that cannot be held, the one needing most (relative to its fs) is released
    first, sliding in the direction of its needed friction, and the rest are tested again.
    """
    fs = (p.fs1, p.fs2)
    vel = (x[1], x[3])
    stuck = [fs[i] > 0.0 and vel[i] == 0.0 for i in (0, 1)]
    coulomb = [fs[i] * ((vel[i] > 0.0) - (vel[i] < 0.0)) for i in (0, 1)]
    while any(stuck):
        _, _, f1, f2 = _mode_accelerations(p, x, drive, tuple(coulomb), tuple(stuck))
        need = (f1, f2)
        excess = [abs(need[i]) / fs[i] if stuck[i] else 0.0 for i in (0, 1)]
        i = 0 if excess[0] >= excess[1] else 1
        if excess[i] <= 1.0:
            break
        stuck[i] = False
        coulomb[i] = math.copysign(fs[i], need[i])
    return tuple(stuck), tuple(coulomb)


def _event_margin(p: ArmParameters, y: State, drive: tuple, coulomb: tuple, stuck: tuple) -> float:
    """Smallest event function over the joints: negative once an event has passed."""
    g = math.inf
    fs = (p.fs1, p.fs2)
    need = None
    batch = isinstance(y[1], _ndarray)
    for i, v in ((0, y[1]), (1, y[3])):
        if not batch and fs[i] <= 0.0:
            continue
        if stuck[i]:            # a stuck joint has fs > 0
            if need is None:
                need = _mode_accelerations(p, y, drive, coulomb, stuck)[2:]
            gi = (fs[i] - abs(need[i])) / fs[i]
        else:                   # a sliding joint: its velocity along its sliding direction
            gi = v * (1.0 if coulomb[i] > 0.0 else -1.0) if not batch else v * np.where(coulomb[i] > 0.0, 1.0, -1.0)
        if batch:               # per arm: a joint without dry friction has no event
            g = np.where(fs[i] > 0.0, np.minimum(g, gi), g)
        else:
            g = min(g, gi)
    return g


def stick_slip_step(p: ArmParameters, x: State, drive: tuple, dt: float) -> State:
    """One step of length dt under the stick-slip law; drive = (a, b): tau1 = a - b dq1."""
    remaining = dt
    for _ in range(MAX_EVENTS_PER_STEP):
        stuck, coulomb = stick_slip_mode(p, x, drive)
        y = _rk4_mode(p, x, drive, coulomb, stuck, remaining)
        if _event_margin(p, y, drive, coulomb, stuck) >= 0.0:
            return y
        # Locate the first event in (0, remaining] by regula falsi (Illinois variant).
        lo, g_lo = 0.0, _event_margin(p, x, drive, coulomb, stuck)
        hi, g_hi, y_hi = remaining, _event_margin(p, y, drive, coulomb, stuck), y
        if g_lo < 0.0:      # the mode chosen at x is already violated (numerical edge): bisect from 0
            g_lo = 0.0
        side = 0
        while hi - lo > EVENT_TIME_TOL:
            t = hi - g_hi * (hi - lo) / (g_hi - g_lo) if g_hi != g_lo else 0.5 * (lo + hi)
            if not lo < t < hi:
                t = 0.5 * (lo + hi)
            yt = _rk4_mode(p, x, drive, coulomb, stuck, t)
            gt = _event_margin(p, yt, drive, coulomb, stuck)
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
        # friction passed fs is released by stick_slip_mode.
        y = list(y_hi)
        for i, k in ((0, 1), (1, 3)):
            if (p.fs1, p.fs2)[i] > 0.0 and not stuck[i] and y[k] * coulomb[i] <= 0.0:
                y[k] = 0.0
        x = tuple(y)
        remaining -= hi
        if remaining <= 0.0:
            return x
    stuck, coulomb = stick_slip_mode(p, x, drive)
    return _rk4_mode(p, x, drive, coulomb, stuck, remaining)


# ----------------------------------------------------------------------------------------
# N arms at once: the same steps, with the per-arm decisions as masks
# ----------------------------------------------------------------------------------------
#
# A batch state is a tuple of four arrays (q1, dq1, q2, dq2), each of shape (N,), so that
# x[1] is the shoulder speed of every arm, as it is of the one arm of a tuple of floats.
# The physics above (_mode_accelerations, _rk4_mode, _event_margin, rk4_step, the motor)
# runs on such tuples unchanged.  What differs per arm is control flow: the stick-slip mode,
# whether a step holds an event, how many regula falsi iterations locate it.  The driver
# below follows stick_slip_step's control flow arm by arm with index sets: arms that share a
# mode are integrated together by the same _rk4_mode call (the mode stays a Python bool
# there, as in the scalar step), and each arm takes exactly the scalar step's sequence of
# operations, so its result is the scalar result to the bit.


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

    def take(self, index) -> "BatchArm":
        sub = object.__new__(BatchArm)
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


def _by_mode(fn, p, x, drive, coulomb, stuck, *rest):
    """fn(p, x, drive, coulomb, (s1, s2), *rest) with a Python-bool mode, called once per group
    of arms that share the mode (stuck: two bool arrays); the results as arrays of shape (N,)."""
    s1, s2 = stuck
    n = len(s1)
    code = s1.astype(np.int8) * 2 + s2.astype(np.int8)
    counts = np.bincount(code, minlength=4)
    groups = [m for m in range(4) if counts[m]]
    if len(groups) == 1:
        m = groups[0]
        res = fn(p, x, drive, coulomb, (bool(m & 2), bool(m & 1)), *rest)
        return tuple(r if isinstance(r, np.ndarray) and r.shape == (n,) else np.full(n, r, dtype=np.float64)
                     for r in res)
    out = None
    for m in groups:
        idx = np.flatnonzero(code == m)
        res = fn(_take_arm(p, idx), _take(x, idx), _take(drive, idx), _take(coulomb, idx),
                 (bool(m & 2), bool(m & 1)), *_take(rest, idx))
        if out is None:
            out = tuple(np.empty(n, dtype=np.float64) for _ in res)
        for o, r in zip(out, res):
            o[idx] = r
    return out


def _margin_by_mode(p, y, drive, coulomb, stuck):
    return _by_mode(lambda *a: (_event_margin(*a),), p, y, drive, coulomb, stuck)[0]


def _stick_slip_mode_batch(p, x, drive):
    """stick_slip_mode for every arm: (stuck, coulomb), each a pair of arrays."""
    n = len(x[0])
    fs = (np.broadcast_to(np.asarray(p.fs1, dtype=np.float64), (n,)),
          np.broadcast_to(np.asarray(p.fs2, dtype=np.float64), (n,)))
    vel = (x[1], x[3])
    stuck = [(fs[i] > 0.0) & (vel[i] == 0.0) for i in (0, 1)]
    coulomb = [fs[i] * am.sign(vel[i]) for i in (0, 1)]
    looping = stuck[0] | stuck[1]
    with np.errstate(all="ignore"):
        for _ in range(2):           # each pass releases one joint or ends the arm's loop
            idx = np.flatnonzero(looping)
            if idx.size == 0:
                break
            st = (stuck[0][idx], stuck[1][idx])
            _, _, f1, f2 = _by_mode(_mode_accelerations, _take_arm(p, idx), _take(x, idx), _take(drive, idx),
                                    (coulomb[0][idx], coulomb[1][idx]), st)
            need = (f1, f2)
            excess = [np.where(st[i], np.abs(need[i]) / fs[i][idx], 0.0) for i in (0, 1)]
            first = excess[0] >= excess[1]
            worst = np.where(first, excess[0], excess[1])
            release = ~(worst <= 1.0)
            for i, which in ((0, first), (1, ~first)):
                r = release & which
                ri = idx[r]
                stuck[i][ri] = False
                coulomb[i][ri] = np.copysign(fs[i][ri], need[i][r])
            looping[idx] = release & (stuck[0][idx] | stuck[1][idx])
    return (stuck[0], stuck[1]), (coulomb[0], coulomb[1])


def _stick_slip_step_batch(p, x, drive, dt: float):
    """stick_slip_step for every arm of the batch state x (arrays), masked per arm."""
    n = len(x[0])
    x = tuple(np.asarray(v, dtype=np.float64) for v in x)
    out = None
    drive = tuple(np.broadcast_to(np.asarray(d, dtype=np.float64), (n,)) if isinstance(d, np.ndarray) else d
                  for d in drive)
    pending = np.arange(n)
    remaining = np.full(n, float(dt))
    fs = (np.broadcast_to(np.asarray(p.fs1, dtype=np.float64), (n,)),
          np.broadcast_to(np.asarray(p.fs2, dtype=np.float64), (n,)))
    with np.errstate(all="ignore"):
        for first in [True] + [False] * (MAX_EVENTS_PER_STEP - 1):
            if pending.size == 0:
                return out
            if first:               # every arm, none moved yet: no copies
                P, X, D, R = p, x, drive, remaining
            else:
                P, X, D, R = _take_arm(p, pending), _take(x, pending), _take(drive, pending), remaining[pending]
            stuck, coulomb = _stick_slip_mode_batch(P, X, D)
            Y = _by_mode(_rk4_mode, P, X, D, coulomb, stuck, R)
            g_y = _margin_by_mode(P, Y, D, coulomb, stuck)
            done = g_y >= 0.0
            if first:
                if done.all():      # the common step: no event in any arm
                    return Y
                out = tuple(np.empty(n, dtype=np.float64) for _ in range(4))
                x = tuple(v.copy() for v in x)      # the arms with events are updated in place
            if done.any():
                for o, y in zip(out, Y):
                    o[pending[done]] = y[done]
            ev = np.flatnonzero(~done)
            if ev.size == 0:
                return out
            # the arms with an event: locate it by regula falsi (Illinois), as stick_slip_step
            arms = pending[ev]
            P, X, D = _take_arm(P, ev), _take(X, ev), _take(D, ev)
            stuck, coulomb = _take(stuck, ev), _take(coulomb, ev)
            lo = np.zeros(ev.size)
            g_lo = _margin_by_mode(P, X, D, coulomb, stuck)
            hi, g_hi, y_hi = R[ev].copy(), g_y[ev].copy(), [y[ev].copy() for y in Y]
            g_lo = np.where(g_lo < 0.0, 0.0, g_lo)
            side = np.zeros(ev.size, dtype=np.int8)
            iterating = hi - lo > EVENT_TIME_TOL
            while iterating.any():
                a = np.flatnonzero(iterating)
                la, ha, gla, gha = lo[a], hi[a], g_lo[a], g_hi[a]
                t = np.where(gha != gla, ha - gha * (ha - la) / (gha - gla), 0.5 * (la + ha))
                t = np.where((la < t) & (t < ha), t, 0.5 * (la + ha))
                sa = _take(stuck, a)
                yt = _by_mode(_rk4_mode, _take_arm(P, a), _take(X, a), _take(D, a), _take(coulomb, a), sa, t)
                gt = _margin_by_mode(_take_arm(P, a), yt, _take(D, a), _take(coulomb, a), sa)
                neg = gt < 0.0
                an, ap = a[neg], a[~neg]
                hi[an], g_hi[an] = t[neg], gt[neg]
                for yh, yv in zip(y_hi, yt):
                    yh[an] = yv[neg]
                g_lo[an[side[an] == -1]] *= 0.5
                side[an] = -1
                lo[ap], g_lo[ap] = t[~neg], gt[~neg]
                g_hi[ap[side[ap] == 1]] *= 0.5
                side[ap] = 1
                iterating[a] = hi[a] - lo[a] > EVENT_TIME_TOL
            # the event's far side: a sliding joint whose velocity crossed zero rests exactly
            for i, k in ((0, 1), (1, 3)):
                rest = (fs[i][arms] > 0.0) & ~stuck[i] & (y_hi[k] * coulomb[i] <= 0.0)
                y_hi[k][rest] = 0.0
            left = R[ev] - hi
            for v, y in zip(x, y_hi):
                v[arms] = y
            remaining[arms] = left
            over = left <= 0.0
            if over.any():
                for o, y in zip(out, y_hi):
                    o[arms[over]] = y[over]
            pending = arms[~over]
        if pending.size:
            P, X, D, R = _take_arm(p, pending), _take(x, pending), _take(drive, pending), remaining[pending]
            stuck, coulomb = _stick_slip_mode_batch(P, X, D)
            Y = _by_mode(_rk4_mode, P, X, D, coulomb, stuck, R)
            for o, y in zip(out, Y):
                o[pending] = y
    return out


def integrate_batch(p, x, tau1, dt: float, substeps: int, motor: "DCMotor | None" = None) -> tuple:
    """integrate() for N arms: x a tuple of four arrays of shape (N,), tau1 one array (or a
    float for all); p an ArmParameters (all arms alike) or a BatchArm.  Each arm's result is
    integrate()'s for that arm to the bit.  An arm whose state is not finite (diverged) is
    all NaN, as integrate() says it, and is not integrated further."""
    x = tuple(np.asarray(v, dtype=np.float64) for v in x)
    n = len(x[0])
    tau1 = np.broadcast_to(np.asarray(tau1, dtype=np.float64), (n,))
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
        if motor is None:
            drive = (tau1, 0.0)
        else:
            n_kt_ra = motor.gear_ratio * motor.kt / motor.Ra
            drive = (n_kt_ra * motor.voltage_for_torque(tau1, x[1]), n_kt_ra * motor.ke * motor.gear_ratio)
        if p.coulomb_velocity_scale > 0.0:
            for _ in range(substeps):
                x = rk4_step(p, x, tau1, dt) if motor is None else _rk4_smooth_drive(p, x, drive, dt)
        else:
            for _ in range(substeps):
                x = _stick_slip_step_batch(p, x, drive, dt)
        x = tuple(np.asarray(v, dtype=np.float64) for v in x)
        bad = ~(np.isfinite(x[0]) & np.isfinite(x[1]) & np.isfinite(x[2]) & np.isfinite(x[3]))
        if bad.any():
            x = tuple(np.where(bad, np.nan, v) for v in x)
    return x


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
