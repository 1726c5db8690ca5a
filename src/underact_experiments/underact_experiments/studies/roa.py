"""Region of attraction: a grid of initial (q1, q2), at rest or at given velocities, to the
origin, for each switching rule.

    study roa [--grid 201] [--q1-range -3.1416 3.1416] [--q2-range ...] [--velocity DQ1 DQ2]
              [--rules thesis improved] [--duration 30] ...

Per rule: the final error (the larger |e| of the two joints after --duration), the time to
settle (both joints within --band to the end) and the switches, on the grid; the share of
the grid that converges (final error within --tolerance).  Writes roa.json and roa.png
(final error and settling time per rule, the converged set's boundary drawn on both, and
the thesis cases x1..x3 marked).
"""
from __future__ import annotations

import os

import numpy as np

from underact_core.cases import THESIS_CASES

from ..output import pyplot, results_dir, write_json
from ..runner import StudyError, runner_for, software_version
from .common import ORIGIN, add_common_arguments, check_common, jobs_for, rule


def add_arguments(p):
    add_common_arguments(p)
    p.add_argument("--grid", type=int, nargs="+", default=[201], metavar="N",
                   help="points per axis: N (square) or N1 N2 (default 201)")
    p.add_argument("--q1-range", type=float, nargs=2, default=[-np.pi, np.pi], metavar=("LO", "HI"))
    p.add_argument("--q2-range", type=float, nargs=2, default=[-np.pi, np.pi], metavar=("LO", "HI"))
    p.add_argument("--velocity", type=float, nargs=2, default=[0.0, 0.0], metavar=("DQ1", "DQ2"),
                   help="initial velocities of every grid point (default at rest)")
    p.add_argument("--rules", nargs="+", default=["thesis", "improved"])


def grid_states(a):
    n = a.grid * 2 if len(a.grid) == 1 else a.grid
    if len(n) != 2 or min(n) < 2:
        raise StudyError(f"--grid takes one or two numbers of at least 2, got {a.grid}")
    for name, r in (("--q1-range", a.q1_range), ("--q2-range", a.q2_range)):
        if not (np.all(np.isfinite(r)) and r[0] < r[1]):
            raise StudyError(f"{name} must be two finite numbers LO < HI, got {r}")
    if not np.all(np.isfinite(a.velocity)):
        raise StudyError(f"--velocity must be finite, got {a.velocity}")
    q1 = np.linspace(a.q1_range[0], a.q1_range[1], n[0])
    q2 = np.linspace(a.q2_range[0], a.q2_range[1], n[1])
    Q1, Q2 = np.meshgrid(q1, q2)           # rows: q2, columns: q1
    x0 = np.column_stack([Q1.ravel(), np.full(Q1.size, a.velocity[0]), Q2.ravel(), np.full(Q1.size, a.velocity[1])])
    return q1, q2, x0


def run(a) -> dict:
    cond, kw = check_common(a)
    rules = {name: rule(name) for name in a.rules}
    q1, q2, x0 = grid_states(a)
    out = results_dir(a.out or os.path.join("results", "roa"))
    chunk = a.chunk_size or 2048   # large batches run fastest (bench_batch); results do not depend on it
    shape = (len(q2), len(q1))
    plant = a.arm_parameters
    data = {"study": "roa", "seed": a.seed, "software": software_version(),
            "grid": {"q1": [a.q1_range[0], a.q1_range[1], len(q1)], "q2": [a.q2_range[0], a.q2_range[1], len(q2)],
                     "dq1": a.velocity[0], "dq2": a.velocity[1], "layout": "rows q2 ascending, columns q1 ascending"},
            "arm": a.arm, "conditions": cond.name, "control_rate": kw["rates"].control_rate,
            "physics_rate": kw["rates"].physics_rate, "duration": a.duration, "target": ORIGIN,
            "tolerance": a.tolerance, "band": a.band, "chunk_size": chunk, "rule_order": list(rules), "rules": {}}
    results = {}
    with runner_for(a) as runner:
        for name, sw in rules.items():
            jobs = jobs_for(x0, chunk, dict(plant=plant, x_desired=ORIGIN, duration=a.duration, switching=sw,
                                            band=a.band, **kw))
            results[name] = runner.run(jobs, desc=f"roa {name}")
    for name, r in results.items():
        converged = ~r["diverged"] & (r["final_error"] <= a.tolerance)
        data["rules"][name] = {
            "converged_share": float(converged.mean()),
            "final_error": r["final_error"].reshape(shape),
            "settling_time": r["settling_time"].reshape(shape),
            "switches": r["switches"].reshape(shape),
            "peak_torque": r["peak_torque"].reshape(shape),
            "thesis_cases": {c: _at(r, q1, q2, x) for c, x in THESIS_CASES.items()},
        }
    write_json(os.path.join(out, "roa.json"), data)
    plot(data, q1, q2, os.path.join(out, "roa.png"))
    summary = {n: round(v["converged_share"], 4) for n, v in data["rules"].items()}
    return {"out": out, "converged_share": summary}


