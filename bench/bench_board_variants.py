"""Where the board path's late share at 2048 Hz comes from: bench_hardware_rate's board run
(the realtime control process, 230400 baud, the emulator SCHED_FIFO 90, recording three
topics) in four variants, each run --repeats times:

    python bench/bench_board_variants.py [--seconds 10] [--repeats 2]

  as-bench      as bench_hardware_rate runs it: the emulator's arm at 8192 Hz, every sample
                published
  physics2048   the emulator's arm integrated at 2048 Hz (a real arm's physics costs the
                host nothing; the emulator's shares its two cores)
  decimate8     every 8th sample published (every sample still recorded, in-process)
  both          the two together
  quiet         no recording and every 1000th sample published: what the loop's read, laws
                and write cost with (almost) nothing else in its interpreter

One JSON line per run: variant, late_share, actuation p50 and p99 (ms), dropped frames,
samples, what the loop skipped, and the load average after it.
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
            ("quiet", {"record": False, "decimation": 1000}))


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=10.0, help="measured window of each run (s)")
    parser.add_argument("--repeats", type=int, default=2, help="runs of each variant")
    args = parser.parse_args()
    if not args.seconds > 0 or args.repeats < 1:
        sys.exit("bench_board_variants: --seconds must be positive and --repeats at least 1")
    isolate_this_run()
    counter = hw.Counter()
    with tempfile.TemporaryDirectory() as tmp:
        for rep in range(args.repeats):
            for name, kwargs in VARIANTS:
                directory = os.path.join(tmp, f"{name}_{rep}")
                os.mkdir(directory)
                r = hw.board_run("realtime", 2048.0, 230400, args.seconds, directory, counter, **kwargs)
                print(json.dumps({"variant": name, "late_share": round(r["late_share"], 5),
                                  "actuation_p50_ms": round(r["actuation_p50_ms"], 3),
                                  "actuation_p99_ms": round(r["actuation_p99_ms"], 3), "dropped": r["dropped"],
                                  "samples": r["samples"], "why": r["why"],
                                  "load_average": round(os.getloadavg()[0], 2)}), flush=True)


if __name__ == "__main__":
    main()
