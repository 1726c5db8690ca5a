"""Sensitivity of the thesis cases' final error to the Coulomb regularisation (in-process).

    python bench/study_coulomb.py

For eps = arm.coulomb_velocity_scale in 0.01, 0.02, 0.05 rad/s, prints the largest final
|error| over both joints after 30 s for x1(0), x2(0), x3(0) at 100 Hz control / 1 kHz physics.
"""
from dataclasses import replace

from underact_core.closed_loop import Rates, simulate
from underact_core.model import SIMULATION_ARM

for eps in (0.01, 0.02, 0.05):
    arm = replace(SIMULATION_ARM, coulomb_velocity_scale=eps)
    finals = []
    for x0 in ((2, 0, 0, 0), (0, 0, 2, 0), (2, 0, 2, 0)):
        x = simulate(arm, x0, (0, 0, 0, 0), 30.0, Rates(100.0, 1000.0)).x[-1]
        finals.append(max(abs(x[0]), abs(x[2])))
    print(f"eps {eps:g} rad/s: final max |e| x1 {finals[0]:.4f}, x2 {finals[1]:.4f}, x3 {finals[2]:.4f} rad")
