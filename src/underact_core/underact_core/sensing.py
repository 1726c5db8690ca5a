"""The velocity estimate the board path gives the controllers, defined once.

The board driver (underact_board_driver.encoders.VelocityFilter) and the batch simulator's
Sensor (underact_core.batch) both estimate a joint's speed as a first-order low-pass of the
difference quotient of successive encoder angles:

    v_k = a v_(k-1) + (1 - a) (q_k - q_(k-1)) / dt_k,    a = exp(-2 pi fc dt_k)

fc = 0 turns the filter off (the raw difference quotient).  Works on floats and, for the
batch, on numpy arrays of N joints (a is a float: dt is the same for all of them).

The same estimate fixes the controllers' rest-speed deadband (`rest_speed`): the smallest
reading a joint can give that is not yet evidence of motion.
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


def rest_speed(radians_per_count: float, cutoff_hz: float, dt: float) -> float:
    """The rest-speed deadband of one joint (rad/s): the filter's response to a single count,
    (1 - a) rpc / dt, a = exp(-2 pi fc dt) (fc = 0: rpc / dt, the raw quotient's step).

    Why this value.  A joint at rest gives no new counts, and its estimate only decays from
    what it last read: it never grows.  A joint that sits on a count edge (or creeps, or is
    nudged by the coupling) flips one count, and from rest that single count reads exactly
    (1 - a) rpc / dt, then decays by a per sample.  So any |v| at or below this value is
    what a joint with at most one count of motion reads: the estimate cannot tell it from
    a joint at rest.  A reading above it needs a second count inside the filter's memory,
    real motion.  The alternative, one count per filter time constant (rpc 2 pi fc), is the
    limit of this value as dt -> 0 and larger at every finite rate; it would class as at
    rest a joint whose estimate already shows more than one count.

    The deadband is a function of the sensing alone, at the rate the estimate is formed
    (the board driver filters at its stream rate, which the bringup makes the loop's control
    rate).  radians_per_count 0 (an exact angle) gives 0: exact velocities need no deadband.
    """
    for name, value in (("radians_per_count", radians_per_count), ("cutoff_hz", cutoff_hz)):
        if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value) or value < 0:
            raise ParameterError(f"rest speed: {name} must be a number >= 0, got {value!r}")
    if not isinstance(dt, (int, float)) or isinstance(dt, bool) or not math.isfinite(dt) or dt <= 0:
        raise ParameterError(f"rest speed: the sample period dt must be a positive number of seconds, got {dt!r}")
    return (1.0 - low_pass_coefficient(cutoff_hz, dt)) * radians_per_count / dt


def check_rest_speeds(value, name: str = "rest_speed") -> tuple:
    """A controller's rest speeds as (shoulder, elbow) floats, rad/s: one number >= 0 for both
    joints or two; a one-line ParameterError naming `name` otherwise."""
    def ok(v):
        return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v >= 0.0
    if ok(value):
        return (float(value), float(value))
    try:
        pair = tuple(value)
    except TypeError:
        pair = None
    if pair is None or len(pair) != 2 or not all(ok(v) for v in pair):
        shown = list(pair) if pair is not None else value
        raise ParameterError(f"{name} must be a number >= 0 rad/s or two of them (shoulder, elbow), got {shown!r}")
    return (float(pair[0]), float(pair[1]))
