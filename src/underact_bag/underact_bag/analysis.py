"""analyze: a bag's step-response figures, plots and reports, without a running ROS graph.

The steps: signals.py turns the bag into the signals of the run (its docstring says how
each is taken from which topic) and their figures (underact_core.metrics.run_figures);
plots.py draws them; report.py writes the Markdown report.  This module runs the steps for
one bag and writes the JSON beside it.

usage: analyze BAG [--band RAD] [--steady-window S] [--no-figures] [--out-dir DIR]
"""
from __future__ import annotations

import argparse
import json
import os
import sys

from underact_core.metrics import DEFAULT_BAND, DEFAULT_STEADY_WINDOW, format_figures

from .bagfile import BagError
from .plots import write_plots
from .report import markdown_report, report_stem
from .signals import extract_signals, figures_of


def analyze(bag_path: str, band: float = DEFAULT_BAND, steady_window: float = DEFAULT_STEADY_WINDOW,
            figures: bool = True, out_dir: str | None = None, progress: bool | None = None) -> dict:
    """The run_figures dict of a bag, plus 'desired_state', 'desired_source', 'bag' and 'paths'
    (json, markdown and, with figures=True, the PNGs), all written next to the bag (or in out_dir)."""
    if not (isinstance(band, (int, float)) and band > 0):
        raise ValueError(f"settling band must be a positive number of rad, got {band!r}")
    if not (isinstance(steady_window, (int, float)) and steady_window > 0):
        raise ValueError(f"steady-state window must be a positive number of s, got {steady_window!r}")
    sig = extract_signals(bag_path, progress)
    fig = figures_of(sig, band, steady_window)
    stem = report_stem(bag_path, out_dir)
    if out_dir:
        os.makedirs(out_dir, exist_ok=True)
    name = os.path.basename(stem)
    scenario = sig.metadata.get("run", {}).get("scenario")
    plots = write_plots(sig, stem, str(scenario) if scenario else name, band) if figures else {}
    fig["desired_state"] = list(sig.desired)
    fig["desired_source"] = sig.desired_source
    fig["bag"] = os.path.abspath(bag_path)
    fig["run_metadata"] = sig.metadata
    paths = {"json": stem + ".analysis.json", "markdown": stem + ".analysis.md", **plots}
    fig["paths"] = paths
    with open(paths["markdown"], "w") as f:
        f.write(markdown_report(name, fig, sig, plots))
    with open(paths["json"], "w") as f:
        json.dump(fig, f, indent=2, default=str)
    return fig


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="analyze", description="Step-response figures, plots and reports of a bag.")
    parser.add_argument("bag")
    parser.add_argument("--band", type=float, default=DEFAULT_BAND,
                        help=f"settling band, +- rad around the target (default {DEFAULT_BAND:g})")
    parser.add_argument("--steady-window", type=float, default=DEFAULT_STEADY_WINDOW,
                        help=f"s at the end over which the steady-state error is averaged (default {DEFAULT_STEADY_WINDOW:g})")
    parser.add_argument("--no-figures", action="store_true", help="skip the PNG plots")
    parser.add_argument("--out-dir", help="where to write the reports (default: beside the bag)")
    parser.add_argument("--progress", action="store_true", help="show progress even when stderr is not a terminal")
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        fig = analyze(args.bag, args.band, args.steady_window, not args.no_figures, args.out_dir,
                      True if args.progress else None)
    except (BagError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    print(format_figures(fig))
    print(f"desired state {fig['desired_state']} from {fig['desired_source']}")
    for key, path in fig["paths"].items():
        print(f"{key}: {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
