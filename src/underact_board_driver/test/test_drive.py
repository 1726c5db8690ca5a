"""Torque to duty through DCMotor, saturation, refusal of non-finite commands, the watchdog."""
import math

import pytest

from underact_board_driver.drive import (CommandError, CommandWatchdog, duty_for_torque, torque_for_duty,
                                         voltage_for_duty)
from underact_board_driver.protocol import DUTY_FULL_SCALE
from underact_core.model import PROTOTYPE_MOTOR, DCMotor

pytestmark = pytest.mark.unit

M = PROTOTYPE_MOTOR
LSB_TORQUE = M.gear_ratio * M.kt / M.Ra * M.supply_voltage / DUTY_FULL_SCALE


@pytest.mark.parametrize("torque", [-1.0, -0.3, -0.01, 0.0, 0.02, 0.5, 1.2])
@pytest.mark.parametrize("speed", [-20.0, 0.0, 3.0, 15.0])
def test_duty_gives_the_commanded_torque_within_one_step(torque, speed):
    v = M.voltage_for_torque(torque, speed)
    duty = duty_for_torque(M, torque, speed)
    assert voltage_for_duty(M, duty) == pytest.approx(v, abs=M.supply_voltage / DUTY_FULL_SCALE / 2 + 1e-12)
    if abs(v) < M.supply_voltage:
        assert torque_for_duty(M, duty, speed) == pytest.approx(torque, abs=LSB_TORQUE / 2 + 1e-12)


def test_duty_saturates_at_the_supply():
    assert duty_for_torque(M, 100.0, 0.0) == DUTY_FULL_SCALE
    assert duty_for_torque(M, -100.0, 0.0) == -DUTY_FULL_SCALE
    # at speed the back-EMF eats into the available torque
    assert torque_for_duty(M, DUTY_FULL_SCALE, 20.0) < torque_for_duty(M, DUTY_FULL_SCALE, 0.0)
    low = DCMotor(supply_voltage=6.0)
    assert voltage_for_duty(low, duty_for_torque(low, 100.0, 0.0)) == pytest.approx(6.0)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, "1.0", None])
def test_non_finite_commands_never_become_a_duty(bad):
    with pytest.raises(CommandError):
        duty_for_torque(M, bad, 0.0)


def test_watchdog_trips_once_at_the_deadline():
    w = CommandWatchdog(0.05)
    assert w.tripped and w.deadline() is None
    w.feed(1.0)
    assert w.deadline() == pytest.approx(1.05)
    assert not w.check(1.0499)
    assert w.check(1.05)
    assert not w.check(1.2)
    assert w.trips == 1 and w.tripped
    w.feed(2.0)
    assert not w.tripped and w.check(2.06) and w.trips == 2
