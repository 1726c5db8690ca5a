"""Lockstep throughput of the multi-process graph at a 1 kHz control rate, and its CPU per sample.

    python bench/bench_lockstep.py [--seconds 20] [--runs 3]

Runs plant, both controllers, supervisor and reference as separate processes in lockstep
(1 kHz control, 1 kHz physics) and prints control steps per second (wall time from the
first to the last sample, start-up excluded).  Target: at least 1000 steps/s (as fast as
real time at 1 kHz); the graph's target is 2000 (`lockstep_rtf_graph` of bench_hardware_rate.py).

Each run also prints the CPU time per sample of every process (utime + stime from /proc,
over a window of a fifth of the simulated time, from 1 s after the first sample), which
unlike the rate hardly depends on what else the machine does.

Last line, JSON: steps_per_s_median, steps_per_s_min, steps_per_s_max (control steps per
second of wall time, over the runs), cpu_us_per_sample_median (CPU per sample of all the
graph's processes together, median over the runs), runs, seconds.
"""

import benchlib  # first: it puts the run in the built workspace

benchlib.enter_workspace()

parser = benchlib.ArgumentParser(description=__doc__.split("\n\n")[0])
parser.add_argument("--seconds", type=float, default=20.0, help="simulated seconds per run")
parser.add_argument("--runs", type=int, default=3)
args = parser.parse_args()
if args.runs < 1:
    parser.error(f"--runs must be at least 1, got {args.runs}")
if not args.seconds >= 5.0:
    parser.error(f"--seconds must be at least 5 (the CPU window starts 1 s in), got {args.seconds:g}")
domain = benchlib.isolate_this_run()
rates, totals = [], []
for i in range(args.runs):
    r, cost = benchlib.timed_run_with_cpu(window=args.seconds / 5.0, duration=args.seconds, control_rate=1000.0,
                                 physics_rate=1000.0, clock_mode="lockstep")
    rates.append(r["steps_per_s"])
    total = sum(cost.values())
    totals.append(total)
    print(f"run {i + 1}: {r['steps']} steps in {r['wall_s']:.2f} s wall = {r['steps_per_s']:.0f} steps/s "
          f"({r['real_time_factor']:.2f} x real time); CPU per sample (us): "
          + ", ".join(f"{label} {us:.0f}" for label, us in sorted(cost.items())) + f", all {total:.0f}", flush=True)
print(f"lockstep 1 kHz, {args.runs} runs of {args.seconds:g} s (domain {domain}): median {benchlib.median(rates):.0f} steps/s, "
      f"min {min(rates):.0f}, max {max(rates):.0f}; CPU per sample, all processes: median {benchlib.median(totals):.0f} us; "
      f"target >= 1000 steps/s")
benchlib.print_result({"steps_per_s_median": round(benchlib.median(rates)), "steps_per_s_min": round(min(rates)),
                       "steps_per_s_max": round(max(rates)), "cpu_us_per_sample_median": round(benchlib.median(totals)),
                       "runs": args.runs, "seconds": args.seconds})
