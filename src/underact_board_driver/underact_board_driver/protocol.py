"""The host <-> board serial protocol: frame layouts, CRC, stream parser, link capacity.

This module and PROTOCOL.md (next to the package) are the one description of the wire
format; PROTOCOL.md explains it byte by byte for a firmware author, this code is the
host's (and the emulator's) implementation.  Nothing here touches ROS or a serial port.

Host -> board, 9 bytes:  5A SEQ CMD A0lo A0hi A1lo A1hi CRChi CRClo
Board -> host, 10 bytes: A5 SEQ E1lo E1hi E2lo E2hi DSlo DShi CRChi CRClo

CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no final xor) over every
byte before the CRC, sent high byte first, so the CRC over a whole good frame is 0.
"""
from __future__ import annotations

import math
import struct
from dataclasses import dataclass

HOST_SYNC = 0x5A
BOARD_SYNC = 0xA5
HOST_FRAME_BYTES = 9
BOARD_FRAME_BYTES = 10
BITS_PER_BYTE_8N1 = 10          # start bit + 8 data bits + stop bit

# Commands (high nibble of CMD) and the DRIVE flag (low nibble).
CMD_DRIVE = 0x1
CMD_ZERO = 0x2
CMD_CONFIGURE = 0x3
DRIVE_ENABLE = 0x1
CONFIGURE_COMPACT = 0x1     # CONFIGURE flag: the board streams compact frames (compact.py, a proposal)
COMMAND_NAMES = {CMD_DRIVE: "DRIVE", CMD_ZERO: "ZERO", CMD_CONFIGURE: "CONFIGURE"}

# Duty: signed, in units of 1/2047 of the supply voltage (12-bit two's complement on the
# board side).  Host DRIVE frames carry it as int16 but must stay in this range.
DUTY_FULL_SCALE = 2047

# Board status flags: bits 12..15 of the DS word (bits 0..11 are the applied duty).
FLAG_ENABLED = 0x1      # H-bridge 1 enabled (duty applied; duty 0 brakes)
FLAG_WATCHDOG = 0x2     # no valid DRIVE frame within the watchdog time: duty forced to 0
FLAG_FAULT = 0x4        # H-bridge fault latched: bridge off until DRIVE without ENABLE
FLAG_ZEROED = 0x8       # counters zeroed by a ZERO frame, no DRIVE frame accepted since

MAX_STREAM_RATE = 0xFFFF
MAX_WATCHDOG_MS = 0xFFFF


class ProtocolError(ValueError):
    """A value that cannot be put on the wire; the text says which and why."""


class LinkCapacityError(ValueError):
    """A stream rate that the serial link cannot carry at the given baud rate."""


# ----------------------------------------------------------------------------- CRC

def _crc16_table():
    table = []
    for byte in range(256):
        crc = byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) if crc & 0x8000 else (crc << 1)
            crc &= 0xFFFF
        table.append(crc)
    return tuple(table)


_CRC_TABLE = _crc16_table()


def crc16(data, crc: int = 0xFFFF) -> int:
    """CRC-16/CCITT-FALSE of `data` (check value of b"123456789" is 0x29B1)."""
    table = _CRC_TABLE
    for b in data:
        crc = ((crc << 8) & 0xFFFF) ^ table[(crc >> 8) ^ b]
    return crc


def _seal(body: bytes) -> bytes:
    return body + crc16(body).to_bytes(2, "big")


# ----------------------------------------------------------------------------- frames

@dataclass(frozen=True)
class HostFrame:
    """One host -> board frame, decoded.  arg0/arg1 are the raw 16-bit fields."""
    seq: int
    command: int
    flags: int
    arg0: int
    arg1: int

    @property
    def name(self) -> str:
        return COMMAND_NAMES.get(self.command, f"0x{self.command:x}")

    @property
    def enable(self) -> bool:
        return bool(self.flags & DRIVE_ENABLE)

    def signed_args(self) -> tuple:
        return (signed16(self.arg0), signed16(self.arg1))


