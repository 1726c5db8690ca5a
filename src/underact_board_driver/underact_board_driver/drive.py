"""Torque commands to PWM duty, and the command watchdog (no ROS, no serial port).

The motor equations live in underact_core.model.DCMotor (eqs. 5.5-5.6, Table 5.2):
voltage_for_torque gives the armature voltage for a link torque at the present shoulder
speed, clipped to the supply; here that voltage becomes a duty in units of 1/2047 of the
supply (protocol.DUTY_FULL_SCALE), and a duty back into voltage and link torque.
"""
from __future__ import annotations

import math

from underact_core.model import DCMotor

from .protocol import DUTY_FULL_SCALE


class CommandError(ValueError):
    """A command that must not reach the board (not a finite number)."""


def duty_for_voltage(motor: DCMotor, voltage: float) -> int:
    if not math.isfinite(voltage):
        raise CommandError(f"voltage {voltage!r} is not finite")
    duty = round(voltage / motor.supply_voltage * DUTY_FULL_SCALE)
    return max(-DUTY_FULL_SCALE, min(DUTY_FULL_SCALE, duty))


def duty_for_torque(motor: DCMotor, torque: float, shoulder_speed: float) -> int:
    """The duty that gives `torque` (N m at the link) at `shoulder_speed` (rad/s), saturated."""
    if not (isinstance(torque, (int, float)) and math.isfinite(torque)):
        raise CommandError(f"torque command {torque!r} is not a finite number")
    if not math.isfinite(shoulder_speed):
        raise CommandError(f"shoulder speed {shoulder_speed!r} is not finite")
    return duty_for_voltage(motor, motor.voltage_for_torque(float(torque), shoulder_speed))


def voltage_for_duty(motor: DCMotor, duty: int) -> float:
    return duty * motor.supply_voltage / DUTY_FULL_SCALE


def torque_for_duty(motor: DCMotor, duty: int, shoulder_speed: float) -> float:
    """Link torque the motor gives at `duty` and `shoulder_speed` (bridge enabled)."""
    return motor.link_torque(voltage_for_duty(motor, duty), shoulder_speed)


class CommandWatchdog:
    """A command is fresh for `timeout` seconds after it was fed; `trips` counts expiries."""

    def __init__(self, timeout: float):
        if not math.isfinite(timeout) or timeout <= 0:
            raise ValueError(f"watchdog timeout must be a positive number of seconds, got {timeout!r}")
        self.timeout = float(timeout)
        self.last_feed = None
        self.tripped = True      # nothing to apply until the first command
        self.trips = 0

    def feed(self, now: float):
        self.last_feed = now
        self.tripped = False

    def deadline(self) -> float | None:
        """When the current command goes stale, or None if it already has (or none came)."""
        return None if self.tripped or self.last_feed is None else self.last_feed + self.timeout

    def check(self, now: float) -> bool:
        """True exactly once, at the first check at or after the deadline."""
        d = self.deadline()
        if d is not None and now >= d:
            self.tripped = True
            self.trips += 1
            return True
        return False
