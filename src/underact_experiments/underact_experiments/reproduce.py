"""reproduce_thesis: run the thesis's simulation cases through the node graph, record each
to bags/, analyse each, and put our Table 4.2 beside the thesis's.

Cases (chapter IV): x1(0) = [2,0,0,0], x2(0) = [0,0,2,0], x3(0) = [2,0,2,0], target the
origin, 30 s, sampling 0.01 s, with the PD and the PID outer loop.  Every run goes through
the bringup (underact_bringup.graph.sim_graph: plant, both controllers, supervisor,
reference and the recorder, as separate processes in lockstep).

The thesis gives one figure per case; ours are per joint, and the case's figure is the
worse joint's (largest overshoot in percent, latest settling, largest steady-state error).

`--prototype` runs the prototype cases of chapter V instead: x_d1..x_d4 from rest, 20 s
of board time, at 1 kHz / 115200 baud, with the thesis gains and with the gains tuned for
the prototype (config/gains_prototype.yaml).  They run through board_emulator and what
`bringup --board --emulate` runs beside it, in lockstep (the emulator runs on board time, so
the figures do not depend on how busy the machine is): by default, as there, the realtime
control process; with `--form graph` the board_driver, controller and supervisor nodes.
On board time both forms drive the board alike (tests/test_realtime_process.py), so the
figures are the same; the control process gets them about four times faster (a 12 s case:
6.4 s against 26 s, quiet machine).  The thesis gives these only as plots, so the report
lists our figures.  Only the topics the analysis needs are recorded.

Both condition sets (underact_core.conditions) are run through the graph: `thesis` (no torque
limit, the command applied as is) and `realistic` (1.41 N m limit, the Table 5.2 motor with its
back-EMF), and the report puts Table 4.2 beside both.

`--in-process --sensing ideal board board-deadband` computes each case once per sensing
(underact_experiments.sensing): the exact state (ideal, the default), the board's encoders
and velocity filter with the controllers' rest-speed deadband 0 (board) and with the
deadband that sensing gives (board-deadband); the report's sets are then named
"<conditions>, sensing <name>" for the measured ones.

usage: reproduce_thesis [--cases x1 x2 x3] [--outer-loops pd pid] [--duration 30] [--conditions thesis realistic]
                        [--band 0.05] [--steady-window 1] [--out-dir bags/] [--no-figures]
                        [--in-process [--sensing ideal board board-deadband]]
       reproduce_thesis --prototype [--cases xd1 .. xd4] [--gains thesis prototype] [--duration 20]
                        [--form realtime|graph]
"""
from __future__ import annotations

import argparse
from dataclasses import replace
import json
import os
import sys
import time

from underact_core.cases import PROTOTYPE_CASES, THESIS_CASES
from underact_core.metrics import DEFAULT_BAND, DEFAULT_STEADY_WINDOW

from underact_bag.analysis import analyze
from underact_bag.bagfile import default_bag_name
from underact_bag.runinfo import default_bag_dir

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


CONDITION_SET_NAMES = ("thesis", "realistic")


def sim_case_specs(case: str, outer_loop: str, duration: float, bag_path: str, control_rate: float = 100.0,
                   conditions: str = "thesis", form: str = ""):
    """The simulated run in `form` ("" = the bringup's default for a simulation: the node graph)."""
    from underact_bringup.graph import RunConfig, graph_for
    run = RunConfig(scenario=f"thesis_{case}_{outer_loop}_{conditions}", initial_state=THESIS_CASES[case],
                    duration=duration, outer_loop=outer_loop, control_rate=control_rate, record=bag_path,
                    conditions=conditions, form=form)
    return graph_for(run)


GAINS_FILES = {"thesis": "", "prototype": "gains_prototype.yaml"}   # --gains NAME: the params file the bringup gets
PROTOTYPE_TOPICS = ("joint_states", "reference", "supervisor/active_controller", "torque_command")


def _without_mcap(path: str) -> str:
    return path[:-len(".mcap")] if path.endswith(".mcap") else path


