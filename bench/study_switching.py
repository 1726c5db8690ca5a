"""The thesis switching rule (eq. 3.37) against the improved rule, alone and with the rollout
supervisor over it (underact_core.rollout), in-process (not a timing benchmark).

    nice -n 10 python bench/study_switching.py

Cases: x1..x3 (Table 4.1, 30 s, 100 Hz control) and x_d1..x_d4 (Table 5.1, from rest at 0, 20 s,
1 kHz and 2048 Hz control, the prototype gains of config/gains_prototype.yaml: the thesis gains
do not settle the Table 5.1 arm, README), under both condition sets (underact_core.conditions),
with the stick-slip plant at its default 1 kHz physics (2048 Hz: one step per period), once
more with model error (the controllers use the other table than the plant), and once more with
model error on x1..x3 with an integral on controller 2's elbow error (the outer loop's PID
option: ki 225, clamp 0.2 rad s; MODEL_ERROR_GAINS2).
Per run: final |e| of q1 / q2 (rad), switches, settling time (+-0.05 rad, both joints, s), for
eq. 3.37, the improved rule and the improved rule with the rollout, on two worker processes;
then how many runs miss a target.  Last line: JSON {case: {"thesis": {"final": [q1, q2],
"switches": n, "settling": s}, "improved": {...}}} for the seven cases under `realistic` (x_d
cases at 1 kHz), where "improved" is the improved rule with the rollout: the rule that meets
the targets (docs/friction.md section 6).

    nice -n 10 python bench/study_switching.py --variants

prints instead the rule variants we measured on the way to the improved rule (x1 and x_d1,
`realistic`, the cases whose elbow starts on target), one line each; no JSON.

    nice -n 10 python bench/study_switching.py --integral

runs every case (both sets, every rate, without and with model error) with eq. 3.37 on PD
outer loops against the improved rule on PD and the improved rule with an integral on
controller 2's elbow error everywhere (ki = that case's kp2, clamp 0.2 rad s), plain and in
its breakaway form (it builds up only while the elbow is at rest away from its target), two
worker processes, one line each, then the count of runs that miss a target; no JSON.

    nice -n 10 python bench/study_switching.py --search [--samples 150]

searches the rule's own parameters (SwitchingConfig) for one that meets all three targets on
the four variant cases, on two worker processes: the velocity weights on a grid, eq. 3.37's
energies with hysteresis and dwell on a grid, and a seeded random sample of weights x
hysteresis ratio x entry scale x dwell x shoulder terminal radius (the other fields as in the
improved rule).  One line per rule, '!' after a cell that misses a target, then the earliest
x_d1 1 kHz settling found, overall and among the rules that meet the targets on the other
three cases; no JSON.

    nice -n 10 python bench/study_switching.py --grid

runs the whole grid of GRID (2880 rules; about 11 min here) on x_d1 at 1 kHz under `realistic`,
then each rule that meets the three targets there on every run of the study that needs no
integral (38: x1..x3 with model error are left out), x1 and x_d3 first, until its first
miss; one line per such rule, then how many met all; no JSON.
"""
import functools
import random
from concurrent.futures import ProcessPoolExecutor
import argparse
import json
from dataclasses import replace

from underact_core.closed_loop import simulate
from underact_core.conditions import CONDITION_SETS, REALISTIC
from underact_core.control_laws import OuterLoopGains
from underact_core.metrics import DEFAULT_BAND
from underact_core.model import PROTOTYPE_ARM, SIMULATION_ARM
from underact_core.rollout import RolloutConfig
from underact_core.switching import IMPROVED_SWITCHING, SWITCHING_RULES, SwitchingConfig

