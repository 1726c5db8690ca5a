"""Gains: a grid over the outer loops' natural frequencies and damping ratios, each gain set
run on the thesis cases; the Pareto front of settling time against peak torque and switches.

    study gains [--wn1 4 5.5 7 8.5 10] [--wn2 10 12.5 15 17.5 20] [--zeta1 0.7 1] [--zeta2 0.7 1]
                [--cases x1 x2 x3] [--rule thesis] ...

A gain set is kp = wn^2, kv = 2 zeta wn per controller (PD).  Its figures over the cases:
settling time = the slowest case's (never: infinite), peak torque = the largest |command|,
switches = the sum; it converges if every case ends within --tolerance.  Among the sets that
converge, the Pareto front minimises all three figures.  The chosen set is the front's
fastest one whose peak torque is within --torque-budget (default the 1.41 N m stall torque),
else the front's fastest.  Writes gains.json, gains.png and chosen_gains.yaml, a params file
the controller nodes load unchanged (`bringup --gains results/gains/chosen_gains.yaml`).
"""
from __future__ import annotations

import itertools
import os

import numpy as np

from underact_core.batch import BatchGains
from underact_core.cases import THESIS_CASES

from ..output import pyplot, results_dir, write_json
from ..runner import StudyError, runner_for, software_version
from .common import ORIGIN, add_common_arguments, check_common, jobs_for, rule


def add_arguments(p):
    add_common_arguments(p)
    p.add_argument("--wn1", type=float, nargs="+", default=[4.0, 5.5, 7.0, 8.5, 10.0], help="rad/s, controller 1")
    p.add_argument("--wn2", type=float, nargs="+", default=[10.0, 12.5, 15.0, 17.5, 20.0], help="rad/s, controller 2")
    p.add_argument("--zeta1", type=float, nargs="+", default=[0.7, 1.0])
    p.add_argument("--zeta2", type=float, nargs="+", default=[0.7, 1.0])
    p.add_argument("--cases", nargs="+", default=sorted(THESIS_CASES))
    p.add_argument("--rule", default="thesis", help="switching rule: thesis (default) or improved")
    p.add_argument("--torque-budget", type=float, default=1.41, help="N m, for the choice (default 1.41)")


def pareto_front(points: np.ndarray) -> np.ndarray:
    """Indices of the rows not dominated by another (all columns minimised), in row order."""
    keep = []
    for i, p in enumerate(points):
        dominated = np.any(np.all(points <= p, axis=1) & np.any(points < p, axis=1))
        if not dominated:
            keep.append(i)
    return np.array(keep, dtype=int)