def prototype_case_specs(case: str, gains: str, duration: float, bag_path: str, control_rate: float = 1000.0,
                         conditions: str = "", form: str = ""):
    """The board run in `form` ("" = the bringup's default for a board: realtime) with the
    emulator behind a pty link next to the bag."""
    from underact_bringup.graph import RunConfig, graph_for, resolved_form
    run = RunConfig(scenario=f"prototype_{case}_{gains}", initial_state=(0.0, 0.0, 0.0, 0.0),
                    desired_state=PROTOTYPE_CASES[case], duration=duration, control_rate=control_rate,
                    physics_rate=control_rate, controller_arm="arm_prototype.yaml",
                    controller_gains=GAINS_FILES[gains], board_port=_without_mcap(bag_path) + ".board",
                    emulate_board=True, record=bag_path, record_topics=PROTOTYPE_TOPICS, form=form)
    if resolved_form(run) == "realtime":
        # the control process records its own topics; the analysis takes the desired state
        # from the run's metadata, which the control process writes into the bag
        run = replace(run, record_topics=tuple(t for t in PROTOTYPE_TOPICS if t != "reference"))
    return graph_for(run)


GRAPH_BUILDERS = {"sim": sim_case_specs, PROTOTYPE_KIND: prototype_case_specs}


def run_case(case: str, outer_loop: str, duration: float, out_dir: str, kind: str = "sim",
             timeout: float = 600.0, control_rate: float = 100.0, conditions: str = "thesis", form: str = "") -> str:
    """Run one case through the bringup, recording it; returns the bag's path.

    For the prototype kind `outer_loop` names the gains ("thesis" or "prototype"); the
    driver ends the run after `duration` seconds of board time (lockstep), in `form` (see
    prototype_case_specs)."""
    from underact_bringup.bringup import run_graph
    builder = GRAPH_BUILDERS[kind]
    prefix = "thesis" if kind == "sim" else "prototype"
    name = f"{prefix}_{case}_{outer_loop}" + (f"_{conditions}" if kind == "sim" else "")
    bag = os.path.join(out_dir, default_bag_name(name, suffix=""))   # a bag directory
    specs = builder(case, outer_loop, duration, bag, control_rate, conditions, form=form)
    code, group = run_graph(specs, output=None, timeout=timeout)
    if code != 0 or not os.path.exists(bag):
        tail = "\n".join(f"  [{k}] {line}" for k, lines in group.lines.items() for line in lines[-3:])
        raise CaseFailed(f"case {case} ({outer_loop}) ended with code {code}:\n{tail}")
    return bag


def check_complete(fig: dict, duration: float, case: str, outer_loop: str):
    """A recording that ends early would give figures of a shorter run: refuse it.

    On a loaded machine the lockstep graph can outrun the recorder by more than its drain
    timeout, and the bag then misses the end of the run."""
    if fig["duration_s"] < duration - 0.02:
        raise CaseFailed(f"case {case} ({outer_loop}): the bag covers {fig['duration_s']:.2f} s of the "
                         f"{duration:g} s run (the recorder fell behind); run again on a less loaded machine")


def case_figures(fig: dict) -> tuple:
    """(overshoot %, settling s or None, steady-state error rad) of a case: the worse joint's."""
    joints = fig["joints"].values()
    overshoot = max((j["overshoot_percent"] or 0.0) for j in joints)
    settling = None if any(j["settling_time"] is None for j in joints) else max(j["settling_time"] for j in joints)
    steady = max(j["steady_state_error"] for j in joints)
    return overshoot, settling, steady


def _fmt(v, fmt, unit=""):
    return "never" if v is None else f"{format(v, fmt)}{unit}"


def per_joint(fig: dict):
    """per(key, fmt) -> 'shoulder / elbow' values of one figure of a run."""
    joints = list(fig["joints"].values())
    return lambda key, fmt: " / ".join(_fmt(j[key], fmt) for j in joints)


def figure_sections(results: list, heading) -> list:
    """Markdown lines linking each run's plots under a heading of heading(result)."""
    lines = ["", "## Figures", ""]
    for r in results:
        if not r["bag"]:
            continue
        lines += [f"### {heading(r)}  ({os.path.basename(r['bag'])})", ""]
        for key in ("angles", "velocities", "torque", "active"):
            if key in r["figures"]["paths"]:
                lines.append(f"![{key}]({os.path.basename(r['figures']['paths'][key])})")
        lines.append("")
    return lines


def write_report(out_dir: str, name: str, markdown: str, payload: dict) -> tuple:
    """<out_dir>/<date>_<name>.md and .json; returns their paths."""
    stem = os.path.join(out_dir, default_bag_name(name, suffix=""))
    with open(stem + ".md", "w") as f:
        f.write(markdown)
    with open(stem + ".json", "w") as f:
        json.dump(payload, f, indent=2, default=str)
    return stem + ".md", stem + ".json"


