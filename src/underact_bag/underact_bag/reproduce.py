"""reproduce_thesis: run the thesis's simulation cases through the node graph, record each
to bags/, analyse each, and put our Table 4.2 beside the thesis's.

Cases (chapter IV): x1(0) = [2,0,0,0], x2(0) = [0,0,2,0], x3(0) = [2,0,2,0], target the
origin, 30 s, sampling 0.01 s, with the PD and the PID outer loop.  Every run goes through
the bringup (underact_bringup.graph.sim_graph: plant, both controllers, supervisor,
reference and the recorder, as separate processes in lockstep).

The thesis gives one figure per case; ours are per joint, and the case's figure is the
worse joint's (largest overshoot in percent, latest settling, largest steady-state error).

Hook for the prototype runs (chapter V, x_d1..x_d4 from rest, 20 s): a case kind has a
graph builder; PROTOTYPE_KIND has none yet (the board driver / emulator graph is a later
step) and `--prototype` says so.  To add it, give GRAPH_BUILDERS["prototype"] a function
(case, outer_loop, duration, bag path) -> [NodeSpec] built on underact_bringup.

usage: reproduce_thesis [--cases x1 x2 x3] [--outer-loops pd pid] [--duration 30]
                        [--band 0.05] [--steady-window 1] [--out-dir bags/] [--no-figures]
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time

from underact_core.metrics import DEFAULT_BAND, DEFAULT_STEADY_WINDOW

from .analysis import analyze
from .bagfile import default_bag_name
from .runinfo import default_bag_dir

# Table 4.2 as printed (thesis-notes.md): (overshoot %, settling time s, steady-state error rad)
THESIS_TABLE_4_2 = {
    ("pd", "x1"): (100.0, 4.0, 0.01), ("pd", "x2"): (100.0, 5.0, 0.01), ("pd", "x3"): (350.0, 5.0, 0.015),
    ("pid", "x1"): (125.0, 10.0, 0.02), ("pid", "x2"): (110.0, 17.0, 0.015), ("pid", "x3"): (350.0, 18.0, 0.01),
}
SIM_CASES = ("x1", "x2", "x3")
OUTER_LOOPS = ("pd", "pid")
PROTOTYPE_KIND = "prototype"


class CaseFailed(RuntimeError):
    pass


def sim_case_specs(case: str, outer_loop: str, duration: float, bag_path: str, control_rate: float = 100.0):
    from underact_bringup.graph import THESIS_CASES, RunConfig, sim_graph
    run = RunConfig(scenario=f"thesis_{case}_{outer_loop}", initial_state=THESIS_CASES[case],
                    duration=duration, outer_loop=outer_loop, control_rate=control_rate, record=bag_path)
    return sim_graph(run)


GRAPH_BUILDERS = {"sim": sim_case_specs, PROTOTYPE_KIND: None}


def run_case(case: str, outer_loop: str, duration: float, out_dir: str, kind: str = "sim",
             timeout: float = 600.0, control_rate: float = 100.0) -> str:
    """Run one case through the bringup, recording it; returns the bag's path."""
    from underact_bringup.bringup import run_graph
    builder = GRAPH_BUILDERS.get(kind)
    if builder is None:
        raise CaseFailed(f"{kind} runs are not available yet (board driver / emulator graph: a later step)")
    bag = os.path.join(out_dir, default_bag_name(f"thesis_{case}_{outer_loop}"))
    specs = builder(case, outer_loop, duration, bag, control_rate)
    code, group = run_graph(specs, output=None, timeout=timeout)
    if code != 0 or not os.path.exists(bag):
        tail = "\n".join(f"  [{k}] {line}" for k, lines in group.lines.items() for line in lines[-3:])
        raise CaseFailed(f"case {case} ({outer_loop}) ended with code {code}:\n{tail}")
    return bag


def case_figures(fig: dict) -> tuple:
    """(overshoot %, settling s or None, steady-state error rad) of a case: the worse joint's."""
    joints = fig["joints"].values()
    overshoot = max((j["overshoot_percent"] or 0.0) for j in joints)
    settling = None if any(j["settling_time"] is None for j in joints) else max(j["settling_time"] for j in joints)
    steady = max(j["steady_state_error"] for j in joints)
    return overshoot, settling, steady


def _fmt(v, fmt, unit=""):
    return "never" if v is None else f"{format(v, fmt)}{unit}"


