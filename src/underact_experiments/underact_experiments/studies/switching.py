"""Switching: eq. 3.37 against the improved rule, alone and with the rollout supervisor over it
(underact_core.rollout), on exact states, in-process.

    study switching [--out DIR] [--cases x1 ... xd4] [--duration S] [--workers 2]

Cases: x1..x3 (Table 4.1, 30 s, 100 Hz control, the thesis gains) and xd1..xd4 (Table 5.1,
from rest at 0, 20 s, 1 kHz and 2048 Hz control, the prototype gains of
underact_core.control_laws.PROTOTYPE_GAINS: the thesis gains do not settle the Table 5.1 arm),
under both condition sets (underact_core.conditions), with the stick-slip plant at its default
1 kHz physics (2048 Hz: one step per period); once more with model error (the controllers use
the other table than the plant); once more with model error on x1..x3 with an integral on
controller 2's elbow error (the outer loop's PID option: ki 225, clamp 0.2 rad s;
MODEL_ERROR_GAINS2).  Per run: final |e| of q1 / q2 (rad), switches, settling time (both
joints within +-0.05 rad to the end, underact_core.metrics.both_joints_settling_time, s), for
eq. 3.37, the improved rule and the improved rule with the rollout, on --workers processes;
then how many runs miss a target.

Last line: JSON {case: {"thesis": {"final": [q1, q2], "switches": n, "settling": s},
"improved": {...}}} for the cases under `realistic` without model error (xd cases at 1 kHz),
where "improved" is the improved rule with the rollout: the rule that meets the targets
(docs/friction.md, "The rollout supervisor").

--out DIR writes DIR/switching.json: {"command": the command line, "runs": [one row per run
with the PD outer loops: {"case", "control_rate", "conditions", "rule" ("thesis", "improved"
or "rollout"), "final": [e1, e2], "switches", "settling" (s or null), "model_error"}]}.  The
runs with the integral on controller 2 are not rows of it (a row does not name the gains).

    study switching --sensing ideal board board-deadband [--out DIR] ...

runs the default study once per sensing (underact_experiments.sensing: the exact state; the
board's encoders and the driver's 50 Hz filter at the control rate with the controllers'
rest-speed deadband 0; the same with the deadband that sensing gives); each row of
switching.json then has a "sensing" field, and the last line's summary is the first
sensing's.  Default: ideal alone, the study as before.

    study switching --variants

prints instead the rule variants measured on the way to the improved rule (x1 and xd1,
`realistic`, the cases whose elbow starts on target), one line each; no JSON.

    study switching --integral

runs every case (both sets, every rate, without and with model error) with eq. 3.37 on PD
outer loops against the improved rule on PD and the improved rule with an integral on
controller 2's elbow error everywhere (ki = that case's kp2, clamp 0.2 rad s), plain and in
its breakaway form (it builds up only while the elbow is at rest away from its target), one
line each, then the count of runs that miss a target; no JSON.

    study switching --search [--samples 150]

searches the rule's own parameters (SwitchingConfig) for one that meets all three targets on
the four variant cases: the velocity weights on a grid, eq. 3.37's energies with hysteresis
and dwell on a grid, and a seeded random sample of weights x hysteresis ratio x entry scale x
dwell x shoulder terminal radius (the other fields as in the improved rule).  One line per
rule, '!' after a cell that misses a target, then the earliest xd1 1 kHz settling found,
overall and among the rules that meet the targets on the other three cases; no JSON.

    study switching --grid

runs the whole grid of GRID (2880 rules) on xd1 at 1 kHz under `realistic`, then each rule
that meets the three targets there on every run of the study that needs no integral (x1..x3
with model error are left out), x1 and xd3 first, until its first miss; one line per such
rule, then how many met all; no JSON.

The targets, against eq. 3.37 on the same run: final |e| of both joints within 5 mrad, at
least 5 times fewer switches, settled no later.
"""
from __future__ import annotations

import contextlib
import functools
import itertools
import os
import random
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace

from underact_core.cases import PROTOTYPE_CASES, THESIS_CASES
from underact_core.closed_loop import simulate
from underact_core.conditions import CONDITION_SETS, REALISTIC
from underact_core.control_laws import (COLLOCATED, NONCOLLOCATED, PROTOTYPE_GAINS, THESIS_GAINS, OuterLoopGains,
                                        pd_gains)
