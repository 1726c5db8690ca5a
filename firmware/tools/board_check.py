"""Bring-up checks of a board over its serial port, step by step (firmware/README.md).

    python firmware/tools/board_check.py --port /dev/ttyUSB0 [--baud 115200] STEP...

Steps, in the order of the checklist:
  listen     CONFIGURE (100 frames/s, watchdog 100 ms), no DRIVE: frames arrive (at least a quarter
             of the rate asked, over 1 s), SEQ counts without gaps, a board fresh from power-up shows WATCHDOG set, ENABLED and ZEROED clear
  zero       ZERO: the next frames show ZEROED and both counters 0
  encoders   print both counters for --seconds while you turn the joints by hand;
             the last line gives the counts moved and the angle they mean
  duty       DRIVE ENABLE with --duty (default 60 = 2.9 % of the supply) for --seconds, then
             bridge off: the board reports that duty applied, and the shoulder's counter
             moved in the duty's direction (a positive duty must count up)
  watchdog   DRIVE ENABLE with --duty, then no more DRIVE: the board must force duty 0 and set
             WATCHDOG no sooner than the watchdog time (--watchdog-ms, less 20 ms of slack)
             after the last DRIVE was sent
Every step prints one line per finding and `PASS` or `FAIL: <why>`; the exit code is the
number of failed steps.  On exit (Ctrl-C too) the bridge is switched off and streaming stopped.
"""
from __future__ import annotations

import argparse
import math
import sys
import time

from underact_board_driver import protocol as p

RATE = 100
WATCHDOG_MS = 100
SHOULDER_COUNTS_PER_REV = 1072 * 4
ELBOW_COUNTS_PER_REV = 1024 * 4


class Board:
    """The board over a serial port.  `link` and `clock` replace the port and time.monotonic
    (the tests run the checks against a board on a virtual clock)."""

    def __init__(self, port: str, baud: int, link=None, clock=time.monotonic):
        self.clock = clock
        if link is not None:
            self.serial = link
        else:
            import serial
            try:
                self.serial = serial.Serial(port, baud, timeout=0.01, write_timeout=1.0)
            except (serial.SerialException, OSError, ValueError) as exc:
                raise SystemExit(f"board_check: error: cannot open {port}: {exc}") from None
        self.parser = p.board_parser()
        self.seq = 0
        self.last_drive_sent = None

    def send(self, frame: bytes):
        self.serial.write(frame)
        self.serial.flush()
        self.seq = (self.seq + 1) & 0xFF

    def configure(self, rate=RATE, watchdog_ms=WATCHDOG_MS):
        self.send(p.encode_configure(self.seq, rate, watchdog_ms))

    def drive(self, duty: int, enable: bool = True):
        self.send(p.encode_drive(self.seq, duty, 0, enable))
        self.last_drive_sent = self.clock()

    def zero(self):
        self.send(p.encode_zero(self.seq))

    def frames(self, seconds: float, every=None, every_period=0.02):
        """(receive time, BoardFrame) for `seconds`; calls every() each every_period (keep-alive)."""
        out = []
        clock = self.clock
        end = clock() + seconds
        next_call = clock()
        while clock() < end:
            if every is not None and clock() >= next_call:
                every()
                next_call += every_period
            data = self.serial.read(256)
            now = clock()
            out.extend((now, f) for f in self.parser.feed(data))
        return out

    def close(self):
        try:
            self.send(p.encode_drive(self.seq, 0, 0, False))
            self.send(p.encode_drive(self.seq, 0, 0, False))
            self.send(p.encode_configure(self.seq, 0, WATCHDOG_MS))
        finally:
            self.serial.close()


def describe(f: p.BoardFrame) -> str:
    names = [n for n, on in (("ENABLED", f.enabled), ("WATCHDOG", f.watchdog), ("FAULT", f.fault),
                             ("ZEROED", f.zeroed)) if on]
    return f"seq {f.seq} counts ({f.count1}, {f.count2}) duty {f.duty} flags {'|'.join(names) or '-'}"


def signed16(v: int) -> int:
    return v - 0x10000 if v & 0x8000 else v


def step_listen(board: Board, args) -> str | None:
    board.configure()              # no DRIVE: it would clear WATCHDOG, the power-up mark
    got = board.frames(2.0)
    if not got:
        return "no board frame within 2 s of CONFIGURE (wiring, baud rate, or the board is not streaming)"
    frames = [f for t, f in got if t <= got[0][0] + 1.0]
    print(f"  {len(frames)} frames in the 1 s after the first, {RATE} frames/s asked; first: {describe(frames[0])}")
    gaps = sum(p.sequence_gap(a.seq, b.seq) for a, b in zip(frames, frames[1:]))
    print(f"  {gaps} frames lost by SEQ, {board.parser.crc_errors} bad CRC")
    if len(frames) < 0.25 * RATE:
        # a quarter: a wrong clock (e.g. no PLL: 16 times slow) fails, a busy host does not
        return f"only {len(frames)} frames in 1 s: the board streams far slower than {RATE} frames/s (clock?)"
    if gaps or board.parser.crc_errors:
        return "frames lost or damaged on a quiet line: check the baud rate and the wiring"
    if not args.not_fresh and (frames[0].zeroed or not frames[0].watchdog or frames[0].enabled):
        return "a board fresh from power-up must show WATCHDOG and not ZEROED (use --not-fresh after other steps)"
    return None


