"""What the benchmarks share: a ROS domain of the run's own, one timed graph run and its
timing report, the CPU time of a process, and the JSON object every benchmark prints as its
last line.  Each benchmark imports it by name (`import benchlib`): Python puts the script's
own folder, bench/, first on the module path."""
import argparse
import importlib.util
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

CLK_TCK = os.sysconf("SC_CLK_TCK")

__all__ = ["enter_workspace", "ArgumentParser", "isolate_this_run", "cpu_seconds", "timed_run", "timed_run_with_cpu", "median", "print_result"]


WORKSPACE = Path(__file__).resolve().parents[1]
REEXEC_MARK = "UNDERACT_BENCH_IN_WORKSPACE"


def enter_workspace():
    """Run the calling benchmark inside the built workspace: started from a plain shell (no
    `source tools/env.sh`), it runs itself again under tools/env.sh (the venv, install/,
    loopback-only DDS).  A workspace not built yet is built first with `make build` (what
    `make bench` does; its output goes to stderr, so the last line of stdout stays the
    benchmark's JSON); a build that fails is one line, exit 2.  Call it before importing any
    underact package."""
    if importlib.util.find_spec("underact_core") is not None:
        return
    name = os.path.basename(sys.argv[0])

    def built() -> bool:
        return (WORKSPACE / "install" / "setup.bash").is_file() and (WORKSPACE / ".venv" / "bin" / "activate").is_file()
    if not built() and not os.environ.get(REEXEC_MARK):
        print(f"{name}: the workspace at {WORKSPACE} is not built yet: running 'make build' first", file=sys.stderr,
              flush=True)
        subprocess.run(["make", "-C", str(WORKSPACE), "build"], stdout=sys.stderr, check=False)
    if os.environ.get(REEXEC_MARK) or not built():
        print(f"{name}: error: the workspace at {WORKSPACE} is not built: run 'make build' there "
              f"(or 'source tools/env.sh' first)", file=sys.stderr)
        sys.exit(2)
    os.environ[REEXEC_MARK] = "1"
    os.execvp("bash", ["bash", "-c", 'source "$1" && shift && exec python "$@"', "bash",
                       str(WORKSPACE / "tools" / "env.sh"), os.path.abspath(sys.argv[0]), *sys.argv[1:]])


def isolate_this_run() -> int:
    """Loopback-only discovery and a ROS domain of the run's own (underact_testing.domain)."""
    from underact_testing.domain import isolate_this_run as isolate
    return isolate()


class ArgumentParser(argparse.ArgumentParser):
    """argparse's parser whose errors (parser.error(...) included) are one line on stderr,
    'bench_x.py: error: ...', exit status 2."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message}\n")


def print_result(result: dict):
    """The benchmark's last line: one JSON object."""
    print(json.dumps(result), flush=True)


def cpu_seconds(pid: int) -> float:
    """utime + stime of a process so far (s), from /proc; nan once it is gone."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / CLK_TCK
    except (OSError, IndexError, ValueError):
        return math.nan


def median(values):
    return statistics.median(values)


def _plant_lines(group) -> str:
    return "\n".join(group.lines.get("plant_simulator", [])[-10:])


def _read_report(path, code, group) -> dict:
    """The plant's timing report, or exit naming the failure with the plant's last lines."""
    if code != 0 or not os.path.exists(path):
        sys.exit(f"benchmark run failed (exit {code}):\n" + _plant_lines(group))
    with open(path) as f:
        return json.load(f)


def timed_run(**run_options) -> dict:
    """One simulated graph run (underact_bringup RunConfig options) and the plant's timing report."""
    from underact_bringup.bringup import run_graph
    from underact_bringup.graph import RunConfig, sim_graph
    with tempfile.TemporaryDirectory() as tmp:
        report = os.path.join(tmp, "timing.json")
        run = RunConfig(timing_report=report, **run_options)
        code, group = run_graph(sim_graph(run), output=None, timeout=600)
        return _read_report(report, code, group)


def timed_run_with_cpu(window: float, **run_options) -> tuple:
    """A lockstep graph run, and the CPU per sample (us) of each of its processes over a
    `window` of wall time that starts 1 s after the plant's first sample.  The sample rate
    in the window is taken as the run's mean (the plant's timing report); a process whose
    figure is nan ended before the window did.  (report, {label: us per sample})."""
    from underact_bringup.graph import RunConfig, sim_graph
    from underact_bringup.processes import ProcessGroup
    with tempfile.TemporaryDirectory() as tmp:
        report_path = os.path.join(tmp, "timing.json")
        run = RunConfig(timing_report=report_path, **run_options)
        group = ProcessGroup(output=None)
        try:
            for spec in sim_graph(run):
                group.start(spec)
            deadline = time.monotonic() + 120
            while not any("graph matched" in line for line in group.lines.get("plant_simulator", [])):
                if time.monotonic() > deadline or not group.running("plant_simulator"):
                    sys.exit("benchmark run failed to start:\n" + _plant_lines(group))
                time.sleep(0.02)
            time.sleep(0.5 + 1.0)     # the plant's start_delay after "graph matched", then 1 s
            pids = {label: proc.pid for label, proc in group.procs.items()}
            c0 = {label: cpu_seconds(pid) for label, pid in pids.items()}
            t0 = time.monotonic()
            time.sleep(window)
            c1 = {label: cpu_seconds(pid) for label, pid in pids.items()}
            t1 = time.monotonic()
            ended = group.wait_required(600)
            code = group.returncodes().get(ended) if ended else 1
        finally:
            group.stop()
        report = _read_report(report_path, code, group)
    samples = report["steps_per_s"] * (t1 - t0)
    return report, {label: (c1[label] - c0[label]) / samples * 1e6 for label in pids}