from underact_core.metrics import both_joints_settling_time
from underact_core.model import PROTOTYPE_ARM, SIMULATION_ARM
from underact_core.rollout import RolloutConfig
from underact_core.switching import IMPROVED_SWITCHING, SWITCHING_RULES, SwitchingConfig

from ..output import results_dir, write_json
from ..sensing import SENSINGS, sensing_kwargs
from ..runner import StudyError

SORT_SUMMARY_KEYS = False     # the last line's keys in the order the study builds them
ORIGIN = (0.0, 0.0, 0.0, 0.0)
# name: (plant, model-error controller table, x0, x_desired, duration, control rates, gains)
CASES = {
    **{case: (SIMULATION_ARM, PROTOTYPE_ARM, x0, ORIGIN, 30.0, (100.0,), pd_gains(THESIS_GAINS))
       for case, x0 in THESIS_CASES.items()},
    **{case: (PROTOTYPE_ARM, SIMULATION_ARM, ORIGIN, xd, 20.0, (1000.0, 2048.0), pd_gains(PROTOTYPE_GAINS))
       for case, xd in PROTOTYPE_CASES.items()},
}
RULES = ("thesis", "improved", "rollout")

# Model error on x1..x3 (Table 5.1 controllers, Table 4.1 arm): controller 2 with an integral on the
# elbow error, so that its torque grows until the stuck elbow breaks loose (docs/friction.md, "The rollout supervisor").
MODEL_ERROR_GAINS2 = OuterLoopGains(*THESIS_GAINS[NONCOLLOCATED], ki=THESIS_GAINS[NONCOLLOCATED][0],
                                    integral_limit=0.2)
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
    "improved, weights 1/kp (prototype gains)": replace(IMPROVED_SWITCHING,
                                                        velocity_weight1=1 / PROTOTYPE_GAINS[COLLOCATED][0],
                                                        velocity_weight2=1 / PROTOTYPE_GAINS[NONCOLLOCATED][0]),
    "improved, weight1 1/kp1 (prototype gains)": replace(IMPROVED_SWITCHING,
                                                         velocity_weight1=1 / PROTOTYPE_GAINS[COLLOCATED][0]),
    "eq. 3.37 energies, terminal phase, dwell 10 ms": SwitchingConfig(min_dwell=0.01, terminal_radius=0.004,
                                                                      terminal_shoulder_radius=0.1),
}
VARIANT_CASES = (("x1", 100.0), ("xd1", 1000.0), ("xd1", 2048.0), ("xd3", 1000.0))


def add_arguments(p):
    p.add_argument("--out", default=None, metavar="DIR", help="write DIR/switching.json, every run as a row")
    p.add_argument("--cases", nargs="+", default=list(CASES), metavar="CASE",
                   help=f"the default study's cases (default all: {' '.join(CASES)})")
    p.add_argument("--duration", type=float, default=None,
                   help="s per run of the default study (default each case's: 30 for x1..x3, 20 for xd1..xd4)")
    p.add_argument("--workers", type=int, default=2, help="worker processes (default 2; 0: in this process)")
    p.add_argument("--variants", action="store_true", help="the rule variants measured on the way; no JSON")
    p.add_argument("--search", action="store_true", help="search the rule's parameters; no JSON")
    p.add_argument("--integral", action="store_true",
                   help="every case with an integral on controller 2 as well; no JSON")
    p.add_argument("--grid", action="store_true",
                   help="the whole grid of the rule's parameters, xd1 first, then every run; no JSON")
    p.add_argument("--samples", type=int, default=150, help="--search: random rules beyond the two grids")
    p.add_argument("--sensing", nargs="+", default=["ideal"], choices=SENSINGS,
                   help="the default study once per sensing (default ideal: the exact state)")


def one_run(case, conditions, rule, control_rate, model_error=False, gains2=None, duration=None, sensing="ideal"):
    """One run; rule: a SwitchingConfig, a preset's name, or "rollout" (the improved rule with
    the rollout supervisor over it, underact_core.rollout); sensing: what the controllers see
    (underact_experiments.sensing)."""
    plant, other, x0, xd, case_duration, _, gains = CASES[case]
    rollout = RolloutConfig() if rule == "rollout" else None
    config = rule if isinstance(rule, SwitchingConfig) else SWITCHING_RULES["improved" if rollout else rule]
    if gains2 is not None:
        gains = {**gains, "gains2": gains2}
    tr = simulate(plant, x0, xd, duration or case_duration, controller_model=other if model_error else None,
                  switching=config, rollout=rollout, **gains, **conditions.simulate_kwargs(control_rate),
                  **sensing_kwargs(sensing, control_rate))
    final = [abs(tr.x[-1][0] - xd[0]), abs(tr.x[-1][2] - xd[2])]
    settling = both_joints_settling_time(tr.t, tr.x, xd)
    return {"final": [round(v, 5) for v in final], "switches": tr.switches,
            "settling": None if settling is None else round(settling, 3)}