class BoardFlags:
    """The status bits of a board frame (full or compact): `flags` holds FLAG_* bits."""
    flags: int

    @property
    def enabled(self) -> bool:
        return bool(self.flags & FLAG_ENABLED)

    @property
    def watchdog(self) -> bool:
        return bool(self.flags & FLAG_WATCHDOG)

    @property
    def fault(self) -> bool:
        return bool(self.flags & FLAG_FAULT)

    @property
    def zeroed(self) -> bool:
        return bool(self.flags & FLAG_ZEROED)


@dataclass(frozen=True)
class BoardFrame(BoardFlags):
    """One board -> host frame, decoded."""
    seq: int
    count1: int          # raw 16-bit counter of encoder input 1 (shoulder)
    count2: int          # raw 16-bit counter of encoder input 2 (elbow)
    duty: int            # duty applied to H-bridge 1, -2047..2047
    flags: int           # FLAG_* bits


def signed16(v: int) -> int:
    return v - 0x10000 if v & 0x8000 else v


def _check_int(name: str, value, low: int, high: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ProtocolError(f"{name} must be an integer, got {value!r}")
    if not low <= value <= high:
        raise ProtocolError(f"{name} must be in {low}..{high}, got {value}")
    return value


def encode_host(seq: int, command: int, flags: int = 0, arg0: int = 0, arg1: int = 0) -> bytes:
    """A host frame from raw fields (arg0/arg1 as 16-bit unsigned)."""
    _check_int("seq", seq, 0, 255)
    _check_int("command", command, 0, 15)
    _check_int("flags", flags, 0, 15)
    _check_int("arg0", arg0, 0, 0xFFFF)
    _check_int("arg1", arg1, 0, 0xFFFF)
    return _seal(struct.pack("<BBBHH", HOST_SYNC, seq, (command << 4) | flags, arg0, arg1))


def encode_drive(seq: int, duty1: int, duty2: int = 0, enable: bool = True) -> bytes:
    """DRIVE: duties per H-bridge in -2047..2047 (units of 1/2047 of the supply)."""
    _check_int("duty1", duty1, -DUTY_FULL_SCALE, DUTY_FULL_SCALE)
    _check_int("duty2", duty2, -DUTY_FULL_SCALE, DUTY_FULL_SCALE)
    return encode_host(seq, CMD_DRIVE, DRIVE_ENABLE if enable else 0, duty1 & 0xFFFF, duty2 & 0xFFFF)


def encode_zero(seq: int) -> bytes:
    """ZERO: set both encoder counters to 0."""
    return encode_host(seq, CMD_ZERO)


def encode_configure(seq: int, stream_rate_hz: int, watchdog_ms: int, compact: bool = False) -> bytes:
    """CONFIGURE: board frames per second (0 stops streaming) and the watchdog time; with
    compact, the board streams the 5-byte compact frames (compact.py)."""
    _check_int("stream rate", stream_rate_hz, 0, MAX_STREAM_RATE)
    _check_int("watchdog time", watchdog_ms, 1, MAX_WATCHDOG_MS)
    return encode_host(seq, CMD_CONFIGURE, CONFIGURE_COMPACT if compact else 0, stream_rate_hz, watchdog_ms)


def encode_board(seq: int, count1: int, count2: int, duty: int, flags: int) -> bytes:
    _check_int("seq", seq, 0, 255)
    _check_int("count1", count1, 0, 0xFFFF)
    _check_int("count2", count2, 0, 0xFFFF)
    _check_int("duty", duty, -DUTY_FULL_SCALE, DUTY_FULL_SCALE)
    _check_int("flags", flags, 0, 15)
    ds = (duty & 0x0FFF) | (flags << 12)
    return _seal(struct.pack("<BBHHH", BOARD_SYNC, seq, count1, count2, ds))


def decode_host(frame) -> HostFrame:
    """Decode a host frame whose sync and CRC have been checked."""
    _, seq, cmd, a0, a1 = struct.unpack_from("<BBBHH", frame)
    return HostFrame(seq, cmd >> 4, cmd & 0x0F, a0, a1)


def decode_board(frame) -> BoardFrame:
    """Decode a board frame whose sync and CRC have been checked."""
    _, seq, c1, c2, ds = struct.unpack_from("<BBHHH", frame)
    duty = ds & 0x0FFF
    if duty & 0x0800:
        duty -= 0x1000
    return BoardFrame(seq, c1, c2, duty, ds >> 12)


def frame_is_intact(frame) -> bool:
    """True when the CRC over the whole frame (CRC bytes included) is 0."""
    return crc16(frame) == 0


def host_frame_problem(f: HostFrame) -> str | None:
    """Why an intact host frame must still be rejected by the board, or None."""
    if f.command == CMD_DRIVE:
        if f.flags & ~DRIVE_ENABLE:
            return f"DRIVE with unknown flag bits 0x{f.flags:x}"
        d1, d2 = f.signed_args()
        if abs(d1) > DUTY_FULL_SCALE or abs(d2) > DUTY_FULL_SCALE:
            return f"DRIVE duty out of range ({d1}, {d2})"
        return None
    if f.command == CMD_CONFIGURE and f.flags & ~CONFIGURE_COMPACT:
        return f"CONFIGURE with unknown flag bits 0x{f.flags:x}"
    if f.flags and f.command != CMD_CONFIGURE:
        return f"{f.name} with non-zero flags 0x{f.flags:x}"
    if f.command == CMD_ZERO:
        return None if f.arg0 == 0 and f.arg1 == 0 else "ZERO with non-zero arguments"
    if f.command == CMD_CONFIGURE:
        return None if f.arg1 >= 1 else "CONFIGURE with watchdog time 0"
    return f"unknown command 0x{f.command:x}"


# ----------------------------------------------------------------------------- parser

class FrameParser:
    """Byte-stream state machine that finds frames of one direction and resynchronises.

    Hunt for the sync byte (bytes before it are counted as garbage), wait for a whole
    frame, check the CRC.  A good frame is consumed whole.  A bad one costs only its sync
    byte: the search restarts at the next byte, so a real frame that begins inside the
    damaged bytes (after garbage, or after a truncated frame) is still found.
    """

    def __init__(self, sync: int, length: int, decode):
        self.sync = sync
        self.length = length
        self.decode = decode
        self.buffer = bytearray()
        self.frames = 0          # good frames returned
        self.crc_errors = 0      # candidates (sync + full length) whose CRC failed
        self.garbage_bytes = 0   # bytes skipped while hunting for a sync byte

    def reset(self):
        """Forget buffered bytes (after a reconnect); counters stay."""
        self.buffer.clear()

    def feed(self, data) -> list:
        """Frames completed by `data`, in order."""
        return [f for f, _ in self.feed_with_ends(data)]

    def feed_with_ends(self, data) -> list:
        """(frame, index in `data` of the frame's last byte) for each frame completed by `data`."""
        buf = self.buffer
        carried = len(buf)
        buf.extend(data)
        out = []
        sync = self.sync
        n = self.length
        consumed = 0
        while True:
            start = buf.find(sync)
            if start < 0:
                self.garbage_bytes += len(buf)
                buf.clear()
                return out
            if start:
                self.garbage_bytes += start
                del buf[:start]
                consumed += start
            if len(buf) < n:
                return out
            candidate = bytes(buf[:n])
            if crc16(candidate) == 0:
                out.append((self.decode(candidate), consumed + n - 1 - carried))
                self.frames += 1
                del buf[:n]
                consumed += n
            else:
                self.crc_errors += 1
                del buf[:1]
                consumed += 1


def board_parser() -> FrameParser:
    """Host side: parses the board's frames."""
    return FrameParser(BOARD_SYNC, BOARD_FRAME_BYTES, decode_board)


def host_parser() -> FrameParser:
    """Board side: parses the host's frames."""
    return FrameParser(HOST_SYNC, HOST_FRAME_BYTES, decode_host)


def sequence_gap(previous: int, current: int) -> int:
    """Frames lost between two 8-bit sequence numbers (0 for consecutive frames)."""
    return (current - previous - 1) & 0xFF


# ----------------------------------------------------------------------------- link capacity

def bytes_per_second(baud: float, bits_per_byte: int = BITS_PER_BYTE_8N1) -> float:
    return baud / bits_per_byte


def max_frame_rate(baud: float, frame_bytes: int, bits_per_byte: int = BITS_PER_BYTE_8N1) -> float:
    """Frames per second one direction carries when the line is never idle."""
    return bytes_per_second(baud, bits_per_byte) / frame_bytes


def frame_time(baud: float, frame_bytes: int, bits_per_byte: int = BITS_PER_BYTE_8N1) -> float:
    """Seconds one frame occupies the line."""
    return frame_bytes * bits_per_byte / baud


@dataclass(frozen=True)
class LinkBudget:
    baud: int
    stream_rate: float
    board_max_rate: float
    host_max_rate: float

    @property
    def board_utilisation(self) -> float:
        return self.stream_rate / self.board_max_rate

    @property
    def host_utilisation(self) -> float:
        return self.stream_rate / self.host_max_rate

    def describe(self) -> str:
        return (f"{self.stream_rate:g} Hz at {self.baud} baud 8N1: board->host {self.board_utilisation:.1%} "
                f"of the line ({self.board_max_rate:.0f} frames/s max), host->board {self.host_utilisation:.1%} "
                f"({self.host_max_rate:.0f} frames/s max)")


def minimum_baud(stream_rate: float) -> float:
    """The lowest baud rate that carries `stream_rate` frames per second both ways."""
    return stream_rate * BITS_PER_BYTE_8N1 * max(BOARD_FRAME_BYTES, HOST_FRAME_BYTES)


STANDARD_BAUDS = (9600, 19200, 38400, 57600, 115200, 230400, 460800, 921600)


def link_budget(stream_rate: float, baud: int) -> LinkBudget:
    """Check that the link carries one board frame and one host frame per period.

    Raises LinkCapacityError naming the numbers and the slowest standard baud rate
    that would do.
    """
    if isinstance(baud, bool) or not isinstance(baud, int) or baud <= 0:
        raise LinkCapacityError(f"baud must be a positive integer, got {baud!r}")
    if isinstance(stream_rate, bool) or not isinstance(stream_rate, (int, float)) \
            or not math.isfinite(stream_rate) or stream_rate <= 0:
        raise LinkCapacityError(f"stream rate must be a positive number of frames per second, got {stream_rate!r}")
    board_max = max_frame_rate(baud, BOARD_FRAME_BYTES)
    host_max = max_frame_rate(baud, HOST_FRAME_BYTES)
    budget = LinkBudget(baud, float(stream_rate), board_max, host_max)
    if stream_rate > board_max or stream_rate > host_max:
        need = minimum_baud(stream_rate)
        faster = [b for b in STANDARD_BAUDS if b >= need]
        hint = f"; use {faster[0]} baud or more" if faster else ""
        raise LinkCapacityError(
            f"the link cannot carry {stream_rate:g} frames/s at {baud} baud 8N1: a {BOARD_FRAME_BYTES}-byte board "
            f"frame allows at most {board_max:.0f} frames/s (a {HOST_FRAME_BYTES}-byte host frame "
            f"{host_max:.0f}/s); {stream_rate:g} Hz needs {need:.0f} baud{hint}")
    return budget
