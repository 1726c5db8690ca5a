"""The board loop with no ROS at all: BoardHardware + SwitchedController against board_emulator
on a pty at 2048 Hz / 230400 baud, SCHED_FIFO 80 (the emulator 90), as the control process
runs it but without its nodes, side publisher or recorder.  It separates what the loop and
the emulator cost from what ROS adds (compare bench/bench_hardware_rate.py's board run).

    python bench/bench_board_loop_bare.py [--seconds 5] [--physics-rate 8192 (board_emulator's default)] [--firmware c]
                                          [--link pty|socket] [--baud 230400]

Prints the loop's CPU per cycle, waits on the port per cycle, and the share of board samples
the loop skipped because a newer one came with it (the late share's main part); the last
line is JSON: {"cycles", "cpu_us_per_cycle", "skipped_share", "emulator_cpu_us_per_cycle",
"physics_rate", "load_average"} (the emulator's from /proc, over the same cycles).
"""
import argparse
import json
import os
import sys
import tempfile
import time

from underact_board_driver.hardware import BoardHardware
from underact_board_driver.emulator.cli import DEFAULT_PHYSICS_RATE
from underact_board_driver.session import SessionConfig
from underact_core.control_laws import OuterLoopGains
from underact_core.model import SIMULATION_ARM
from underact_core.switched_controller import SwitchedController
from underact_testing.board import EmulatorProcess

from bench_hardware_rate import cpu_seconds     # utime + stime of a process, from /proc

RATE, BAUD = 2048.0, 230400


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=5.0)
    parser.add_argument("--physics-rate", type=float, default=DEFAULT_PHYSICS_RATE,
                        help="the emulator's arm integration rate")
    parser.add_argument("--firmware", choices=("python", "c"), default="python",
                        help="the emulator's board core: the Python reference or the C core (make firmware)")
    parser.add_argument("--baud", type=int, default=BAUD, help=f"the line's baud (default {BAUD})")
    parser.add_argument("--link", choices=("pty", "socket"), default="pty",
                        help="the emulator's endpoint: a pty (default) or a Unix socket (board_emulator --socket)")
    args = parser.parse_args()
    if not (args.seconds > 0 and args.physics_rate > 0 and args.baud > 0):
        sys.exit("bench_board_loop_bare: --seconds, --physics-rate and --baud must be positive")
    tmp = tempfile.mkdtemp()
    link = os.path.join(tmp, "board")
    emulator = EmulatorProcess(link, os.path.join(tmp, "trace.csv"), "--baud", args.baud,
                               "--physics-rate", args.physics_rate, "--firmware", args.firmware, endpoint=args.link)
    try:
        try:
            os.sched_setscheduler(emulator.proc.pid, os.SCHED_FIFO, os.sched_param(90))
        except OSError:
            pass
        hw = BoardHardware(SessionConfig(stream_rate=RATE, baud=args.baud), link, log=lambda level, text: None)
        control = SwitchedController(SIMULATION_ARM, OuterLoopGains(49.0, 14.0), OuterLoopGains(225.0, 30.0),
                                     control_rate=RATE, x_desired=(0.5, 0.0, 0.0, 0.0))
        waits = [0]
        service = hw._service

        def counted(limit):
            waits[0] += 1
            return service(limit)
        hw._service = counted
        hw.configure()
        hw.activate()
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(80))
            policy = "SCHED_FIFO 80"
        except OSError:
            policy = "SCHED_OTHER (SCHED_FIFO refused)"
        n = int(args.seconds * RATE)
        waits[0] = 0
        skipped0 = hw.skipped
        cpu0 = time.thread_time()
        emulator_cpu0 = cpu_seconds(emulator.proc.pid)
        t0 = time.perf_counter()
        for _ in range(n):
            sample = hw.read()
            hw.write(control.step(sample.stamp, sample.x).command)
        wall = time.perf_counter() - t0
        cpu = time.thread_time() - cpu0
        emulator_cpu = cpu_seconds(emulator.proc.pid) - emulator_cpu0
        hw.deactivate()
    finally:
        emulator.stop()
    skipped = hw.skipped - skipped0
    load = os.getloadavg()[0]
    print(f"{n} cycles in {wall:.2f} s ({policy}): loop CPU {cpu / n * 1e6:.0f} us/cycle, {waits[0] / n:.2f} waits "
          f"on the port per cycle, {skipped} samples skipped ({skipped / n:.4f}); emulator CPU "
          f"{emulator_cpu / n * 1e6:.0f} us/cycle, physics {args.physics_rate:g} Hz; load average {load:.2f}")
    print(json.dumps({"cycles": n, "cpu_us_per_cycle": round(cpu / n * 1e6, 1), "skipped_share": round(skipped / n, 5),
                      "emulator_cpu_us_per_cycle": round(emulator_cpu / n * 1e6, 1),
                      "physics_rate": args.physics_rate, "load_average": round(load, 2)}))


if __name__ == "__main__":
    main()
