"""Outer-loop gains on the prototype cases, in-process (not a timing benchmark).

    python bench/study_prototype_gains.py

The Table 5.1 arm from rest at 0 to x_d1..x_d4 of chapter V, 20 s, 1 kHz control and
physics, PD outer loops with critically damped gains (kp = wn^2, kv = 2 wn).  Prints the
largest final |error| over both joints per case.  The first row is the thesis' gains
(wn 7 and 15 rad/s).  This is the ideal loop: exact state, no encoder quantisation.
"""
from underact_core.closed_loop import Rates, simulate
from underact_core.control_laws import OuterLoopGains
from underact_core.model import PROTOTYPE_ARM

CASES = {"x_d1": (2, 0, 0, 0), "x_d2": (0, 0, 1.5, 0), "x_d3": (1, 0, -1, 0), "x_d4": (1, 0, 1, 0)}
print(f"{'wn1 wn2 (rad/s)':<18}" + "".join(f"{c:>9}" for c in CASES))
for wn1, wn2 in ((7, 15), (10, 30), (14, 30), (14, 40), (14, 50), (10, 50)):
    row = f"{wn1:>6} {wn2:<11}"
    for xd in CASES.values():
        tr = simulate(PROTOTYPE_ARM, (0, 0, 0, 0), xd, 20.0, Rates(1000.0, 1000.0),
                      gains1=OuterLoopGains(wn1 * wn1, 2.0 * wn1), gains2=OuterLoopGains(wn2 * wn2, 2.0 * wn2))
        row += f"{max(abs(tr.x[-1][0] - xd[0]), abs(tr.x[-1][2] - xd[2])):>9.4f}"
    print(row, flush=True)