ORIGIN = (0.0, 0.0, 0.0, 0.0)
REST = ORIGIN
THESIS_GAINS = {}
PROTOTYPE_GAINS = {"gains1": OuterLoopGains(196.0, 28.0), "gains2": OuterLoopGains(2500.0, 100.0)}
# name: (plant, model-error controller table, x0, x_desired, duration, control rates, gains)
CASES = {
    "x1": (SIMULATION_ARM, PROTOTYPE_ARM, (2.0, 0.0, 0.0, 0.0), ORIGIN, 30.0, (100.0,), THESIS_GAINS),
    "x2": (SIMULATION_ARM, PROTOTYPE_ARM, (0.0, 0.0, 2.0, 0.0), ORIGIN, 30.0, (100.0,), THESIS_GAINS),
    "x3": (SIMULATION_ARM, PROTOTYPE_ARM, (2.0, 0.0, 2.0, 0.0), ORIGIN, 30.0, (100.0,), THESIS_GAINS),
    "xd1": (PROTOTYPE_ARM, SIMULATION_ARM, REST, (2.0, 0.0, 0.0, 0.0), 20.0, (1000.0, 2048.0), PROTOTYPE_GAINS),
    "xd2": (PROTOTYPE_ARM, SIMULATION_ARM, REST, (0.0, 0.0, 1.5, 0.0), 20.0, (1000.0, 2048.0), PROTOTYPE_GAINS),
    "xd3": (PROTOTYPE_ARM, SIMULATION_ARM, REST, (1.0, 0.0, -1.0, 0.0), 20.0, (1000.0, 2048.0), PROTOTYPE_GAINS),
    "xd4": (PROTOTYPE_ARM, SIMULATION_ARM, REST, (1.0, 0.0, 1.0, 0.0), 20.0, (1000.0, 2048.0), PROTOTYPE_GAINS),
}


def settling_time(tr, xd, band=DEFAULT_BAND):
    """Earliest time after which both joints stay within the band (None: never)."""
    last_out = None
    for t, x in zip(tr.t, tr.x):
        if abs(x[0] - xd[0]) > band or abs(x[2] - xd[2]) > band:
            last_out = t
    if last_out is None:
        return 0.0
    return None if last_out >= tr.t[-1] else last_out


# Model error on x1..x3 (Table 5.1 controllers, Table 4.1 arm): controller 2 with an integral on the
# elbow error, so that its torque grows until the stuck elbow breaks loose (docs/friction.md section 6).
MODEL_ERROR_GAINS2 = OuterLoopGains(225.0, 30.0, ki=225.0, integral_limit=0.2)
# The breakaway form of that integral (OuterLoopGains.integral_stuck_speed): it builds up only
# while the elbow is at rest (|dq2| < 0.01 rad/s) more than the terminal radius from its target.
BREAKAWAY_INTEGRAL = {"integral_stuck_speed": 0.01, "integral_deadband": 0.004}

# --variants: the rules measured on the way (name: SwitchingConfig).
VARIANTS = {
    "eq. 3.37": SwitchingConfig(),
    "improved before (ratio 2 both ways)": replace(IMPROVED_SWITCHING, hysteresis_scale_to_noncollocated=1.0),
    "improved (ratio 2 out of C2, 0.5 into C2)": IMPROVED_SWITCHING,
    "ratio 0 into C2": replace(IMPROVED_SWITCHING, hysteresis_scale_to_noncollocated=0.0),
    "ratio 1 both ways": replace(IMPROVED_SWITCHING, hysteresis_ratio=1.0, hysteresis_scale_to_noncollocated=1.0),
    "ratio 0.5 both ways": replace(IMPROVED_SWITCHING, hysteresis_ratio=0.5, hysteresis_scale_to_noncollocated=1.0),
    "improved, weights 1/196 1/2500 (prototype Kp)": replace(IMPROVED_SWITCHING, velocity_weight1=1 / 196,
                                                             velocity_weight2=1 / 2500),
    "improved, weight1 1/196": replace(IMPROVED_SWITCHING, velocity_weight1=1 / 196),
    "eq. 3.37 energies, terminal phase, dwell 10 ms": SwitchingConfig(min_dwell=0.01, terminal_radius=0.004,
                                                                      terminal_shoulder_radius=0.1),
}
VARIANT_CASES = (("x1", 100.0), ("xd1", 1000.0), ("xd1", 2048.0), ("xd3", 1000.0))


