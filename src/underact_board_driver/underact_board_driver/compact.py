"""The compact frame set for the thesis's line: 2048 Hz over 115200 baud 8N1.

Chosen by CONFIGURE with flag COMPACT (PROTOCOL.md, "The compact frame set"): the board
side is in firmware.py and firmware/core, the driver's in session.py (frame_set: compact),
both on this codec and these receivers.  protocol.py keeps the 10- and 9-byte frames, which
the handshake and every ZERO and CONFIGURE still use.

115200 baud carries 11520 bytes/s: 5.6 bytes per sample each way at 2048 Hz.  5 bytes each
way, no sync byte: frames are found by their CRC-8 and their 4-bit sequence numbers
(CompactParser); `study compact-frame` measures detection and resynchronisation.
"""
from __future__ import annotations

from dataclasses import dataclass

from .protocol import (CMD_DRIVE, CONFIGURE_COMPACT, DUTY_FULL_SCALE, STANDARD_BAUDS, BoardFlags, HostFrame,
                       LinkBudget, LinkCapacityError, _check_int,
                       bytes_per_second, max_frame_rate)

# Chosen by CONFIGURE with flag COMPACT.
# Board -> host (after a CONFIGURE with COMPACT):
#   byte 0     SEQ (bits 4-7, +1 per frame mod 16) | status flags (bits 0-3, FLAG_*)
#   bytes 1-3  ENC1 low 12 bits | ENC2 low 12 bits << 12, little-endian 24-bit
#   byte 4     CRC-8 of bytes 0-3 (poly 0x2F, init 0xFF, not reflected, no final xor)
# Host -> board (DRIVE only; ZERO and CONFIGURE stay 9-byte frames, which a board always accepts):
#   byte 0     SEQ (bits 4-7, the low 4 bits of the host SEQ) | 0b101 (bits 1-3) | ENABLE (bit 0)
#   bytes 1-3  duty 1 (12-bit two's complement, -2047..2047) | duty 2 << 12, little-endian 24-bit
#   byte 4     CRC-8 of bytes 0-3 (poly 0x2F, init 0x5A)
# The board frame carries no duty: in compact mode the host takes the applied duty as that
# of its last DRIVE while ENABLED is set and WATCHDOG and FAULT are clear, else 0.

__all__ = ["CONFIGURE_COMPACT"]   # defined in protocol.py (CONFIGURE's flag), used here
COMPACT_FRAME_BYTES = 5
CRC8_POLY = 0x2F
COMPACT_BOARD_CRC_INIT = 0xFF
COMPACT_HOST_CRC_INIT = 0x5A
COMPACT_DRIVE_MARKER = 0b1010    # bits 1-3 of byte 0 (bit 0: ENABLE)
COMPACT_COUNTER_MASK = 0x0FFF


def _crc8_table():
    table = []
    for byte in range(256):
        c = byte
        for _ in range(8):
            c = ((c << 1) ^ CRC8_POLY) & 0xFF if c & 0x80 else (c << 1) & 0xFF
        table.append(c)
    return tuple(table)


_CRC8_TABLE = _crc8_table()


def crc8(data, crc: int) -> int:
    """CRC-8, poly 0x2F, not reflected, no final xor, from the given initial value."""
    table = _CRC8_TABLE
    for b in data:
        crc = table[crc ^ b]
    return crc


@dataclass(frozen=True)
class CompactBoardFrame(BoardFlags):
    seq: int             # 4 bits
    count1: int          # low 12 bits of encoder counter 1
    count2: int          # low 12 bits of encoder counter 2
    flags: int


def _pack24(a: int, b: int) -> bytes:
    v = (a & 0x0FFF) | ((b & 0x0FFF) << 12)
    return bytes((v & 0xFF, (v >> 8) & 0xFF, v >> 16))


def _unpack24(b1: int, b2: int, b3: int) -> tuple:
    v = b1 | (b2 << 8) | (b3 << 16)
    return v & 0x0FFF, v >> 12


def _signed12(v: int) -> int:
    return v - 0x1000 if v & 0x800 else v


