"""Controllers: eq. 3.37, the improved rule, the rollout supervisor and the optimal tracker
(plan + TVLQR, underact_core.tracking) on the same cases, both condition sets.

    study controllers [--out FILE.json] [--cases x1 ... xd4] [--duration S] [--draws 40]
                      [--rollout-draws 0] [--robust-duration 30] [--seed 0] [--workers 2]

Cases: x1..x3 (Table 4.1 arm, from the case to the origin, 100 Hz control, the thesis gains)
and xd1..xd4 (Table 5.1 arm, from rest at 0 to the case, 1 kHz control, the prototype gains),
as `study switching` runs them (its CASES; the first control rate of each), 30 s and 20 s,
under `thesis` and `realistic`.  The optimal tracker plans with the condition set's motor
(realistic) and the stall torque as its bound under both (a plan needs one), and is run
synchronously (background=False: deterministic).  "rollout" is the improved rule with the
rollout supervisor over it (underact_core.rollout).

Per run: settling time (both joints within +-0.05 rad to the end,
metrics.both_joints_settling_time; "never" if not), the final |e| of q1 and q2 (rad), the
peak |applied torque| (N m, after the motor under realistic), the energy E = integral of
|tau dq1| dt (the shoulder's absolute mechanical work, J, from the applied torque and the
shoulder speed at each control sample, rectangle rule), switches (0 for the tracker).

Model error: the draws of `study robustness` with its defaults (Table 4.1 arm, m1 m2 l1 r1 r2
I1 I2 fv2 fs2 each uniform within +-20 %, the initial state one of x1..x3, --seed 0), the
first --draws of them, the same for every controller; the controllers keep the nominal model.
Share: the draws whose final |e| of both joints is within 0.01 rad after --robust-duration s.
The rules run as one batch (simulate_batch), the tracker and the rollout draw by draw
(simulate: the tracker replans per arm); the rollout costs some 10-20 s per draw, so it takes
only the first --rollout-draws (default 0: not run, "-").

Last line: JSON {"runs": [rows], "robust_share": {set: {controller: share}}, "draws": n}.
--out FILE.json writes that object with the command line.
"""
from __future__ import annotations

import argparse
import os

import numpy as np

from underact_core.batch import simulate_batch
from underact_core.cases import THESIS_CASES
from underact_core.closed_loop import simulate
from underact_core.conditions import CONDITION_SETS
from underact_core.metrics import both_joints_settling_time
from underact_core.model import SIMULATION_ARM, BatchArm
from underact_core.planning import PlanConfig
from underact_core.rollout import RolloutConfig
from underact_core.switching import SWITCHING_RULES
from underact_core.tracking import TrajectoryController

from ..output import write_json
from ..runner import StudyError
from . import robustness
from .switching import CASES, mapper

SORT_SUMMARY_KEYS = False
CONTROLLERS = ("thesis", "improved", "rollout", "optimal")
TOLERANCE = 0.01      # rad: a robustness draw within this on both joints counts


def add_arguments(p):
    p.add_argument("--out", default=None, metavar="FILE.json", help="write the runs and shares to this file")
    p.add_argument("--cases", nargs="+", default=list(CASES), metavar="CASE",
                   help=f"cases (default all: {' '.join(CASES)})")
    p.add_argument("--duration", type=float, default=None,
                   help="s per run (default each case's: 30 for x1..x3, 20 for xd1..xd4)")
    p.add_argument("--draws", type=int, default=40, help="robustness draws per controller and set (default 40)")
    p.add_argument("--rollout-draws", type=int, default=0,
                   help="of them, how many the rollout supervisor runs (default 0: slow, 10-20 s a draw)")
    p.add_argument("--robust-duration", type=float, default=30.0, help="s per robustness draw (default 30)")
    p.add_argument("--seed", type=int, default=0, help="the robustness draws' seed (default 0, study robustness's)")
    p.add_argument("--workers", type=int, default=2, help="worker processes (default 2; 0: in this process)")


def controller_for(name, plant, xd, rate, conditions, switching_kwargs):
    """simulate()'s keyword arguments for one controller."""
    if name == "optimal":
        return {"control": TrajectoryController(plant, rate, xd, PlanConfig(motor=conditions.motor))}
    if name == "rollout":
        return {"switching": SWITCHING_RULES["improved"], "rollout": RolloutConfig(), **switching_kwargs}
    return {"switching": SWITCHING_RULES[name], **switching_kwargs}


def figures(tr, xd) -> dict:
    dt = tr.t[1] - tr.t[0]
    settling = both_joints_settling_time(tr.t, tr.x, xd)
    energy = sum(abs(u * x[1]) for u, x in zip(tr.applied, tr.x)) * dt
    return {"settling": None if settling is None else round(settling, 3),
            "final": [round(abs(tr.x[-1][0] - xd[0]), 5), round(abs(tr.x[-1][2] - xd[2]), 5)],
            "peak_torque": round(max(abs(u) for u in tr.applied), 4), "energy": round(energy, 4),
            "switches": tr.switches}


def nominal_run(job) -> dict:
    """One case, one set, one controller, on the exact model."""
    case, cname, controller, duration = job
    plant, _, x0, xd, case_duration, rates, gains = CASES[case]
    cond = CONDITION_SETS[cname]
    kw = controller_for(controller, plant, xd, rates[0], cond, gains)
    tr = simulate(plant, x0, xd, duration or case_duration, **kw, **cond.simulate_kwargs(rates[0]))
    return {"case": case, "conditions": cname, "controller": controller, **figures(tr, xd)}