def run(case, conditions, rule, control_rate, model_error=False, gains2=None):
    """One run; rule: a SwitchingConfig, a preset's name, or "rollout" (the improved rule with
    the rollout supervisor over it, underact_core.rollout)."""
    plant, other, x0, xd, duration, _, gains = CASES[case]
    rollout = RolloutConfig() if rule == "rollout" else None
    config = rule if isinstance(rule, SwitchingConfig) else SWITCHING_RULES["improved" if rollout else rule]
    if gains2 is not None:
        gains = {**gains, "gains2": gains2}
    tr = simulate(plant, x0, xd, duration, controller_model=other if model_error else None,
                  switching=config, rollout=rollout, **gains, **conditions.simulate_kwargs(control_rate))
    final = [abs(tr.x[-1][0] - xd[0]), abs(tr.x[-1][2] - xd[2])]
    return {"final": [round(v, 5) for v in final], "switches": tr.switches,
            "settling": None if settling_time(tr, xd) is None else round(settling_time(tr, xd), 3)}


def verdict(th, im):
    ok_err = max(im["final"]) <= 0.005
    ok_sw = im["switches"] * 5 <= th["switches"]
    ok_settle = im["settling"] is not None and (th["settling"] is None or im["settling"] <= th["settling"])
    return " ".join(f"{k}:{'ok' if v else 'MISS'}" for k, v in (("err", ok_err), ("5x", ok_sw), ("settle", ok_settle)))


def fmt(r):
    s = "never" if r["settling"] is None else f"{r['settling']:.2f}"
    return f"{r['final'][0]:.4f} / {r['final'][1]:.4f}  {r['switches']:5d}  {s:>6}"


def controller2_blocks(case, conditions, rule, control_rate):
    """Before settling: the switches, and the longest controller-2 block (start s, length s, and the
    elbow's error and velocity at its start); what the x_d1 paragraph of docs/friction.md quotes."""
    plant, _, x0, xd, duration, _, gains = CASES[case]
    tr = simulate(plant, x0, xd, duration, switching=rule, **gains, **conditions.simulate_kwargs(control_rate))
    settle = settling_time(tr, xd)
    end = len(tr.active) if settle is None else sum(1 for t in tr.t[:-1] if t <= settle)
    switches = sum(1 for k in range(1, end) if tr.active[k] != tr.active[k - 1])
    best, start = (0, 0), None
    for k in range(end + 1):
        if k < end and tr.active[k] == 2:
            start = k if start is None else start
        elif start is not None:
            best = max(best, (k - start, start))
            start = None
    length, k0 = best
    return switches, tr.t[k0], length / control_rate, xd[2] - tr.x[k0][2], -tr.x[k0][3]


def variants():
    """One line per rule variant: x1 and x_d1 (and x_d3, the case that diverged) under `realistic`."""
    print(f"{'variant':<50}" + "".join(f"{c + ' ' + format(r, 'g') + ' Hz':<34}" for c, r in VARIANT_CASES))
    for name, config in VARIANTS.items():
        cells = [fmt(run(case, REALISTIC, config, rate)) for case, rate in VARIANT_CASES]
        print(f"{name:<50}" + "".join(f"{c:<34}" for c in cells), flush=True)
    print("before settling, `realistic`: switches; longest controller-2 block: start, length, "
          "elbow e2 and de2 at its start")
    for name in ("eq. 3.37", "improved before (ratio 2 both ways)", "improved (ratio 2 out of C2, 0.5 into C2)"):
        for case, rate in VARIANT_CASES[:3]:
            n, t0, length, e2, de2 = controller2_blocks(case, REALISTIC, VARIANTS[name], rate)
            print(f"  {name:<44}{case:<5}{rate:>6g} Hz: {n:4d} switches; block at {t0:.3f} s "
                  f"for {length * 1e3:.0f} ms, e2 {e2:+.3f} rad, de2 {de2:+.2f} rad/s", flush=True)


