"""The board's side of the protocol, as plain logic: what the dsPIC firmware must do.

The emulator runs this; a firmware author can read it next to PROTOCOL.md.  Time is
passed in explicitly (seconds, any monotonic origin), encoder counts too, so every rule
is testable without a clock, a port or physics.

State at power-up: bridge disabled, duty 0, WATCHDOG set (no DRIVE yet), not streaming,
counters at 0, ZEROED clear.  ENABLE is refused until a ZERO has been applied since
power-up: the board never drives the motor for a host that has not referenced the
encoders, and a host that finds the bridge disabled after a gap knows the board was reset.

The watchdog time is kept exact (a Fraction of a second, arg1 / 1000): given exact times
(Fractions), the deadline is exact, as on the board's tick timer, which is what the
differential tests of the C core (firmware/core) need; given float times it is a float.
"""
from __future__ import annotations

from fractions import Fraction

from .compact import BoardReceiver, COMPACT_FRAME_BYTES, encode_compact_board
from .protocol import (BOARD_FRAME_BYTES, CMD_CONFIGURE, CMD_DRIVE, CMD_ZERO, CONFIGURE_COMPACT, FLAG_ENABLED,
                       FLAG_FAULT, FLAG_WATCHDOG, FLAG_ZEROED, HostFrame, encode_board, host_frame_problem)

DEFAULT_WATCHDOG_S = Fraction(100, 1000)


class BoardFirmware:
    def __init__(self, watchdog_s: float = DEFAULT_WATCHDOG_S, max_stream_rate: float = float("inf")):
        self.parser = BoardReceiver()       # 9-byte frames and compact DRIVEs
        self.max_stream_rate = max_stream_rate     # for 10-byte frames; compact frames: twice as many
        self.compact = False                # CONFIGURE with COMPACT: stream compact frames (compact.py)
        self.watchdog_s = watchdog_s
        self.enable_request = False
        self.duty_request = (0, 0)
        self.last_drive = None
        self._deadline_key = None           # (last_drive, watchdog_s) that _deadline is the sum of
        self._deadline = None
        self.watchdog_tripped = True
        self.watchdog_trips = 0
        self.fault = False
        self.zeroed = False
        self.referenced = False        # a ZERO was applied since power-up
        self.stream_rate = 0.0
        self.seq = 0
        self.offsets = (0, 0)
        self.frames_accepted = 0
        self.frames_rejected = 0       # intact frames with a meaning the board refuses
        self.last_rejection = None
        self.log = []                  # (time, HostFrame) of accepted frames, if keep_log
        self.keep_log = False

    # -------------------------------------------------------------- host frames
    def receive(self, data, now: float, counts) -> list:
        """Feed received bytes; apply every complete frame at `now`. Returns the frames applied.
        Byte by byte, as the board does: a CONFIGURE switches the receiver's mode for the
        bytes after it."""
        applied = []
        for byte in bytes(data):
            for frame in self.parser.feed(bytes((byte,))):
                if self.apply(frame, now, counts):
                    applied.append(frame)
        return applied

    def apply(self, f: HostFrame, now: float, counts) -> bool:
        problem = host_frame_problem(f)
        if problem is not None:
            self.frames_rejected += 1
            self.last_rejection = problem
            return False
        self.frames_accepted += 1
        if self.keep_log:
            self.log.append((now, f))
        if f.command == CMD_DRIVE:
            self.last_drive = now
            self.watchdog_tripped = False
            self.zeroed = False
            self.enable_request = f.enable and self.referenced
            if not f.enable:
                self.fault = False          # DRIVE without ENABLE acknowledges a fault
            self.duty_request = f.signed_args()
        elif f.command == CMD_ZERO:
            self.offsets = (counts[0], counts[1])
            self.zeroed = True
            self.referenced = True
        elif f.command == CMD_CONFIGURE:
            self.compact = bool(f.flags & CONFIGURE_COMPACT)
            self.parser.set_compact(self.compact, f.seq + 1)
            # compact frames are half as long: twice the 10-byte frames' limit
            limit = self.max_stream_rate * (BOARD_FRAME_BYTES // COMPACT_FRAME_BYTES) if self.compact \
                else self.max_stream_rate
            self.stream_rate = min(float(f.arg0), limit)
            self.watchdog_s = Fraction(f.arg1, 1000)
        return True

    # -------------------------------------------------------------- timing
    def watchdog_deadline(self) -> float | None:
        if self.watchdog_tripped or self.last_drive is None:
            return None
        # the sum once per DRIVE (or watchdog time): a float time plus the Fraction is a
        # Fraction operation, and the emulator's event loop asks several times a period
        key = (self.last_drive, self.watchdog_s)
        if self._deadline_key is None or key[0] is not self._deadline_key[0] or key[1] is not self._deadline_key[1]:
            self._deadline_key = key
            self._deadline = self.last_drive + self.watchdog_s
        return self._deadline

    def check_watchdog(self, now: float) -> bool:
        """Trip the watchdog if its deadline has passed; True when it trips now."""
        d = self.watchdog_deadline()
        if d is not None and now >= d:
            self.watchdog_tripped = True
            self.watchdog_trips += 1
            return True
        return False

    def inject_fault(self):
        """An H-bridge fault (over-current, over-temperature): latched until acknowledged."""
        self.fault = True

    # -------------------------------------------------------------- outputs
    @property
    def bridge_enabled(self) -> bool:
        """Switches driven (duty applied, duty 0 brakes); False: all off, the motor coasts."""
        return self.enable_request and not self.fault

    def applied_duties(self) -> tuple:
        if not self.bridge_enabled or self.watchdog_tripped:
            return (0, 0)
        return self.duty_request

    def flags(self) -> int:
        f = 0
        if self.bridge_enabled:
            f |= FLAG_ENABLED
        if self.watchdog_tripped:
            f |= FLAG_WATCHDOG
        if self.fault:
            f |= FLAG_FAULT
        if self.zeroed:
            f |= FLAG_ZEROED
        return f

    def registers(self, counts) -> tuple:
        """The 16-bit counter registers for the true edge counts."""
        return ((counts[0] - self.offsets[0]) & 0xFFFF, (counts[1] - self.offsets[1]) & 0xFFFF)

    def board_frame(self, counts) -> bytes:
        """The next frame to stream, latching counters, applied duty and flags now."""
        r1, r2 = self.registers(counts)
        if self.compact:
            frame = encode_compact_board(self.seq, r1, r2, self.flags())
        else:
            frame = encode_board(self.seq, r1, r2, self.applied_duties()[0], self.flags())
        self.seq = (self.seq + 1) & 0xFF
        return frame
