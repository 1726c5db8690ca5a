"""The velocity estimate the board path gives the controllers, defined once.

The board driver (underact_board_driver.encoders.VelocityFilter) and the batch simulator's
Sensor (underact_core.batch) both estimate a joint's speed as a first-order low-pass of the
difference quotient of successive encoder angles:

    v_k = a v_(k-1) + (1 - a) (q_k - q_(k-1)) / dt_k,    a = exp(-2 pi fc dt_k)

fc = 0 turns the filter off (the raw difference quotient).  Works on floats and, for the
batch, on numpy arrays of N joints (a is a float: dt is the same for all of them).
"""
from __future__ import annotations

import math

from .errors import ParameterError


def check_cutoff_hz(value, name: str) -> float:
    """The filter's cutoff as a float; a ParameterError naming `name` unless a number >= 0."""
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value) or value < 0:
        raise ParameterError(f"{name} must be a number >= 0 Hz, got {value!r}")
    return float(value)


def low_pass_coefficient(cutoff_hz: float, dt: float) -> float:
    """a = exp(-2 pi fc dt); 0.0 for fc = 0 (no filtering)."""
    return math.exp(-2.0 * math.pi * cutoff_hz * dt) if cutoff_hz > 0.0 else 0.0


def filtered_velocity(previous, raw, a: float):
    """One step of the filter: a * previous + (1 - a) * raw (raw itself when a is 0)."""
    if a == 0.0:
        return raw
    return a * previous + (1.0 - a) * raw