def search_space(samples: int, seed: int = 1) -> list:
    """The SwitchingConfig fields --search tries: three families (see the module's text)."""
    weights = [dict(velocity_weight1=a, velocity_weight2=b)
               for a in (1 / 196, 1 / 100, 1 / 49, 1 / 25) for b in (1 / 2500, 1 / 900, 1 / 225, 1 / 100, 1 / 49)]
    thesis_energies = [dict(velocity_weight1=a, velocity_weight2=b, hysteresis_ratio=r,
                            hysteresis_scale_to_noncollocated=sc, min_dwell=d)
                       for a in (1.0, 0.25) for b in (1.0, 0.25) for r in (1.0, 2.0, 4.0)
                       for sc in (0.25, 1.0) for d in (0.0, 0.01)]
    grid = [dict(velocity_weight1=a, velocity_weight2=b, hysteresis_ratio=r, hysteresis_scale_to_noncollocated=sc,
                 min_dwell=d, terminal_shoulder_radius=tr)
            for a in (1 / 100, 1 / 49, 1 / 25) for b in (1 / 2500, 1 / 900, 1 / 225) for r in (0.5, 1.0, 2.0, 3.0)
            for sc in (0.0, 0.1, 0.25, 0.5, 1.0) for d in (0.0, 0.005, 0.01, 0.02) for tr in (0.05, 0.1, 0.2)]
    return weights + thesis_energies + random.Random(seed).sample(grid, min(samples, len(grid)))


@functools.lru_cache(maxsize=None)
def thesis_run(case, rate, cname="realistic", model_error=False):
    """Eq. 3.37 on a case (under `realistic` unless told), once per worker process."""
    return run(case, CONDITION_SETS[cname], "thesis", rate, model_error)


def searched(fields: dict):
    """One rule of the search on the four variant cases: (fields, cells, verdicts per case)."""
    config = replace(IMPROVED_SWITCHING, **fields)
    cells, verdicts = [], []
    for case, rate in VARIANT_CASES:
        th = thesis_run(case, rate)
        im = run(case, REALISTIC, config, rate)
        cells.append(im)
        verdicts.append("MISS" not in verdict(th, im))
    return fields, cells, verdicts


def search(samples: int):
    print("rule fields (the rest as in the improved rule); per case: worse final |e|, switches, settling "
          "('!': misses a target against eq. 3.37)")
    print("cases: " + ", ".join(f"{c} {r:g} Hz" for c, r in VARIANT_CASES))
    xd1_1k = VARIANT_CASES.index(("xd1", 1000.0))
    best_any = best_others = None
    with ProcessPoolExecutor(2) as pool:
        for fields, cells, ok in pool.map(searched, search_space(samples)):
            text = "  ".join(f"{max(c['final']):.4f},{c['switches']},{c['settling']}{'' if good else '!'}"
                             for c, good in zip(cells, ok))
            print(f"{'ALL ' if all(ok) else '    '}{ {k: round(v, 5) for k, v in fields.items()} }  {text}", flush=True)
            settle = cells[xd1_1k]["settling"]
            if settle is None:
                continue
            if best_any is None or settle < best_any[0]:
                best_any = (settle, fields)
            if all(g for k, g in enumerate(ok) if k != xd1_1k) and (best_others is None or settle < best_others[0]):
                best_others = (settle, fields)
    baseline = thesis_run("xd1", 1000.0)["settling"]
    print(f"x_d1 at 1 kHz: eq. 3.37 settles at {baseline} s; earliest found {best_any}; earliest among the rules "
          f"that meet the targets on the other three cases {best_others}")


# --grid: the whole grid (6 x 6 x 4 x 5 x 4 = 2880 rules), the other fields as in the improved rule.
GRID = {"velocity_weight1": (1 / 4, 1 / 9, 1 / 25, 1 / 49, 1 / 100, 1 / 196),
        "velocity_weight2": (1 / 4, 1 / 25, 1 / 100, 1 / 225, 1 / 900, 1 / 2500),
        "hysteresis_ratio": (0.5, 1.0, 2.0, 3.0),
        "hysteresis_scale_to_noncollocated": (0.0, 0.1, 0.25, 0.5, 1.0),
        "min_dwell": (0.0, 0.005, 0.01, 0.02)}


