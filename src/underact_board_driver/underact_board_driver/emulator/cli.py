"""The board_emulator command line: options, checks of their combinations, and main."""
from __future__ import annotations

import argparse
import math
import os
import random
import signal
import sys

from underact_core.errors import ParameterError

from ..encoders import EncoderGeometry
from ..firmware_c import FirmwareLibraryError
from ..protocol import DUTY_FULL_SCALE
from .board import BoardEmulator, WiringFaults
from .endpoints import PtyEndpoint, SerialEndpoint, SocketEndpoint, UsageError
from .link import LinkFaults
from .trace import Trace

DEFAULT_PHYSICS_RATE = 8192.0   # Hz: the emulated arm's integration rate


class OneLineParser(argparse.ArgumentParser):
    def error(self, message):
        print(f"{self.prog}: error: {message}", file=sys.stderr)
        raise SystemExit(2)


def _probability(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number")
    if not 0.0 <= v < 1.0:
        raise argparse.ArgumentTypeError(f"{text!r} must be a probability in [0, 1)")
    return v


def _nonnegative(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number")
    if not math.isfinite(v) or v < 0.0:
        raise argparse.ArgumentTypeError(f"{text!r} must be a number >= 0")
    return v


def _positive(text: str) -> float:
    v = _nonnegative(text)
    if v <= 0.0:
        raise argparse.ArgumentTypeError(f"{text!r} must be a number > 0")
    return v


def _baud(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number")
    if v <= 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be positive")
    return v


def _priority(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number")
    if not 0 <= v <= 99:
        raise argparse.ArgumentTypeError(f"{text!r} must be 0 (do not ask) or a SCHED_FIFO priority 1-99")
    return v


def _duty(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number")
    if not -DUTY_FULL_SCALE <= v <= DUTY_FULL_SCALE:
        raise argparse.ArgumentTypeError(f"{text!r} must be a duty in -{DUTY_FULL_SCALE}..{DUTY_FULL_SCALE} "
                                         f"(1/{DUTY_FULL_SCALE} of the supply)")
    return v


def _state(text: str) -> tuple:
    try:
        v = tuple(float(p) for p in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not four comma-separated numbers q1,dq1,q2,dq2")
    if len(v) != 4 or not all(math.isfinite(p) for p in v):
        raise argparse.ArgumentTypeError(f"{text!r} is not four comma-separated numbers q1,dq1,q2,dq2")
    return v


def build_parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog="board_emulator", description=(
        "Emulate the dsPIC board and the prototype arm on a pseudo-terminal (default) or a serial port."))
    where = p.add_mutually_exclusive_group()
    where.add_argument("--link", help="symlink to create pointing at the pty (give this path to the driver; "
                                      "needed for --disconnect-after)")
    where.add_argument("--socket", help="listen on a Unix socket at this path instead of a pty (give the path to "
                                        "the driver): a socket wakes its reader sooner and more steadily")
    where.add_argument("--port", help="use this serial port instead of a pty")
    p.add_argument("--baud", type=_baud, default=115200, help="line rate the wire timing models (default 115200)")
    p.add_argument("--physics-rate", type=_positive, default=DEFAULT_PHYSICS_RATE,
                   help=f"arm integration rate, Hz (default {DEFAULT_PHYSICS_RATE:g})")
    p.add_argument("--ppr1", type=_positive, default=1072.0, help="shoulder encoder ppr at the gearbox output")
    p.add_argument("--ppr2", type=_positive, default=1024.0, help="elbow encoder ppr")
    p.add_argument("--quadrature", type=int, choices=(1, 2, 4), default=4, help="counts per encoder pulse")
    p.add_argument("--initial-state", type=_state, default=(0.0, 0.0, 0.0, 0.0),
                   help="true arm state q1,dq1,q2,dq2 at start (the counters start at 0 anyway)")
    p.add_argument("--drop-rate", type=_probability, default=0.0, help="probability a byte is lost")
    p.add_argument("--flip-rate", type=_probability, default=0.0, help="probability a byte gets one bit flipped")
    p.add_argument("--faults-direction", choices=("both", "to-host", "to-board"), default="both",
                   help="which direction --drop-rate and --flip-rate damage (default both)")
    p.add_argument("--latency-ms", type=_nonnegative, default=0.0, help="extra one-way latency, ms")
    p.add_argument("--disconnect-after", type=_positive, help="close the port after this many seconds")
    p.add_argument("--reconnect-after", type=_positive, help="reopen it this many seconds after closing")
    p.add_argument("--fault-after", type=_positive, help="latch an H-bridge fault after this many seconds")
    p.add_argument("--freeze-encoder", type=_nonnegative, metavar="S",
                   help="wiring fault: from S seconds on the shoulder's counter stops changing (a loose encoder "
                        "cable) while the arm moves on")
    p.add_argument("--reverse-motor", action="store_true",
                   help="wiring fault: the motor's leads are swapped, its torque has the wrong sign")
    p.add_argument("--ignore-duty", type=_duty, metavar="D",
                   help="wiring fault: the board applies and reports duty D (-2047..2047) whatever DRIVE frames "
                        "ask (ENABLE and the watchdog still act)")
    p.add_argument("--ignore-duty-after", type=_nonnegative, metavar="S",
                   help="with --ignore-duty: from S seconds on (default: from power-up)")
    p.add_argument("--clock", choices=("realtime", "lockstep"), default="realtime",
                   help="realtime: the arm runs on the wall clock; lockstep: virtual time, one stream period "
                        "per answer from the host, so closed-loop results do not depend on machine load "
                        "(see BoardEmulator.run_lockstep)")
    p.add_argument("--lockstep-timeout", type=_positive, default=30.0,
                   help="lockstep: wall seconds without an answer after which the board goes on (default 30: "
                        "longer than a busy host's pauses, each of which would otherwise change the run)")
    p.add_argument("--duration", type=_positive,
                   help="stop after this many seconds (virtual seconds with --clock lockstep; default: until signalled)")
    p.add_argument("--firmware", choices=("python", "c"), default="python",
                   help="the board's rules: python (firmware.BoardFirmware, the reference) or c (the firmware "
                        "core in firmware/core, as flashed, via ctypes; built by make -C firmware)")
    p.add_argument("--sched-priority", type=_priority, default=0,
                   help="realtime clock: run SCHED_FIFO at this priority (1-99; default 0: do not ask). The "
                        "emulator stands for the board's own processor, which no host process delays; "
                        "bringup asks 90, above the control loop's 80")
    p.add_argument("--avoid-cpu", type=int, default=-1,
                   help="realtime clock: keep off this CPU, the one the host's control loop is pinned to "
                        "(control_loop's cpu_affinity): the board has a processor of its own (default -1: anywhere)")
    p.add_argument("--seed", type=int, default=None, help="seed of the fault generator")
    p.add_argument("--trace", help="write a CSV event trace here (see emulator/trace.py)")
    return p


def emulator_from_args(args) -> BoardEmulator:
    if args.clock == "lockstep" and args.disconnect_after is not None:
        raise UsageError("--disconnect-after needs --clock realtime (in lockstep nothing moves while unplugged)")
    if args.reconnect_after is not None and args.disconnect_after is None:
        raise UsageError("--reconnect-after needs --disconnect-after")
    if args.ignore_duty_after is not None and args.ignore_duty is None:
        raise UsageError("--ignore-duty-after needs --ignore-duty")
    if args.disconnect_after is not None and not (args.link or args.socket):
        raise UsageError("--disconnect-after needs --link or --socket (the driver must be pointed at a path that "
                         "survives the pty being replaced)")
    if args.link:
        parent = os.path.dirname(os.path.abspath(args.link))
        if not os.path.isdir(parent):
            raise UsageError(f"--link {args.link}: directory {parent} does not exist")
        if os.path.exists(args.link) and not os.path.islink(args.link):
            raise UsageError(f"--link {args.link}: exists and is not a symlink; refusing to replace it")
    if args.port:
        endpoint = SerialEndpoint(args.port, args.baud)
    elif args.socket:
        endpoint = SocketEndpoint(args.socket)
    else:
        endpoint = PtyEndpoint(args.link)
    to_board = args.faults_direction in ("both", "to-board")
    to_host = args.faults_direction in ("both", "to-host")
    rng = random.Random(args.seed)
    f_board = LinkFaults(args.drop_rate if to_board else 0.0, args.flip_rate if to_board else 0.0,
                         rng.randrange(1 << 30))
    f_host = LinkFaults(args.drop_rate if to_host else 0.0, args.flip_rate if to_host else 0.0,
                        rng.randrange(1 << 30))
    return BoardEmulator(endpoint, args.baud, args.physics_rate,
                         EncoderGeometry(args.ppr1, args.quadrature), EncoderGeometry(args.ppr2, args.quadrature),
                         f_board, f_host, latency=args.latency_ms / 1000.0,
                         disconnect_after=args.disconnect_after, reconnect_after=args.reconnect_after,
                         fault_after=args.fault_after, x0=args.initial_state, trace=Trace(args.trace),
                         firmware=args.firmware,
                         wiring=WiringFaults(args.freeze_encoder, args.reverse_motor, args.ignore_duty,
                                             args.ignore_duty_after or 0.0))


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        emulator = emulator_from_args(args)
    except (UsageError, OSError, FirmwareLibraryError) as exc:
        print(f"board_emulator: error: {exc}", file=sys.stderr)
        return 2

    def stop(signum, frame):
        emulator.stop_requested = True

    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
    if args.sched_priority and args.clock == "realtime":
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(args.sched_priority))
            emulator.say(f"SCHED_FIFO {args.sched_priority}")
        except (AttributeError, OSError) as exc:
            emulator.say(f"SCHED_FIFO {args.sched_priority} refused ({exc}); running at normal priority")
    if args.avoid_cpu >= 0 and args.clock == "realtime":
        from underact_ros.cpu_affinity import keep_off
        try:
            emulator.say(keep_off(args.avoid_cpu))
        except ParameterError as exc:
            emulator.say(f"--avoid-cpu {args.avoid_cpu} not applied: {exc}")
    try:
        if args.clock == "lockstep":
            emulator.run_lockstep(args.duration, args.lockstep_timeout)
        else:
            emulator.run(args.duration)
    except UsageError as exc:
        print(f"board_emulator: error: {exc}", file=sys.stderr)
        return 2
    return 0

