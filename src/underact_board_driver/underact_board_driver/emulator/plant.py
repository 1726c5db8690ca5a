"""The prototype arm and its motor as the emulated board drives them."""
from __future__ import annotations

import math

from underact_core.model import PROTOTYPE_ARM, PROTOTYPE_MOTOR, integrate

from ..protocol import DUTY_FULL_SCALE


class ArmPlant:
    """The prototype arm and its motor (PROTOTYPE_ARM driven by PROTOTYPE_MOTOR: motor voltage ->
    link torque by DCMotor.link_torque), integrated with underact_core.model.integrate from one
    event to the next."""

    def __init__(self, physics_rate: float, x0=(0.0, 0.0, 0.0, 0.0), t0: float = 0.0,
                 arm=PROTOTYPE_ARM, motor=PROTOTYPE_MOTOR):
        self.arm = arm
        self.motor = motor
        self.max_step = 1.0 / physics_rate
        self.x = tuple(float(v) for v in x0)
        self.t = t0
        self.voltage = 0.0
        self.driven = False        # bridge enabled: voltage applied; else the motor coasts

    def torque(self, x) -> float:
        return self.motor.link_torque(self.voltage, x[1]) if self.driven else 0.0

    def advance(self, t: float):
        """Integrate from self.t to t with the present voltage (back-EMF updated per step)."""
        span = t - self.t
        if span <= 0.0:
            return
        n = max(1, math.ceil(span / self.max_step - 1e-9))
        h = span / n
        x = self.x
        for _ in range(n):
            x = integrate(self.arm, x, self.torque(x), h, 1)
        self.x = x
        self.t = t

    def set_drive(self, duty: int, driven: bool):
        self.voltage = duty * self.motor.supply_voltage / DUTY_FULL_SCALE
        self.driven = driven