def _grid_xd1(fields):
    return fields, run("xd1", REALISTIC, replace(IMPROVED_SWITCHING, **fields), 1000.0)


def grid_runs() -> list:
    """Every run of the study that needs no integral (x1..x3 with model error need one whatever
    the rule), x1 and x_d3 first: they are where the rules that settle x_d1 early fail."""
    jobs = [(cname, case, rate, model_error) for model_error in (False, True) for cname in CONDITION_SETS
            for case, spec in CASES.items() for rate in spec[5] if not (model_error and not case.startswith("xd"))]
    return sorted(jobs, key=lambda j: (j[1] != "x1", j[1] != "xd3", j[1] != "xd1"))


def _grid_first_miss(fields):
    """The rule on grid_runs() until its first miss: (fields, runs met, the missed run or None)."""
    config = replace(IMPROVED_SWITCHING, **fields)
    for n, job in enumerate(grid_runs()):
        cname, case, rate, model_error = job
        try:
            im = run(case, CONDITION_SETS[cname], config, rate, model_error)
        except (ValueError, OverflowError, ZeroDivisionError):     # diverged until the model's math failed
            return fields, n, (job, "diverged")
        v = verdict(thesis_run(case, rate, cname, model_error), im)
        if "MISS" in v:
            return fields, n, (job, f"{fmt(im)}  {v}")
    return fields, len(grid_runs()), None


def grid():
    """Stage 1: all of GRID on x_d1 at 1 kHz under `realistic`; stage 2: the rules that meet the
    three targets there, on every run that needs no integral, each until its first miss."""
    import itertools
    rules = [dict(zip(GRID, values)) for values in itertools.product(*GRID.values())]
    baseline = thesis_run("xd1", 1000.0)
    with ProcessPoolExecutor(2) as pool:
        stage1 = list(pool.map(_grid_xd1, rules, chunksize=8))
        met = [f for f, r in stage1 if "MISS" not in verdict(baseline, r)]
        print(f"stage 1: {len(rules)} rules on x_d1 at 1 kHz, `realistic`; {len(met)} meet the three targets "
              f"against eq. 3.37 ({fmt(baseline)})", flush=True)
        n_runs = len(grid_runs())
        passed = []
        for fields, n, first in pool.map(_grid_first_miss, met):
            where = "all met" if first is None else f"first miss {'/'.join(map(str, first[0]))}: {first[1]}"
            print(f"  {n:2d} of {n_runs} met  { {k: round(v, 5) for k, v in fields.items()} }  {where}", flush=True)
            if first is None:
                passed.append(fields)
    print(f"stage 2: {len(passed)} of {len(met)} rules meet the targets on all {n_runs} runs")


def integral_gains2(case, breakaway: bool = False) -> OuterLoopGains:
    """Controller 2's gains of a case with an integral of gain kp2 and clamp 0.2 rad s: the
    plain one, or (breakaway) one that builds up only while the elbow is at rest more than
    the terminal radius (0.004 rad) away (BREAKAWAY_INTEGRAL)."""
    g = CASES[case][6].get("gains2", OuterLoopGains(225.0, 30.0))
    extra = BREAKAWAY_INTEGRAL if breakaway else {}
    return OuterLoopGains(g.kp, g.kv, ki=g.kp, integral_limit=0.2, **extra)


def _integral_job(job):
    cname, case, rate, model_error = job
    cond = CONDITION_SETS[cname]
    return (run(case, cond, "thesis", rate, model_error), run(case, cond, "improved", rate, model_error),
            run(case, cond, "improved", rate, model_error, integral_gains2(case)),
            run(case, cond, "improved", rate, model_error, integral_gains2(case, breakaway=True)))