def overshoot_variants(case: str, outer_loop: str, duration: float, conditions: str, sensing: str = "ideal") -> dict:
    """Overshoot under other definitions than ours, in % of the case's step (the largest initial
    error), from simulate() under the same conditions (the graph equals it to 1e-9,
    tests/test_graph_lockstep.py).  None of them reaches the thesis's 350 % on x3; the
    closest is the sum of the joints' peak errors (docs/friction.md).  sensing: as in_process_figures'."""
    from underact_bringup.graph import PID_INTEGRAL_GAINS
    from .sensing import sensing_kwargs
    from underact_core.closed_loop import simulate
    from underact_core.conditions import condition_set
    from underact_core.control_laws import COLLOCATED, NONCOLLOCATED, THESIS_GAINS, OuterLoopGains
    from underact_core.model import SIMULATION_ARM
    x0 = THESIS_CASES[case]
    ki = PID_INTEGRAL_GAINS if outer_loop == "pid" else {1: 0.0, 2: 0.0}
    kw = condition_set(conditions).simulate_kwargs()
    tr = simulate(SIMULATION_ARM, x0, (0.0, 0.0, 0.0, 0.0), duration, gains1=OuterLoopGains(*THESIS_GAINS[COLLOCATED], ki[1]),
                  gains2=OuterLoopGains(*THESIS_GAINS[NONCOLLOCATED], ki[2]), **kw,
                  **sensing_kwargs(sensing, kw["rates"].control_rate))
    step = max(abs(x0[0]), abs(x0[2]))
    peak1 = max(abs(x[0]) for x in tr.x)
    peak2 = max(abs(x[2]) for x in tr.x)
    return {"peak_error": 100.0 * max(peak1, peak2) / step,
            "sum_of_peaks": 100.0 * (peak1 + peak2) / step,
            "link2_absolute": 100.0 * max(abs(x[0] + x[2]) for x in tr.x) / step}


def run_label(r: dict) -> str:
    """The set a result is reported under: its condition set, and its sensing unless ideal."""
    conditions, sensing = r.get("conditions", "thesis"), r.get("sensing", "ideal")
    return conditions if sensing == "ideal" else f"{conditions}, sensing {sensing}"


def report_markdown(results: list, band: float, steady_window: float, duration: float) -> str:
    sets = list(dict.fromkeys(run_label(r) for r in results))
    graph = all(r["bag"] for r in results)
    lines = ["# Thesis Table 4.2, reproduced " + ("through the node graph" if graph else "in process (simulate())"), "",
             f"Simulation cases of chapter IV, target the origin, {duration:g} s, lockstep at 100 Hz, "
             f"thesis gains (Kp1 49, Kv1 14, Kp2 225, Kv2 30), exact stick-slip Coulomb friction. Our settling "
             f"band is +-{band:g} rad (the thesis does not state its band); steady-state error = mean |e| over the "
             f"last {steady_window:g} s; overshoot in % of the initial error (a joint that starts on target: of the "
             "case's step). A case's figure is its worse joint's; per-joint values follow as shoulder / elbow. "
             "Condition sets (underact_core/conditions.py): `thesis` = no torque limit, the command applied as is; "
             "`realistic` = 1.41 N m limit and the Table 5.2 motor (back-EMF).", ""]
    by_key = {(r["outer_loop"], r["case"], run_label(r)): r for r in results}
    for name in sets:
        lines += [f"## Condition set `{name}`", "",
                  "| outer loop | case | overshoot thesis | overshoot ours | settling thesis | settling ours | "
                  "steady-state error thesis | steady-state error ours | switches | max torque (N m) |",
                  "|---|---|---|---|---|---|---|---|---|---|"]
        for r in results:
            if run_label(r) != name:
                continue
            fig = r["figures"]
            th = THESIS_TABLE_4_2.get((r["outer_loop"], r["case"]))
            ov, st, ss = case_figures(fig)
            per = per_joint(fig)
            lines.append(
                f"| {r['outer_loop'].upper()} | {r['case']}(0) | {th[0]:g} % | {ov:.0f} % ({per('overshoot_percent', '.0f')}) | "
                f"{th[1]:g} s | {_fmt(st, '.2f', ' s')} ({per('settling_time', '.2f')}) | {th[2]:g} rad | "
                f"{ss:.4f} rad ({per('steady_state_error', '.4f')}) | {fig['switches']} | {fig['max_abs_torque']:.3f} |")
        lines.append("")
    lines += ["## Side by side", "",
              "Steady-state error (rad), its ratio to the printed value, settling (s) and overshoot: ours, and "
              "under the definition closest to the thesis's 350 % on x3 (sum of both joints' peak |error|, in % of "
              "the step).", "",
              "| outer loop | case | printed: ss error / settling / overshoot | "
              + " | ".join(f"`{n}`: ss error (ratio) / settling / overshoot ours / sum of peaks" for n in sets) + " |",
              "|---|---|---|" + "---|" * len(sets)]
    for (loop, case) in dict.fromkeys((r["outer_loop"], r["case"]) for r in results):
        th = THESIS_TABLE_4_2[(loop, case)]
        cells = []
        for name in sets:
            r = by_key.get((loop, case, name))
            if r is None:
                cells.append("-")
                continue
            ov, st, ss = case_figures(r["figures"])
            alt = r.get("overshoot_variants", {}).get("sum_of_peaks")
            cells.append(f"{ss:.4f} ({ss / th[2]:.2f}x) / {_fmt(st, '.2f', ' s')} / {ov:.0f} % / "
                         f"{'-' if alt is None else format(alt, '.0f') + ' %'}")
        lines.append(f"| {loop.upper()} | {case}(0) | {th[2]:g} rad / {th[1]:g} s / {th[0]:g} % | " + " | ".join(cells) + " |")
    lines += figure_sections(results, lambda r: f"{r['outer_loop'].upper()}, {r['case']}(0), `{run_label(r)}`")
    return "\n".join(lines)


