"""Where the board path's late share at 2048 Hz comes from: bench_hardware_rate's board run
(the realtime control process, 230400 baud, the emulator SCHED_FIFO 90, recording three
topics) in several variants, each run --repeats times:

    python bench/bench_board_variants.py [--seconds 10] [--repeats 2] [--baud 230400] [--variants NAME ...]

  as-bench      as bench_hardware_rate runs it: the emulator's arm at 8192 Hz, every sample
                published
  physics2048   the emulator's arm integrated at 2048 Hz (a real arm's physics costs the
                host nothing; the emulator's shares its two cores)
  decimate8     every 8th sample published (every sample still recorded, in-process)
  both          the two together
  quiet         no recording and every 1000th sample published: what the loop's read, laws
                and write cost with (almost) nothing else in its interpreter
  no-recording  as-bench without recording
  socket        as-bench with the emulator on a Unix socket (board_emulator --socket)
  socket-no-recording  both of the last two

The variants run in the order given, one of each per repeat, so that a machine that gets
busier or quieter during the bench shifts all of them alike.

One JSON line per run: variant, late_share, actuation p50 and p99 (ms), dropped frames,
samples, what the loop skipped, the load average after it, and the share of the machine's
CPU time the hypervisor took (steal, from /proc/stat) during it.
"""
import argparse
import json
import os
import sys
import tempfile

import bench_hardware_rate as hw
from underact_testing.domain import isolate_this_run

VARIANTS = (("as-bench", {}), ("physics2048", {"emulator_physics_rate": 2048.0}),
            ("decimate8", {"decimation": 8}), ("both", {"emulator_physics_rate": 2048.0, "decimation": 8}),
            ("quiet", {"record": False, "decimation": 1000}), ("no-recording", {"record": False}),
            ("socket", {"endpoint": "socket"}), ("socket-no-recording", {"endpoint": "socket", "record": False}))
NAMES = [name for name, _ in VARIANTS]




def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=10.0, help="measured window of each run (s)")
    parser.add_argument("--repeats", type=int, default=2, help="runs of each variant")
    parser.add_argument("--baud", type=int, default=230400,
                        help="the line's baud (default 230400, the baud these variants were first measured at; "
                             "bench_hardware_rate.py runs 2048 Hz at 460800)")
    parser.add_argument("--variants", nargs="+", default=NAMES[:5], metavar="NAME",
                        help=f"which, in this order (default: the first five); one of {NAMES}")
    args = parser.parse_args()
    if not args.seconds > 0 or args.repeats < 1:
        sys.exit("bench_board_variants: --seconds must be positive and --repeats at least 1")
    if args.baud <= 0:
        sys.exit("bench_board_variants: --baud must be positive")
    unknown = [v for v in args.variants if v not in NAMES]
    if unknown:
        sys.exit(f"bench_board_variants: unknown variant {unknown[0]!r}; choose from {NAMES}")
    chosen = [(name, dict(VARIANTS)[name]) for name in args.variants]
    isolate_this_run()
    counter = hw.Counter()
    with tempfile.TemporaryDirectory() as tmp:
        for rep in range(args.repeats):
            for name, kwargs in chosen:
                directory = os.path.join(tmp, f"{name}_{rep}")
                os.mkdir(directory)
                steal0, all0 = hw.steal_ticks()
                r = hw.board_run("realtime", 2048.0, args.baud, args.seconds, directory, counter, **kwargs)
                steal1, all1 = hw.steal_ticks()
                print(json.dumps({"variant": name, "late_share": round(r["late_share"], 5),
                                  "actuation_p50_ms": round(r["actuation_p50_ms"], 3),
                                  "actuation_p99_ms": round(r["actuation_p99_ms"], 3), "dropped": r["dropped"],
                                  "samples": r["samples"], "why": r["why"],
                                  "load_average": round(os.getloadavg()[0], 2),
                                  "steal_share": round((steal1 - steal0) / max(1, all1 - all0), 4)}), flush=True)


if __name__ == "__main__":
    main()