def draws(seed: int, n: int):
    """The first n of `study robustness`'s draws with its defaults: (plants, x0)."""
    a = argparse.Namespace(seed=seed, draws=n, spread=0.2, parameters=list(robustness.DEFAULT_PARAMETERS),
                           distribution=None, cases=sorted(THESIS_CASES))
    plants, x0, _, _ = robustness.draw(a, SIMULATION_ARM, robustness.distribution(a, SIMULATION_ARM))
    return plants, x0


def robust_draw(job) -> float:
    """A draw run one by one (optimal, rollout): its worse final |e|, inf if it diverged."""
    controller, cname, seed, n, index, duration = job
    plants, x0 = draws(seed, n)
    cond = CONDITION_SETS[cname]
    gains = CASES["x1"][6]
    origin = (0.0, 0.0, 0.0, 0.0)
    kw = controller_for(controller, SIMULATION_ARM, origin, cond.control_rate, cond, gains)
    if controller != "optimal":
        kw["controller_model"] = SIMULATION_ARM
    tr = simulate(plants[index], tuple(x0[index]), origin, duration, **kw, **cond.simulate_kwargs())
    e = max(abs(tr.x[-1][0]), abs(tr.x[-1][2]))
    return float(e) if np.isfinite(e) else float("inf")


def robust_rules(cname, seed, n, duration) -> dict:
    """The rules' shares, one batch per rule."""
    plants, x0 = draws(seed, n)
    cond = CONDITION_SETS[cname]
    out = {}
    for rule in ("thesis", "improved"):
        r = simulate_batch(BatchArm(plants), x0, (0.0, 0.0, 0.0, 0.0), duration, controller_model=SIMULATION_ARM,
                           switching=SWITCHING_RULES[rule], **CASES["x1"][6], **cond.simulate_kwargs())
        out[rule] = float(np.mean(~r.diverged & (r.final_error <= TOLERANCE)))
    return out


def check(a):
    unknown = [c for c in a.cases if c not in CASES]
    if unknown:
        raise StudyError(f"unknown case {unknown[0]!r} (one of {', '.join(CASES)})")
    if a.duration is not None and not (0 < a.duration < float("inf")):
        raise StudyError(f"--duration must be a positive number of seconds, got {a.duration}")
    if not (0 < a.robust_duration < float("inf")):
        raise StudyError(f"--robust-duration must be a positive number of seconds, got {a.robust_duration}")
    if a.draws < 0 or a.rollout_draws < 0 or a.rollout_draws > a.draws:
        raise StudyError(f"--draws must be 0 or more and --rollout-draws within 0..--draws, got {a.draws} and "
                         f"{a.rollout_draws}")
    if a.workers < 0:
        raise StudyError(f"--workers must be 0 or more, got {a.workers}")


def fmt_row(r, share) -> str:
    s = "never" if r["settling"] is None else f"{r['settling']:.2f}"
    sh = "-" if share is None else f"{100 * share:.0f} %"
    return (f"{r['conditions']:<10}{r['case']:<6}{r['controller']:<10}{s:>9}{r['final'][0]:>10.4f}{r['final'][1]:>9.4f}"
            f"{r['peak_torque']:>8.3f}{r['energy']:>9.3f}{r['switches']:>7d}{sh:>9}")


def run(a):
    check(a)
    cases = list(dict.fromkeys(a.cases))
    jobs = [(case, cname, c, a.duration) for cname in CONDITION_SETS for case in cases for c in CONTROLLERS]
    shares = {cname: {} for cname in CONDITION_SETS}
    with mapper(a.workers) as pmap:
        rows = list(pmap(nominal_run, jobs))
        if a.draws:
            one_by_one = [(c, cname, a.seed, a.draws, i, a.robust_duration) for cname in CONDITION_SETS
                          for c in ("optimal", "rollout") for i in range(a.draws if c == "optimal" else a.rollout_draws)]
            errors = list(pmap(robust_draw, one_by_one))
            for cname in CONDITION_SETS:
                shares[cname].update(robust_rules(cname, a.seed, a.draws, a.robust_duration))
                for c in ("optimal", "rollout"):
                    e = [err for job, err in zip(one_by_one, errors) if job[0] == c and job[1] == cname]
                    shares[cname][c] = float(np.mean(np.array(e) <= TOLERANCE)) if e else None
    print(f"settling: both joints within +-0.05 rad to the end (s); final |e| q1, q2 (rad); peak |applied torque| "
          f"(N m); energy = integral of |tau dq1| dt (J); robust: share of {a.draws} draws of study robustness "
          f"(seed {a.seed}, +-20 %) within {TOLERANCE:g} rad after {a.robust_duration:g} s")
    print(f"{'set':<10}{'case':<6}{'control':<10}{'settling':>9}{'final q1':>10}{'q2':>9}{'peak':>8}{'energy':>9}"
          f"{'sw':>7}{'robust':>9}")
    for r in rows:
        print(fmt_row(r, shares[r["conditions"]].get(r["controller"]) if a.draws else None))
    summary = {"runs": rows, "robust_share": shares if a.draws else None, "draws": a.draws,
               "rollout_draws": a.rollout_draws, "seed": a.seed}
    if a.out is not None:
        os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
        write_json(a.out, {"command": a.command, **summary})
    return summary
