"""Shared runner of the graph benchmarks: isolated domain, one run, its timing report."""
import json
import os
import statistics
import sys
import tempfile

from underact_bringup.bringup import run_graph
from underact_bringup.graph import RunConfig, sim_graph
from underact_testing.domain import isolate_this_run


def timed_run(**run_options) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        report = os.path.join(tmp, "timing.json")
        run = RunConfig(timing_report=report, **run_options)
        code, group = run_graph(sim_graph(run), output=None, timeout=600)
        if code != 0 or not os.path.exists(report):
            sys.exit(f"benchmark run failed (exit {code}):\n" + "\n".join(group.lines.get("plant_simulator", [])[-10:]))
        with open(report) as f:
            return json.load(f)


def median(values):
    return statistics.median(values)


__all__ = ["timed_run", "median", "isolate_this_run"]