def encode_compact_board(seq: int, count1: int, count2: int, flags: int) -> bytes:
    """seq mod 16 and the counters mod 4096 are taken as given (wrapping is the point)."""
    _check_int("flags", flags, 0, 15)
    body = bytes(((seq & 0x0F) << 4 | flags,)) + _pack24(count1, count2)
    return body + bytes((crc8(body, COMPACT_BOARD_CRC_INIT),))


def encode_compact_drive(seq: int, duty1: int, duty2: int = 0, enable: bool = True) -> bytes:
    _check_int("duty1", duty1, -DUTY_FULL_SCALE, DUTY_FULL_SCALE)
    _check_int("duty2", duty2, -DUTY_FULL_SCALE, DUTY_FULL_SCALE)
    body = bytes(((seq & 0x0F) << 4 | COMPACT_DRIVE_MARKER | (1 if enable else 0),)) + _pack24(duty1, duty2)
    return body + bytes((crc8(body, COMPACT_HOST_CRC_INIT),))


def decode_compact_board(frame) -> CompactBoardFrame | None:
    """The frame, or None if its CRC fails."""
    if crc8(frame[:4], COMPACT_BOARD_CRC_INIT) != frame[4]:
        return None
    c1, c2 = _unpack24(frame[1], frame[2], frame[3])
    return CompactBoardFrame(frame[0] >> 4, c1, c2, frame[0] & 0x0F)


def decode_compact_drive(frame) -> HostFrame | None:
    """A compact DRIVE as the HostFrame of the same meaning (arg0/arg1 as 16-bit fields, seq 4 bits),
    or None if its CRC or marker fails.  A duty of -2048 decodes as such: host_frame_problem refuses it."""
    if (frame[0] & 0x0E) != COMPACT_DRIVE_MARKER or crc8(frame[:4], COMPACT_HOST_CRC_INIT) != frame[4]:
        return None
    d1, d2 = _unpack24(frame[1], frame[2], frame[3])
    return HostFrame(frame[0] >> 4, CMD_DRIVE, frame[0] & 0x01, _signed12(d1) & 0xFFFF, _signed12(d2) & 0xFFFF)


