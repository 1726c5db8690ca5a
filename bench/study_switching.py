"""Switching rules compared in-process on the thesis cases (not a timing benchmark).

    python bench/study_switching.py

For x1(0), x2(0), x3(0) -> origin over 30 s at 100 Hz control / 1 kHz physics, prints per
switching configuration the largest final |error| over both joints, the largest |error|
over the last 5 s, and the number of switches.  The first row is the thesis rule.
"""
from underact_core.closed_loop import Rates, simulate
from underact_core.model import SIMULATION_ARM
from underact_core.switching import SwitchingConfig

CASES = {"x1": (2, 0, 0, 0), "x2": (0, 0, 2, 0), "x3": (2, 0, 2, 0)}
CONFIGS = [
    ("thesis rule (eq. 3.37)", SwitchingConfig()),
    ("hysteresis ratio 0.1", SwitchingConfig(hysteresis_ratio=0.1)),
    ("hysteresis ratio 0.2", SwitchingConfig(hysteresis_ratio=0.2)),
    ("hysteresis ratio 0.5", SwitchingConfig(hysteresis_ratio=0.5)),
    ("band 1e-4", SwitchingConfig(hysteresis_band=1e-4)),
    ("min dwell 0.02 s", SwitchingConfig(min_dwell=0.02)),
    ("min dwell 0.05 s", SwitchingConfig(min_dwell=0.05)),
]

print(f"{'rule':<24}" + "".join(f"{c + ' final':>11}{c + ' last5s':>11}{c + ' sw':>8}" for c in CASES))
for label, cfg in CONFIGS:
    row = f"{label:<24}"
    for x0 in CASES.values():
        tr = simulate(SIMULATION_ARM, x0, (0, 0, 0, 0), 30.0, Rates(100.0, 1000.0), switching=cfg)
        final = max(abs(tr.x[-1][0]), abs(tr.x[-1][2]))
        tail = max(max(abs(s[0]), abs(s[2])) for s in tr.x[-500:])
        row += f"{final:>11.4f}{tail:>11.4f}{tr.switches:>8d}"
    print(row)
