"""Convergence: does the closed-loop result converge as the physics step shrinks?  (in-process)

    study convergence [--duration 30] [--physics-rates 1000 2000 5000 10000 20000]
                      [--control-rates 100 1000 2048]

x1..x3 (Table 4.1, --duration s, thesis PD gains, thesis switching rule) under the `thesis`
condition set, with the exact stick-slip Coulomb law, at each of --physics-rates and each of
--control-rates (100 Hz: the thesis; 1 kHz and 2048 Hz: the prototype).  The physics rate must
be a multiple of the control rate, so the nearest multiple is used (at least one step per
period); the table shows the rate used.  Each cell: final |e| of q1 / q2 (rad), switches.
Then, for comparison, x3 at 100 Hz with the tanh regularisation of the Coulomb law (eps 0.001)
at 1 and 10 kHz, and with sgn(0) = 0 in the controllers.

Last line, JSON: max_spread_rad (largest change of final |e| between successive physics rates at
or above default_physics_hz, any case, joint or control rate), default_physics_hz,
thesis_ss_error {case: [q1, q2]} (mean |e| over the last 1 s, `thesis` set, 100 Hz, default
physics), improved {case: {"final": [q1, q2], "switches": n}} (the improved switching rule,
same runs otherwise).
"""
from __future__ import annotations

import math
from dataclasses import replace

from underact_core.cases import THESIS_CASES
from underact_core.closed_loop import Rates, simulate
from underact_core.conditions import THESIS
from underact_core.model import SIMULATION_ARM
from underact_core.switching import IMPROVED_SWITCHING

from ..runner import StudyError

SORT_SUMMARY_KEYS = False     # the last line's keys in the order the study builds them
ORIGIN = (0.0, 0.0, 0.0, 0.0)
PHYSICS_HZ = (1000.0, 2000.0, 5000.0, 10000.0, 20000.0)
CONTROL_HZ = (100.0, 1000.0, 2048.0)
DEFAULT_PHYSICS_HZ = Rates().physics_rate


def add_arguments(p):
    p.add_argument("--duration", type=float, default=30.0, help="s per run (default 30)")
    p.add_argument("--physics-rates", type=float, nargs="+", default=list(PHYSICS_HZ), metavar="HZ",
                   help="physics rates asked, ascending (default 1, 2, 5, 10 and 20 kHz)")
    p.add_argument("--control-rates", type=float, nargs="+", default=list(CONTROL_HZ), metavar="HZ",
                   help=f"control rates (default {' '.join(f'{r:g}' for r in CONTROL_HZ)}); "
                        f"thesis_ss_error needs {THESIS.control_rate:g}")


def rates_for(control, physics):
    sub = max(1, round(physics / control))
    return Rates(control, control * sub)


def final_error(tr):
    return [abs(tr.x[-1][0]), abs(tr.x[-1][2])]


def steady_error(tr, window=1.0):
    rate = round(1.0 / (tr.t[1] - tr.t[0]))
    tail = tr.x[-int(window * rate) - 1:]
    return [sum(abs(x[0]) for x in tail) / len(tail), sum(abs(x[2]) for x in tail) / len(tail)]


def check(a):
    if not (a.duration > 0 and math.isfinite(a.duration)):
        raise StudyError(f"--duration must be a positive number of seconds, got {a.duration}")
    for name, rates in (("--physics-rates", a.physics_rates), ("--control-rates", a.control_rates)):
        if not all(r > 0 and math.isfinite(r) for r in rates):
            raise StudyError(f"{name} must be positive numbers of Hz, got {rates}")
    if list(a.physics_rates) != sorted(a.physics_rates):
        raise StudyError(f"--physics-rates must be ascending, got {a.physics_rates}")


def run(a) -> dict:
    check(a)
    spread = 0.0
    thesis_ss = {}
    header = "".join(f"{f'{p / 1000:g} kHz':>33}" for p in a.physics_rates)
    for control in a.control_rates:
        print(f"\ncontrol {control:g} Hz; physics rate asked (used):")
        print(f"{'case':<6}{header}")
        for case, x0 in THESIS_CASES.items():
            row, seen = f"{case:<6}", {}
            previous = None
            for physics in a.physics_rates:
                rates = rates_for(control, physics)
                if rates.physics_rate not in seen:
                    tr = simulate(SIMULATION_ARM, x0, ORIGIN, a.duration, rates=rates,
                                  torque_limit=THESIS.torque_limit, motor=THESIS.motor)
                    seen[rates.physics_rate] = (final_error(tr), tr.switches)
                    if control == THESIS.control_rate and rates.physics_rate == DEFAULT_PHYSICS_HZ:
                        thesis_ss[case] = [round(v, 5) for v in steady_error(tr)]
                    if rates.physics_rate >= DEFAULT_PHYSICS_HZ and previous is not None:
                        spread = max(spread, *(abs(a_ - b) for a_, b in zip(seen[rates.physics_rate][0], previous)))
                    if rates.physics_rate >= DEFAULT_PHYSICS_HZ:
                        previous = seen[rates.physics_rate][0]
                e, n = seen[rates.physics_rate]
                cell = f"{e[0]:.5f} / {e[1]:.5f}, {n}"
                if rates.physics_rate != physics:
                    cell += f" ({rates.physics_rate:g})"
                row += f"{cell:>33}"
            print(row, flush=True)
    print("\nfor comparison, x3 at 100 Hz control (final |e| q1 / q2, switches):")
    tanh_arm = replace(SIMULATION_ARM, coulomb_velocity_scale=0.001)
    for label, arm, physics, aware in (("tanh eps 0.001, 1 kHz", tanh_arm, 1000.0, True),
                                       ("tanh eps 0.001, 10 kHz", tanh_arm, 10000.0, True),
                                       ("stick-slip, sgn(0) = 0 in the controllers", SIMULATION_ARM, 1000.0, False)):
        tr = simulate(arm, THESIS_CASES["x3"], ORIGIN, a.duration, rates=Rates(100.0, physics),
                      torque_limit=THESIS.torque_limit, stiction_aware=aware)
        e = final_error(tr)
        print(f"  {label:<44}{e[0]:.5f} / {e[1]:.5f}, {tr.switches}", flush=True)
    improved = {}
    for case, x0 in THESIS_CASES.items():
        tr = simulate(SIMULATION_ARM, x0, ORIGIN, a.duration, switching=IMPROVED_SWITCHING, **THESIS.simulate_kwargs())
        improved[case] = {"final": [round(v, 5) for v in final_error(tr)], "switches": tr.switches}
    return {"max_spread_rad": spread, "default_physics_hz": DEFAULT_PHYSICS_HZ,
            "thesis_ss_error": thesis_ss, "improved": improved}
