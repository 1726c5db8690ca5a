"""Prototype gains: outer-loop gains on the prototype cases, in-process.

    study prototype-gains [--duration 20] [--wn WN1 WN2 [WN1 WN2 ...]]

The Table 5.1 arm from rest at 0 to xd1..xd4 of chapter V (underact_core.cases), --duration s,
1 kHz control and physics, PD outer loops with critically damped gains (kp = wn^2, kv = 2 wn).
Prints the largest final |error| over both joints per case and gain pair.  The default pairs
start with the thesis gains (wn 7 and 15 rad/s) and include the prototype gains
(underact_core.control_laws.PROTOTYPE_GAINS, wn 14 and 50).  This is the ideal loop: exact
state, no encoder quantisation.

Last line, JSON: {"duration": s, "gains": [{"wn1", "wn2", "final": {case: rad}}, ...]}.
"""
from __future__ import annotations

import math

from underact_core.cases import PROTOTYPE_CASES
from underact_core.closed_loop import Rates, simulate
from underact_core.control_laws import OuterLoopGains
from underact_core.model import PROTOTYPE_ARM

from ..runner import StudyError

SORT_SUMMARY_KEYS = False     # the last line's keys in the order the study builds them
REST = (0.0, 0.0, 0.0, 0.0)
WN_PAIRS = ((7, 15), (10, 30), (14, 30), (14, 40), (14, 50), (10, 50))


def add_arguments(p):
    p.add_argument("--duration", type=float, default=20.0, help="s per run (default 20)")
    p.add_argument("--wn", type=float, nargs="+", default=[w for pair in WN_PAIRS for w in pair],
                   metavar="WN", help="natural frequencies in rad/s, in pairs WN1 WN2 (default "
                                      + ", ".join(f"{a} {b}" for a, b in WN_PAIRS) + ")")


def critically_damped(wn: float) -> OuterLoopGains:
    return OuterLoopGains(wn * wn, 2.0 * wn)


def run(a) -> dict:
    if not (a.duration > 0 and math.isfinite(a.duration)):
        raise StudyError(f"--duration must be a positive number of seconds, got {a.duration}")
    if len(a.wn) % 2 or not all(w > 0 and math.isfinite(w) for w in a.wn):
        raise StudyError(f"--wn takes pairs WN1 WN2 of positive numbers, got {a.wn}")
    pairs = list(zip(a.wn[0::2], a.wn[1::2]))
    print(f"{'wn1 wn2 (rad/s)':<18}" + "".join(f"{c:>9}" for c in PROTOTYPE_CASES))
    results = []
    for wn1, wn2 in pairs:
        row, finals = f"{wn1:>6g} {wn2:<11g}", {}
        for case, xd in PROTOTYPE_CASES.items():
            tr = simulate(PROTOTYPE_ARM, REST, xd, a.duration, Rates(1000.0, 1000.0),
                          gains1=critically_damped(wn1), gains2=critically_damped(wn2))
            finals[case] = round(max(abs(tr.x[-1][0] - xd[0]), abs(tr.x[-1][2] - xd[2])), 5)
            row += f"{finals[case]:>9.4f}"
        results.append({"wn1": wn1, "wn2": wn2, "final": finals})
        print(row, flush=True)
    return {"duration": a.duration, "gains": results}
