"""The two partly stable controllers of the thesis (chapter III), as pure functions.

Inner loops (partial feedback linearization, with h = H + friction from the model):
  collocated     u = (D/m22) v1 + h1 - (m12/m22) h2      (eq. 3.23)  ->  ddq1 = v1
  non-collocated u = -(D/m12) v2 + h1 - (m11/m12) h2     (eq. 3.29)  ->  ddq2 = v2
Outer loops: PD  v = ddq_d + Kv (dq_d - dq) + Kp (q_d - q)   (eq. 3.26, and 3.32 with the
dq1/dq2 misprint corrected), or PID with a clamped integral (anti-windup).

rest_speeds (shoulder, elbow), rad/s: the deadband of the friction compensation's "joint at
rest" branch, |dq| <= rest speed (model.joint_friction).  (0, 0), the default, is the exact
test dq == 0 for the simulated plant's exact velocities; on measured velocities it is the
sensing's deadband (sensing.rest_speed).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import arraymath as am
from .model import ArmParameters, bias_torques, mass_matrix
from .errors import ParameterError
from .sensing import check_rest_speeds

COLLOCATED = 1      # controller 1: linearizes the actuated shoulder q1
NONCOLLOCATED = 2   # controller 2: linearizes the passive elbow q2

# Critically damped gains of the thesis: wn = 7 rad/s (joint 1) and 15 rad/s (joint 2).
THESIS_GAINS = {COLLOCATED: (49.0, 14.0), NONCOLLOCATED: (225.0, 30.0)}
# Critically damped gains tuned for the Table 5.1 prototype (beyond the thesis): wn = 14 rad/s
# (joint 1) and 50 rad/s (joint 2); config/gains_prototype.yaml holds the same numbers for the
# nodes (a test checks it).  The thesis gains do not settle the Table 5.1 arm
# (`study prototype-gains`).
PROTOTYPE_GAINS = {COLLOCATED: (196.0, 28.0), NONCOLLOCATED: (2500.0, 100.0)}

# Anti-windup clamp of the PID integral (rad s).  A tight clamp turns the integral into a
# small bounded bias that breaks the switched loop's slow limit cycle: with ki = kp it takes
# the thesis cases to 0.003-0.005 rad after 30 s against 0.025-0.028 rad with PD, while a
# loose clamp (0.5) lets x2 and x3 wind up and never settle (`study outer-loop`).
DEFAULT_INTEGRAL_LIMIT = 0.05


_ndarray = np.ndarray


def _sign(v: float) -> float:
    if isinstance(v, _ndarray):
        return am.sign(v)
    return float((v > 0.0) - (v < 0.0))


def collocated_pfl_torque(p: ArmParameters, x, v1: float, stiction_aware: bool = True,
                          rest_speeds: tuple = (0.0, 0.0)) -> float:
    """Shoulder torque that makes ddq1 = v1 (eq. 3.23).

    stiction_aware: a shoulder at rest (|dq1| <= rest_speeds[0]) is compensated for the
    friction it meets when it starts to move as commanded, fs1 sgn(v1) (sgn(0) = 0
    otherwise, see noncollocated)."""
    m11, m12, m22 = mass_matrix(p, x[2])
    h1, h2 = bias_torques(p, x, (_sign(v1) if stiction_aware else 0.0, 0.0), rest_speeds)
    det = m11 * m22 - m12 * m12
    return (det / m22) * v1 + h1 - (m12 / m22) * h2


def noncollocated_pfl_torque(p: ArmParameters, x, v2: float, stiction_aware: bool = True,
                             rest_speeds: tuple = (0.0, 0.0)) -> float:
    """Shoulder torque that makes ddq2 = v2 (eq. 3.29); needs m12 != 0 (strong coupling).

    stiction_aware: with exact Coulomb friction, an elbow at rest (|dq2| <= rest_speeds[1]) is
    compensated for
    fs2 sgn(v2), the friction it meets once it slips the commanded way.  With sgn(0) = 0
    instead (stiction_aware False) the elbow cannot be broken loose while
    |v2| < fs2 m11 / D: with Kp2 225 on Table 4.1 that is a dead zone of about 0.038 rad of
    elbow error at rest, and the thesis cases stall there (docs/friction.md)."""
    m11, m12, m22 = mass_matrix(p, x[2])
    h1, h2 = bias_torques(p, x, (0.0, _sign(v2) if stiction_aware else 0.0), rest_speeds)
    det = m11 * m22 - m12 * m12
    return -(det / m12) * v2 + h1 - (m11 / m12) * h2


def pfl_torque(which: int, p: ArmParameters, x, v: float, stiction_aware: bool = True,
               rest_speeds: tuple = (0.0, 0.0)) -> float:
    if which == COLLOCATED:
        return collocated_pfl_torque(p, x, v, stiction_aware, rest_speeds)
    if which == NONCOLLOCATED:
        return noncollocated_pfl_torque(p, x, v, stiction_aware, rest_speeds)
    raise ParameterError(f"controller must be 1 (collocated) or 2 (non-collocated), got {which!r}")


def joint_error(which: int, x, x_desired) -> tuple:
    """(e, de) = (q_d - q, dq_d - dq) of the joint the controller linearizes."""
    i = 0 if which == COLLOCATED else 2
    return (x_desired[i] - x[i], x_desired[i + 1] - x[i + 1])


GAIN_FIELDS = ("kp", "kv", "ki", "integral_limit", "integral_stuck_speed", "integral_deadband")


@dataclass(frozen=True)
class OuterLoopGains:
    kp: float
    kv: float
    ki: float = 0.0                # 0 gives the PD outer loop of the thesis
    integral_limit: float = DEFAULT_INTEGRAL_LIMIT  # |integral of e dt| clamp (rad s): anti-windup
    # > 0: the integral builds up only while the joint is at rest (|de| below this, rad/s) and
    # more than integral_deadband from its target, holds while it moves, and starts over at 0
    # when the error changes sign; 0: it integrates every sample (the plain PID)
    integral_stuck_speed: float = 0.0
    integral_deadband: float = 0.0  # rad; with integral_stuck_speed only

    def __post_init__(self):
        for name in GAIN_FIELDS:
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
                raise ParameterError(f"gain {name} must be a finite number, got {value!r}")
            if value < 0.0:
                raise ParameterError(f"gain {name} must not be negative, got {value!r}")


def pd_gains(table: dict) -> dict:
    """simulate()'s and SwitchedController's gains1 / gains2 of a PD gain table
    (THESIS_GAINS, PROTOTYPE_GAINS: {controller: (kp, kv)})."""
    return {"gains1": OuterLoopGains(*table[COLLOCATED]), "gains2": OuterLoopGains(*table[NONCOLLOCATED])}


class PartlyStableController:
    """One partly stable controller: outer loop (PD or PID) plus its PFL inner loop.

    Holds the integral state of the PID option; `torque` is otherwise a pure function of
    (model, state, reference).  The integral integrates e over the control period dt with
    the left-rectangle rule and is clamped to +-integral_limit (anti-windup).

    With integral_stuck_speed > 0 it is a breakaway integral: it builds up only while the
    joint is at rest away from its target, as a joint that dry friction holds is, until the
    torque breaks it loose; it holds while the joint moves, and starts over when the error
    changes sign.  With the controllers on the other parameter table than the arm, this is
    what brings a stuck elbow home without changing the cases that need no integral
    (docs/friction.md, section 6).

    rest_speed: the friction compensation's rest-speed deadband, one number for both joints
    or (shoulder, elbow), rad/s (see the module's text); 0 is the exact dq == 0 test.
    """

    def __init__(self, which: int, model: ArmParameters, gains: OuterLoopGains, stiction_aware: bool = True,
                 rest_speed=(0.0, 0.0)):
        if which not in (COLLOCATED, NONCOLLOCATED):
            raise ParameterError(f"controller must be 1 (collocated) or 2 (non-collocated), got {which!r}")
        self.which = which
        self.model = model
        self.gains = gains
        self.stiction_aware = bool(stiction_aware)
        self.rest_speed = check_rest_speeds(rest_speed)
        self.integral = 0.0

    def reset(self):
        self.integral = 0.0

    def auxiliary_input(self, x, x_desired, dt: float, ddq_desired: float = 0.0) -> float:
        e, de = joint_error(self.which, x, x_desired)
        g = self.gains
        v = ddq_desired + g.kv * de + g.kp * e
        ki = g.ki
        if ki.any() if isinstance(ki, _ndarray) else ki > 0.0:   # per-arm gains: ki 0 adds 0 * integral
            lim = g.integral_limit
            stuck_speed = getattr(g, "integral_stuck_speed", 0.0)   # BatchGains: the plain PID
            if stuck_speed > 0.0:
                crossed = e * self.integral < 0.0     # the push built up on the other side
                self.integral = am.select(crossed, 0.0 * self.integral, self.integral)
                v += ki * self.integral
                at_rest = (abs(de) < stuck_speed) & (abs(e) > g.integral_deadband)
                self.integral = am.select(at_rest, am.clip(self.integral + e * dt, -lim, lim), self.integral)
            else:
                v += ki * self.integral
                self.integral = am.clip(self.integral + e * dt, -lim, lim)
        return v

    def torque(self, x, x_desired, dt: float, ddq_desired: float = 0.0) -> float:
        v = self.auxiliary_input(x, x_desired, dt, ddq_desired)
        return pfl_torque(self.which, self.model, x, v, self.stiction_aware, self.rest_speed)
