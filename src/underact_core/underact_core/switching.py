"""The supervisor's switching logic (eqs. 3.35-3.37), plus optional hysteresis and dwell.

e_i = q_di - q_i, E_i = e_i^2 + de_i^2 (de_i = dq_di - dq_i).  The thesis rule picks
controller 1 if E1 > E2, else controller 2.  Beyond the thesis (its future work asks for
fewer switches) two optional brakes on switching:

- hysteresis: leave controller 2 for 1 only if E1 > (1 + ratio) E2 + band, and leave 1 for 2
  only if E2 >= (1 + ratio * scale12) E1 + band; in between the active controller stays.
  scale12 (`hysteresis_scale_to_noncollocated`, default 1: the same ratio both ways) makes the
  hysteresis asymmetric.  The improved rule uses 0.25 (ratio 0.5 into controller 2, 2 out of
  it): with ratio 2 both ways, controller 2 came in only once E2 >= 3 E1, after the elbow had
  been dragged off its target and stuck, and x1 / x_d1 settled later than eq. 3.37
  (docs/friction.md section 6).  It is a config field, not state: Supervisor's state is
  unchanged (active, last_switch_time, switches, energies, terminal).
- dwell: after a switch, stay at least `min_dwell` seconds before the next.

- terminal phase: once both joints' position errors are within `terminal_radius` (rad), hold
  controller 1 and stop switching; resume the rule when either error leaves
  `terminal_exit_ratio` times that radius.  Controller 1 then takes the driven shoulder to
  its target while the elbow, whose error is already small, is held by its own dry friction
  (the coupling torque controller 1 puts on it near the target is below fs2).

With ratio = band = min_dwell = terminal_radius = 0 (the defaults) the rule is exactly
eq. 3.37 at every sample, whatever hysteresis_scale_to_noncollocated is.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from . import arraymath as am
from .control_laws import COLLOCATED, NONCOLLOCATED
from .errors import ParameterError


def error_energies(x, x_desired, velocity_weights: tuple = (1.0, 1.0)) -> tuple:
    """(E1, E2) of eq. 3.36; velocity_weights w_i give E_i = e_i^2 + w_i de_i^2 (1, 1: eq. 3.36)."""
    e1 = x_desired[0] - x[0]
    de1 = x_desired[1] - x[1]
    e2 = x_desired[2] - x[2]
    de2 = x_desired[3] - x[3]
    return (e1 * e1 + velocity_weights[0] * de1 * de1, e2 * e2 + velocity_weights[1] * de2 * de2)


def thesis_rule(e1: float, e2: float) -> int:
    """Eq. 3.37: controller 1 if E1 > E2, else controller 2."""
    return NONCOLLOCATED - (e1 > e2)     # 1 where E1 > E2, else 2 (bools count 1 and 0)


@dataclass(frozen=True)
class SwitchingConfig:
    hysteresis_ratio: float = 0.0
    hysteresis_band: float = 0.0
    min_dwell: float = 0.0
    terminal_radius: float = 0.0       # rad; 0: no terminal phase
    terminal_exit_ratio: float = 2.0   # leave the terminal phase outside ratio * radius
    terminal_shoulder_radius: float = 0.0  # rad; the shoulder's entry radius (0: terminal_radius)
    velocity_weight1: float = 1.0      # E1 = e1^2 + w1 de1^2 (1: eq. 3.36)
    velocity_weight2: float = 1.0      # E2 = e2^2 + w2 de2^2
    hysteresis_scale_to_noncollocated: float = 1.0  # leave 1 for 2 at ratio * this (1: symmetric)

    def __post_init__(self):
        if not (isinstance(self.terminal_exit_ratio, (int, float)) and not isinstance(self.terminal_exit_ratio, bool)
                and math.isfinite(self.terminal_exit_ratio) and self.terminal_exit_ratio >= 1.0):
            raise ParameterError(f"supervisor parameter terminal_exit_ratio must be a finite number >= 1, "
                                 f"got {self.terminal_exit_ratio!r}")
        for name in ("hysteresis_ratio", "hysteresis_band", "min_dwell", "terminal_radius",
                     "terminal_shoulder_radius", "velocity_weight1", "velocity_weight2",
                     "hysteresis_scale_to_noncollocated"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value) or value < 0.0:
                raise ParameterError(f"supervisor parameter {name} must be a finite number >= 0, got {value!r}")


# The improved rule (bench/study_switching.py): energies normalised by the thesis gains
# (E_i = e_i^2 + de_i^2 / Kp_i, a position-equivalent error), asymmetric hysteresis (leave
# controller 2 for 1 at ratio 2, leave 1 for 2 at ratio 0.5), and a terminal phase that holds
# controller 1 once the elbow is within 4 mrad and the shoulder within 0.1 rad.
# The thesis rule stays the default: SwitchingConfig() is eq. 3.37.
IMPROVED_SWITCHING = SwitchingConfig(hysteresis_ratio=2.0, hysteresis_scale_to_noncollocated=0.25,
                                     terminal_radius=0.004, terminal_shoulder_radius=0.1,
                                     velocity_weight1=1.0 / 49.0, velocity_weight2=1.0 / 225.0)
SWITCHING_RULES = {"thesis": SwitchingConfig(), "improved": IMPROVED_SWITCHING}


class Supervisor:
    """Stateful switching index: call `select(t, x, x_desired)` once per state sample.

    One definition for one arm and for N arms: x may be a tuple of four arrays of shape (N,)
    (underact_core.batch), and then active, switches, terminal and last_switch_time are
    per-arm arrays; the per-arm decisions are masks.  For one arm they are the plain
    conditionals of eq. 3.37 and its brakes.
    """

    def __init__(self, config: SwitchingConfig = SwitchingConfig()):
        self.config = config
        self.active = None          # no decision yet
        self.last_switch_time = None
        self.switches = 0
        self.energies = (math.nan, math.nan)
        self.terminal = False       # inside the terminal phase

    def select(self, t: float, x, x_desired):
        # One definition for a float arm and for arrays of arms, written with operators so
        # that one arm runs at plain-Python speed: a comparison gives a bool (or a bool
        # array), `b ^ True` is its negation (`~` is not, on a Python bool), and an int
        # choice between 1 and 2 is arithmetic on bools (True counts 1).
        c = self.config
        e1, e2 = error_energies(x, x_desired, (c.velocity_weight1, c.velocity_weight2))
        self.energies = (e1, e2)
        if self.active is None:
            self.active = thesis_rule(e1, e2)
            self.last_switch_time = t
            return self.active
        active = self.active
        hold = False                # the terminal phase or the dwell keeps the choice below
        if c.terminal_radius > 0.0:
            r2 = c.terminal_radius
            r1 = c.terminal_shoulder_radius or r2
            a1, a2 = abs(x_desired[0] - x[0]), abs(x_desired[2] - x[2])
            k = c.terminal_exit_ratio
            was = self.terminal     # inside: stay within k radii; outside: enter within the radii
            self.terminal = (was & (a1 <= k * r1) & (a2 <= k * r2)) | ((was ^ True) & (a1 < r1) & (a2 < r2))
            to_collocated = self.terminal & (active != COLLOCATED)
            if to_collocated is not False:
                self.last_switch_time = am.select(to_collocated, t, self.last_switch_time)
                self.switches = self.switches + to_collocated
                active = active - to_collocated          # 2 -> 1 where it enters the phase
            hold = self.terminal
        if c.min_dwell > 0.0:
            hold = hold | (t - self.last_switch_time < c.min_dwell)
        from_2 = active == NONCOLLOCATED
        # from 2: go to 1 if E1 > (1 + ratio) E2 + band;
        # from 1: go to 2 if E2 >= (1 + ratio * scale12) E1 + band
        k_from_2 = 1.0 + c.hysteresis_ratio
        k_from_1 = 1.0 + c.hysteresis_ratio * c.hysteresis_scale_to_noncollocated
        leave = ((from_2 & (e1 > k_from_2 * e2 + c.hysteresis_band))
                 | ((from_2 ^ True) & (e2 >= k_from_1 * e1 + c.hysteresis_band)))
        change = leave & (hold ^ True)
        if change is not False:
            self.last_switch_time = am.select(change, t, self.last_switch_time)
            self.switches = self.switches + change
            active = active + change * (3 - 2 * active)  # 1 <-> 2 where it changes
        self.active = active
        return active
