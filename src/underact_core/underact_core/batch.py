"""N arms at once: the closed loop of `closed_loop.simulate()` on numpy arrays.

Nothing here is physics or a control law.  Each control sample runs the one definition the
scalar loop runs, on arrays of shape (N,):
  - `SwitchedController.step` (both PFL laws, their PD/PID outer loops, the switching rule:
    control_laws.py and switching.py are written on `arraymath`, so a float is an arm and an
    array is N arms),
  - `model.saturate`, the motor's sample torque,
  - `model.integrate_batch`: model.integrate's steps; the stick-slip step, whose events
    (stick, slip) differ per arm, is numba's compilation of the float code the scalar path
    runs (underact_core.jit), looped over the arms.
So every arm of a batch equals `simulate()` for that arm to the bit (test_batch.py), and a
change to the model or to a rule reaches both paths at once.

What a batch may vary per arm: the initial state, the plant's parameters (a `BatchArm`,
for robustness studies; the controllers keep their model) and the outer-loop gains
(`BatchGains`, for gains studies).  Shared by all arms: the reference, the rates, the
switching rule, the torque limit, the motor and the controllers' model.

Rather than the whole trajectory (N x samples x 4 floats), a run keeps per-arm figures as it
goes (final error, settling time, peak torque, switches); `record=True` also keeps the
sampled states, for tests and for small batches.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .closed_loop import STALL_TORQUE, Rates, check_control, steps_for
from .control_laws import OuterLoopGains
from .interfaces import sample_time_ns
from .metrics import DEFAULT_BAND
from .errors import ParameterError
from .model import ArmParameters, BatchArm, DCMotor, integrate_batch, saturate
from .sensing import check_cutoff_hz, filtered_velocity, low_pass_coefficient, rest_speed
from .switched_controller import SwitchedController
from .switching import SwitchingConfig


class BatchGains:
    """Outer-loop gains of N arms: kp, kv, ki, integral_limit as arrays of shape (N,)
    (or floats shared by all), read by PartlyStableController as OuterLoopGains is."""

    def __init__(self, kp, kv, ki=0.0, integral_limit=OuterLoopGains(0.0, 0.0).integral_limit):
        values = {"kp": kp, "kv": kv, "ki": ki, "integral_limit": integral_limit}
        for name, v in values.items():
            a = np.asarray(v, dtype=np.float64)
            if not np.all(np.isfinite(a)):
                raise ParameterError(f"gain {name} must be finite numbers")
            if np.any(a < 0.0):
                raise ParameterError(f"gain {name} must not be negative")
            setattr(self, name, a if a.ndim else float(a))

    def take(self, index) -> "BatchGains":
        """The gains of the arms `index` (shared floats stay shared)."""
        return BatchGains(*(v[index] if isinstance(v, np.ndarray) else v
                            for v in (self.kp, self.kv, self.ki, self.integral_limit)))

    @classmethod
    def of(cls, gains: list) -> "BatchGains":
        """From one OuterLoopGains per arm."""
        return cls(*(np.array([getattr(g, f) for g in gains]) for f in ("kp", "kv", "ki", "integral_limit")))


@dataclass(frozen=True)
class Sensor:
    """What the controllers see instead of the exact state (the board path, simplified).

    Angles are quantised like an incremental encoder (floor of angle / radians_per_count,
    as underact_board_driver.encoders counts edges); velocities are the difference quotient
    of successive quantised angles over the control period (0 at the first sample), through
    the board driver's first-order low-pass (underact_core.sensing) when
    velocity_cutoff_hz > 0; with delay_samples 1 the controllers at sample k get the
    measurement of sample k - 1 (the first sample's at k = 0).  radians_per_count 0 leaves
    a joint unquantised.  simulate() takes the same Sensor for one arm (floats).
    """
    radians_per_count: tuple = (0.0, 0.0)
    delay_samples: int = 0
    velocity_cutoff_hz: float = 0.0

    def __post_init__(self):
        if len(self.radians_per_count) != 2 or not all(
                isinstance(r, (int, float)) and math.isfinite(r) and r >= 0 for r in self.radians_per_count):
            raise ParameterError("sensor radians_per_count must be two numbers >= 0 (shoulder, elbow)")
        if self.delay_samples not in (0, 1):
            raise ParameterError(f"sensor delay_samples must be 0 or 1, got {self.delay_samples!r}")
        check_cutoff_hz(self.velocity_cutoff_hz, "sensor velocity_cutoff_hz")

    def quantise(self, q, joint: int):
        r = self.radians_per_count[joint]
        if r == 0.0:
            return q
        if isinstance(q, np.ndarray):
            return np.floor(q / r + 1e-9) * r
        return math.floor(q / r + 1e-9) * r

    def rest_speeds(self, control_dt: float) -> tuple:
        """The rest-speed deadband this sensing gives each joint at the control period
        (sensing.rest_speed: one count through the velocity filter), rad/s."""
        return tuple(rest_speed(r, self.velocity_cutoff_hz, control_dt) for r in self.radians_per_count)

    def reader(self, n, control_dt: float) -> "SensorReader":
        """What the controllers of N arms see, sample after sample (a fresh history); n None:
        one arm, on floats (simulate())."""
        return SensorReader(self, n, control_dt)


class SensorReader:
    """A Sensor's state over one run: reader(x) is the measurement of the exact batch state
    x (a tuple of four arrays) at the next control sample."""

    def __init__(self, sensor: Sensor, n: int, control_dt: float):
        self.sensor, self.n, self.dt = sensor, n, control_dt
        self.a = low_pass_coefficient(sensor.velocity_cutoff_hz, control_dt)
        self.previous_angles, self.speeds, self.delayed = None, None, None

    def __call__(self, x):
        s = self.sensor
        angles = (s.quantise(x[0], 0), s.quantise(x[2], 1))
        if self.previous_angles is None:
            self.speeds = (0.0, 0.0) if self.n is None else (np.zeros(self.n), np.zeros(self.n))
        else:
            self.speeds = tuple(filtered_velocity(self.speeds[j], (angles[j] - self.previous_angles[j]) / self.dt,
                                                  self.a) for j in (0, 1))
        self.previous_angles = angles
        y = (angles[0], self.speeds[0], angles[1], self.speeds[1])
        if s.delay_samples:
            y, self.delayed = (self.delayed if self.delayed is not None else y), y
        return y


@dataclass
class BatchResult:
    """Per-arm figures of a batch run (arrays of shape (N,)), and the states if recorded."""
    t_end: float
    final_state: np.ndarray          # (N, 4)
    final_error: np.ndarray          # max over both joints of |q_d - q| at the last sample, rad
    settling_time: np.ndarray        # earliest t after which both |e| stay within band; NaN: never
    peak_torque: np.ndarray          # largest |saturated command| held, N m
    switches: np.ndarray             # int
    diverged: np.ndarray             # bool: the state stopped being finite
    band: float
    states: np.ndarray | None = None  # (N, samples + 1, 4) when record=True

    def converged(self, tolerance: float) -> np.ndarray:
        return ~self.diverged & (self.final_error <= tolerance)


def _check_states(x0) -> np.ndarray:
    try:
        x0 = np.asarray(x0, dtype=np.float64)
    except (TypeError, ValueError):
        raise ParameterError("initial states must be numbers, shape (N, 4)") from None
    if x0.ndim == 1:
        x0 = x0[None, :]
    if x0.ndim != 2 or x0.shape[1] != 4 or x0.shape[0] == 0:
        raise ParameterError(f"initial states must have shape (N, 4), got {x0.shape}")
    if not np.all(np.isfinite(x0)):
        raise ParameterError("initial states must be finite")
    return x0


def simulate_batch(plant, x0, x_desired, duration: float, rates: Rates = Rates(),
                   controller_model: ArmParameters | None = None,
                   gains1=OuterLoopGains(49.0, 14.0), gains2=OuterLoopGains(225.0, 30.0),
                   switching: SwitchingConfig = SwitchingConfig(), torque_limit: float = STALL_TORQUE,
                   only_controller: int | None = None, motor: DCMotor | None = None,
                   stiction_aware: bool = True, band: float = DEFAULT_BAND, record: bool = False,
                   sensor: Sensor | None = None, control=None, rest_speed=(0.0, 0.0)) -> BatchResult:
    """simulate() for N arms at once; x0 has shape (N, 4).

    plant: one ArmParameters for all arms, or a BatchArm (one per arm); the controllers use
    controller_model (default: the plant; with a BatchArm plant it must be given).
    gains1, gains2: OuterLoopGains shared by all arms, or BatchGains.
    sensor: None gives the controllers the exact state (as simulate()); a Sensor quantises
    and delays what they see (the plant and the figures keep the exact state).
    rest_speed: the controllers' rest-speed deadband, as simulate()'s (shared by all arms).
    control: as simulate()'s, a controller object run instead of the switched controller
    (tracking.TrajectoryController: one plan and its gains for all arms); it must step arrays.
    """
    x0 = _check_states(x0)
    n = x0.shape[0]
    if isinstance(plant, BatchArm):
        if plant.n != n:
            raise ParameterError(f"the batch has {n} initial states but {plant.n} plant parameter sets")
        if controller_model is None and control is None:
            raise ParameterError("a batch of different plants needs the controllers' model (controller_model)")
    for g in (gains1, gains2):
        if isinstance(g, BatchGains):
            for name in ("kp", "kv", "ki", "integral_limit"):
                v = getattr(g, name)
                if isinstance(v, np.ndarray) and v.shape != (n,):
                    raise ParameterError(f"gain {name} has {v.shape[0]} values for {n} arms")
    if control is None:
        model = controller_model if controller_model is not None else plant
        control = SwitchedController(model, gains1, gains2, switching, rates.control_rate, x_desired,
                                     only_controller=only_controller, stiction_aware=stiction_aware,
                                     rest_speed=rest_speed)
    else:
        check_control(control, x_desired)
    xd = control.reference
    steps = steps_for(duration, rates.control_rate)
    dt_p, sub = rates.physics_dt, rates.substeps
    x = tuple(x0[:, i].copy() for i in range(4))
    peak = np.zeros(n)
    last_out = np.full(n, -1, dtype=np.int64)     # the last sample index with |e| > band
    states = np.empty((n, steps + 1, 4)) if record else None

    def note(k, x):
        out = (np.abs(x[0] - xd[0]) > band) | (np.abs(x[2] - xd[2]) > band) | ~np.isfinite(x[0] + x[2])
        last_out[out] = k
        if record:
            for i in range(4):
                states[:, k, i] = x[i]

    measured = sensor.reader(n, rates.control_dt) if sensor is not None else (lambda x: x)

    with np.errstate(all="ignore"):
        for k in range(steps):
            note(k, x)
            out = control.step(sample_time_ns(k, rates.control_rate), measured(x))
            tau = np.broadcast_to(np.asarray(saturate(out.command, torque_limit), dtype=np.float64), (n,))
            peak = np.fmax(peak, np.abs(tau))
            x = integrate_batch(plant, x, tau, dt_p, sub, motor)
        note(steps, x)
    t = np.array([sample_time_ns(k, rates.control_rate) * 1e-9 for k in range(steps + 1)])
    settle = np.where(last_out < 0, t[0], np.where(last_out >= steps, np.nan, t[np.minimum(last_out + 1, steps)]))
    final = np.maximum(np.abs(x[0] - xd[0]), np.abs(x[2] - xd[2]))
    diverged = ~np.isfinite(final)
    switches = np.broadcast_to(np.asarray(control.switches), (n,)).astype(np.int64)
    return BatchResult(t_end=float(t[-1]), final_state=np.stack(x, axis=1), final_error=np.where(diverged, np.inf, final),
                       settling_time=settle, peak_torque=peak, switches=switches, diverged=diverged, band=band,
                       states=states)


__all__ = ["BatchArm", "BatchGains", "BatchResult", "Sensor", "SensorReader", "simulate_batch"]
