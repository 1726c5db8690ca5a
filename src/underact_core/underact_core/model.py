"""The arm model: the one place the physics of the two-link underactuated arm lives.

Horizontal plane (no gravity), joint 1 (shoulder) driven, joint 2 (elbow) passive.
State x = (q1, dq1, q2, dq2).  Equations follow the thesis chapter II, with the misprints
of eqs. 2.7, 2.14, 2.15 and 2.21 corrected by deriving again from the Lagrangian (2.10):

    M(q) ddq + H(q, dq) + Fv dq + Fs sgn(dq) = (tau1, 0)

    theta1 = m1 r1^2 + m2 l1^2 + I1
    theta2 = m2 r2^2 + I2
    theta3 = m2 l1 r2

Everything here is plain floats so that one control step costs microseconds; numpy is not
needed for 2x2 algebra.  Coulomb friction uses a regularised sign, fs * tanh(dq / eps), so
that a fixed-step integrator stays well behaved near zero velocity; eps = 0 gives the exact
sign function (discontinuous, as printed in eq. 2.18).
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields

State = tuple  # (q1, dq1, q2, dq2)


class ParameterError(ValueError):
    """A parameter value that makes the model meaningless (one line, names the parameter)."""


@dataclass(frozen=True)
class ArmParameters:
    """Geometric, inertial and friction parameters (SI units)."""

    m1: float = 0.12
    m2: float = 0.05
    l1: float = 0.1
    l2: float = 0.15
    r1: float = 0.0976
    r2: float = 0.09
    I1: float = 0.005
    I2: float = 0.0002
    fv1: float = 0.0
    fv2: float = 0.006
    fs1: float = 0.0
    fs2: float = 0.004
    coulomb_velocity_scale: float = 0.02  # rad/s; eps of the regularised sign

    def __post_init__(self):
        for f in fields(self):
            value = getattr(self, f.name)
            if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
                raise ParameterError(f"arm parameter {f.name} must be a finite number, got {value!r}")
        for name in ("m1", "m2", "l1", "l2", "I1", "I2"):
            if getattr(self, name) <= 0.0:
                raise ParameterError(f"arm parameter {name} must be positive, got {getattr(self, name)!r}")
        for name in ("r1", "r2", "fv1", "fv2", "fs1", "fs2", "coulomb_velocity_scale"):
            if getattr(self, name) < 0.0:
                raise ParameterError(f"arm parameter {name} must not be negative, got {getattr(self, name)!r}")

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
    c2 = math.cos(q2)
    t2 = p.theta2
    t3c = p.theta3 * c2
    return (p.theta1 + t2 + 2.0 * t3c, t2 + t3c, t2)


def coriolis_centripetal(p: ArmParameters, q2: float, dq1: float, dq2: float) -> tuple:
    """H(q, dq): the Coriolis and centripetal torques (h1, h2)."""
    t3s = p.theta3 * math.sin(q2)
    return (-t3s * (2.0 * dq1 * dq2 + dq2 * dq2), t3s * dq1 * dq1)


def smooth_sign(v: float, scale: float) -> float:
    """sgn(v) regularised as tanh(v / scale); scale 0 is the exact sign (0 at 0)."""
    if scale > 0.0:
        return math.tanh(v / scale)
    return (v > 0.0) - (v < 0.0)


def joint_friction(p: ArmParameters, dq1: float, dq2: float) -> tuple:
    """Viscous plus Coulomb friction torques Fv dq + Fs sgn(dq), per joint."""
    eps = p.coulomb_velocity_scale
    return (p.fv1 * dq1 + p.fs1 * smooth_sign(dq1, eps),
            p.fv2 * dq2 + p.fs2 * smooth_sign(dq2, eps))


def bias_torques(p: ArmParameters, x: State) -> tuple:
    """h = H(q, dq) + friction: everything in the equations of motion but M ddq and tau."""
    _, dq1, q2, dq2 = x
    h1, h2 = coriolis_centripetal(p, q2, dq1, dq2)
    f1, f2 = joint_friction(p, dq1, dq2)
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


def integrate(p: ArmParameters, x: State, tau1: float, dt: float, substeps: int) -> State:
    """Advance `substeps` RK4 steps of length dt with tau1 held (zero-order hold)."""
    for _ in range(substeps):
        x = rk4_step(p, x, tau1, dt)
    return x


def kinetic_energy(p: ArmParameters, x: State) -> float:
    """K = 1/2 dq^T M(q) dq (eq. 2.9); the whole energy, since the plane is horizontal."""
    _, dq1, q2, dq2 = x
    m11, m12, m22 = mass_matrix(p, q2)
    return 0.5 * (m11 * dq1 * dq1 + 2.0 * m12 * dq1 * dq2 + m22 * dq2 * dq2)


def saturate(value: float, limit: float) -> float:
    """Clip to [-limit, limit]; a non-positive or infinite limit means no saturation."""
    if limit > 0.0 and math.isfinite(limit):
        return max(-limit, min(limit, value))
    return value


@dataclass(frozen=True)
class DCMotor:
    """Armature-controlled geared DC motor of Table 5.2, inductance neglected (eqs. 5.5-5.6).

    Torque at the link: tau1 = n kt (V - ke n dq1) / Ra.
    """

    Ra: float = 2.4
    La: float = 0.01
    kt: float = 4e-3
    ke: float = 4e-3
    Jm: float = 0.056e-6
    Bm: float = 1.6e-6
    gear_ratio: float = 67.0
    supply_voltage: float = 12.0

    def __post_init__(self):
        for f in fields(self):
            value = getattr(self, f.name)
            if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
                raise ParameterError(f"motor parameter {f.name} must be a finite number, got {value!r}")
        for name in ("Ra", "kt", "ke", "gear_ratio", "supply_voltage"):
            if getattr(self, name) <= 0.0:
                raise ParameterError(f"motor parameter {name} must be positive, got {getattr(self, name)!r}")
        for name in ("La", "Jm", "Bm"):
            if getattr(self, name) < 0.0:
                raise ParameterError(f"motor parameter {name} must not be negative, got {getattr(self, name)!r}")

    def link_torque(self, voltage: float, dq1: float) -> float:
        n = self.gear_ratio
        return n * self.kt * (voltage - self.ke * n * dq1) / self.Ra

    def voltage_for_torque(self, tau1: float, dq1: float) -> float:
        """The armature voltage that gives tau1 at the link at speed dq1, clipped to the supply."""
        n = self.gear_ratio
        v = tau1 * self.Ra / (n * self.kt) + self.ke * n * dq1
        return max(-self.supply_voltage, min(self.supply_voltage, v))

    def as_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_mapping(cls, values: dict, prefix: str = "") -> "DCMotor":
        names = {f.name for f in fields(cls)}
        kwargs = {k[len(prefix):]: v for k, v in values.items()
                  if k.startswith(prefix) and k[len(prefix):] in names}
        return cls(**kwargs)


PROTOTYPE_MOTOR = DCMotor()