def step_zero(board: Board, args) -> str | None:
    board.configure(watchdog_ms=args.watchdog_ms)
    zeroed = []
    for _ in range(10):                  # ZERO every 0.2 s until a frame shows ZEROED, as the driver does
        board.zero()
        zeroed = [f for _, f in board.frames(0.2) if f.zeroed]
        if zeroed:
            break
    if not zeroed:
        return "no frame with ZEROED within 2 s of repeated ZEROs"
    f = zeroed[0]
    print(f"  first frame after ZERO: {describe(f)}")
    if abs(signed16(f.count1)) > 2 or abs(signed16(f.count2)) > 2:
        return f"counters not 0 after ZERO (the arm moved by more than 2 counts?): ({f.count1}, {f.count2})"
    return None


def step_encoders(board: Board, args) -> str | None:
    board.configure()
    board.zero()
    board.frames(0.1)
    print(f"  turn the shoulder, then the elbow, by hand for {args.seconds:g} s "
          "(positive: counter-clockwise seen from above, as the model's angles)")
    last = None
    end = board.clock() + args.seconds
    while board.clock() < end:
        got = board.frames(0.25)
        if got:
            last = got[-1][1]
            print(f"  shoulder {signed16(last.count1):+7d}  elbow {signed16(last.count2):+7d}", flush=True)
    if last is None:
        return "no frames"
    a1 = signed16(last.count1) * 360.0 / SHOULDER_COUNTS_PER_REV
    a2 = signed16(last.count2) * 360.0 / ELBOW_COUNTS_PER_REV
    print(f"  moved: shoulder {signed16(last.count1):+d} counts = {a1:+.1f} deg, "
          f"elbow {signed16(last.count2):+d} counts = {a2:+.1f} deg; compare with what you did")
    return None


def step_duty(board: Board, args) -> str | None:
    board.configure()
    board.zero()
    board.frames(0.1)
    got = [f for _, f in board.frames(args.seconds, every=lambda: board.drive(args.duty))]
    board.drive(0, enable=False)
    applied = [f for f in got if f.enabled and f.duty == args.duty]
    if not applied:
        seen = describe(got[-1]) if got else "no frames"
        return f"the board never reported duty {args.duty} applied with ENABLED (last: {seen})"
    moved = signed16(got[-1].count1)
    print(f"  duty {args.duty} applied in {len(applied)} of {len(got)} frames; shoulder moved {moved:+d} counts")
    if args.duty and moved and (moved > 0) != (args.duty > 0):
        return (f"duty {args.duty:+d} moved the shoulder {moved:+d} counts: the motor or the encoder is wired "
                "the other way round (swap the motor leads or encoder A/B)")
    if args.duty and not moved:
        print("  the shoulder did not move: friction may hold it at this duty; try a larger --duty")
    return None


def step_watchdog(board: Board, args) -> str | None:
    wd = args.watchdog_ms
    board.configure(RATE, wd)
    board.zero()
    board.frames(0.1)
    board.frames(0.2, every=lambda: board.drive(args.duty), every_period=min(0.02, wd / 4000.0))
    sent = board.last_drive_sent
    got = board.frames(0.5 + wd / 1000.0)
    board.drive(0, enable=False)
    tripped = [(t, f) for t, f in got if f.watchdog]
    if not tripped:
        return f"no WATCHDOG within {0.5 + wd / 1000:.1f} s of the last DRIVE"
    t, f = tripped[0]
    late_ms = (t - sent) * 1000.0
    print(f"  WATCHDOG seen {late_ms:.0f} ms after the last DRIVE was sent ({wd} ms set): {describe(f)}")
    if f.duty != 0:
        return f"WATCHDOG set but duty {f.duty} still applied"
    # The board trips no sooner than wd after the DRIVE arrived, which is after it was sent; a
    # realtime emulator starved of CPU dates bytes up to a few ms early, hence two frame periods
    # of slack (a wrong clock, the failure this looks for, is off by 4x to 16x).
    slack_ms = 2000.0 / RATE
    if late_ms < wd - slack_ms:
        return f"the watchdog tripped {late_ms:.0f} ms after the last DRIVE, before its {wd} ms"
    return None


STEPS = {"listen": step_listen, "zero": step_zero, "encoders": step_encoders, "duty": step_duty,
         "watchdog": step_watchdog}


def duty_value(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if abs(v) > p.DUTY_FULL_SCALE:
        raise argparse.ArgumentTypeError(f"{text!r} must be in -2047..2047")
    return v


def run_steps(board: Board, args) -> int:
    """Run args.steps in order; returns the number that failed.  The bridge is left off."""
    failed = 0
    try:
        for name in args.steps:
            print(f"{name}:", flush=True)
            why = STEPS[name](board, args)
            print(f"  {'PASS' if why is None else 'FAIL: ' + why}", flush=True)
            failed += why is not None
            args.not_fresh = True
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        failed += 1
    finally:
        board.close()
    return failed


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="board_check", description=__doc__.split("\n\n")[0])
    ap.add_argument("--port", required=True)
    ap.add_argument("--baud", type=int, default=115200)
    ap.add_argument("--duty", type=duty_value, default=60)
    ap.add_argument("--seconds", type=float, default=1.0)
    ap.add_argument("--watchdog-ms", type=int, default=WATCHDOG_MS,
                    help="the watchdog time the watchdog step sets (default 100)")
    ap.add_argument("--not-fresh", action="store_true", help="the board was used since power-up")
    ap.add_argument("steps", nargs="+", choices=sorted(STEPS))
    return ap


def main(argv=None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    if not math.isfinite(args.seconds) or args.seconds <= 0:
        ap.error("--seconds must be a number > 0")
    if not 1 <= args.watchdog_ms <= 65535:
        ap.error("--watchdog-ms must be in 1..65535")
    return run_steps(Board(args.port, args.baud), args)


if __name__ == "__main__":
    raise SystemExit(main())
