"""`demo` (what `make demo` runs): thesis case x3(0) = [2, 0, 2, 0] to the origin for 30 s
through the full node graph in lockstep mode, recorded to MCAP, then analysed.

Prints per joint the final error, steady-state error, settling time (band +-0.05 rad),
maximum overshoot, and the maximum torque and number of switches; says where the bag,
figures and reports are.
"""
from __future__ import annotations

import argparse
import datetime
import os
import sys

from underact_core.metrics import DEFAULT_BAND, format_figures
from underact_core.errors import ParameterError

from .bringup import run_graph
from underact_core.cases import THESIS_CASES

from .graph import RunConfig, sim_graph
from .processes import LaunchError


def default_bag_path(scenario: str) -> str:
    stamp = datetime.datetime.now().strftime("%Y%m%d_%H%M%S")
    return os.path.abspath(os.path.join("bags", f"{stamp}_demo_{scenario}"))   # a rosbag2 bag directory


def main(argv=None):
    parser = argparse.ArgumentParser(prog="demo", description=__doc__.split("\n\n")[0])
    parser.add_argument("--case", choices=sorted(THESIS_CASES), default="x3")
    parser.add_argument("--duration", type=float, default=30.0)
    parser.add_argument("--band", type=float, default=DEFAULT_BAND, help="settling band, rad (default 0.05)")
    parser.add_argument("--bag", default="", help="where to record: a bag directory, or a file if it ends in .mcap "
                        "(default bags/<date>_<time>_demo_<case>/)")
    parser.add_argument("--outer-loop", choices=("pd", "pid"), default="pd",
                        help="pd: the thesis (default); pid: ki = kp with the anti-windup clamp")
    parser.add_argument("--hysteresis-ratio", type=float, default=0.0, help="0: the thesis rule (default)")
    parser.add_argument("--quiet", action="store_true", help="do not stream the nodes' logs")
    args = parser.parse_args(argv)
    try:
        bag = os.path.abspath(args.bag) if args.bag else default_bag_path(args.case)
        os.makedirs(os.path.dirname(bag), exist_ok=True)
        run = RunConfig(scenario=args.case, initial_state=THESIS_CASES[args.case], duration=args.duration,
                        record=bag, outer_loop=args.outer_loop, hysteresis_ratio=args.hysteresis_ratio)
        print(f"demo: thesis case {args.case}(0) = {list(run.initial_state)} -> origin, {args.duration:g} s, "
              f"lockstep, {run.control_rate:g} Hz control / {run.physics_rate:g} Hz physics; recording {bag}",
              flush=True)
        code, _ = run_graph(sim_graph(run), output=None if args.quiet else sys.stdout)
        if code != 0:
            print(f"demo: the run failed (exit code {code})", file=sys.stderr)
            return 1
        from underact_bag.analysis import analyze
        report = analyze(bag, band=args.band)
    except (ParameterError, LaunchError, OSError) as exc:
        print(f"demo: {exc}", file=sys.stderr)
        return 2
    print()
    rule = "thesis switching rule" if not args.hysteresis_ratio else f"hysteresis ratio {args.hysteresis_ratio:g}"
    print(f"thesis case {args.case}(0), {args.outer_loop.upper()} outer loop, {rule}")
    print(format_figures(report))
    print()
    print(f"bag:       {bag}")
    for key, path in report.get("paths", {}).items():
        print(f"{key + ':':<10} {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
