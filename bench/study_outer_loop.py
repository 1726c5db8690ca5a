"""PD against PID outer loops on the thesis cases, in-process (not a timing benchmark).

    python bench/study_outer_loop.py

x1(0), x2(0), x3(0) -> origin, 30 s, 100 Hz control / 1 kHz physics.  Prints per outer loop
the largest final |error| over both joints, the later joint's settling time (band 0.05 rad)
and the number of switches.  PID rows use ki = kp and the integral clamp shown.
"""
from underact_core.closed_loop import Rates, simulate
from underact_core.control_laws import OuterLoopGains
from underact_core.metrics import run_figures
from underact_core.model import SIMULATION_ARM
from underact_core.switching import SwitchingConfig

CASES = {"x1": (2, 0, 0, 0), "x2": (0, 0, 2, 0), "x3": (2, 0, 2, 0)}
LOOPS = [("PD (thesis)", 0.0, 0.05, 0.0)] + [(f"PID clamp {c:g}", 1.0, c, 0.0) for c in (0.02, 0.05, 0.1, 0.5)] + \
        [("PID clamp 0.05 + hyst 0.2", 1.0, 0.05, 0.2)]

print(f"{'outer loop':<28}" + "".join(f"{c + ' final':>10}{c + ' settle':>10}{c + ' sw':>7}" for c in CASES))
for label, ki_factor, clamp, ratio in LOOPS:
    g1 = OuterLoopGains(49.0, 14.0, 49.0 * ki_factor, clamp)
    g2 = OuterLoopGains(225.0, 30.0, 225.0 * ki_factor, clamp)
    row = f"{label:<28}"
    for x0 in CASES.values():
        tr = simulate(SIMULATION_ARM, x0, (0, 0, 0, 0), 30.0, Rates(100.0, 1000.0), gains1=g1, gains2=g2,
                      switching=SwitchingConfig(hysteresis_ratio=ratio))
        fig = run_figures(tr.t, [(s[0], s[2]) for s in tr.x], (0, 0), tr.t[:-1], tr.applied, tr.t[:-1], tr.active)
        settle = [j["settling_time"] for j in fig["joints"].values()]
        settle_txt = "never" if None in settle else f"{max(settle):.1f} s"
        row += f"{max(abs(tr.x[-1][0]), abs(tr.x[-1][2])):>10.4f}{settle_txt:>10}{tr.switches:>7d}"
    print(row)