def side_by_side_text(results: list) -> str:
    """Table 4.2 beside our figures under each condition set, for the terminal."""
    sets = list(dict.fromkeys(run_label(r) for r in results))
    head = f"{'loop':<5}{'case':<5}{'printed ss/settle/ovs':>24}" + "".join(f"{n + ': ss (ratio) settle ovs':>40}" for n in sets)
    rows = [head]
    by_key = {(r["outer_loop"], r["case"], run_label(r)): r for r in results}
    for (loop, case) in dict.fromkeys((r["outer_loop"], r["case"]) for r in results):
        th = THESIS_TABLE_4_2[(loop, case)]
        row = f"{loop.upper():<5}{case:<5}{f'{th[2]:g} / {th[1]:g} s / {th[0]:g} %':>24}"
        for name in sets:
            r = by_key.get((loop, case, name))
            if r is None:
                row += f"{'-':>40}"
                continue
            ov, st, ss = case_figures(r["figures"])
            cell = f"{ss:.4f} ({ss / th[2]:.2f}x) {_fmt(st, '.2f', ' s')} {ov:.0f} %"
            row += f"{cell:>40}"
        rows.append(row)
    return "\n".join(rows)


def in_process_figures(case: str, outer_loop: str, duration: float, conditions: str,
                       band: float = DEFAULT_BAND, steady_window: float = DEFAULT_STEADY_WINDOW,
                       sensing: str = "ideal") -> dict:
    """The figures of a case from simulate() instead of a recorded graph run (--in-process).

    The same metrics (underact_core.metrics.run_figures) on the same signals: sample times,
    angles, the torque applied after each sample, the controller chosen for each sample.  The
    lockstep graph equals simulate() to 1e-9 rad (tests/test_graph_lockstep.py).  sensing:
    what the controllers see (underact_experiments.sensing); the figures are of the exact state."""
    from underact_bringup.graph import PID_INTEGRAL_GAINS
    from .sensing import sensing_kwargs
    from underact_core.closed_loop import simulate
    from underact_core.conditions import condition_set
    from underact_core.control_laws import COLLOCATED, NONCOLLOCATED, THESIS_GAINS, OuterLoopGains
    from underact_core.metrics import run_figures
    from underact_core.model import SIMULATION_ARM
    ki = PID_INTEGRAL_GAINS if outer_loop == "pid" else {1: 0.0, 2: 0.0}
    kw = condition_set(conditions).simulate_kwargs()
    tr = simulate(SIMULATION_ARM, THESIS_CASES[case], (0.0, 0.0, 0.0, 0.0), duration,
                  gains1=OuterLoopGains(*THESIS_GAINS[COLLOCATED], ki[1]), gains2=OuterLoopGains(*THESIS_GAINS[NONCOLLOCATED], ki[2]),
                  **kw, **sensing_kwargs(sensing, kw["rates"].control_rate))
    fig = run_figures(tr.t, [(x[0], x[2]) for x in tr.x], (0.0, 0.0), tr.t[:-1], tr.applied, tr.t[:-1],
                      tr.active, band=band, steady_window=steady_window)
    fig["max_abs_command"] = max(abs(u) for u in tr.command)
    fig["paths"] = {}
    return fig


