"""Realtime mode: state-to-command latency and late periods at 500 Hz and 1 kHz.

    python bench/bench_realtime.py [--seconds 20]

The plant runs on the wall clock; for every sample it times the first command that comes
back (state published -> command received, in the plant process) and counts a period as
late when no command came before the next sample was due.  Target: under 1 % late at 500 Hz.
"""
import argparse

from graph_bench import isolate_this_run, timed_run

parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
parser.add_argument("--seconds", type=float, default=20.0)
parser.add_argument("--rates", type=float, nargs="+", default=[500.0, 1000.0])
args = parser.parse_args()
domain = isolate_this_run()
for rate in args.rates:
    physics = 1000.0 if 1000.0 % rate == 0 else rate   # 1 kHz physics where it is a multiple
    r = timed_run(duration=args.seconds, control_rate=rate, physics_rate=physics, clock_mode="realtime")
    print(f"realtime {rate:g} Hz, {args.seconds:g} s (domain {domain}): latency p50 {r['latency_p50_s'] * 1e3:.3f} ms, "
          f"p99 {r['latency_p99_s'] * 1e3:.3f} ms, max {r['latency_max_s'] * 1e3:.3f} ms; "
          f"late {r['late']} of {r['samples']} periods = {100 * r['late_share']:.2f} %", flush=True)
