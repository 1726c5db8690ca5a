"""Lockstep throughput of the multi-process graph at a 1 kHz control rate.

    python bench/bench_lockstep.py [--seconds 20] [--runs 3]

Runs plant, both controllers, supervisor and reference as separate processes in lockstep
(1 kHz control, 1 kHz physics) and prints control steps per second (wall time from the
first to the last sample, start-up excluded).  Target: at least 1000 steps/s (as fast as
real time at 1 kHz).
"""
import argparse

from graph_bench import isolate_this_run, median, timed_run

parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
parser.add_argument("--seconds", type=float, default=20.0, help="simulated seconds per run")
parser.add_argument("--runs", type=int, default=3)
args = parser.parse_args()
domain = isolate_this_run()
rates = []
for i in range(args.runs):
    r = timed_run(duration=args.seconds, control_rate=1000.0, physics_rate=1000.0, clock_mode="lockstep")
    rates.append(r["steps_per_s"])
    print(f"run {i + 1}: {r['steps']} steps in {r['wall_s']:.2f} s wall = {r['steps_per_s']:.0f} steps/s "
          f"({r['real_time_factor']:.2f} x real time)", flush=True)
print(f"lockstep 1 kHz, {args.runs} runs of {args.seconds:g} s (domain {domain}): median {median(rates):.0f} steps/s, "
      f"min {min(rates):.0f}, max {max(rates):.0f}; target >= 1000")
