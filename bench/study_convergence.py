"""Does the closed-loop result converge as the physics step shrinks?  (in-process, not a timing benchmark)

    nice -n 10 python bench/study_convergence.py

x1..x3 (Table 4.1, 30 s, thesis PD gains, thesis switching rule) under the `thesis` condition
set, with the exact stick-slip Coulomb law, at physics rates of 1, 2, 5, 10 and 20 kHz and
control rates of 100 Hz (the thesis), 1 kHz and 2048 Hz (the prototype).  At 2048 Hz the physics
rate must be a multiple of the control rate, so the nearest multiple is used (at least one step
per period); the table shows the rate used.  Each cell: final |e| of q1 / q2 (rad), switches.

Last line, JSON: max_spread_rad (largest change of final |e| between successive physics rates at
or above default_physics_hz, any case, joint or control rate), default_physics_hz,
thesis_ss_error {case: [q1, q2]} (mean |e| over the last 1 s, `thesis` set, 100 Hz, default
physics), improved {case: {"final": [q1, q2], "switches": n}} (the improved switching rule,
same runs otherwise).
"""
import json
from dataclasses import replace

from underact_core.closed_loop import Rates, simulate
from underact_core.conditions import THESIS
from underact_core.model import SIMULATION_ARM
from underact_core.switching import IMPROVED_SWITCHING

CASES = {"x1": (2.0, 0.0, 0.0, 0.0), "x2": (0.0, 0.0, 2.0, 0.0), "x3": (2.0, 0.0, 2.0, 0.0)}
ORIGIN = (0.0, 0.0, 0.0, 0.0)
PHYSICS_HZ = (1000.0, 2000.0, 5000.0, 10000.0, 20000.0)
CONTROL_HZ = (100.0, 1000.0, 2048.0)
DEFAULT_PHYSICS_HZ = Rates().physics_rate


def rates_for(control, physics):
    sub = max(1, round(physics / control))
    return Rates(control, control * sub)


def final_error(tr):
    return [abs(tr.x[-1][0]), abs(tr.x[-1][2])]


def steady_error(tr, window=1.0):
    rate = round(1.0 / (tr.t[1] - tr.t[0]))
    tail = tr.x[-int(window * rate) - 1:]
    return [sum(abs(x[0]) for x in tail) / len(tail), sum(abs(x[2]) for x in tail) / len(tail)]


def main():
    spread = 0.0
    thesis_ss = {}
    header = "".join(f"{f'{p / 1000:g} kHz':>33}" for p in PHYSICS_HZ)
    for control in CONTROL_HZ:
        print(f"\ncontrol {control:g} Hz; physics rate asked (used):")
        print(f"{'case':<6}{header}")
        for case, x0 in CASES.items():
            row, seen = f"{case:<6}", {}
            previous = None
            for physics in PHYSICS_HZ:
                rates = rates_for(control, physics)
                if rates.physics_rate not in seen:
                    tr = simulate(SIMULATION_ARM, x0, ORIGIN, 30.0, rates=rates, torque_limit=THESIS.torque_limit,
                                  motor=THESIS.motor)
                    seen[rates.physics_rate] = (final_error(tr), tr.switches)
                    if control == THESIS.control_rate and rates.physics_rate == DEFAULT_PHYSICS_HZ:
                        thesis_ss[case] = [round(v, 5) for v in steady_error(tr)]
                    if rates.physics_rate >= DEFAULT_PHYSICS_HZ and previous is not None:
                        spread = max(spread, *(abs(a - b) for a, b in zip(seen[rates.physics_rate][0], previous)))
                    if rates.physics_rate >= DEFAULT_PHYSICS_HZ:
                        previous = seen[rates.physics_rate][0]
                e, n = seen[rates.physics_rate]
                cell = f"{e[0]:.5f} / {e[1]:.5f}, {n}"
                if rates.physics_rate != physics:
                    cell += f" ({rates.physics_rate:g})"
                row += f"{cell:>33}"
            print(row, flush=True)
    print("\nfor comparison, x3 at 100 Hz control (final |e| q1 / q2, switches):")
    for label, arm, physics, aware in (("tanh eps 0.001, 1 kHz", replace(SIMULATION_ARM, coulomb_velocity_scale=0.001), 1000.0, True),
                                       ("tanh eps 0.001, 10 kHz", replace(SIMULATION_ARM, coulomb_velocity_scale=0.001), 10000.0, True),
                                       ("stick-slip, sgn(0) = 0 in the controllers", SIMULATION_ARM, 1000.0, False)):
        tr = simulate(arm, CASES["x3"], ORIGIN, 30.0, rates=Rates(100.0, physics), torque_limit=THESIS.torque_limit,
                      stiction_aware=aware)
        e = final_error(tr)
        print(f"  {label:<44}{e[0]:.5f} / {e[1]:.5f}, {tr.switches}", flush=True)
    improved = {}
    for case, x0 in CASES.items():
        tr = simulate(SIMULATION_ARM, x0, ORIGIN, 30.0, switching=IMPROVED_SWITCHING, **THESIS.simulate_kwargs())
        improved[case] = {"final": [round(v, 5) for v in final_error(tr)], "switches": tr.switches}
    print(json.dumps({"max_spread_rad": spread, "default_physics_hz": DEFAULT_PHYSICS_HZ,
                      "thesis_ss_error": thesis_ss, "improved": improved}))


if __name__ == "__main__":
    main()