def run(a) -> dict:
    cond, kw = check_common(a)
    for name in ("wn1", "wn2", "zeta1", "zeta2"):
        v = getattr(a, name)
        if not all(np.isfinite(x) and x > 0 for x in v):
            raise StudyError(f"--{name} must be positive numbers, got {v}")
    unknown = [c for c in a.cases if c not in THESIS_CASES]
    if unknown:
        raise StudyError(f"unknown case {unknown[0]!r} (one of {', '.join(sorted(THESIS_CASES))})")
    software = software_version()          # before the run: the code that computed it
    sets = list(itertools.product(a.wn1, a.zeta1, a.wn2, a.zeta2))
    n_sets, n_cases = len(sets), len(a.cases)
    g = np.array(sets)
    kp1, kv1 = g[:, 0] ** 2, 2.0 * g[:, 1] * g[:, 0]
    kp2, kv2 = g[:, 2] ** 2, 2.0 * g[:, 3] * g[:, 2]
    # arm k = set (k // cases), case (k % cases)
    x0 = np.array([THESIS_CASES[c] for _ in range(n_sets) for c in a.cases])
    rep = lambda v: np.repeat(v, n_cases)  # noqa: E731
    gains1, gains2 = BatchGains(rep(kp1), rep(kv1)), BatchGains(rep(kp2), rep(kv2))
    out = results_dir(a.out or os.path.join("results", "gains"))
    chunk = a.chunk_size or 64 * n_cases
    idx = lambda s, e: np.arange(s, e)  # noqa: E731
    jobs = jobs_for(x0, chunk, dict(plant=a.arm_parameters, x_desired=ORIGIN, duration=a.duration,
                                    switching=rule(a.rule), band=a.band, **kw),
                    per_arm=lambda s, e: {"gains1": gains1.take(idx(s, e)), "gains2": gains2.take(idx(s, e))})
    with runner_for(a) as runner:
        r = runner.run(jobs, desc="gains")
    shape = (n_sets, n_cases)
    err = r["final_error"].reshape(shape)
    settle = np.where(np.isnan(r["settling_time"]), np.inf, r["settling_time"]).reshape(shape).max(axis=1)
    peak = r["peak_torque"].reshape(shape).max(axis=1)
    switches = r["switches"].reshape(shape).sum(axis=1)
    converged = np.all(np.isfinite(err) & (err <= a.tolerance), axis=1) & np.isfinite(settle)
    cand = np.flatnonzero(converged)
    front = cand[pareto_front(np.column_stack([settle[cand], peak[cand], switches[cand]]))] if cand.size else cand
    chosen = None
    if front.size:
        within = front[peak[front] <= a.torque_budget]
        pool = within if within.size else front
        chosen = int(pool[np.lexsort((np.arange(pool.size), switches[pool], settle[pool]))[0]])
    table = [{"wn1": s[0], "zeta1": s[1], "wn2": s[2], "zeta2": s[3], "kp1": kp1[i], "kv1": kv1[i],
              "kp2": kp2[i], "kv2": kv2[i], "settling_time": settle[i], "peak_torque": peak[i],
              "switches": int(switches[i]), "converged": bool(converged[i]), "final_error": err[i]}
             for i, s in enumerate(sets)]
    data = {"study": "gains", "seed": a.seed, "software": software, "arm": a.arm, "rule": a.rule,
            "conditions": cond.name, "control_rate": kw["rates"].control_rate,
            "physics_rate": kw["rates"].physics_rate, "duration": a.duration, "cases": a.cases,
            "tolerance": a.tolerance, "band": a.band, "torque_budget": a.torque_budget,
            "grid": {"wn1": a.wn1, "zeta1": a.zeta1, "wn2": a.wn2, "zeta2": a.zeta2}, "chunk_size": chunk,
            "sets": table, "pareto_front": front, "chosen": chosen}
    write_json(os.path.join(out, "gains.json"), data)
    if chosen is not None:
        write_gains_yaml(os.path.join(out, "chosen_gains.yaml"), table[chosen], a)
    plot(settle, peak, switches, converged, front, chosen, os.path.join(out, "gains.png"))
    return {"out": out, "sets": n_sets, "converged": int(converged.sum()), "pareto": int(front.size),
            "chosen": None if chosen is None else {k: table[chosen][k] for k in
                                                   ("wn1", "zeta1", "wn2", "zeta2", "settling_time", "peak_torque",
                                                    "switches")}}


def write_gains_yaml(path, row, a):
    text = (f"# Chosen by study gains ({a.rule} rule, {a.conditions} set, {a.arm} arm, cases {' '.join(a.cases)}):\n"
            f"# wn1 {row['wn1']:g} rad/s, zeta1 {row['zeta1']:g}; wn2 {row['wn2']:g} rad/s, zeta2 {row['zeta2']:g}.\n"
            f"# Slowest case settles in {row['settling_time']:.2f} s, peak |torque| {row['peak_torque']:.3f} N m,\n"
            f"# {row['switches']} switches over the cases.  Load with: bringup --gains {path}\n"
            "controller1:\n  ros__parameters:\n"
            f"    kp: {float(row['kp1'])!r}\n    kv: {float(row['kv1'])!r}\n"
            "controller2:\n  ros__parameters:\n"
            f"    kp: {float(row['kp2'])!r}\n    kv: {float(row['kv2'])!r}\n")
    with open(path, "w") as f:
        f.write(text)


def plot(settle, peak, switches, converged, front, chosen, path):
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 4))
    c = np.flatnonzero(converged)
    sc = ax.scatter(settle[c], peak[c], c=switches[c], cmap="viridis", s=18, label="converged sets")
    fig.colorbar(sc, ax=ax, label="switches (sum over the cases)")
    if front.size:
        o = front[np.argsort(settle[front])]
        ax.plot(settle[o], peak[o], "o", mfc="none", mec="red", ms=8, label="Pareto front")
    if chosen is not None:
        ax.plot(settle[chosen], peak[chosen], "*", color="red", ms=14, label="chosen")
    ax.set_xlabel("settling time of the slowest case (s)")
    ax.set_ylabel("peak |torque| (N m)")
    ax.set_title(f"{converged.sum()} of {len(settle)} gain sets converge", fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=72)
    plt.close(fig)
