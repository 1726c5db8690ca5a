"""A rollout supervisor: a switching rule that looks ahead on the controllers' model.

A base rule (`Supervisor`, the improved rule by default) decides at every sample.  Every
`period` seconds, while the arm is outside the settling band and the base rule is not in its
terminal phase, the supervisor simulates two futures on the controllers' own model, each over
`horizon` seconds:

  (a) the base rule from now on;
  (b) the other controller than the base rule's choice for one period, then the base rule.

It applies (b) for that one period when (b) settles inside the horizon (both joints within
`band` for the last `hold` seconds of it) and (a) does not, or when both settle and (b) costs
less by `margin`.  Otherwise the base rule's choice stands.  The cost of a future is the time
of its last exit from the band, plus `switch_cost` per switch, plus `error_weight` times the
integral of |e1| + |e2|, plus `terminal_weight` times |e1| + |e2| at the horizon's end.

This is one step of policy improvement over the base rule (a rollout policy, in Bertsekas's
sense): it departs from the base rule only where its own model says the departure settles
the arm sooner.  Between two looks the base rule runs as it is, sample by sample, so a look
that finds nothing better leaves the base rule's behaviour exactly as it was.

Costs: each look integrates 2 x horizon / step steps of the model (3000 with the defaults),
so the rule is for the in-process loop (`closed_loop.simulate(..., rollout=RolloutConfig())`)
and studies; the nodes do not offer it (docs/friction.md section 6 gives its cost per look).
The rollouts use the torque limit `torque_limit` and no motor model, and each of their steps
computes only the acting controller's torque: a PID integral in a look steps only while its
controller acts (in the loop both step every sample).
"""
from __future__ import annotations

import copy
import math
from dataclasses import dataclass

from .control_laws import COLLOCATED, NONCOLLOCATED
from .errors import ParameterError
from .model import integrate, saturate
from .switching import IMPROVED_SWITCHING, Supervisor, SwitchingConfig


@dataclass(frozen=True)
class RolloutConfig:
    period: float = 0.02          # s between two looks (and the length of an override)
    horizon: float = 3.0          # s simulated by each look
    step: float = 0.002           # s, the model's integration step in a look
    torque_limit: float = 1.41    # N m, the command limit the looks apply (the stall torque)
    band: float = 0.05            # rad, the settling band
    hold: float = 0.5             # s a future must stay in the band to count as settled
    switch_cost: float = 0.1      # s per switch (docs/friction.md section 6: other values lost x1 or x_d2)
    error_weight: float = 0.1     # weight of the integral of |e1| + |e2| (rad s)
    terminal_weight: float = 10.0  # weight of |e1| + |e2| at the horizon's end
    margin: float = 0.02          # s: how much cheaper (b) must be when both settle

    def __post_init__(self):
        for name in ("period", "horizon", "step", "torque_limit", "band", "hold"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise ParameterError(f"rollout {name} must be a positive number, got {v!r}")
        for name in ("switch_cost", "error_weight", "terminal_weight", "margin"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise ParameterError(f"rollout {name} must be a finite number >= 0, got {v!r}")
        if self.step > self.period or self.hold >= self.horizon:
            raise ParameterError(f"rollout step ({self.step:g} s) must not exceed its period ({self.period:g} s), "
                                 f"and hold ({self.hold:g} s) must be shorter than the horizon ({self.horizon:g} s)")


class RolloutSupervisor:
    """The rollout rule, with Supervisor's interface (select, active, switches, energies,
    terminal, config).  `controllers` are the loop's own {1: ..., 2: ...} PartlyStableControllers:
    each look runs copies of them (their integral state included) on their model."""

    def __init__(self, controllers: dict, base: SwitchingConfig = IMPROVED_SWITCHING,
                 rollout: RolloutConfig = RolloutConfig()):
        self.controllers = controllers
        self.base = Supervisor(base)
        self.rollout = rollout
        self.active = None
        self.switches = 0
        self.looks = 0             # looks taken
        self.overrides = 0         # looks that applied (b)
        self._next_look = 0.0
        self._override_until = -math.inf
        self._override = None
        self._steps = int(round(rollout.horizon / rollout.step))
        self._override_steps = max(1, int(round(rollout.period / rollout.step)))

    # Supervisor's attributes that the loop and the nodes read
    @property
    def config(self) -> SwitchingConfig:
        return self.base.config

    @config.setter
    def config(self, value: SwitchingConfig):
        self.base.config = value

    @property
    def energies(self):
        return self.base.energies

    @property
    def terminal(self):
        return self.base.terminal

    @property
    def last_switch_time(self):
        return self.base.last_switch_time

    def select(self, t: float, x, x_desired) -> int:
        started = self.base.active is not None
        overriding = started and t + 1e-12 < self._override_until
        look_due = started and not overriding and t + 1e-12 >= self._next_look
        before = copy.copy(self.base) if look_due else None   # the base rule's state before this sample
        choice = self.base.select(t, x, x_desired)
        if overriding:
            choice = self._override
        elif look_due:
            self._next_look = t + self.rollout.period
            choice = self._look(t, x, x_desired, before, choice)
        self.base.active = choice              # the base rule goes on from what is applied
        if self.active is not None and choice != self.active:
            self.switches += 1
        self.active = choice
        return choice

    def _look(self, t, x, xd, before, choice) -> int:
        r = self.rollout
        inside = abs(xd[0] - x[0]) <= r.band and abs(xd[2] - x[2]) <= r.band
        if self.base.terminal or inside:
            return choice
        self.looks += 1
        other = COLLOCATED + NONCOLLOCATED - choice
        cost_a, settles_a = self._future(t, x, xd, before, None)
        cost_b, settles_b = self._future(t, x, xd, before, other)
        if settles_b and (not settles_a or cost_b < cost_a - r.margin):
            self.overrides += 1
            self._override, self._override_until = other, t + r.period - 1e-9
            return other
        return choice

    def _future(self, t0, x, xd, base, forced):
        """(cost, settles) of the base rule from `base`'s state, with `forced` for one period."""
        r = self.rollout
        rule = copy.copy(base)
        ctrl = {k: copy.copy(c) for k, c in self.controllers.items()}
        model = ctrl[COLLOCATED].model
        cost, last, out_last = 0.0, rule.active, 0.0
        e1 = e2 = 0.0
        y = x
        for k in range(self._steps):
            a = rule.select(t0 + k * r.step, y, xd)
            if forced is not None and k < self._override_steps:
                a = rule.active = forced
            if a != last:
                cost += r.switch_cost
                last = a
            y = integrate(model, y, saturate(ctrl[a].torque(y, xd, r.step), r.torque_limit), r.step, 1)
            e1, e2 = abs(xd[0] - y[0]), abs(xd[2] - y[2])
            if not (e1 < 1e3 and e2 < 1e3):          # the model diverged (or NaN)
                return math.inf, False
            if e1 > r.band or e2 > r.band:
                out_last = (k + 1) * r.step
            cost += r.error_weight * (e1 + e2) * r.step
        return cost + out_last + r.terminal_weight * (e1 + e2), out_last < r.horizon - r.hold