def reproduce(cases=SIM_CASES, outer_loops=OUTER_LOOPS, duration: float = 30.0, out_dir: str | None = None,
              band: float = DEFAULT_BAND, steady_window: float = DEFAULT_STEADY_WINDOW, figures: bool = True,
              log=print, condition_sets=CONDITION_SET_NAMES, in_process: bool = False,
              sensings=("ideal",)) -> dict:
    """Run, record and analyse every case under every condition set; write the report;
    returns {'results', 'report', 'json', 'table'}."""
    out_dir = os.path.abspath(out_dir or default_bag_dir())
    os.makedirs(out_dir, exist_ok=True)
    if not in_process and tuple(sensings) != ("ideal",):
        raise ValueError("--sensing other than ideal needs --in-process (the graph runs the simulated plant's state)")
    results = []
    for conditions, sensing in ((c, s) for s in sensings for c in condition_sets):
        for outer_loop in outer_loops:
            for case in cases:
                log(f"reproduce_thesis: running {case}(0) with the {outer_loop.upper()} outer loop "
                    f"under `{conditions}` ({duration:g} s, sensing {sensing})")
                started = time.monotonic()
                if in_process:
                    bag = None
                    fig = in_process_figures(case, outer_loop, duration, conditions, band, steady_window, sensing)
                else:
                    bag = run_case(case, outer_loop, duration, out_dir, conditions=conditions)
                    fig = analyze(bag, band=band, steady_window=steady_window, figures=figures)
                    check_complete(fig, duration, case, outer_loop)
                log(f"reproduce_thesis:   {os.path.basename(bag) if bag else 'in process'} in {time.monotonic() - started:.1f} s; "
                    f"overshoot {case_figures(fig)[0]:.0f} %, settling {_fmt(case_figures(fig)[1], '.2f', ' s')}")
                results.append({"case": case, "outer_loop": outer_loop, "conditions": conditions, "bag": bag,
                                "figures": fig, **({} if sensing == "ideal" else {"sensing": sensing}),
                                "overshoot_variants": overshoot_variants(case, outer_loop, duration, conditions, sensing),
                                "thesis": dict(zip(("overshoot_percent", "settling_time_s", "steady_state_error_rad"),
                                                   THESIS_TABLE_4_2[(outer_loop, case)]))})
    report, report_json = write_report(
        out_dir, "thesis_report", report_markdown(results, band, steady_window, duration),
        {"band_rad": band, "steady_window_s": steady_window, "duration_s": duration, "cases": results})
    return {"results": results, "report": report, "json": report_json, "table": side_by_side_text(results)}


def prototype_report_markdown(results: list, band: float, steady_window: float, duration: float) -> str:
    lines = ["# Thesis prototype cases (chapter V), through the board driver and the emulator", "",
             f"x_d1..x_d4 from rest at 0, {duration:g} s of board time from the first sample (lockstep: the emulator advances one period per DRIVE frame), 1 kHz over "
             f"115200 baud, Table 5.1 arm behind board_emulator. Band +-{band:g} rad; steady-state error = mean |e| "
             f"over the last {steady_window:g} s. Gains: thesis (Kp1 49, Kv1 14, Kp2 225, Kv2 30) and ours for the "
             "prototype (config/gains_prototype.yaml: Kp1 196, Kv1 28, Kp2 2500, Kv2 100). The thesis shows these "
             "runs as plots only. Per joint: shoulder / elbow.", "",
             "| case | gains | final error (rad) | steady-state error (rad) | settling | overshoot | switches | "
             "max torque (N m) |", "|---|---|---|---|---|---|---|---|"]
    for r in results:
        fig = r["figures"]
        per = per_joint(fig)
        lines.append(f"| {r['case']} | {r['outer_loop']} | {per('final_error', '.4f')} | "
                     f"{per('steady_state_error', '.4f')} | {per('settling_time', '.2f')} s | "
                     f"{per('overshoot_percent', '.0f')} % | {fig['switches']} | {fig['max_abs_torque']:.3f} |")
    lines += figure_sections(results, lambda r: f"{r['case']}, {r['outer_loop']} gains")
    return "\n".join(lines)