def integral_everywhere():
    jobs = [(cname, case, rate, model_error) for model_error in (False, True) for cname in CONDITION_SETS
            for case, spec in CASES.items() for rate in spec[5]]
    columns = ("improved, PD", "improved, integral on C2", "improved, breakaway integral on C2")
    print(f"{'set':<10}{'model':<7}{'case':<6}{'ctrl Hz':>7}  {'eq. 3.37, PD':<33}"
          + "".join(f"{c + ' ':<33}{'verdict':<27}" for c in columns))
    misses = {c: {"thesis arm": 0, "prototype arm": 0} for c in columns}
    with ProcessPoolExecutor(2) as pool:
        for (cname, case, rate, model_error), (th, *others) in zip(jobs, pool.map(_integral_job, jobs)):
            line = f"{cname:<10}{'error' if model_error else 'exact':<7}{case:<6}{rate:>7g}  {fmt(th):<33}"
            for column, r in zip(columns, others):
                v = verdict(th, r)
                misses[column]["prototype arm" if case.startswith("xd") else "thesis arm"] += "MISS" in v
                line += f"{fmt(r):<33}{v:<27}"
            print(line, flush=True)
    n_thesis = sum(1 for job in jobs if not job[1].startswith("xd"))
    print(f"runs that miss a target, of {n_thesis} on x1..x3 and {len(jobs) - n_thesis} on x_d1..x_d4: "
          + "; ".join(f"{c} {m['thesis arm']} and {m['prototype arm']}" for c, m in misses.items()))


# The default study's runs: (model label, set, case, control rate).  "err+I2": x1..x3 with model
# error and an integral on controller 2 (MODEL_ERROR_GAINS2).
STUDY_JOBS = [(label, cname, case, rate)
              for label in ("exact", "error", "err+I2") for cname in CONDITION_SETS
              for case, spec in CASES.items() if not (label == "err+I2" and case.startswith("xd"))
              for rate in spec[5]]


def _study_job(job):
    label, cname, case, rate = job
    cond, model_error = CONDITION_SETS[cname], label != "exact"
    gains2 = MODEL_ERROR_GAINS2 if label == "err+I2" else None
    return tuple(run(case, cond, rule, rate, model_error, gains2) for rule in ("thesis", "improved", "rollout"))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--variants", action="store_true", help="the rule variants measured on the way; no JSON")
    parser.add_argument("--search", action="store_true", help="search the rule's parameters; no JSON")
    parser.add_argument("--integral", action="store_true",
                        help="every case with an integral on controller 2 as well; no JSON")
    parser.add_argument("--grid", action="store_true",
                        help="the whole grid of the rule's parameters, x_d1 first, then every run; no JSON")
    parser.add_argument("--samples", type=int, default=150, help="--search: random rules beyond the two grids")
    args = parser.parse_args()
    if args.samples < 0:
        parser.error("--samples must be 0 or more")
    if args.variants:
        variants()
        return
    if args.search:
        search(args.samples)
        return
    if args.integral:
        integral_everywhere()
        return
    if args.grid:
        grid()
        return
    summary = {}
    print(f"{'set':<10}{'model':<8}{'case':<6}{'ctrl Hz':>8}  {'eq. 3.37: final q1 / q2, switches, settling':<36}"
          f"{'improved rule':<36}{'improved rule + rollout':<36}verdicts (improved; + rollout)")
    misses = [0, 0]
    with ProcessPoolExecutor(2) as pool:
        for (label, cname, case, rate), (th, im, ro) in zip(STUDY_JOBS, pool.map(_study_job, STUDY_JOBS)):
            v_im, v_ro = verdict(th, im), verdict(th, ro)
            misses[0] += "MISS" in v_im
            misses[1] += "MISS" in v_ro
            print(f"{cname:<10}{label:<8}{case:<6}{rate:>8g}  {fmt(th):<36}{fmt(im):<36}{fmt(ro):<36}"
                  f"{v_im}; {v_ro}", flush=True)
            if cname == "realistic" and label == "exact" and rate == CASES[case][5][0]:
                summary[case] = {"thesis": th, "improved": ro}
    print(f"runs that miss a target, of {len(STUDY_JOBS)}: improved rule {misses[0]}, with the rollout {misses[1]}")
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
