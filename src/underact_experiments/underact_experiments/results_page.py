"""The results page, docs/results.md, written from the studies' JSON files in docs/results/.

    python -m underact_experiments.results_page            # write the page
    python -m underact_experiments.results_page --check    # exit 1, one line, if the page is stale
    python -m underact_experiments.results_page --take roa RESULTS/roa.json --command "study roa ..."

Each file in docs/results/ is a study's own output with the command that produced it under
"command"; the page prints each table with that command beside it, and every number on the
page comes from one of those files.  A section whose file is absent is left out.

`--take KIND FILE --command CMD` saves a study's output there: the whole of it, or for the
studies that write per-point arrays (roa, robustness) the summary without them, with the
command added and what was left out listed under "left_out".  KIND is one of SOURCES.
"""
from __future__ import annotations

import argparse
import copy
import json
import math
import sys
from pathlib import Path

WORKSPACE = Path(__file__).resolve().parents[3]
DOCS = WORKSPACE / "docs"
PAGE = DOCS / "results.md"
RESULTS = DOCS / "results"
COMMAND = "python -m underact_experiments.results_page"

# kind -> (file in docs/results/, keys left out of a study's output: dotted paths, * = every key)
SOURCES = {
    "thesis_table": ("thesis_table_4_2.json", ()),
    "thesis_table_sensing": ("thesis_table_4_2_sensing.json", ()),
    "switching": ("switching.json", ()),
    "switching_sensing": ("switching_sensing.json", ()),
    "roa": ("roa.json", ("rules.*.final_error", "rules.*.settling_time", "rules.*.switches",
                         "rules.*.peak_torque", "software.git")),
    "robustness": ("robustness.json", ("per_draw", "worst.*.arm_file", "worst.*.bringup", "software.git")),
    "robustness_improved": ("robustness_improved.json", ("per_draw", "worst.*.arm_file", "worst.*.bringup",
                                                         "software.git")),
    "hardware_rate": ("hardware_rate.json", ()),
}


class ResultsError(Exception):
    pass


# ---------------------------------------------------------------------------- saving a study's output
def _drop(data, path: list):
    if not path:
        return
    head, rest = path[0], path[1:]
    items = (data.items() if isinstance(data, dict) else enumerate(data)) if head == "*" else None
    if items is not None:
        for _, v in list(items):
            if isinstance(v, (dict, list)):
                _drop(v, rest)
        return
    if isinstance(data, dict) and head in data:
        if rest:
            _drop(data[head], rest)
        else:
            del data[head]


def summary(kind: str, data: dict, command: str) -> dict:
    """What docs/results/ keeps of a study's output: `data` without the kind's left-out keys,
    with its command."""
    _, left_out = SOURCES[kind]
    kept = copy.deepcopy(data)
    for path in left_out:
        _drop(kept, path.split("."))
    kept["command"] = command
    if left_out:
        kept["left_out"] = list(left_out)
    return kept


def read_output(path: Path) -> dict:
    """A study's JSON: a file that is one JSON object, or a log whose last line is one."""
    try:
        text = path.read_text()
    except OSError as exc:
        raise ResultsError(f"cannot read {path}: {exc.strerror}") from None
    for candidate in (text, text.strip().splitlines()[-1] if text.strip() else ""):
        try:
            data = json.loads(candidate)
        except json.JSONDecodeError:
            continue
        if isinstance(data, dict):
            return data
    raise ResultsError(f"{path} holds no JSON object (neither the whole file nor its last line)")


# ---------------------------------------------------------------------------- formatting
def num(v, fmt: str = ".4g", unit: str = "", none: str = "-") -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return none
    return f"{format(v, fmt)}{unit}"


def percent(share) -> str:
    return num(None if share is None else 100.0 * share, ".2f", " %")


def command_line(data: dict) -> list:
    return [f"Command: `{data.get('command', '(not stored)')}`", ""]


