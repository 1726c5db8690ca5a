"""One switched controller: both partly stable controllers, their outer loops, the
supervisor's switching rule and the pairing of outputs with states, as one pure object.

This is the one code path every form of the loop runs:
  - `closed_loop.simulate()` calls `SwitchedController.step` once per control sample;
  - the separate-process graph runs the same pieces split over nodes: each controller node
    holds one `PartlyStableController`, the supervisor node a `Supervisor` and a
    `CommandPairing` (below), which pairs outputs and decisions by the state's stamp because
    they arrive as separate messages;
  - the realtime control process (underact_realtime) holds one `SwitchedController` and
    calls `step` between the hardware's read and write.

One sample, in this order (the order matters for bit-identical results): controller 1's
torque, controller 2's torque (each steps its PID integral once), the supervisor's choice
from the energies of the same state, the chosen torque.  A stamp seen again (a re-sent
sample) is answered with the cached output, without stepping an integral or deciding twice.
A non-finite chosen output is replaced by the last finite command (`replaced` says so).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from . import arraymath as am
from .control_laws import COLLOCATED, NONCOLLOCATED, OuterLoopGains, PartlyStableController
from .model import ArmParameters
from .errors import ParameterError
from .switching import Supervisor, SwitchingConfig

MAX_PENDING = 1000


@dataclass(frozen=True)
class ControlOutput:
    """What one sample gives: both outputs, the decision and the command to write."""
    stamp: int                 # ns, the state's stamp
    u1: float                  # controller 1 (collocated) output, N m
    u2: float                  # controller 2 (non-collocated) output, N m
    active: int                # 1 or 2
    command: float             # the chosen output (or the last finite one, see replaced)
    energies: tuple            # (E1, E2) of the state; NaN when a controller is forced
    replaced: bool = False     # the chosen output was not finite


class SwitchedController:
    """The whole control law of one sample.  Not thread safe: one caller (the loop)."""

    def __init__(self, model: ArmParameters, gains1: OuterLoopGains = OuterLoopGains(49.0, 14.0),
                 gains2: OuterLoopGains = OuterLoopGains(225.0, 30.0),
                 switching: SwitchingConfig = SwitchingConfig(), control_rate: float = 100.0,
                 x_desired=(0.0, 0.0, 0.0, 0.0), only_controller: int | None = None,
                 model2: ArmParameters | None = None, stiction_aware: bool = True, rollout=None,
                 rest_speed=(0.0, 0.0), rest_speed2=None):
        """rest_speed: the controllers' rest-speed deadband (control_laws), one number or
        (shoulder, elbow) rad/s; rest_speed2, like model2, gives controller 2 its own (None:
        the same)."""
        if only_controller not in (None, 0, COLLOCATED, NONCOLLOCATED) or isinstance(only_controller, (bool, str)):
            raise ParameterError(
                f"only_controller must be 1 (collocated), 2 (non-collocated) or None, got {only_controller!r}")
        if isinstance(control_rate, bool) or not isinstance(control_rate, (int, float)) \
                or not math.isfinite(control_rate) or control_rate <= 0:
            raise ParameterError(f"control_rate must be a positive number, got {control_rate!r}")
        self.controllers = {
            COLLOCATED: PartlyStableController(COLLOCATED, model, gains1, stiction_aware, rest_speed),
            NONCOLLOCATED: PartlyStableController(NONCOLLOCATED, model2 if model2 is not None else model, gains2,
                                                  stiction_aware, rest_speed if rest_speed2 is None else rest_speed2),
        }
        if rollout is None:
            self.supervisor = Supervisor(switching)
        else:   # the rollout rule (rollout.py) looks ahead with copies of these controllers
            from .rollout import RolloutSupervisor
            self.supervisor = RolloutSupervisor(self.controllers, switching, rollout)
        self.dt = 1.0 / control_rate
        self.only_controller = only_controller or None
        self.reference = self._state(x_desired, "desired_state")
        self.last_valid = 0.0
        self.last = None           # the ControlOutput of the newest stamp

    @staticmethod
    def _state(values, name) -> tuple:
        try:
            x = tuple(float(v) for v in values)
        except (TypeError, ValueError):
            raise ParameterError(f"{name} must be 4 numbers [q1, dq1, q2, dq2], got {values!r}")
        if len(x) != 4 or not all(math.isfinite(v) for v in x):
            raise ParameterError(f"{name} must be 4 finite numbers [q1, dq1, q2, dq2], got {list(x)}")
        return x

    # ------------------------------------------------------------ changes (between samples)
    def set_reference(self, x_desired):
        self.reference = self._state(x_desired, "desired_state")

    def set_gains(self, which: int, gains: OuterLoopGains):
        """New outer-loop gains for one controller; its integral state is kept."""
        self.controllers[which].gains = gains

    def set_switching(self, config: SwitchingConfig):
        self.supervisor.config = config

    @property
    def switches(self) -> int:
        return self.supervisor.switches

    # ------------------------------------------------------------ one sample
    def step(self, stamp: int, x) -> ControlOutput:
        """The output for the state x sampled at `stamp` (ns)."""
        if self.last is not None and stamp == self.last.stamp:
            return self.last
        xd = self.reference
        u1 = self.controllers[COLLOCATED].torque(x, xd, self.dt)
        u2 = self.controllers[NONCOLLOCATED].torque(x, xd, self.dt)
        active = self.only_controller or self.supervisor.select(stamp * 1e-9, x, xd)
        if isinstance(u1, am.ndarray) or isinstance(active, am.ndarray):   # N arms: the same, per arm
            u = am.select(active == COLLOCATED, u1, u2)
            replaced = ~am.isfinite(u)
            u = am.select(replaced, self.last_valid, u)
        else:
            u = u1 if active == COLLOCATED else u2
            replaced = not math.isfinite(u)
            if replaced:
                u = self.last_valid
        self.last_valid = u
        self.last = ControlOutput(stamp, u1, u2, active, u,
                                  self.supervisor.energies if not self.only_controller else (math.nan, math.nan),
                                  replaced)
        return self.last


class CommandPairing:
    """The graph's form of the pairing: decisions and controller outputs arrive as separate
    messages and are paired by the state's stamp; pure, so it is tested without ROS."""

    def __init__(self):
        self.decisions = {}   # stamp -> active controller
        self.outputs = {}     # (controller, stamp) -> torque
        self.answered = set()
        self.newest_answered = None

    def add_decision(self, stamp, active):
        """Returns the torque to send now, or None."""
        if stamp in self.answered or stamp in self.decisions:
            return None
        self.decisions[stamp] = active
        return self._try(stamp)

    def add_output(self, which, stamp, torque):
        if stamp in self.answered:
            return None
        self.outputs[(which, stamp)] = torque
        if len(self.outputs) > 2 * MAX_PENDING:
            for key in sorted(self.outputs, key=lambda k: k[1])[:MAX_PENDING]:
                del self.outputs[key]
        return self._try(stamp) if stamp in self.decisions else None

    def _try(self, stamp):
        key = (self.decisions[stamp], stamp)
        if key not in self.outputs:
            return None
        torque = self.outputs[key]
        self.answered.add(stamp)
        self.newest_answered = stamp if self.newest_answered is None else max(stamp, self.newest_answered)
        cutoff = self.newest_answered
        self.decisions = {s: a for s, a in self.decisions.items() if s > cutoff}
        self.outputs = {k: v for k, v in self.outputs.items() if k[1] > cutoff}
        if len(self.answered) > MAX_PENDING:
            self.answered = {s for s in self.answered if s >= cutoff}
        return torque