def report_markdown(results: list, band: float, steady_window: float, duration: float) -> str:
    lines = ["# Thesis Table 4.2, reproduced through the node graph", "",
             f"Simulation cases of chapter IV, target the origin, {duration:g} s, lockstep at 100 Hz, "
             f"thesis gains (Kp1 49, Kv1 14, Kp2 225, Kv2 30). Our settling band is +-{band:g} rad (the "
             f"thesis does not state its band); steady-state error = mean |e| over the last {steady_window:g} s; "
             f"overshoot in % of the initial error (a joint that starts on target: of the case's step). "
             "A case's figure is its worse joint's; per-joint values follow as shoulder / elbow.", "",
             "| outer loop | case | overshoot thesis | overshoot ours | settling thesis | settling ours | "
             "steady-state error thesis | steady-state error ours | switches | max torque (N m) |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in results:
        fig = r["figures"]
        th = THESIS_TABLE_4_2.get((r["outer_loop"], r["case"]))
        ov, st, ss = case_figures(fig)
        js = list(fig["joints"].values())
        per = lambda key, fmt: " / ".join(_fmt(j[key], fmt) for j in js)  # noqa: E731
        lines.append(
            f"| {r['outer_loop'].upper()} | {r['case']}(0) | {th[0]:g} % | {ov:.0f} % ({per('overshoot_percent', '.0f')}) | "
            f"{th[1]:g} s | {_fmt(st, '.2f', ' s')} ({per('settling_time', '.2f')}) | {th[2]:g} rad | "
            f"{ss:.4f} rad ({per('steady_state_error', '.4f')}) | {fig['switches']} | {fig['max_abs_torque']:.3f} |")
    lines += ["", "## Figures", ""]
    for r in results:
        lines.append(f"### {r['outer_loop'].upper()}, {r['case']}(0)  ({os.path.basename(r['bag'])})")
        lines.append("")
        for key in ("angles", "velocities", "torque", "active"):
            if key in r["figures"]["paths"]:
                lines.append(f"![{key}]({os.path.basename(r['figures']['paths'][key])})")
        lines.append("")
    return "\n".join(lines)


def reproduce(cases=SIM_CASES, outer_loops=OUTER_LOOPS, duration: float = 30.0, out_dir: str | None = None,
              band: float = DEFAULT_BAND, steady_window: float = DEFAULT_STEADY_WINDOW, figures: bool = True,
              log=print) -> dict:
    """Run, record and analyse every case; write the report; returns {'results', 'report', 'json'}."""
    out_dir = os.path.abspath(out_dir or default_bag_dir())
    os.makedirs(out_dir, exist_ok=True)
    results = []
    for outer_loop in outer_loops:
        for case in cases:
            log(f"reproduce_thesis: running {case}(0) with the {outer_loop.upper()} outer loop ({duration:g} s)")
            started = time.monotonic()
            bag = run_case(case, outer_loop, duration, out_dir)
            fig = analyze(bag, band=band, steady_window=steady_window, figures=figures)
            log(f"reproduce_thesis:   {os.path.basename(bag)} in {time.monotonic() - started:.1f} s; "
                f"overshoot {case_figures(fig)[0]:.0f} %, settling {_fmt(case_figures(fig)[1], '.2f', ' s')}")
            results.append({"case": case, "outer_loop": outer_loop, "bag": bag, "figures": fig,
                            "thesis": dict(zip(("overshoot_percent", "settling_time_s", "steady_state_error_rad"),
                                               THESIS_TABLE_4_2[(outer_loop, case)]))})
    stem = os.path.join(out_dir, default_bag_name("thesis_report")[:-len(".mcap")])
    report, report_json = stem + ".md", stem + ".json"
    with open(report, "w") as f:
        f.write(report_markdown(results, band, steady_window, duration))
    with open(report_json, "w") as f:
        json.dump({"band_rad": band, "steady_window_s": steady_window, "duration_s": duration,
                   "cases": [{k: v for k, v in r.items()} for r in results]}, f, indent=2, default=str)
    return {"results": results, "report": report, "json": report_json}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="reproduce_thesis", description=__doc__.split("\n\n")[0])
    parser.add_argument("--cases", nargs="+", choices=SIM_CASES, default=list(SIM_CASES))
    parser.add_argument("--outer-loops", nargs="+", choices=OUTER_LOOPS, default=list(OUTER_LOOPS))
    parser.add_argument("--duration", type=float, default=30.0, help="s per run (thesis: 30)")
    parser.add_argument("--band", type=float, default=DEFAULT_BAND, help=f"settling band, rad (default {DEFAULT_BAND:g})")
    parser.add_argument("--steady-window", type=float, default=DEFAULT_STEADY_WINDOW,
                        help=f"s averaged for the steady-state error (default {DEFAULT_STEADY_WINDOW:g})")
    parser.add_argument("--out-dir", help="where bags, figures and the report go (default <workspace>/bags)")
    parser.add_argument("--no-figures", action="store_true")
    parser.add_argument("--prototype", action="store_true", help="the prototype cases of chapter V (not yet available)")
    args = parser.parse_args(argv)
    if args.prototype:
        print("error: prototype runs through the board driver / emulator are not available yet", file=sys.stderr)
        return 2
    if not args.duration > 0:
        print(f"error: --duration must be positive, got {args.duration:g}", file=sys.stderr)
        return 2
    try:
        out = reproduce(args.cases, args.outer_loops, args.duration, args.out_dir, args.band, args.steady_window,
                        not args.no_figures)
    except CaseFailed as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    except (ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    print(f"report: {out['report']}\njson: {out['json']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
