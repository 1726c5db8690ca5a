"""Realtime mode: state-to-command latency and late periods at 500 Hz and 1 kHz.

    python bench/bench_realtime.py [--seconds 20] [--rates 500 1000]

The plant runs on the wall clock; for every sample it times the first command that comes
back (state published -> command received, in the plant process) and counts a period as
late when no command came before the next sample was due.  Target: under 1 % late at 500 Hz.

Last line, JSON: {"seconds": s, "rates": {"<Hz>": {"latency_p50_ms", "latency_p99_ms",
"latency_max_ms", "late", "samples", "late_share"}}} (late: periods with no command back
before the next sample; samples: periods; late_share = late / samples).
"""

import benchlib  # first: it puts the run in the built workspace

benchlib.enter_workspace()

parser = benchlib.ArgumentParser(description=__doc__.split("\n\n")[0])
parser.add_argument("--seconds", type=float, default=20.0, help="seconds per rate (default 20)")
parser.add_argument("--rates", type=float, nargs="+", default=[500.0, 1000.0], help="control rates, Hz (default 500 1000)")
args = parser.parse_args()
if not args.seconds > 0 or not all(r > 0 for r in args.rates):
    parser.error("--seconds and --rates must be positive")
domain = benchlib.isolate_this_run()
results = {}
for rate in args.rates:
    physics = 1000.0 if 1000.0 % rate == 0 else rate   # 1 kHz physics where it is a multiple
    r = benchlib.timed_run(duration=args.seconds, control_rate=rate, physics_rate=physics, clock_mode="realtime")
    print(f"realtime {rate:g} Hz, {args.seconds:g} s (domain {domain}): latency p50 {r['latency_p50_s'] * 1e3:.3f} ms, "
          f"p99 {r['latency_p99_s'] * 1e3:.3f} ms, max {r['latency_max_s'] * 1e3:.3f} ms; "
          f"late {r['late']} of {r['samples']} periods = {100 * r['late_share']:.2f} %", flush=True)
    results[f"{rate:g}"] = {"latency_p50_ms": round(r["latency_p50_s"] * 1e3, 3),
                            "latency_p99_ms": round(r["latency_p99_s"] * 1e3, 3),
                            "latency_max_ms": round(r["latency_max_s"] * 1e3, 3),
                            "late": r["late"], "samples": r["samples"], "late_share": round(r["late_share"], 6)}
benchlib.print_result({"seconds": args.seconds, "rates": results})
