"""SimulatedHardware: the plant behind the Hardware interface."""
import math

import pytest

from underact_core.closed_loop import Rates, simulate
from underact_core.hardware import HardwareError, SimulatedHardware
from underact_core.model import SIMULATION_ARM, integrate
from underact_core.errors import ParameterError
from underact_core.switched_controller import SwitchedController

pytestmark = pytest.mark.unit


def test_read_write_loop_reproduces_simulate_exactly():
    hw = SimulatedHardware(SIMULATION_ARM, 100.0, 1000.0, (2.0, 0.0, 2.0, 0.0))
    control = SwitchedController(SIMULATION_ARM, control_rate=100.0)
    hw.configure()
    hw.activate()
    states = []
    for _ in range(200):
        s = hw.read()
        states.append(s.x)
        hw.write(control.step(s.stamp, s.x).command)
    states.append(hw.read().x)
    expected = simulate(SIMULATION_ARM, (2.0, 0.0, 2.0, 0.0), (0, 0, 0, 0), 2.0, Rates(100.0, 1000.0))
    assert states == expected.x
    assert hw.read().stamp == 2_000_000_000


def test_physics_steps_of_a_period_equal_one_held_period_and_effort_is_the_mean():
    a = SimulatedHardware(SIMULATION_ARM, 100.0, 1000.0, (0.3, 0.0, -0.2, 0.0))
    b = SimulatedHardware(SIMULATION_ARM, 100.0, 1000.0, (0.3, 0.0, -0.2, 0.0))
    a.write(0.5)
    b.set_command(0.5)
    for j in range(10):
        if j == 5:
            b.set_command(-0.5)
        b.physics_step()
    b.end_period()
    assert b.k == a.k == 1
    assert b.applied == pytest.approx(0.0) and a.applied == 0.5
    c = integrate(SIMULATION_ARM, integrate(SIMULATION_ARM, (0.3, 0.0, -0.2, 0.0), 0.5, 1e-3, 5), -0.5, 1e-3, 5)
    assert b.x == c


def test_saturation_rejection_and_motor_off():
    hw = SimulatedHardware(SIMULATION_ARM, torque_limit=1.41)
    assert hw.set_command(5.0) and hw.held == 1.41
    assert not hw.set_command(math.nan) and hw.held == 1.41 and hw.rejected == 1
    hw.deactivate()
    assert hw.held == 0.0


def test_divergence_is_a_hardware_error_and_bad_setup_a_parameter_error():
    hw = SimulatedHardware(SIMULATION_ARM, 100.0, 1000.0, (0.0, 1e200, 0.5, 1e200))
    with pytest.raises(HardwareError, match="diverged at sample 1"):
        hw.write(0.0)
    with pytest.raises(ParameterError, match="physics_rate"):
        SimulatedHardware(SIMULATION_ARM, 300.0, 1000.0)
    with pytest.raises(ParameterError, match="initial_state"):
        SimulatedHardware(SIMULATION_ARM, initial_state=(1.0, 2.0))


def test_a_loop_that_misses_its_periods_gets_duty_0_after_the_command_timeout():
    from underact_core.model import PROTOTYPE_ARM, DCMotor
    said = []
    hw = SimulatedHardware(PROTOTYPE_ARM, 1000.0, 1000.0, motor=DCMotor(), torque_limit=1.0, command_timeout=0.05)
    hw.on_timeout = said.append
    hw.write(0.5)                      # one command, then the loop starves
    hw.hold(49)
    assert not hw.timed_out and hw.applied > 0.3          # held until the timeout
    speed = hw.x[1]
    hw.hold(1)
    assert hw.timed_out and hw.command_timeouts == 1 and len(said) == 1 and "duty 0" in said[0]
    hw.hold(500)
    assert abs(hw.x[1]) < 0.05 * abs(speed)             # braked, not spinning on its last torque
    assert hw.applied <= 0.0
    hw.write(0.2)                      # a command again: driven again
    assert not hw.timed_out and hw.applied > 0.0


def test_without_a_command_timeout_the_plant_holds_the_torque():
    from underact_core.model import PROTOTYPE_ARM
    hw = SimulatedHardware(PROTOTYPE_ARM, 1000.0, 1000.0, torque_limit=1.0)
    hw.write(0.1)
    hw.hold(500)
    assert not hw.timed_out and hw.applied == 0.1