def _at(r, q1, q2, x):
    """The grid point nearest a thesis case, if the grid holds it (at rest only)."""
    i, j = int(np.argmin(np.abs(q2 - x[2]))), int(np.argmin(np.abs(q1 - x[0])))
    if abs(q1[j] - x[0]) > 1e-9 or abs(q2[i] - x[2]) > 1e-9:
        return None
    k = i * len(q1) + j
    return {"final_error": r["final_error"][k], "settling_time": r["settling_time"][k], "switches": r["switches"][k]}


def plot(data, q1, q2, path):
    plt = pyplot()
    from matplotlib.colors import LogNorm
    rules = data.get("rule_order") or list(data["rules"])
    fig, axes = plt.subplots(2, len(rules), figsize=(4.2 * len(rules), 7.2), squeeze=False)
    extent = (q1[0], q1[-1], q2[0], q2[-1])
    tol = data["tolerance"]
    finite = [v for name in rules for v in np.ravel(np.asarray(data["rules"][name]["final_error"], dtype=float))
              if np.isfinite(v) and v > 0]
    lo = max(1e-6, min(finite, default=tol) * 0.9)      # one colour scale for every rule, spanning the data
    hi = max(2.0 * tol, max(finite, default=tol) * 1.1)
    for c, name in enumerate(rules):
        d = data["rules"][name]
        err = np.asarray(d["final_error"], dtype=float)
        settle = np.asarray(d["settling_time"], dtype=float)
        shown = np.clip(np.where(np.isfinite(err), err, hi), lo, hi)
        im = axes[0, c].imshow(shown, origin="lower", extent=extent, aspect="auto", cmap="viridis",
                               norm=LogNorm(lo, hi), interpolation="nearest")
        fig.colorbar(im, ax=axes[0, c], label="final error, worse joint (rad; diverged: top)")
        axes[0, c].set_title(f"{name}: {100 * d['converged_share']:.1f} % within {tol:g} rad", fontsize=9)
        im = axes[1, c].imshow(np.ma.masked_invalid(settle), origin="lower", extent=extent, aspect="auto",
                               cmap="magma", vmin=0.0, vmax=data["duration"], interpolation="nearest")
        fig.colorbar(im, ax=axes[1, c], label=f"time to settle (s, ±{data['band']:g} rad; blank: never)")
        for ax in axes[:, c]:
            conv = (np.isfinite(err) & (err <= tol)).astype(float)
            if 0 < conv.sum() < conv.size:
                ax.contour(q1, q2, conv, levels=[0.5], colors="white", linewidths=0.8)
            for case, x in THESIS_CASES.items():
                ax.plot(x[0], x[2], marker="x", color="red", ms=6)
                ax.annotate(case, (x[0], x[2]), color="red", fontsize=8, xytext=(3, 3), textcoords="offset points")
            ax.set_xlabel("q1(0) (rad)")
            ax.set_ylabel("q2(0) (rad)")
    fig.suptitle(f"region of attraction, {data['conditions']} set, {data['duration']:g} s, grid "
                 f"{len(q1)}x{len(q2)}; white: boundary of the converged set", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=72)
    plt.close(fig)