def table(header: list, rows: list) -> list:
    return (["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
            + ["| " + " | ".join(str(c).replace("|", "\\|") for c in row) + " |" for row in rows] + [""])


# ---------------------------------------------------------------------------- the sections
SENSING_TEXT = ("The board's sensing (`--sensing`, underact_experiments/sensing.py): the controllers see the "
                "encoders' quantised angles (4288 / 4096 counts per revolution) and the board driver's 50 Hz "
                "first-order velocity filter, formed at the control rate; `board` keeps the controllers' rest-speed "
                "deadband at 0 (the exact test dq == 0), `board-deadband` gives them the deadband that sensing "
                "yields (one count through the filter, underact_core.sensing.rest_speed; "
                "[friction report](friction.md#measured-velocities)). The figures are of the plant's exact state.")


def thesis_table_section(data: dict, title: str = "## Table 4.2 reproduced", intro: tuple = ()) -> list:
    from .reproduce import case_figures, run_label
    cases = data["cases"]
    graph = all(r.get("bag") for r in cases)
    sets = list(dict.fromkeys(run_label(r) for r in cases))
    lines = [title, "", *intro,
             f"The thesis's simulation cases, run {'through the node graph' if graph else 'in process (simulate())'}: "
             f"{num(data['duration_s'], 'g')} s each, settling band +-{num(data['band_rad'], 'g')} rad, "
             f"steady-state error = mean |e| over the last {num(data['steady_window_s'], 'g')} s. A case's figure "
             "is its worse joint's. The printed values are the thesis's Table 4.2.", ""]
    lines += command_line(data)
    for name in sets:
        rows = []
        for r in cases:
            if run_label(r) != name:
                continue
            th = r["thesis"]
            ov, st, ss = case_figures(r["figures"])
            rows.append([r["outer_loop"].upper(), f"{r['case']}(0)",
                         num(th["overshoot_percent"], "g", " %"), num(ov, ".0f", " %"),
                         num(th["settling_time_s"], "g", " s"), num(st, ".2f", " s", none="never"),
                         num(th["steady_state_error_rad"], "g", " rad"), num(ss, ".4f", " rad"),
                         r["figures"]["switches"], num(r["figures"]["max_abs_torque"], ".3f")])
        lines += [f"### Condition set `{name}`", ""]
        lines += table(["outer loop", "case", "overshoot printed", "overshoot ours", "settling printed",
                        "settling ours", "steady-state error printed", "steady-state error ours", "switches",
                        "max torque (N m)"], rows)
    return lines


SWITCHING_RULES = ("thesis", "improved", "rollout")


def switching_section(data: dict, title: str = "## The switching rules", intro: tuple = ()) -> list:
    runs = data["runs"]
    sensed = any("sensing" in run for run in runs)
    rules = [r for r in SWITCHING_RULES if any(run["rule"] == r for run in runs)]
    rules += sorted({run["rule"] for run in runs} - set(rules))
    groups = {}
    for run in runs:
        key = (run.get("sensing", "ideal"), run["case"], run["control_rate"], run["conditions"], bool(run["model_error"]))
        groups.setdefault(key, {})[run["rule"]] = run
    rows = []
    for (sensing, case, rate, conditions, model_error), by_rule in groups.items():
        cells = []
        for rule in rules:
            run = by_rule.get(rule)
            if run is None:
                cells.append("-")
                continue
            e1, e2 = run["final"]
            cells.append(f"{num(e1, '.4f')} / {num(e2, '.4f')} rad, {run['switches']} switches, "
                         f"{num(run['settling'], '.2f', ' s', none='not settled')}")
        rows.append(([f"`{sensing}`"] if sensed else []) + [case, num(rate, "g", " Hz"), f"`{conditions}`",
                                                             "yes" if model_error else "no"] + cells)
    lines = [title, "", *intro,
             "Eq. 3.37 (`thesis`), the improved rule and the improved rule with the rollout supervisor, on the "
             "same runs, in process. Per run: final |e| of q1 / q2, switches, and the time after which both "
             "joints stay within +-0.05 rad.", ""]
    lines += command_line(data)
    lines += table((["sensing"] if sensed else []) + ["case", "control rate", "conditions", "model error"]
                   + [f"rule `{r}`" for r in rules], rows)
    return lines


def roa_section(data: dict, figure: Path | None) -> list:
    g = data["grid"]
    rules = data.get("rule_order") or list(data["rules"])
    cases = sorted({c for name in rules for c in (data["rules"][name].get("thesis_cases") or {})})
    rows = []
    for name in rules:
        r = data["rules"][name]
        row = [f"`{name}`", percent(r["converged_share"])]
        for c in cases:
            at = (r.get("thesis_cases") or {}).get(c)
            row.append("-" if at is None else f"{num(at['final_error'], '.4f')} rad, "
                       f"{num(at['settling_time'], '.2f', ' s', none='not settled')}, {at['switches']} switches")
        rows.append(row)
    lines = ["## Region of attraction", "",
             f"A {g['q1'][2]} x {g['q2'][2]} grid of initial states at rest (dq1 {num(g['dq1'], 'g')}, dq2 "
             f"{num(g['dq2'], 'g')}), q1 in [{num(g['q1'][0], 'g')}, {num(g['q1'][1], 'g')}] rad, q2 in "
             f"[{num(g['q2'][0], 'g')}, {num(g['q2'][1], 'g')}] rad, to the origin: the `{data['arm']}` arm, "
             f"condition set `{data['conditions']}`, {num(data['control_rate'], 'g')} Hz control, "
             f"{num(data['physics_rate'], 'g')} Hz physics, {num(data['duration'], 'g')} s per run. Converged: final "
             f"|e| of both joints within {num(data['tolerance'], 'g')} rad. The thesis cases' columns are the grid "
             "points at them: final error, settling time, switches.", ""]
    lines += command_line(data)
    lines += table(["rule", "converged share of the grid"] + [f"{c}(0)" for c in cases], rows)
    if figure is not None:
        lines += [f"![Region of attraction: final error and settling time per rule]({figure.as_posix()})", ""]
    return lines


def drawn_from(spec: list) -> str:
    """A parameter's distribution as robustness.json states it: uniform low high | normal mean std."""
    kind, a, b = spec
    if kind == "uniform":
        return f"uniform in [{num(a, '.4g')}, {num(b, '.4g')}]"
    return f"{kind}: mean {num(a, '.4g')}, std {num(b, '.4g')}"


def robustness_section(files: list) -> list:
    lines = ["## Robustness", "",
             "Monte Carlo over the plant's parameters, the controllers on the nominal model: each draw is one "
             "plant (every parameter drawn independently, as the table below says) and one of the cases. "
             "Success: final |e| of both joints within the tolerance.", ""]
    for data in files:
        dist = data["distribution"]
        lines += ["### The optimal tracker" if data.get("controller") == "optimal" else f"### Rule `{data['rule']}`", ""]
        lines += command_line(data)
        lines += [f"{data['draws']} draws (seed {data['seed']}) over the cases {', '.join(data['cases'])}: the "
                  f"`{data['arm']}` arm, condition set `{data['conditions']}`, {num(data['control_rate'], 'g')} Hz "
                  f"control, {num(data['duration'], 'g')} s per run, tolerance {num(data['tolerance'], 'g')} rad, "
                  f"sensing {'exact' if data.get('sensor') is None else 'through the board path'}.", ""]
        q = data["final_error_quantiles"]
        lines += table(["draws", "success rate", "diverged", "final error p50", "p90", "p99"],
                       [[data["draws"], percent(data["success_rate"]), data["diverged"],
                         num(q.get("p50"), ".4f", " rad"), num(q.get("p90"), ".4f", " rad"),
                         num(q.get("p99"), ".4f", " rad")]])
        lines += table(["parameter", "drawn from"], [[f"`{k}`", drawn_from(v)] for k, v in dist.items()])
        if data.get("worst"):
            lines += ["The worst draws:", ""]
            lines += table(["draw", "case", "final error"],
                           [[w["draw"], w["case"], num(w["final_error"], ".4f", " rad")] for w in data["worst"]])
    return lines


def hardware_rate_section(data: dict) -> list:
    rows = [[f"`{k}`", v] for k, v in data.items() if k != "command"]
    lines = ["## The 2048 Hz loop", "",
             "The last line of the hardware-rate bench (`bench/bench_hardware_rate.py`; its docstring defines each "
             "figure): the realtime control process against the board emulator at 2048 Hz, the simulated plant at "
             "2048 Hz on the wall clock, and the lockstep real-time factors. Wall-clock figures: they depend on the "
             "machine and how busy it was.", ""]
    lines += command_line(data)
    lines += table(["figure", "value"], rows)
    return lines


# ---------------------------------------------------------------------------- the page
def load(results: Path, kind: str) -> dict | None:
    path = results / SOURCES[kind][0]
    if not path.is_file():
        return None
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ResultsError(f"{path} is not JSON: {exc}") from None


def render(results: Path = RESULTS, docs: Path = DOCS) -> str:
    lines = ["# Results", "",
             f"Written by `{COMMAND}` from the JSON files in `docs/results/`, each a study's output with the "
             f"command that produced it; `{COMMAND} --check` fails when this page differs from them. Do not edit "
             "it by hand. Every number below comes from those files.", ""]
    sections = []
    try:
        thesis = load(results, "thesis_table")
        if thesis is not None:
            sections.append(thesis_table_section(thesis))
        thesis_sensing = load(results, "thesis_table_sensing")
        if thesis_sensing is not None:
            sections.append(thesis_table_section(thesis_sensing, "## Table 4.2 on measured signals",
                                                 (SENSING_TEXT, "")))
        switching = load(results, "switching")
        if switching is not None:
            sections.append(switching_section(switching))
        switching_sensing = load(results, "switching_sensing")
        if switching_sensing is not None:
            sections.append(switching_section(switching_sensing, "## The switching rules on measured signals",
                                              (SENSING_TEXT, "")))
        roa = load(results, "roa")
        if roa is not None:
            figure = docs / "figures" / "roa_x1_x3.png"
            sections.append(roa_section(roa, figure.relative_to(docs) if figure.is_file() else None))
        robustness = [d for d in (load(results, "robustness"), load(results, "robustness_improved")) if d is not None]
        if robustness:
            sections.append(robustness_section(robustness))
        rate = load(results, "hardware_rate")
        if rate is not None:
            sections.append(hardware_rate_section(rate))
    except (KeyError, TypeError, ValueError) as exc:
        raise ResultsError(f"a file in {results} does not have the fields its section reads: {exc!r}") from None
    for s in sections:
        lines += s
    return "\n".join(lines).rstrip("\n") + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="results_page", description=__doc__.split("\n\n")[0])
    parser.add_argument("--check", action="store_true", help="exit 1 if the page differs from docs/results/")
    parser.add_argument("--take", nargs=2, metavar=("KIND", "FILE"),
                        help=f"save a study's output in docs/results/; KIND: {', '.join(SOURCES)}")
    parser.add_argument("--command", help="with --take: the command that produced FILE")
    parser.add_argument("--results", default=str(RESULTS), help="the JSON folder (default docs/results)")
    parser.add_argument("--out", default=str(PAGE), help="the page (default docs/results.md)")
    args = parser.parse_args(argv)
    results, page = Path(args.results), Path(args.out)
    try:
        if args.take:
            kind, source = args.take
            if kind not in SOURCES:
                raise ResultsError(f"--take: kind {kind!r} is not one of {', '.join(SOURCES)}")
            if not args.command:
                raise ResultsError("--take needs --command: the command that produced the file")
            data = read_output(Path(source))
            results.mkdir(parents=True, exist_ok=True)
            (results / SOURCES[kind][0]).write_text(json.dumps(summary(kind, data, args.command), indent=1,
                                                               sort_keys=True) + "\n")
            return 0
        text = render(results, page.parent)
        if args.check:
            current = page.read_text() if page.is_file() else None
            if current != text:
                print(f"error: {page} is not what {results} gives: run {COMMAND}", file=sys.stderr)
                return 1
            return 0
        page.write_text(text)
        return 0
    except ResultsError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    except OSError as exc:
        print(f"error: {exc.filename}: {exc.strerror}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
