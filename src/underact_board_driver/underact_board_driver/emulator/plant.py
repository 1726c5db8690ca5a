"""The prototype arm and its motor as the emulated board drives them."""
from __future__ import annotations

import math

from underact_core.model import PROTOTYPE_ARM, PROTOTYPE_MOTOR, integrate_drive, motor_drive

from ..protocol import DUTY_FULL_SCALE

COASTING = (0.0, 0.0)     # bridge disabled: no torque from the motor


class ArmPlant:
    """The prototype arm and its motor (PROTOTYPE_ARM driven by PROTOTYPE_MOTOR: the armature
    voltage of the applied duty, held, gives the link torque n kt (V - ke n dq1) / Ra,
    back-EMF acting inside each step), integrated with underact_core.model.integrate_drive
    from one event to the next in steps of at most 1 / physics_rate.

    reversed_leads: the motor's leads swapped (a wiring fault, board_emulator --reverse-motor):
    the armature sees minus the voltage the duty asks, so the torque's sign is reversed while
    back-EMF still opposes the motion."""

    def __init__(self, physics_rate: float, x0=(0.0, 0.0, 0.0, 0.0), t0: float = 0.0,
                 arm=PROTOTYPE_ARM, motor=PROTOTYPE_MOTOR, reversed_leads: bool = False):
        self.arm = arm
        self.motor = motor
        self.reversed_leads = reversed_leads
        self.max_step = 1.0 / physics_rate
        self.x = tuple(float(v) for v in x0)
        self.t = t0
        self.drive = COASTING      # (a, b): the shoulder torque a - b dq1 (bridge disabled: coasting)

    def advance(self, t: float):
        """Integrate from self.t to t with the present voltage."""
        span = t - self.t
        if span <= 0.0:
            return
        n = max(1, math.ceil(span / self.max_step - 1e-9))
        self.x = integrate_drive(self.arm, self.x, self.drive, span / n, n)
        self.t = t

    def set_drive(self, duty: int, driven: bool):
        """The applied duty on an enabled bridge (driven), or a disabled bridge: the motor coasts."""
        voltage = duty * self.motor.supply_voltage / DUTY_FULL_SCALE
        if self.reversed_leads:
            voltage = -voltage
        self.drive = motor_drive(self.motor, voltage) if driven else COASTING
