"""Encoder counts to joint angles and velocities: unwrapping and the velocity filter.

The board's counters are 16-bit and wrap.  CounterUnwrapper turns successive raw readings
into one continuous count by taking each change modulo 2^16 as a signed number, which is
exact as long as a joint moves less than half the counter range (32768 counts: 7.6 turns
of the shoulder at 4288 counts/rev) between two readings that reach the host.

VelocityFilter is a first-order low-pass filter applied to the difference quotient of
successive angles: v_k = a v_(k-1) + (1 - a) (q_k - q_(k-1)) / dt_k, a = exp(-2 pi fc dt_k)
(underact_core.sensing, which the batch simulator's Sensor uses too), so a frame lost on
the link (dt_k = two periods) is weighted correctly.  fc = 0 turns the
filter off (raw difference).  Its delay is about 1 / (2 pi fc) for slow signals.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from underact_core.errors import ParameterError
from underact_core.sensing import check_cutoff_hz, filtered_velocity, low_pass_coefficient

COUNTER_BITS = 16
COUNTER_MODULUS = 1 << COUNTER_BITS
HALF_RANGE = COUNTER_MODULUS // 2


def signed_delta(previous: int, current: int, modulus: int = COUNTER_MODULUS) -> int:
    """current - previous on a wrapping counter, in [-modulus/2, modulus/2)."""
    d = (current - previous) % modulus
    return d - modulus if d >= modulus // 2 else d


class CounterUnwrapper:
    """Continuous count from a wrapping 16-bit counter that starts near 0."""

    def __init__(self):
        self.total = None
        self.last_raw = None

    @property
    def started(self) -> bool:
        return self.total is not None

    def start(self, raw: int) -> int:
        """First reading after the counter was zeroed: small values either side of 0."""
        self.last_raw = raw
        self.total = raw - COUNTER_MODULUS if raw >= HALF_RANGE else raw
        return self.total

    def update(self, raw: int) -> int:
        if self.total is None:
            return self.start(raw)
        self.total += signed_delta(self.last_raw, raw)
        self.last_raw = raw
        return self.total


@dataclass(frozen=True)
class EncoderGeometry:
    """Counts per revolution of one joint: ppr x quadrature factor, and its sign."""
    ppr: float
    quadrature: int = 4
    direction: int = 1

    def __post_init__(self):
        if not isinstance(self.ppr, (int, float)) or isinstance(self.ppr, bool) or not math.isfinite(self.ppr) \
                or self.ppr <= 0:
            raise ParameterError(f"encoder ppr must be a positive number, got {self.ppr!r}")
        if self.quadrature not in (1, 2, 4):
            raise ParameterError(f"encoder quadrature factor must be 1, 2 or 4, got {self.quadrature!r}")
        if self.direction not in (1, -1):
            raise ParameterError(f"encoder direction must be 1 or -1, got {self.direction!r}")

    @property
    def counts_per_revolution(self) -> float:
        return self.ppr * self.quadrature

    @property
    def radians_per_count(self) -> float:
        return 2.0 * math.pi / self.counts_per_revolution

    def angle(self, total_counts: int) -> float:
        return self.direction * total_counts * self.radians_per_count

    def counts(self, angle: float) -> int:
        """The counter value a real encoder shows at `angle` (floor: counts edges passed)."""
        return math.floor(self.direction * angle / self.radians_per_count + 1e-9)


# Thesis section 5.4: 16 ppr on the motor shaft x 67 = 1072 ppr at the gearbox output;
# 1024 ppr optical encoder on the elbow.
SHOULDER_ENCODER = EncoderGeometry(1072.0)
ELBOW_ENCODER = EncoderGeometry(1024.0)


class VelocityFilter:
    """First-order low-pass filtered difference quotient (see the module docstring)."""

    def __init__(self, cutoff_hz: float):
        self.cutoff_hz = check_cutoff_hz(cutoff_hz, "velocity filter cutoff")
        self.reset()

    def reset(self, angle: float | None = None):
        """Forget the history (after a gap in the data); the next velocity starts from 0."""
        self.last_angle = angle
        self.velocity = 0.0

    def update(self, angle: float, dt: float) -> float:
        if self.last_angle is None or dt <= 0.0:
            self.last_angle = angle
            return self.velocity
        raw = (angle - self.last_angle) / dt
        self.last_angle = angle
        self.velocity = filtered_velocity(self.velocity, raw, low_pass_coefficient(self.cutoff_hz, dt))
        return self.velocity


class JointChannel:
    """One joint: raw counter -> continuous angle and filtered velocity."""

    def __init__(self, geometry: EncoderGeometry, cutoff_hz: float):
        self.geometry = geometry
        self.unwrapper = CounterUnwrapper()
        self.filter = VelocityFilter(cutoff_hz)
        self.angle = 0.0

    def start(self, raw: int) -> float:
        """Reference the channel on a freshly zeroed counter."""
        self.angle = self.geometry.angle(self.unwrapper.start(raw))
        self.filter.reset(self.angle)
        return self.angle

    def resume(self, raw: int) -> float:
        """After a gap: continue the count across it, restart the velocity estimate."""
        self.angle = self.geometry.angle(self.unwrapper.update(raw))
        self.filter.reset(self.angle)
        return self.angle

    def update(self, raw: int, dt: float) -> tuple:
        self.angle = self.geometry.angle(self.unwrapper.update(raw))
        return self.angle, self.filter.update(self.angle, dt)
