"""The optimal-control baseline (plan + TVLQR, underact_core.tracking) against eq. 3.37 and
the improved rule, under the `realistic` condition set (1.41 N m, the Table 5.2 motor).

    python bench/bench_controllers.py [--draws 40] [--robust-duration 30] [--workers 2]

Cases as `study controllers` (and `study switching`) run them: x1..x3 on the Table 4.1 arm,
100 Hz control, 30 s; xd1..xd4 on the Table 5.1 arm, 1 kHz control, 20 s.  "improved" is the
improved rule alone (SWITCHING_RULES["improved"], no rollout).  Per case and controller:
settling time (both joints within +-0.05 rad to the end, s; null: never), final |e| of q1
and q2 (rad), peak |applied torque| (N m).

plan_time_s: the wall time of planning x3 (Table 4.1 arm, to the origin, the realistic
PlanConfig) from scratch, the NLP built anew, in this process pinned to one core; the best
of three.  robust_share: the first --draws of `study robustness`'s draws (seed 0, +-20 %,
x1..x3) under `realistic`, the share within 0.01 rad on both joints after --robust-duration s,
the same draws for every controller (the controllers on the nominal model).

Last line, JSON: {"x1": {"optimal": {"settling", "final", "peak_torque"}, "thesis": {...},
"improved": {...}}, ..., "xd4": {...}, "plan_time_s": s, "robust_share": {"optimal", "thesis",
"improved"}} (the draws: the line above it).  Targets: x3 optimal settles in <= 3 s and ends within 0.005 rad;
x1..x3 optimal settle at least 3 times sooner than eq. 3.37; plan_time_s <= 2.
"""

import benchlib  # first: it puts the run in the built workspace

benchlib.enter_workspace()

import os
import time

import numpy as np

from underact_core.cases import THESIS_CASES
from underact_core.conditions import REALISTIC
from underact_core.model import SIMULATION_ARM
from underact_core.planning import PlanConfig, plan_point_to_point
from underact_experiments.studies import controllers as study

CASES = ("x1", "x2", "x3", "xd1", "xd2", "xd3", "xd4")
CONTROLLERS = ("optimal", "thesis", "improved")


def plan_time() -> float:
    """Best of three plans of x3 from scratch, on one core."""
    try:
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    except (AttributeError, OSError):
        pass
    best = float("inf")
    for _ in range(3):
        started = time.perf_counter()
        plan_point_to_point(SIMULATION_ARM, THESIS_CASES["x3"], (0.0, 0.0, 0.0, 0.0),
                            PlanConfig(motor=REALISTIC.motor), reuse=False)
        best = min(best, time.perf_counter() - started)
    return best


def main() -> int:
    p = benchlib.ArgumentParser(prog="bench_controllers.py", description=__doc__.splitlines()[0])
    p.add_argument("--draws", type=int, default=40, help="robustness draws (default 40; 0: skip)")
    p.add_argument("--robust-duration", type=float, default=30.0, help="s per draw (default 30)")
    p.add_argument("--workers", type=int, default=2, help="worker processes for the runs (default 2; 0: this one)")
    a = p.parse_args()
    if a.draws < 0 or a.workers < 0 or not (0 < a.robust_duration < float("inf")):
        p.error("--draws and --workers must be 0 or more, --robust-duration a positive number of seconds")
    result = {case: {} for case in CASES}
    jobs = [(case, "realistic", c, None) for case in CASES for c in CONTROLLERS]
    print(f"{'case':<6}{'controller':<11}{'settling s':>11}{'final q1':>10}{'q2':>9}{'peak N m':>10}", flush=True)
    with study.mapper(a.workers) as pmap:
        for r in pmap(study.nominal_run, jobs):
            result[r["case"]][r["controller"]] = {k: r[k] for k in ("settling", "final", "peak_torque")}
            s = "never" if r["settling"] is None else f"{r['settling']:.3f}"
            print(f"{r['case']:<6}{r['controller']:<11}{s:>11}{r['final'][0]:>10.5f}{r['final'][1]:>9.5f}"
                  f"{r['peak_torque']:>10.3f}", flush=True)
        share = None
        if a.draws:
            errors = list(pmap(study.robust_draw, [("optimal", "realistic", 0, a.draws, i, a.robust_duration)
                                                   for i in range(a.draws)]))
            share = {"optimal": float(np.mean(np.array(errors) <= study.TOLERANCE)),
                     **study.robust_rules("realistic", 0, a.draws, a.robust_duration)}
            print(f"robust share, {a.draws} draws (seed 0, +-20 %, within {study.TOLERANCE:g} rad after "
                  f"{a.robust_duration:g} s): " + ", ".join(f"{k} {v:.3f}" for k, v in share.items()), flush=True)
            worst = sorted(range(a.draws), key=lambda i: -errors[i])[:3]
            print("optimal's worst draws: " + ", ".join(f"#{i} {errors[i]:.4f} rad" for i in worst), flush=True)
    t_plan = plan_time()
    print(f"plan x3 from scratch, one core: {t_plan:.3f} s", flush=True)
    x3 = result["x3"]["optimal"]
    print(f"targets: x3 settles <= 3 s: {x3['settling']}; ends within 0.005 rad: {max(x3['final'])}; "
          + "; ".join(f"{c} {result[c]['thesis']['settling']} / {result[c]['optimal']['settling']} >= 3x"
                      for c in ("x1", "x2", "x3")) + f"; plan_time_s <= 2: {t_plan:.3f}", flush=True)
    result.update({"plan_time_s": round(t_plan, 4), "robust_share": share})
    benchlib.print_result(result)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
