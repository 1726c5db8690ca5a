"""The hardware loop over a pty: board_emulator <-> board_driver <-> controllers <-> supervisor.

    python bench/bench_board_loop.py [--seconds 10] [--case 2,0,0,0] [--flip-rate 0]
                                     [--gains config/gains_prototype.yaml] [--rates 1000:115200,2048:230400]

Runs the thesis prototype case x_d1 (by default) at 1 kHz over 115200 baud and at 2048 Hz
(the thesis's 1/2048 s) over 230400 baud, real time, every process on loopback discovery in
a ROS domain of its own (not 0), and prints for each run:
  - achieved frame rates: board frames the driver got per second, DRIVE frames per second
    the board applied;
  - command-to-board latency: a torque_command reaching the driver -> the board applying its
    duty (the modelled wire time of the 9-byte frame included), p50 / p99;
  - sample-to-actuation latency: the board latching the counters -> the board applying the
    command the graph computed from that sample (driver, both controllers, supervisor and
    both wire times), p50 / p99;
  - bad frames (CRC) and dropped frames (sequence gaps) the driver counted, host frames the
    board rejected, board watchdog trips, and the final error.
Times come from the emulator's and the driver's traces, both on time.monotonic().  When the
emulator itself was starved of CPU ("stalls") it dates the host bytes it then finds early
(emulator.board.STALL), which can make a few latencies read short, even negative.
"""
import argparse
import os
import re
import sys
import tempfile

from underact_testing.board import ClosedLoop, match_commands, read_drive_log
from underact_board_driver.protocol import CMD_DRIVE, link_budget
from underact_testing.domain import isolate_this_run

WORKSPACE = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def percentile(values, q):
    values = sorted(values)
    if not values:
        return float("nan")
    return values[min(len(values) - 1, int(round(q * (len(values) - 1))))]


def one_run(rate, baud, seconds, xd, flip_rate, gains_file=None):
    with tempfile.TemporaryDirectory() as tmp:
        args = ("--flip-rate", str(flip_rate), "--seed", "1") if flip_rate else ()
        loop = ClosedLoop(WORKSPACE, tmp, xd, stream_rate=rate, baud=baud, emulator_args=args,
                          controller_params_files=[gains_file] if gains_file else ())
        try:
            t0 = loop.wait_closed()
            loop.run(seconds)
            error = loop.final_error(seconds)
        finally:
            loop.stop()
        trace = loop.trace()
        log = read_drive_log(loop.drive_log)
        summary = loop.emulator.summary()
        driver_lines = loop.group.lines.get("board_driver", [])
    t1 = t0 + seconds
    board_frames = [s for s in trace.samples if t0 <= s.t < t1]
    drives = [a for a in trace.applied if a.command == CMD_DRIVE and t0 <= a.t < t1]
    matched = [m for m in match_commands(log, trace) if t0 <= m[0] < t1]
    command_latency = [applied - command for command, applied, _ in matched]
    loop_latency = [applied - latched for _, applied, latched in matched if latched is not None]
    counts = next((re.search(r"(\d+) frames, (\d+) bad, (\d+) dropped", l) for l in reversed(driver_lines)
                   if "stopped:" in l), None)
    frames, bad, dropped = (int(v) for v in counts.groups()) if counts else (0, 0, 0)
    host_bad = re.search(r"(\d+) with a bad CRC, (\d+) rejected", summary)
    stalls = re.search(r"(\d+) stalls", summary)
    trips = len([w for w in trace.watchdog if t0 <= w < t1])
    budget = link_budget(rate, baud)
    print(f"{rate:g} Hz at {baud} baud ({budget.board_utilisation:.1%} / {budget.host_utilisation:.1%} of the "
          f"line), {seconds:g} s of x_d={list(xd)}" + (f", {flip_rate:.1%} bytes flipped" if flip_rate else ""))
    print(f"  frames: board->host {len(board_frames) / seconds:.1f} /s latched, driver got {frames} "
          f"({bad} bad CRC, {dropped} dropped); host->board {len(drives) / seconds:.1f} DRIVE /s applied "
          f"({host_bad.group(1) if host_bad else '?'} bad CRC at the board); board watchdog trips {trips}; "
          f"emulator CPU stalls {stalls.group(1) if stalls else '?'}")
    print(f"  command-to-board latency: p50 {percentile(command_latency, 0.5) * 1e3:.3f} ms, "
          f"p99 {percentile(command_latency, 0.99) * 1e3:.3f} ms ({len(command_latency)} commands)")
    print(f"  sample-to-actuation latency: p50 {percentile(loop_latency, 0.5) * 1e3:.3f} ms, "
          f"p99 {percentile(loop_latency, 0.99) * 1e3:.3f} ms, max {max(loop_latency, default=float('nan')) * 1e3:.1f} ms")
    print(f"  final error at {seconds:g} s: ({error[0]:+.4f}, {error[1]:+.4f}) rad", flush=True)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--case", default="2,0,0,0", help="desired state qd1,dqd1,qd2,dqd2")
    parser.add_argument("--flip-rate", type=float, default=0.0, help="share of bytes with a flipped bit")
    parser.add_argument("--gains", help="params file for the controllers (default: the thesis gains)")
    parser.add_argument("--rates", default="1000:115200,2048:230400", help="rate:baud pairs to run")
    args = parser.parse_args()
    try:
        xd = tuple(float(v) for v in args.case.split(","))
        assert len(xd) == 4
    except (ValueError, AssertionError):
        sys.exit(f"bench_board_loop: --case must be four numbers, got {args.case!r}")
    domain = isolate_this_run()
    print(f"ROS_DOMAIN_ID={domain} ROS_AUTOMATIC_DISCOVERY_RANGE={os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE']}")
    try:
        pairs = [(float(p.split(":")[0]), int(p.split(":")[1])) for p in args.rates.split(",")]
    except (ValueError, IndexError):
        sys.exit(f"bench_board_loop: --rates must be rate:baud pairs, got {args.rates!r}")
    if args.gains and not os.path.isfile(args.gains):
        sys.exit(f"bench_board_loop: --gains {args.gains}: no such file")
    for rate, baud in pairs:
        one_run(rate, baud, args.seconds, xd, args.flip_rate, args.gains)


if __name__ == "__main__":
    main()
