"""The C firmware core (firmware/core, the code that is flashed) behind BoardFirmware's interface.

`CBoardFirmware` loads the host build of the core, `firmware/build/libboardcore.so`
(`make -C firmware lib`; or the path in $UNDERACT_FIRMWARE_LIB) with ctypes and offers the
methods and attributes of `firmware.BoardFirmware` that the emulator uses, so
`board_emulator --firmware c` runs the board path over the real core.  Bytes go through
the C receiver (resynchronisation, CRC), frames through the C state machine.

Time: the core counts uint32 ticks (`ticks_per_second`, 1 MHz here); the emulator's float
seconds are converted relative to the first time seen.  `state()` reads the whole C state
(the layout is mirrored below and checked against the library's sizeof at load).
"""
from __future__ import annotations

import ctypes
import os
import subprocess
from pathlib import Path

from .protocol import HostFrame

LIBRARY_ENV = "UNDERACT_FIRMWARE_LIB"
DEFAULT_TICKS_PER_SECOND = 1_000_000
MAX_UINT16 = 0xFFFF

REJECTION_NAMES = {0: None, 1: "drive flags", 2: "drive duty", 3: "flags", 4: "zero arguments",
                   5: "watchdog zero", 6: "unknown command", 7: "configure flags"}


class FirmwareLibraryError(RuntimeError):
    """The compiled core cannot be found, built or loaded; the text says which and how to fix it."""


def firmware_dir() -> Path:
    """firmware/ of the source tree (the package is symlink-installed, so resolve() finds src/)."""
    return Path(__file__).resolve().parents[3] / "firmware"


def library_path() -> Path:
    env = os.environ.get(LIBRARY_ENV)
    return Path(env) if env else firmware_dir() / "build" / "libboardcore.so"


def build_library() -> Path:
    """Run `make -C firmware lib` (idempotent) and return the library's path."""
    fdir = firmware_dir()
    if not (fdir / "Makefile").is_file():
        raise FirmwareLibraryError(f"no firmware sources at {fdir}; set {LIBRARY_ENV} to a built libboardcore.so")
    try:
        r = subprocess.run(["make", "-s", "-C", str(fdir), "lib"], capture_output=True, text=True)
    except OSError as exc:
        raise FirmwareLibraryError(f"cannot run make to build the firmware core: {exc}") from None
    if r.returncode != 0:
        last = (r.stderr.strip().splitlines() or ["(no output)"])[-1]
        raise FirmwareLibraryError(f"building the firmware core failed (make -C {fdir} lib): {last}")
    return fdir / "build" / "libboardcore.so"


class HostFrameC(ctypes.Structure):
    _fields_ = [("seq", ctypes.c_uint8), ("command", ctypes.c_uint8), ("flags", ctypes.c_uint8),
                ("arg0", ctypes.c_uint16), ("arg1", ctypes.c_uint16)]


class HostRxC(ctypes.Structure):
    _fields_ = [("buf", ctypes.c_uint8 * 9), ("len", ctypes.c_uint8), ("frames", ctypes.c_uint32),
                ("crc_errors", ctypes.c_uint32), ("garbage_bytes", ctypes.c_uint32)]


class CompactRxC(ctypes.Structure):
    _fields_ = [("buf", ctypes.c_uint8 * 10), ("len", ctypes.c_uint8), ("locked", ctypes.c_uint8),
                ("last_seq", ctypes.c_uint8), ("anchored", ctypes.c_uint8), ("anchor_seq", ctypes.c_uint8),
                ("frames", ctypes.c_uint32), ("crc_errors", ctypes.c_uint32),
                ("garbage_bytes", ctypes.c_uint32)]


class BoardC(ctypes.Structure):
    """Mirror of board_t in firmware/core/board.h (same order, same types)."""
    _fields_ = [("rx", HostRxC), ("ticks_per_second", ctypes.c_uint32), ("max_stream_rate", ctypes.c_uint16),
                ("enable_request", ctypes.c_uint8), ("referenced", ctypes.c_uint8), ("zeroed", ctypes.c_uint8),
                ("fault", ctypes.c_uint8), ("watchdog_tripped", ctypes.c_uint8), ("drive_seen", ctypes.c_uint8),
                ("duty_request", ctypes.c_int16 * 2), ("last_drive", ctypes.c_uint32),
                ("watchdog_ms", ctypes.c_uint16), ("watchdog_floor", ctypes.c_uint32),
                ("watchdog_rem", ctypes.c_uint16), ("offset", ctypes.c_uint16 * 2), ("seq", ctypes.c_uint8),
                ("stream_rate", ctypes.c_uint16), ("sample_base", ctypes.c_uint32), ("sample_rem", ctypes.c_uint32),
                ("step_floor", ctypes.c_uint32), ("step_rem", ctypes.c_uint32),
                ("frames_accepted", ctypes.c_uint32), ("frames_rejected", ctypes.c_uint32),
                ("watchdog_trips", ctypes.c_uint32), ("last_rejection", ctypes.c_uint8),
                ("crx", CompactRxC), ("compact", ctypes.c_uint8), ("compact_seen", ctypes.c_uint8),
                ("rx_position", ctypes.c_uint32), ("last_compact_end", ctypes.c_uint32),
                ("overlapped", ctypes.c_uint32)]


