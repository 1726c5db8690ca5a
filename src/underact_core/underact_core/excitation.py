"""The excitation of the shoulder for identification: a seeded Fourier-series torque plus a
weak PD hold, and the object that runs it in a control loop in place of the switched
controller.

    tau(t, x) = sum_k a_k sin(k w t) + b_k cos(k w t) - kp q1 - kd dq1,  w = 2 pi / period,

clipped to +-torque_limit.  `fourier_excitation` draws the coefficients N(0, 1) / k from a seed
and scales them so the Fourier part peaks at `peak` N m (default 0.06 N m, ten harmonics of
0.2 Hz, seed 1: the excitation `identify` is tested on).  Pure math: the offline run
(underact_experiments.excitation) and the realtime control process (underact_realtime,
`bringup --excitation`) use the same one.

ExcitationController.step(stamp, x) has SwitchedController.step's shape: the sample's time is
counted from the first sample it is given, and the command is the excitation's torque of
that time and state (0 N m when the state is not finite: nothing but a finite torque is ever
written).
"""
from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass

import numpy as np

from .closed_loop import STALL_TORQUE
from .switched_controller import ControlOutput

DEFAULT_PEAK = 0.06           # N m, the Fourier part's peak
DEFAULT_HARMONICS = 10
DEFAULT_PERIOD = 5.0          # s: harmonics at 0.2 to 2 Hz
DEFAULT_SEED = 1
DEFAULT_DURATION = 20.0       # s: four periods
DEFAULT_RATE = 1000.0         # Hz


class ExcitationError(ValueError):
    """Bad options or an excitation beyond the limits; one line."""


@dataclass(frozen=True)
class FourierExcitation:
    """tau(t, x) = sum_k a_k sin(k w t) + b_k cos(k w t) - kp q1 - kd dq1, w = 2 pi / period,
    clipped to +-torque_limit."""
    period: float = DEFAULT_PERIOD
    sine: tuple = ()
    cosine: tuple = ()
    hold_kp: float = 0.02
    hold_kd: float = 0.002
    torque_limit: float = STALL_TORQUE

    def feedforward(self, t: float) -> float:
        w = 2.0 * math.pi / self.period
        return sum(a * math.sin((k + 1) * w * t) + b * math.cos((k + 1) * w * t)
                   for k, (a, b) in enumerate(zip(self.sine, self.cosine)))

    def torque(self, t: float, x) -> float:
        u = self.feedforward(t) - self.hold_kp * x[0] - self.hold_kd * x[1]
        return max(-self.torque_limit, min(self.torque_limit, u))

    def peak_feedforward(self) -> float:
        return max(abs(self.feedforward(t)) for t in np.linspace(0.0, self.period, 4001))

    def to_json(self) -> str:
        return json.dumps(asdict(self))

    @classmethod
    def from_json(cls, text: str) -> "FourierExcitation":
        """The excitation of to_json's text; ExcitationError (one line) for anything else."""
        try:
            data = json.loads(text)
            exc = cls(**{**data, "sine": tuple(float(v) for v in data["sine"]),
                         "cosine": tuple(float(v) for v in data["cosine"])})
        except (ValueError, TypeError, KeyError) as e:
            raise ExcitationError(f"not an excitation (FourierExcitation as JSON): {e}") from None
        numbers = (exc.period, exc.hold_kp, exc.hold_kd, exc.torque_limit, *exc.sine, *exc.cosine)
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in numbers):
            raise ExcitationError("an excitation's period, gains, limit and coefficients must be finite numbers")
        if exc.period <= 0.0 or exc.torque_limit <= 0.0 or len(exc.sine) != len(exc.cosine) or not exc.sine:
            raise ExcitationError("an excitation needs a positive period and torque limit and as many sine as "
                                  "cosine coefficients (at least one)")
        return exc


def fourier_excitation(peak: float = DEFAULT_PEAK, harmonics: int = DEFAULT_HARMONICS, period: float = DEFAULT_PERIOD,
                       seed: int = DEFAULT_SEED, torque_limit: float = STALL_TORQUE) -> FourierExcitation:
    """Seeded coefficients N(0, 1) / k, scaled so the feedforward's peak is `peak` N m."""
    if not (peak > 0.0 and math.isfinite(peak)) or peak > torque_limit:
        raise ExcitationError(f"--peak must be above 0 and at most the torque limit {torque_limit:g} N m, got {peak!r}")
    if not (isinstance(harmonics, int) and 1 <= harmonics <= 50):
        raise ExcitationError(f"--harmonics must be a whole number in 1..50, got {harmonics!r}")
    if not (period > 0.0 and math.isfinite(period)):
        raise ExcitationError(f"--period must be a positive number of seconds, got {period!r}")
    rng = np.random.default_rng(seed)
    k = np.arange(1, harmonics + 1)
    a, b = rng.normal(size=harmonics) / k, rng.normal(size=harmonics) / k
    raw = FourierExcitation(period, tuple(a), tuple(b), torque_limit=torque_limit)
    scale = peak / raw.peak_feedforward()
    return FourierExcitation(period, tuple(float(v) for v in a * scale), tuple(float(v) for v in b * scale),
                             torque_limit=torque_limit)


class ExcitationController:
    """The excitation as a control loop's controller (SwitchedController.step's shape).

    step(stamp, x) -> ControlOutput with command = u1 = the excitation's torque at
    (stamp - first stamp) s and x; u2 and the energies NaN, active 0 (no controller).  A
    stamp seen again is answered with the cached output.  A non-finite state gives 0 N m
    (replaced = True).  peaks: the largest |torque| commanded and |dq1|, |dq2| seen."""

    reference = (0.0, 0.0, 0.0, 0.0)     # what the loop's figures measure against: the hold's origin
    switches = 0

    def __init__(self, excitation: FourierExcitation):
        self.excitation = excitation
        self.t0 = None
        self.last = None
        self.peaks = {"torque": 0.0, "shoulder_speed": 0.0, "elbow_speed": 0.0}

    def step(self, stamp: int, x) -> ControlOutput:
        if self.last is not None and stamp == self.last.stamp:
            return self.last
        if self.t0 is None:
            self.t0 = stamp
        # the hold's clip would turn a NaN into the full limit (min(limit, nan) is limit): check first
        u = self.excitation.torque((stamp - self.t0) * 1e-9, x) if all(map(math.isfinite, x)) else math.nan
        replaced = not math.isfinite(u)
        if replaced:
            u = 0.0
        else:
            p = self.peaks
            p["torque"] = max(p["torque"], abs(u))
            p["shoulder_speed"] = max(p["shoulder_speed"], abs(x[1]))
            p["elbow_speed"] = max(p["elbow_speed"], abs(x[3]))
        self.last = ControlOutput(stamp, u, math.nan, 0, u, (math.nan, math.nan), replaced)
        return self.last