def verdict(th, im):
    ok_err = max(im["final"]) <= 0.005
    ok_sw = im["switches"] * 5 <= th["switches"]
    ok_settle = im["settling"] is not None and (th["settling"] is None or im["settling"] <= th["settling"])
    return " ".join(f"{k}:{'ok' if v else 'MISS'}" for k, v in (("err", ok_err), ("5x", ok_sw), ("settle", ok_settle)))


def fmt(r):
    """A run's cell: final |e| of q1 / q2, switches, settling."""
    s = "never" if r["settling"] is None else f"{r['settling']:.2f}"
    return f"{r['final'][0]:.4f} / {r['final'][1]:.4f}  {r['switches']:5d}  {s:>6}"


@contextlib.contextmanager
def mapper(workers: int):
    """map() over `workers` processes, or in this process with 0."""
    if workers == 0:
        yield map
        return
    with ProcessPoolExecutor(workers) as pool:
        yield pool.map


def controller2_blocks(case, conditions, rule, control_rate):
    """Before settling: the switches, and the longest controller-2 block (start s, length s, and the
    elbow's error and velocity at its start); what the xd1 paragraph of docs/friction.md quotes."""
    plant, _, x0, xd, duration, _, gains = CASES[case]
    tr = simulate(plant, x0, xd, duration, switching=rule, **gains, **conditions.simulate_kwargs(control_rate))
    settle = both_joints_settling_time(tr.t, tr.x, xd)
    end = len(tr.active) if settle is None else sum(1 for t in tr.t[:-1] if t < settle)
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
    """One line per rule variant: x1 and xd1 (and xd3, the case that diverged) under `realistic`."""
    print(f"{'variant':<50}" + "".join(f"{c + ' ' + format(r, 'g') + ' Hz':<34}" for c, r in VARIANT_CASES))
    for name, config in VARIANTS.items():
        cells = [fmt(one_run(case, REALISTIC, config, rate)) for case, rate in VARIANT_CASES]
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
    return one_run(case, CONDITION_SETS[cname], "thesis", rate, model_error)


def searched(fields: dict):
    """One rule of the search on the four variant cases: (fields, cells, verdicts per case)."""
    config = replace(IMPROVED_SWITCHING, **fields)
    cells, verdicts = [], []
    for case, rate in VARIANT_CASES:
        th = thesis_run(case, rate)
        im = one_run(case, REALISTIC, config, rate)
        cells.append(im)
        verdicts.append("MISS" not in verdict(th, im))
    return fields, cells, verdicts


def search(samples: int, workers: int):
    print("rule fields (the rest as in the improved rule); per case: worse final |e|, switches, settling "
          "('!': misses a target against eq. 3.37)")
    print("cases: " + ", ".join(f"{c} {r:g} Hz" for c, r in VARIANT_CASES))
    xd1_1k = VARIANT_CASES.index(("xd1", 1000.0))
    best_any = best_others = None
    with mapper(workers) as pmap:
        for fields, cells, ok in pmap(searched, search_space(samples)):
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
    print(f"xd1 at 1 kHz: eq. 3.37 settles at {baseline} s; earliest found {best_any}; earliest among the rules "
          f"that meet the targets on the other three cases {best_others}")


# --grid: the whole grid (6 x 6 x 4 x 5 x 4 = 2880 rules), the other fields as in the improved rule.
GRID = {"velocity_weight1": (1 / 4, 1 / 9, 1 / 25, 1 / 49, 1 / 100, 1 / 196),
        "velocity_weight2": (1 / 4, 1 / 25, 1 / 100, 1 / 225, 1 / 900, 1 / 2500),
        "hysteresis_ratio": (0.5, 1.0, 2.0, 3.0),
        "hysteresis_scale_to_noncollocated": (0.0, 0.1, 0.25, 0.5, 1.0),
        "min_dwell": (0.0, 0.005, 0.01, 0.02)}


def _grid_xd1(fields):
    return fields, one_run("xd1", REALISTIC, replace(IMPROVED_SWITCHING, **fields), 1000.0)