_LIB = None


def load_library(path: Path | None = None, build: bool = True):
    """The core as a ctypes library (built first if it is missing and `build`)."""
    global _LIB
    if _LIB is not None and path is None:
        return _LIB
    p = Path(path) if path is not None else library_path()
    if not p.is_file():
        if build and path is None and not os.environ.get(LIBRARY_ENV):
            p = build_library()
        else:
            raise FirmwareLibraryError(f"firmware core library {p} does not exist; build it with make -C firmware lib")
    try:
        lib = ctypes.CDLL(str(p))
    except OSError as exc:
        raise FirmwareLibraryError(f"cannot load the firmware core {p}: {exc}") from None
    u8, u16, u32, i16 = ctypes.c_uint8, ctypes.c_uint16, ctypes.c_uint32, ctypes.c_int16
    pb, pf, pbytes = ctypes.POINTER(BoardC), ctypes.POINTER(HostFrameC), ctypes.POINTER(ctypes.c_uint8)
    sigs = {
        "crc16": (u16, [pbytes, u8]),
        "host_rx_init": (None, [ctypes.POINTER(HostRxC)]),
        "host_rx_reset": (None, [ctypes.POINTER(HostRxC)]),
        "host_rx_push": (u8, [ctypes.POINTER(HostRxC), u8, pf]),
        "board_init": (None, [pb, u32, u16]),
        "board_frame_problem": (u8, [pf]),
        "board_apply": (u8, [pb, pf, u32, u16, u16]),
        "board_latch": (u8, [pb, u16, u16, pbytes]),
        "board_receive": (u8, [pb, u8, pf]),
        "board_poll": (u8, [pb, u32, u16, u16, pbytes]),
        "board_check_watchdog": (u8, [pb, u32]),
        "board_watchdog_remaining": (u32, [pb, u32]),
        "board_fault": (None, [pb]),
        "board_bridge_enabled": (u8, [pb]),
        "board_applied_duty": (i16, [pb, u8]),
        "board_flags": (u8, [pb]),
        "board_register": (u16, [pb, u8, u16]),
        "board_sample_remaining": (u32, [pb, u32]),
        "board_sizeof": (u32, []),
        "uart_brg": (u16, [u32, u32]),
        "uart_actual_baud": (u32, [u32, u16]),
        "uart_error_ppm": (ctypes.c_int32, [u32, u32]),
        "max_stream_rate": (u16, [u32, u32]),
        "pwm_compare": (u16, [i16]),
    }
    for name, (res, args) in sigs.items():
        fn = getattr(lib, name)
        fn.restype = res
        fn.argtypes = args
    if lib.board_sizeof() != ctypes.sizeof(BoardC):
        raise FirmwareLibraryError(f"{p}: board_t is {lib.board_sizeof()} bytes, the binding expects "
                                   f"{ctypes.sizeof(BoardC)}: firmware_c.BoardC is out of date with board.h")
    if path is None:
        _LIB = lib
    return lib


def crc16(data: bytes) -> int:
    lib = load_library()
    buf = (ctypes.c_uint8 * max(1, len(data))).from_buffer_copy(data or b"\0")
    return lib.crc16(buf, len(data))


def _frame_c(f: HostFrame) -> HostFrameC:
    return HostFrameC(f.seq, f.command, f.flags, f.arg0, f.arg1)


class CHostParser:
    """protocol.FrameParser's interface over the core's receiver (host_rx_push, byte by byte)."""

    def __init__(self, lib, board: BoardC):
        self._lib = lib
        self._board = board
        self._b = ctypes.pointer(board)
        self._frames = (HostFrameC * 2)()

    @property
    def frames(self) -> int:
        return self._board.rx.frames

    @property
    def crc_errors(self) -> int:
        return self._board.rx.crc_errors

    @property
    def garbage_bytes(self) -> int:
        return self._board.rx.garbage_bytes

    @property
    def compact_hunting(self) -> bool:
        """Compact mode, and the compact receiver neither locked nor anchored."""
        b = self._board
        return bool(b.compact) and not b.crx.locked and not b.crx.anchored

    @property
    def buffered(self) -> bytes:
        rx = self._board.rx
        return bytes(rx.buf[:rx.len])

    def reset(self):
        self._lib.host_rx_reset(ctypes.pointer(self._board.rx))

    def feed_with_ends(self, data) -> list:
        """Frames (9-byte and compact) completed by `data`, through board_receive."""
        out = []
        receive, b, frs = self._lib.board_receive, self._b, self._frames
        for i, byte in enumerate(bytes(data)):
            for k in range(receive(b, byte, frs)):
                fr = frs[k]
                out.append((HostFrame(fr.seq, fr.command, fr.flags, fr.arg0, fr.arg1), i))
        return out

    def feed(self, data) -> list:
        return [f for f, _ in self.feed_with_ends(data)]