class CompactParser:
    """Finds 5-byte compact frames in a byte stream that has no sync byte.

    Locked (after a confirmed frame): the next 5 bytes are a frame if they pass the CRC-8
    and carry the next SEQ (mod 16); if not, the window is counted (crc_errors) and the
    parser unlocks.  Hunting: slide a byte at a time until a window checks AND the 5 bytes
    after it are a frame whose SEQ is one more; both are then returned and the parser locks.
    So garbage is taken for a frame with probability about 2^-12 per window while locked
    (CRC-8 and SEQ) and 2^-20 per position while hunting, and after a lost or added byte the
    parser loses the damaged frame and returns the next one a frame late
    (`study compact-frame` measures both).
    Anchored (anchor(seq): the next byte fed begins a frame, as after a 9-byte frame): the
    window there is taken alone, and locks, if it checks and carries that SEQ; if not, hunt.
    With `alone` (a rule on the last frame returned and a candidate: the host in lockstep,
    where the board sends one frame and waits, so a pair never comes), hunting takes only
    the window that ends at the last byte fed (the board's latest frame), if the rule
    accepts it.  With hunting False, bytes are dropped unless locked or anchored (the host
    while the board still sends 10-byte frames).
    Worst case per byte: a bounded number of CRC-8 checks over a 10-byte buffer."""

    def __init__(self, decode, seq_of, plausible=None, alone=None):
        self.decode = decode
        self.seq_of = seq_of
        self.plausible = plausible or (lambda previous, frame: True)
        self.alone = alone
        self.hunting = True
        self.buffer = bytearray()
        self.locked = False
        self.anchor_seq = None    # the SEQ the window at the anchor must carry (None: no anchor)
        self.last = None
        self.last_seq = 0
        self.frames = 0
        self.crc_errors = 0       # windows that failed while locked (a damaged or lost frame)
        self.garbage_bytes = 0    # bytes skipped while hunting

    def reset(self):
        self.buffer.clear()
        self.locked = False
        self.anchor_seq = None

    def anchor(self, seq: int):
        """A frame boundary is known: the next byte fed begins a frame, taken alone if it
        checks and carries `seq` (mod 16)."""
        self.buffer.clear()
        self.locked = False
        self.anchor_seq = seq & 0x0F

    def _take(self, frame, out, i):
        """The frame at the front of the buffer is returned, and the parser locks on it."""
        out.append((frame, i))
        self.frames += 1
        self.locked = True
        self.last, self.last_seq = frame, self.seq_of(frame)
        del self.buffer[:COMPACT_FRAME_BYTES]

    def feed(self, data) -> list:
        return [f for f, _ in self.feed_with_ends(data)]

    def feed_with_ends(self, data) -> list:
        """(frame, index in `data` of the byte that completed it) for each frame returned."""
        out = []
        buf = self.buffer
        n = COMPACT_FRAME_BYTES
        data = bytes(data)
        end = len(data) - 1
        for i, byte in enumerate(data):
            buf.append(byte)
            while True:
                if not (self.locked or self.hunting) and self.anchor_seq is None:
                    buf.clear()           # dormant: not this parser's bytes (not counted)
                    break
                if len(buf) < n:
                    break
                first = self.decode(bytes(buf[:n]))
                if self.anchor_seq is not None:
                    expected, self.anchor_seq = self.anchor_seq, None
                    if first is not None and self.seq_of(first) == expected:
                        self._take(first, out, i)
                        continue
                if self.locked:
                    if first is None or self.seq_of(first) != (self.last_seq + 1) & 0x0F \
                            or not self.plausible(self.last, first):
                        self.crc_errors += 1
                        self.locked = False
                        del buf[:1]
                        self.garbage_bytes += 1
                        continue
                    self._take(first, out, i)
                    continue
                if self.alone is not None:
                    # lockstep: the board sends one frame and waits, so its latest frame is the
                    # last 5 bytes fed: only that window may be taken, by the rule
                    if first is not None and self.hunting and len(buf) == n and i == end \
                            and self.last is not None and self.alone(self.last, first):
                        self._take(first, out, i)
                        continue
                    del buf[:1]
                    self.garbage_bytes += 1
                    continue
                if first is None or not self.hunting:
                    del buf[:1]
                    self.garbage_bytes += 1
                    continue
                if len(buf) < 2 * n:
                    break
                second = self.decode(bytes(buf[n:2 * n]))
                if second is not None and self.seq_of(second) == (self.seq_of(first) + 1) & 0x0F \
                        and self.plausible(first, second):
                    out.append((first, i))
                    out.append((second, i))
                    self.frames += 2
                    del buf[:2 * n]
                    self.locked = True
                    self.last, self.last_seq = second, self.seq_of(second)
                    continue
                del buf[:1]
                self.garbage_bytes += 1
        return out


def compact_step(previous: int, current: int) -> int:
    """Signed change of a 12-bit counter between two frames (-2048..2047)."""
    return ((current - previous + 0x800) & 0x0FFF) - 0x800


def compact_board_parser(max_step: int | None = None) -> CompactParser:
    """Host side, compact mode: parses the board's 5-byte frames.  With max_step, two
    consecutive frames whose counters differ by more than max_step counts are not
    consecutive frames of the arm (a window misaligned by a lost byte has random counters):
    the later one is refused like a bad CRC."""
    if max_step is None:
        return CompactParser(decode_compact_board, lambda f: f.seq)

    def plausible(previous, frame):
        return (abs(compact_step(previous.count1, frame.count1)) <= max_step
                and abs(compact_step(previous.count2, frame.count2)) <= max_step)
    return CompactParser(decode_compact_board, lambda f: f.seq, plausible)


def compact_host_parser() -> CompactParser:
    """Board side: parses compact DRIVE frames (the 9-byte parser runs beside it)."""
    return CompactParser(decode_compact_drive, lambda f: f.seq)