def grid_runs() -> list:
    """Every run of the study that needs no integral (x1..x3 with model error need one whatever
    the rule), x1 and xd3 first: they are where the rules that settle xd1 early fail."""
    jobs = [(cname, case, rate, model_error) for model_error in (False, True) for cname in CONDITION_SETS
            for case, spec in CASES.items() for rate in spec[5] if not (model_error and not case.startswith("xd"))]
    return sorted(jobs, key=lambda j: (j[1] != "x1", j[1] != "xd3", j[1] != "xd1"))


def _grid_first_miss(fields):
    """The rule on grid_runs() until its first miss: (fields, runs met, the missed run or None)."""
    config = replace(IMPROVED_SWITCHING, **fields)
    for n, job in enumerate(grid_runs()):
        cname, case, rate, model_error = job
        try:
            im = one_run(case, CONDITION_SETS[cname], config, rate, model_error)
        except (ValueError, OverflowError, ZeroDivisionError):     # diverged until the model's math failed
            return fields, n, (job, "diverged")
        v = verdict(thesis_run(case, rate, cname, model_error), im)
        if "MISS" in v:
            return fields, n, (job, f"{fmt(im)}  {v}")
    return fields, len(grid_runs()), None


def grid(workers: int):
    """Stage 1: all of GRID on xd1 at 1 kHz under `realistic`; stage 2: the rules that meet the
    three targets there, on every run that needs no integral, each until its first miss."""
    rules = [dict(zip(GRID, values)) for values in itertools.product(*GRID.values())]
    baseline = thesis_run("xd1", 1000.0)
    with mapper(workers) as pmap:
        stage1 = list(pmap(_grid_xd1, rules))
        met = [f for f, r in stage1 if "MISS" not in verdict(baseline, r)]
        print(f"stage 1: {len(rules)} rules on xd1 at 1 kHz, `realistic`; {len(met)} meet the three targets "
              f"against eq. 3.37 ({fmt(baseline)})", flush=True)
        n_runs = len(grid_runs())
        passed = []
        for fields, n, first in pmap(_grid_first_miss, met):
            where = "all met" if first is None else f"first miss {'/'.join(map(str, first[0]))}: {first[1]}"
            print(f"  {n:2d} of {n_runs} met  { {k: round(v, 5) for k, v in fields.items()} }  {where}", flush=True)
            if first is None:
                passed.append(fields)
    print(f"stage 2: {len(passed)} of {len(met)} rules meet the targets on all {n_runs} runs")


def integral_gains2(case, breakaway: bool = False) -> OuterLoopGains:
    """Controller 2's gains of a case with an integral of gain kp2 and clamp 0.2 rad s: the
    plain one, or (breakaway) one that builds up only while the elbow is at rest more than
    the terminal radius (0.004 rad) away (BREAKAWAY_INTEGRAL)."""
    g = CASES[case][6]["gains2"]
    extra = BREAKAWAY_INTEGRAL if breakaway else {}
    return OuterLoopGains(g.kp, g.kv, ki=g.kp, integral_limit=0.2, **extra)


def _integral_job(job):
    cname, case, rate, model_error = job
    cond = CONDITION_SETS[cname]
    return (one_run(case, cond, "thesis", rate, model_error), one_run(case, cond, "improved", rate, model_error),
            one_run(case, cond, "improved", rate, model_error, integral_gains2(case)),
            one_run(case, cond, "improved", rate, model_error, integral_gains2(case, breakaway=True)))


def integral_everywhere(workers: int):
    jobs = [(cname, case, rate, model_error) for model_error in (False, True) for cname in CONDITION_SETS
            for case, spec in CASES.items() for rate in spec[5]]
    columns = ("improved, PD", "improved, integral on C2", "improved, breakaway integral on C2")
    print(f"{'set':<10}{'model':<7}{'case':<6}{'ctrl Hz':>7}  {'eq. 3.37, PD':<33}"
          + "".join(f"{c + ' ':<33}{'verdict':<27}" for c in columns))
    misses = {c: {"thesis arm": 0, "prototype arm": 0} for c in columns}
    with mapper(workers) as pmap:
        for (cname, case, rate, model_error), (th, *others) in zip(jobs, pmap(_integral_job, jobs)):
            line = f"{cname:<10}{'error' if model_error else 'exact':<7}{case:<6}{rate:>7g}  {fmt(th):<33}"
            for column, r in zip(columns, others):
                v = verdict(th, r)
                misses[column]["prototype arm" if case.startswith("xd") else "thesis arm"] += "MISS" in v
                line += f"{fmt(r):<33}{v:<27}"
            print(line, flush=True)
    n_thesis = sum(1 for job in jobs if not job[1].startswith("xd"))
    print(f"runs that miss a target, of {n_thesis} on x1..x3 and {len(jobs) - n_thesis} on xd1..xd4: "
          + "; ".join(f"{c} {m['thesis arm']} and {m['prototype arm']}" for c, m in misses.items()))


