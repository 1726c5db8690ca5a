"""In-process closed loop: the same computation the node graph performs in lockstep mode.

Step k: the plant's state x_k at t_k = k / control_rate is sampled; both controllers
compute their torque from x_k; the supervisor picks one from the energies of x_k; the plant
holds the saturated torque for one control period, integrating `physics_rate /
control_rate` RK4 substeps, and reaches x_{k+1}.  The plant publishes x_0 .. x_N
(N = duration * control_rate) and asks for a command for x_0 .. x_{N-1}.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from .interfaces import sample_time_ns
from .control_laws import COLLOCATED, NONCOLLOCATED, THESIS_GAINS, OuterLoopGains
from .model import ArmParameters, DCMotor, integrate, saturate
from .errors import ParameterError
from .switched_controller import SwitchedController
from .switching import SwitchingConfig

STALL_TORQUE = 1.41  # N m at the gearbox output, Table 5.2 section 5.3


@dataclass(frozen=True)
class Rates:
    control_rate: float = 100.0
    physics_rate: float = 1000.0

    def __post_init__(self):
        for name in ("control_rate", "physics_rate"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v) or v <= 0:
                raise ParameterError(f"{name} must be a positive number, got {v!r}")
        ratio = self.physics_rate / self.control_rate
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ParameterError(
                f"physics_rate {self.physics_rate:g} Hz is not an integer multiple of control_rate {self.control_rate:g} Hz")

    @property
    def substeps(self) -> int:
        return int(round(self.physics_rate / self.control_rate))

    @property
    def physics_dt(self) -> float:
        return 1.0 / self.physics_rate

    @property
    def control_dt(self) -> float:
        return 1.0 / self.control_rate


def steps_for(duration: float, control_rate: float) -> int:
    if not math.isfinite(duration) or duration <= 0:
        raise ParameterError(f"duration must be a positive number of seconds, got {duration!r}")
    return int(round(duration * control_rate))


def check_control(control, x_desired) -> None:
    """A controller object given to simulate / simulate_batch: it steps, and aims at x_desired."""
    if not callable(getattr(control, "step", None)) or not hasattr(control, "reference"):
        raise ParameterError(f"control must be a controller with step(stamp, x) and a reference, got "
                             f"{type(control).__name__}")
    try:
        xd = tuple(float(v) for v in x_desired)
    except (TypeError, ValueError):
        raise ParameterError(f"x_desired must be 4 numbers [q1, dq1, q2, dq2], got {x_desired!r}") from None
    if xd != tuple(control.reference):
        raise ParameterError(f"x_desired {list(xd)} is not the controller's reference {list(control.reference)}")


@dataclass
class Trajectory:
    t: list = field(default_factory=list)
    x: list = field(default_factory=list)          # x_0 .. x_N
    command: list = field(default_factory=list)    # supervisor output for x_0 .. x_{N-1}
    applied: list = field(default_factory=list)    # saturated torque held after x_k
    active: list = field(default_factory=list)     # controller used for x_k
    energies: list = field(default_factory=list)   # (E1, E2) of x_k
    switches: int = 0


def simulate(plant: ArmParameters, x0, x_desired, duration: float,
             rates: Rates = Rates(), controller_model: ArmParameters | None = None,
             gains1: OuterLoopGains = OuterLoopGains(*THESIS_GAINS[COLLOCATED]),
             gains2: OuterLoopGains = OuterLoopGains(*THESIS_GAINS[NONCOLLOCATED]),
             switching: SwitchingConfig = SwitchingConfig(),
             torque_limit: float = STALL_TORQUE, only_controller: int | None = None,
             motor: DCMotor | None = None, stiction_aware: bool = True, rollout=None,
             control=None, rest_speed=(0.0, 0.0), sensor=None) -> Trajectory:
    """Run the switched closed loop in one process and return the sampled trajectory.

    only_controller 1 or 2 forces that controller at every sample; None (or 0) lets the
    supervisor choose.  The control law of a sample is SwitchedController.step, the same
    object the realtime control process runs.  motor: the DC motor of Table 5.2 between the
    (saturated) command and the joint (model.integrate); None applies the command as torque.
    The named condition sets give these: simulate(..., **conditions.REALISTIC.simulate_kwargs()).
    stiction_aware: the controllers' friction compensation for a joint at rest
    (control_laws); False is sgn(0) = 0.
    rest_speed: the controllers' rest-speed deadband, rad/s, one number or (shoulder, elbow):
    a joint with |dq| <= it takes the at-rest branch (control_laws); 0, the default, is the
    exact test for this plant's exact velocities.
    sensor: a batch.Sensor (encoder quantisation, the driver's velocity filter, a delay) between
    the plant and the controllers, as simulate_batch's; None gives them the exact state.  The
    trajectory keeps the plant's exact state either way.
    rollout: a rollout.RolloutConfig puts the rollout rule over `switching` (rollout.py).
    control: a controller object with SwitchedController.step's shape (step(stamp, x) ->
    ControlOutput, `switches`, `reference`), e.g. tracking.TrajectoryController, run instead of
    the switched controller (the gains, switching, only_controller, stiction_aware, rollout
    rest_speed and controller_model arguments are then unused); its reference must be x_desired.  One
    object serves one run.  None (the default): the switched controller of those arguments.
    """
    if control is None:
        model = controller_model if controller_model is not None else plant
        control = SwitchedController(model, gains1, gains2, switching, rates.control_rate, x_desired,
                                     only_controller=only_controller, stiction_aware=stiction_aware, rollout=rollout,
                                     rest_speed=rest_speed)
    else:
        check_control(control, x_desired)
    n = steps_for(duration, rates.control_rate)
    dt_p, sub = rates.physics_dt, rates.substeps
    x = tuple(float(v) for v in x0)
    out = Trajectory()
    measured = sensor.reader(None, rates.control_dt) if sensor is not None else None
    for k in range(n):
        stamp = sample_time_ns(k, rates.control_rate)
        step = control.step(stamp, x if measured is None else measured(x))
        tau = saturate(step.command, torque_limit)
        if motor is not None:   # the torque the motor gives at the sample (back-EMF, supply)
            tau_sample = motor.link_torque(motor.voltage_for_torque(tau, x[1]), x[1])
        else:
            tau_sample = tau
        out.t.append(stamp * 1e-9)
        out.x.append(x)
        out.command.append(step.command)
        out.applied.append(tau_sample)
        out.active.append(step.active)
        out.energies.append(step.energies)
        x = integrate(plant, x, tau, dt_p, sub, motor)
    out.t.append(sample_time_ns(n, rates.control_rate) * 1e-9)
    out.x.append(x)
    out.switches = control.switches
    return out