def reproduce_prototype(cases=tuple(PROTOTYPE_CASES), gains=tuple(GAINS_FILES), duration: float = 20.0,
                        out_dir: str | None = None, band: float = DEFAULT_BAND,
                        steady_window: float = DEFAULT_STEADY_WINDOW, figures: bool = True, log=print,
                        form: str = "") -> dict:
    out_dir = os.path.abspath(out_dir or default_bag_dir())
    os.makedirs(out_dir, exist_ok=True)
    results = []
    for g in gains:
        for case in cases:
            log(f"reproduce_thesis: prototype case {case} with the {g} gains ({duration:g} s, board emulator)")
            bag = run_case(case, g, duration, out_dir, kind=PROTOTYPE_KIND, control_rate=1000.0, form=form)
            fig = analyze(bag, band=band, steady_window=steady_window, figures=figures)
            worst = max(j["final_error"] for j in fig["joints"].values())
            log(f"reproduce_thesis:   {os.path.basename(bag)}: final error {worst:.4f} rad")
            results.append({"case": case, "outer_loop": g, "bag": bag, "figures": fig})
    report, report_json = write_report(
        out_dir, "prototype_report", prototype_report_markdown(results, band, steady_window, duration),
        {"band_rad": band, "steady_window_s": steady_window, "duration_s": duration, "cases": results})
    return {"results": results, "report": report, "json": report_json}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="reproduce_thesis", description=__doc__.split("\n\n")[0])
    parser.add_argument("--cases", nargs="+", choices=SIM_CASES + tuple(PROTOTYPE_CASES), default=None,
                        help="default: x1 x2 x3, or xd1..xd4 with --prototype")
    parser.add_argument("--outer-loops", nargs="+", choices=OUTER_LOOPS, default=list(OUTER_LOOPS))
    parser.add_argument("--duration", type=float, default=None, help="s per run (thesis: 30, prototype: 20)")
    parser.add_argument("--gains", nargs="+", choices=tuple(GAINS_FILES), default=list(GAINS_FILES),
                        help="with --prototype: which gains to run (default both)")
    parser.add_argument("--band", type=float, default=DEFAULT_BAND, help=f"settling band, rad (default {DEFAULT_BAND:g})")
    parser.add_argument("--steady-window", type=float, default=DEFAULT_STEADY_WINDOW,
                        help=f"s averaged for the steady-state error (default {DEFAULT_STEADY_WINDOW:g})")
    parser.add_argument("--out-dir", help="where bags, figures and the report go (default <workspace>/bags)")
    parser.add_argument("--no-figures", action="store_true")
    parser.add_argument("--conditions", nargs="+", choices=CONDITION_SET_NAMES, default=list(CONDITION_SET_NAMES),
                        help="condition sets to run the simulation cases under (default both)")
    parser.add_argument("--in-process", action="store_true",
                        help="compute the simulation cases with simulate() instead of recorded graph runs")
    parser.add_argument("--sensing", nargs="+", choices=("ideal", "board", "board-deadband"), default=["ideal"],
                        help="with --in-process: what the controllers see, each in turn (default ideal: the exact "
                             "state; board: encoders and the driver's filter, rest-speed deadband 0; "
                             "board-deadband: the same with the deadband it gives)")
    parser.add_argument("--prototype", action="store_true",
                        help="the prototype cases of chapter V through the board driver and the emulator")
    parser.add_argument("--form", choices=("realtime", "graph"), default=None,
                        help="with --prototype: the realtime control process (default, as bringup --board) or "
                             "the node graph")
    args = parser.parse_args(argv)
    if args.form and not args.prototype:
        print("error: --form is for --prototype runs (the simulation cases run through the node graph)",
              file=sys.stderr)
        return 2
    allowed = tuple(PROTOTYPE_CASES) if args.prototype else SIM_CASES
    cases = args.cases or list(allowed)
    wrong = [c for c in cases if c not in allowed]
    if wrong:
        print(f"error: case {wrong[0]} is not a {'prototype' if args.prototype else 'simulation'} case "
              f"({', '.join(allowed)})", file=sys.stderr)
        return 2
    duration = args.duration if args.duration is not None else (20.0 if args.prototype else 30.0)
    if not duration > 0:
        print(f"error: --duration must be positive, got {duration:g}", file=sys.stderr)
        return 2
    try:
        if args.prototype:
            out = reproduce_prototype(cases, args.gains, duration, args.out_dir, args.band, args.steady_window,
                                      not args.no_figures, form=args.form or "")
        else:
            out = reproduce(cases, args.outer_loops, duration, args.out_dir, args.band, args.steady_window,
                            not args.no_figures, condition_sets=args.conditions, in_process=args.in_process,
                            sensings=list(dict.fromkeys(args.sensing)))
            print(out["table"])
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
