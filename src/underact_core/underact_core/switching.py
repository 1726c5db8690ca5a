"""The supervisor's switching logic (eqs. 3.35-3.37), plus optional hysteresis and dwell.

e_i = q_di - q_i, E_i = e_i^2 + de_i^2 (de_i = dq_di - dq_i).  The thesis rule picks
controller 1 if E1 > E2, else controller 2.  Beyond the thesis (its future work asks for
fewer switches) two optional brakes on switching:

- hysteresis: leave controller 2 for 1 only if E1 > (1 + ratio) E2 + band, and leave 1 for 2
  only if E2 >= (1 + ratio) E1 + band; in between the active controller stays.
- dwell: after a switch, stay at least `min_dwell` seconds before the next.

With ratio = band = min_dwell = 0 (the defaults) the rule is exactly eq. 3.37 at every sample.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from .control_laws import COLLOCATED, NONCOLLOCATED
from .model import ParameterError


def error_energies(x, x_desired) -> tuple:
    """(E1, E2) of eq. 3.36."""
    e1 = x_desired[0] - x[0]
    de1 = x_desired[1] - x[1]
    e2 = x_desired[2] - x[2]
    de2 = x_desired[3] - x[3]
    return (e1 * e1 + de1 * de1, e2 * e2 + de2 * de2)


def thesis_rule(e1: float, e2: float) -> int:
    """Eq. 3.37: controller 1 if E1 > E2, else controller 2."""
    return COLLOCATED if e1 > e2 else NONCOLLOCATED


@dataclass(frozen=True)
class SwitchingConfig:
    hysteresis_ratio: float = 0.0
    hysteresis_band: float = 0.0
    min_dwell: float = 0.0

    def __post_init__(self):
        for name in ("hysteresis_ratio", "hysteresis_band", "min_dwell"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value) or value < 0.0:
                raise ParameterError(f"supervisor parameter {name} must be a finite number >= 0, got {value!r}")


class Supervisor:
    """Stateful switching index: call `select(t, x, x_desired)` once per state sample."""

    def __init__(self, config: SwitchingConfig = SwitchingConfig()):
        self.config = config
        self.active = None          # no decision yet
        self.last_switch_time = None
        self.switches = 0
        self.energies = (math.nan, math.nan)

    def select(self, t: float, x, x_desired) -> int:
        e1, e2 = error_energies(x, x_desired)
        self.energies = (e1, e2)
        c = self.config
        if self.active is None:
            self.active = thesis_rule(e1, e2)
            self.last_switch_time = t
            return self.active
        if c.min_dwell > 0.0 and t - self.last_switch_time < c.min_dwell:
            return self.active
        k = 1.0 + c.hysteresis_ratio
        if self.active == NONCOLLOCATED:
            wanted = COLLOCATED if e1 > k * e2 + c.hysteresis_band else NONCOLLOCATED
        else:
            wanted = NONCOLLOCATED if e2 >= k * e1 + c.hysteresis_band else COLLOCATED
        if wanted != self.active:
            self.active = wanted
            self.last_switch_time = t
            self.switches += 1
        return self.active