def compact_link_budget(stream_rate: float, baud: int) -> LinkBudget:
    """The load of compact frames (5 bytes each way) at this baud, or LinkCapacityError."""
    if isinstance(baud, bool) or not isinstance(baud, int) or baud <= 0:
        raise LinkCapacityError(f"baud must be a positive integer, got {baud!r}")
    capacity = max_frame_rate(baud, COMPACT_FRAME_BYTES)
    if stream_rate > capacity:
        need = next((b for b in STANDARD_BAUDS if max_frame_rate(b, COMPACT_FRAME_BYTES) >= stream_rate), None)
        raise LinkCapacityError(f"{stream_rate:g} compact frames/s each way need {stream_rate * COMPACT_FRAME_BYTES:g} "
                                f"bytes/s; {baud} baud carries {bytes_per_second(baud):g}" +
                                (f" (use {need} baud or more)" if need else ""))
    return LinkBudget(baud, stream_rate, capacity, capacity)


def compact_capacity_table(bauds=(57600, 115200, 230400, 460800, 921600)) -> list:
    """(baud, bytes/s, compact frames/s max, both directions) rows, as in PROTOCOL.md."""
    return [(b, bytes_per_second(b), max_frame_rate(b, COMPACT_FRAME_BYTES)) for b in bauds]


class BoardReceiver:
    """The board's receiver: the 9-byte frames (protocol.FrameParser) and compact DRIVEs
    (CompactParser) in one byte stream.  A 9-byte frame that begins at or before the last
    byte of a compact frame already taken is refused (counted in overlapped): on compact
    data the 9-byte parser checks a CRC-16 at every 0x5A byte, and a random pass there
    would otherwise apply a ZERO or a CONFIGURE nobody sent.  The counters of the 9-byte
    parser are exposed as this object's (frames, crc_errors, garbage_bytes, buffer)."""

    def __init__(self):
        from .protocol import host_parser
        self.full = host_parser()
        self.compact = compact_host_parser()
        self.position = 0            # bytes fed so far
        self.last_compact_end = -1   # position of the last byte of the last compact frame taken
        self.overlapped = 0
        self.compact_enabled = False  # compact DRIVEs only in compact mode (set_compact)

    def set_compact(self, on: bool, next_seq: int | None = None):
        """Compact mode on (a fresh start for the compact receiver, anchored at `next_seq`: the
        CONFIGURE that turns it on ends where a compact DRIVE may begin) or off.  Off, the
        compact receiver does not run: on 9-byte traffic it would find a false pair about once
        in 7 x 10^7 bytes (computed).  The mode is the board's at the time a byte is parsed, as
        on the board."""
        if on and not self.compact_enabled:
            self.compact.reset()
            if next_seq is not None:
                self.compact.anchor(next_seq)
        self.compact_enabled = on

    @property
    def compact_hunting(self) -> bool:
        """Compact mode, and the compact receiver neither locked nor anchored."""
        return self.compact_enabled and not self.compact.locked and self.compact.anchor_seq is None

    @property
    def frames(self):
        return self.full.frames

    @property
    def crc_errors(self):
        return self.full.crc_errors

    @property
    def garbage_bytes(self):
        return self.full.garbage_bytes

    @property
    def buffer(self):
        return self.full.buffer

    def reset(self):
        self.full.reset()
        self.compact.reset()

    def feed(self, data) -> list:
        return [f for f, _ in self.feed_with_ends(data)]

    def feed_with_ends(self, data) -> list:
        """Byte by byte, as the board does: in compact mode a 9-byte frame taken anchors the
        compact receiver at the byte after it, with the next SEQ (PROTOCOL.md)."""
        out = []
        for i, byte in enumerate(bytes(data)):
            position = self.position
            self.position += 1
            one = (byte,)
            if self.compact_enabled:
                for f, _ in self.compact.feed_with_ends(one):
                    self.last_compact_end = position
                    out.append((f, i))
            for f, _ in self.full.feed_with_ends(one):
                if position - 8 > self.last_compact_end:
                    out.append((f, i))
                    if self.compact_enabled:
                        self.compact.anchor(f.seq + 1)
                else:
                    self.overlapped += 1
        return out
