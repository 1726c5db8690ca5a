"""The hardware interface of the control loop, after ros2_control's SystemInterface, and
the simulated arm behind it.

A `Hardware` has a life cycle and a per-sample pair of calls:

    configure()   check the set-up, open what must be opened (nothing moves)
    activate()    start producing samples; the first read() returns sample 0
    read()        the newest state sample (stamp ns, x, effort applied over the last period)
    write(u)      the torque (N m) computed from the sample read() gave
    deactivate()  motor off; after it nothing drives the arm

Two implementations: `SimulatedHardware` here (the plant of model.py, RK4, saturation,
the plant node's semantics), and `underact_board_driver.hardware.BoardHardware` (the
serial board).  The plant node (`plant_simulator`) and the realtime control process
(`underact_realtime`) are thin around them.

SimulatedHardware keeps virtual time: sample k is stamped round(k * 1e9 / control_rate)
ns.  write(u) holds the saturated torque for one control period (physics_rate /
control_rate RK4 substeps) and reaches sample k+1: the lockstep semantics, which a
realtime loop also gets when it keeps its deadlines.  For a plant on the wall clock,
set_command() / physics_step() / end_period() split the same period into its RK4 steps,
each with the command held at that moment.  `hold(periods)` advances whole periods with
the held torque, for a loop that missed its deadlines.

command_timeout (s, None = off) is the board driver's rule on the simulated arm: a period
that starts command_timeout or more after the last command applies duty 0 (with the motor
in the loop the armature shorted: braking, as the board does; without it no torque) until
a command comes, and on_timeout(text) says so once per spell.  A realtime loop that misses
its deadlines (hold) then fails as a real one would, instead of spinning the arm on its
last torque.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from .closed_loop import STALL_TORQUE, Rates
from .interfaces import sample_time_ns
from .model import ArmParameters, integrate, integrate_drive, motor_drive, saturate
from .errors import ParameterError


@dataclass(frozen=True)
class Sample:
    stamp: int        # ns
    x: tuple          # (q1, dq1, q2, dq2)
    effort: float     # shoulder torque applied over the period that ended at this sample


class HardwareError(RuntimeError):
    """The hardware cannot go on (a diverged plant, a lost board); the text says why."""


class Hardware:
    """Interface; see the module docstring for the contract."""
    name = "hardware"
    rate = 0.0                # samples per second

    def configure(self):
        pass

    def activate(self):
        pass

    def read(self) -> Sample:
        raise NotImplementedError

    def write(self, torque: float):
        raise NotImplementedError

    def deactivate(self):
        pass


class SimulatedHardware(Hardware):
    name = "plant_simulator"

    def __init__(self, arm: ArmParameters, control_rate: float = 100.0, physics_rate: float = 1000.0,
                 initial_state=(0.0, 0.0, 0.0, 0.0), torque_limit: float = STALL_TORQUE, motor=None,
                 command_timeout: float | None = None):
        self.rates = Rates(control_rate, physics_rate)     # ParameterError naming a bad rate
        self.rate = self.rates.control_rate
        x = tuple(float(v) for v in initial_state)
        if len(x) != 4 or not all(math.isfinite(v) for v in x):
            raise ParameterError(f"initial_state must be 4 finite numbers, got {list(initial_state)}")
        if isinstance(torque_limit, bool) or not isinstance(torque_limit, (int, float)) or math.isnan(torque_limit):
            raise ParameterError(f"torque_limit must be a number, got {torque_limit!r}")
        self.arm = arm
        self.motor = motor        # model.DCMotor between the command and the joint, or None
        self.x = x
        self.torque_limit = float(torque_limit)
        self.k = 0
        self.applied = 0.0        # torque held over the period that ended at sample k
        self.held = 0.0           # the saturated torque now held
        self.last_valid = 0.0     # last finite command
        self.rejected = 0         # non-finite commands
        self.active = False
        if command_timeout is not None and (isinstance(command_timeout, bool) or not isinstance(
                command_timeout, (int, float)) or not math.isfinite(command_timeout) or command_timeout <= 0):
            raise ParameterError(f"command_timeout must be a positive number of seconds, got {command_timeout!r}")
        # periods after the last command from which duty 0 applies
        self.timeout_periods = None if command_timeout is None else \
            max(1, math.ceil(command_timeout * self.rate - 1e-9))
        self.command_timeout = command_timeout
        self.periods_without_command = 0
        self.timed_out = False
        self.command_timeouts = 0   # spells of duty 0 for want of a command
        self.on_timeout = None      # callback(text) at the start of each
        self._period_sum = 0.0
        self._steps_in_period = 0

    def activate(self):
        self.active = True

    def deactivate(self):
        self.held = 0.0           # motor off
        self.active = False

    def sample(self) -> Sample:
        return Sample(sample_time_ns(self.k, self.rate), self.x, self.applied)

    def read(self) -> Sample:
        return self.sample()

    # --------------------------------------------------------------- commands
    def set_command(self, torque) -> bool:
        """Hold this command from now on (saturated); a non-finite one is rejected (False)
        and the last finite command stays held."""
        try:
            value = float(torque)
        except (TypeError, ValueError):
            value = math.nan
        accepted = math.isfinite(value)
        if accepted:
            self.last_valid = value
        else:
            self.rejected += 1
        self.held = saturate(self.last_valid, self.torque_limit)
        self.periods_without_command = 0
        self.timed_out = False
        return accepted

    def write(self, torque: float) -> bool:
        """Lockstep: hold the command for one control period; the state is then sample k+1."""
        accepted = self.set_command(torque)
        self.hold(1)
        return accepted

    # --------------------------------------------------------------- time
    def hold(self, periods: int):
        """Advance whole control periods with the held torque."""
        r = self.rates
        for _ in range(periods):
            if self.timeout_periods is not None and not self.timed_out \
                    and self.periods_without_command >= self.timeout_periods:
                self.timed_out = True
                self.command_timeouts += 1
                if self.on_timeout is not None:
                    self.on_timeout(f"no command for {self.command_timeout:g} s (the loop missed its periods): "
                                    f"duty 0 at sample {self.k}, as the board's driver would")
            self.periods_without_command += 1
            applied = self._effort()
            self.x = self._integrate(r.substeps)
            self.applied = applied
            self.k += 1
            self._check()

    def physics_step(self):
        """One RK4 step of the period, with the torque held now (wall-clock plants)."""
        self.x = self._integrate(1)
        self._period_sum += self.held
        self._steps_in_period += 1

    def end_period(self):
        """After physics_rate / control_rate steps: sample k+1, effort = the mean torque."""
        n = self._steps_in_period
        self.applied = self._period_sum / n if n else self.held
        self._period_sum, self._steps_in_period = 0.0, 0
        self.k += 1
        self._check()

    def _integrate(self, steps: int) -> tuple:
        try:
            if self.timed_out:
                drive = motor_drive(self.motor, 0.0) if self.motor is not None else (0.0, 0.0)
                return integrate_drive(self.arm, self.x, drive, self.rates.physics_dt, steps)
            return integrate(self.arm, self.x, self.held, self.rates.physics_dt, steps, self.motor)
        except (ValueError, OverflowError):     # math domain errors once the state is enormous
            raise HardwareError(f"state diverged at sample {self.k + 1}: {list(self.x)}") from None

    def _effort(self) -> float:
        """The torque at the joint at this sample: the held command, or with a motor in the
        loop the torque it gives at the present speed (what simulate() records)."""
        if self.timed_out:
            return 0.0 if self.motor is None else self.motor.link_torque(0.0, self.x[1])
        if self.motor is None:
            return self.held
        return self.motor.link_torque(self.motor.voltage_for_torque(self.held, self.x[1]), self.x[1])

    def _check(self):
        if not all(math.isfinite(v) for v in self.x):
            raise HardwareError(f"state diverged at sample {self.k}: {list(self.x)}")