class CBoardFirmware:
    """firmware.BoardFirmware's interface, run by the C core (float seconds in, ticks inside)."""

    def __init__(self, watchdog_s=None, max_stream_rate: float = float("inf"),
                 ticks_per_second: int = DEFAULT_TICKS_PER_SECOND, library=None):
        self._lib = library or load_library()
        self.ticks_per_second = int(ticks_per_second)
        rate = MAX_UINT16 if max_stream_rate == float("inf") else int(min(max_stream_rate, MAX_UINT16))
        self._board = BoardC()
        self._b = ctypes.pointer(self._board)
        self._lib.board_init(self._b, self.ticks_per_second, rate)
        if watchdog_s is not None and round(float(watchdog_s) * 1000) != self._board.watchdog_ms:
            raise ValueError("the C core powers up with the protocol's watchdog time (100 ms) only")
        self.parser = CHostParser(self._lib, self._board)
        self._origin = None
        self._latest = 0.0
        self._out = (ctypes.c_uint8 * 10)()
        self.last_rejection = None
        self.keep_log = False
        self.log = []

    # -------------------------------------------------------------- time
    def _ticks(self, now: float) -> int:
        if self._origin is None:
            self._origin = now
        self._latest = max(self._latest, now)
        return round((now - self._origin) * self.ticks_per_second) & 0xFFFFFFFF

    # -------------------------------------------------------------- host frames
    def receive(self, data, now: float, counts) -> list:
        return [f for f in self.parser.feed(data) if self.apply(f, now, counts)]

    def apply(self, f: HostFrame, now: float, counts) -> bool:
        ok = bool(self._lib.board_apply(self._b, _frame_c(f), self._ticks(now),
                                        counts[0] & 0xFFFF, counts[1] & 0xFFFF))
        if not ok:
            self.last_rejection = REJECTION_NAMES.get(self._board.last_rejection)
        elif self.keep_log:
            self.log.append((now, f))
        return ok

    # -------------------------------------------------------------- timing
    def watchdog_deadline(self):
        if self._origin is None:
            return None
        now = self._latest
        remaining = self._lib.board_watchdog_remaining(self._b, self._ticks(now))
        if remaining == 0xFFFFFFFF:
            return None
        return now + remaining / self.ticks_per_second

    def check_watchdog(self, now: float) -> bool:
        return bool(self._lib.board_check_watchdog(self._b, self._ticks(now)))

    def inject_fault(self):
        self._lib.board_fault(self._b)

    # -------------------------------------------------------------- outputs
    @property
    def bridge_enabled(self) -> bool:
        return bool(self._lib.board_bridge_enabled(self._b))

    def applied_duties(self) -> tuple:
        return (self._lib.board_applied_duty(self._b, 0), self._lib.board_applied_duty(self._b, 1))

    def flags(self) -> int:
        return self._lib.board_flags(self._b)

    def registers(self, counts) -> tuple:
        return (self._lib.board_register(self._b, 0, counts[0] & 0xFFFF),
                self._lib.board_register(self._b, 1, counts[1] & 0xFFFF))

    def board_frame(self, counts) -> bytes:
        n = self._lib.board_latch(self._b, counts[0] & 0xFFFF, counts[1] & 0xFFFF, self._out)
        return bytes(self._out[:n])

    # -------------------------------------------------------------- state, as BoardFirmware names it
    @property
    def stream_rate(self) -> float:
        return float(self._board.stream_rate)

    @property
    def compact(self) -> bool:
        return bool(self._board.compact)

    @property
    def watchdog_s(self) -> float:
        return self._board.watchdog_ms / 1000.0

    @property
    def watchdog_tripped(self) -> bool:
        return bool(self._board.watchdog_tripped)

    @property
    def fault(self) -> bool:
        return bool(self._board.fault)

    @property
    def zeroed(self) -> bool:
        return bool(self._board.zeroed)

    @property
    def referenced(self) -> bool:
        return bool(self._board.referenced)

    @property
    def enable_request(self) -> bool:
        return bool(self._board.enable_request)

    @property
    def duty_request(self) -> tuple:
        return tuple(self._board.duty_request)

    @property
    def seq(self) -> int:
        return self._board.seq

    @property
    def frames_accepted(self) -> int:
        return self._board.frames_accepted

    @property
    def frames_rejected(self) -> int:
        return self._board.frames_rejected

    @property
    def watchdog_trips(self) -> int:
        return self._board.watchdog_trips


def firmware_factory(kind: str):
    """The BoardFirmware class for `board_emulator --firmware python|c`."""
    if kind == "python":
        from .firmware import BoardFirmware
        return BoardFirmware
    if kind == "c":
        load_library()          # fail now, with one line, rather than at the first frame
        return CBoardFirmware
    raise ValueError(f"firmware must be 'python' or 'c', got {kind!r}")


__all__ = ["CBoardFirmware", "CHostParser", "FirmwareLibraryError", "build_library", "crc16", "firmware_factory",
           "library_path", "load_library"]
