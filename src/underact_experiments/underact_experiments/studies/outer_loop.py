"""Outer loop: PD against PID outer loops on the thesis cases, in-process.

    study outer-loop [--duration 30]

x1..x3 (Table 4.1) to the origin, --duration s, 100 Hz control / 1 kHz physics, thesis gains.
Prints per outer loop the largest final |error| over both joints, the later joint's settling
time (band 0.05 rad) and the number of switches.  PID rows use ki = kp and the integral clamp
shown; the last row adds a hysteresis ratio of 0.2 to eq. 3.37.

Last line, JSON: {"loops": {label: {case: {"final": rad, "settling": s or null, "switches": n}}},
"duration": s}.
"""
from __future__ import annotations

import math

from underact_core.cases import THESIS_CASES
from underact_core.closed_loop import Rates, simulate
from underact_core.control_laws import COLLOCATED, NONCOLLOCATED, THESIS_GAINS, OuterLoopGains
from underact_core.metrics import both_joints_settling_time
from underact_core.model import SIMULATION_ARM
from underact_core.switching import SwitchingConfig

from ..runner import StudyError

SORT_SUMMARY_KEYS = False     # the last line's keys in the order the study builds them
ORIGIN = (0.0, 0.0, 0.0, 0.0)
# (label, ki as a multiple of kp, integral clamp in rad s, hysteresis ratio of eq. 3.37)
LOOPS = [("PD (thesis)", 0.0, 0.05, 0.0)] + [(f"PID clamp {c:g}", 1.0, c, 0.0) for c in (0.02, 0.05, 0.1, 0.5)] + \
        [("PID clamp 0.05 + hyst 0.2", 1.0, 0.05, 0.2)]


def add_arguments(p):
    p.add_argument("--duration", type=float, default=30.0, help="s per run (default 30)")


def gains(which: int, ki_factor: float, clamp: float) -> OuterLoopGains:
    kp, kv = THESIS_GAINS[which]
    return OuterLoopGains(kp, kv, kp * ki_factor, clamp)


def run(a) -> dict:
    if not (a.duration > 0 and math.isfinite(a.duration)):
        raise StudyError(f"--duration must be a positive number of seconds, got {a.duration}")
    print(f"{'outer loop':<28}" + "".join(f"{c + ' final':>10}{c + ' settle':>10}{c + ' sw':>7}"
                                          for c in THESIS_CASES))
    loops = {}
    for label, ki_factor, clamp, ratio in LOOPS:
        g1, g2 = gains(COLLOCATED, ki_factor, clamp), gains(NONCOLLOCATED, ki_factor, clamp)
        row, cells = f"{label:<28}", {}
        for case, x0 in THESIS_CASES.items():
            tr = simulate(SIMULATION_ARM, x0, ORIGIN, a.duration, Rates(100.0, 1000.0), gains1=g1, gains2=g2,
                          switching=SwitchingConfig(hysteresis_ratio=ratio))
            settle = both_joints_settling_time(tr.t, tr.x, ORIGIN)
            final = max(abs(tr.x[-1][0]), abs(tr.x[-1][2]))
            cells[case] = {"final": round(final, 5), "settling": None if settle is None else round(settle, 3),
                           "switches": tr.switches}
            settle_txt = "never" if settle is None else f"{settle:.1f} s"
            row += f"{final:>10.4f}{settle_txt:>10}{tr.switches:>7d}"
        loops[label] = cells
        print(row, flush=True)
    return {"loops": loops, "duration": a.duration}