def study_jobs(cases, duration=None, sensings=("ideal",)) -> list:
    """The default study's runs: (model label, set, case, control rate, duration, sensing).
    "err+I2": x1..x3 with model error and an integral on controller 2 (MODEL_ERROR_GAINS2)."""
    return [(label, cname, case, rate, duration, sensing)
            for sensing in sensings
            for label in ("exact", "error", "err+I2") for cname in CONDITION_SETS
            for case in cases if not (label == "err+I2" and case.startswith("xd"))
            for rate in CASES[case][5]]


def _study_job(job):
    label, cname, case, rate, duration, sensing = job
    cond, model_error = CONDITION_SETS[cname], label != "exact"
    gains2 = MODEL_ERROR_GAINS2 if label == "err+I2" else None
    return tuple(one_run(case, cond, rule, rate, model_error, gains2, duration, sensing) for rule in RULES)


def check(a):
    modes = [name for name in ("variants", "search", "integral", "grid") if getattr(a, name)]
    if len(modes) > 1:
        raise StudyError(f"--{modes[0]} and --{modes[1]} are two studies: give one")
    if modes and (a.out is not None or a.duration is not None or a.cases != list(CASES) or a.sensing != ["ideal"]):
        raise StudyError(f"--out, --cases, --duration and --sensing belong to the default study, not --{modes[0]}")
    if a.samples < 0:
        raise StudyError(f"--samples must be 0 or more, got {a.samples}")
    if a.workers < 0:
        raise StudyError(f"--workers must be 0 or more, got {a.workers}")
    unknown = [c for c in a.cases if c not in CASES]
    if unknown:
        raise StudyError(f"unknown case {unknown[0]!r} (one of {', '.join(CASES)})")
    if a.duration is not None and not (a.duration > 0 and a.duration < float("inf")):
        raise StudyError(f"--duration must be a positive number of seconds, got {a.duration}")
    return modes[0] if modes else None


def run(a):
    mode = check(a)
    if mode == "variants":
        return variants()
    if mode == "search":
        return search(a.samples, a.workers)
    if mode == "integral":
        return integral_everywhere(a.workers)
    if mode == "grid":
        return grid(a.workers)
    out = results_dir(a.out) if a.out is not None else None
    sensings = list(dict.fromkeys(a.sensing))
    jobs = study_jobs(list(dict.fromkeys(a.cases)), a.duration, sensings)
    summary, rows = {}, []
    print(f"{'sensing':<16}{'set':<10}{'model':<8}{'case':<6}{'ctrl Hz':>8}  {'eq. 3.37: final q1 / q2, switches, settling':<36}"
          f"{'improved rule':<36}{'improved rule + rollout':<36}verdicts (improved; + rollout)")
    misses = [0, 0]
    with mapper(a.workers) as pmap:
        for (label, cname, case, rate, _, sensing), results in zip(jobs, pmap(_study_job, jobs)):
            th, im, ro = results
            v_im, v_ro = verdict(th, im), verdict(th, ro)
            misses[0] += "MISS" in v_im
            misses[1] += "MISS" in v_ro
            print(f"{sensing:<16}{cname:<10}{label:<8}{case:<6}{rate:>8g}  {fmt(th):<36}{fmt(im):<36}{fmt(ro):<36}"
                  f"{v_im}; {v_ro}", flush=True)
            if cname == "realistic" and label == "exact" and rate == CASES[case][5][0] and sensing == sensings[0]:
                summary[case] = {"thesis": th, "improved": ro}
            if label != "err+I2":
                rows += [{"case": case, "control_rate": rate, "conditions": cname, "rule": rule, **r,
                          "model_error": label == "error", **({} if sensing == "ideal" else {"sensing": sensing})}
                         for rule, r in zip(RULES, results)]
    print(f"runs that miss a target, of {len(jobs)}: improved rule {misses[0]}, with the rollout {misses[1]}")
    if out is not None:
        write_json(os.path.join(out, "switching.json"), {"command": a.command, "runs": rows})
    return summary
