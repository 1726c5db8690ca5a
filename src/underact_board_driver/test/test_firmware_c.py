"""Differential tests: the C firmware core (firmware/core) against the Python reference.

The reference is firmware.BoardFirmware plus the emulator's streaming schedule (sample k
of a stream started at t0 by a CONFIGURE that changed the rate is due at t0 + k / rate; a
sample due at the same instant as the watchdog deadline is latched first), run in exact
time (Fractions of a second).  The core runs in uint32 ticks from an arbitrary origin (so
the tick counter wraps in some runs).  Both get the same byte streams, clocks, encoder
counts, faults and resets; after every step the bytes they sent and their whole states
must be identical.  hypothesis generates the streams: valid and invalid frames, flipped
bits, lost and inserted bytes, garbage rich in SYNC bytes, and clocks that land exactly
on, just before and just after the watchdog deadline and the next sample time.
"""
from __future__ import annotations

import ctypes
import math
from fractions import Fraction

import pytest

pytestmark = pytest.mark.slow

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings, strategies as st  # noqa: E402

from underact_board_driver import protocol as p  # noqa: E402
from underact_board_driver.firmware import BoardFirmware  # noqa: E402
from underact_board_driver import compact as cp  # noqa: E402
from underact_board_driver import firmware_c  # noqa: E402

WRAP = 1 << 32
@pytest.fixture(scope="module")
def lib():
    firmware_c.build_library()
    return firmware_c.load_library()


def rejection_code(text):
    """host_frame_problem's text -> the core's enum board_rejection."""
    if text is None:
        return 0
    for needle, code in (("CONFIGURE with unknown flag", 7), ("DRIVE with unknown flag", 1), ("DRIVE duty out of range", 2), ("with non-zero flags", 3),
                         ("ZERO with non-zero arguments", 4), ("watchdog time 0", 5), ("unknown command", 6)):
        if needle in text:
            return code
    raise AssertionError(f"unmapped rejection {text!r}")


# ----------------------------------------------------------------------------- the two boards

class ReferenceBoard:
    """BoardFirmware and the emulator's schedule, exact time in seconds (Fraction)."""

    def __init__(self, tps: int, max_rate: int):
        self.fw = BoardFirmware(max_stream_rate=max_rate)
        self.tps = tps
        self.rate = 0
        self.start = None
        self.k = 0
        self.sent = []

    def seconds(self, ticks: int) -> Fraction:
        return Fraction(ticks, self.tps)

    def next_sample(self):
        return None if self.rate == 0 else self.start + Fraction(self.k, self.rate)

    def poll(self, ticks: int, counts) -> list:
        now = self.seconds(ticks)
        out = []
        while True:
            ts, wd = self.next_sample(), self.fw.watchdog_deadline()
            if ts is not None and ts <= now and (wd is None or ts <= wd):
                out.append(self.fw.board_frame(counts))
                self.sent.append(out[-1])
                self.k += 1
            elif wd is not None and wd <= now:
                assert self.fw.check_watchdog(wd)
            else:
                return out

    def receive(self, data: bytes, ticks: int, counts):
        """Byte by byte, each frame applied at once, as the board does (a CONFIGURE sets the
        receiver's mode for the bytes after it)."""
        t = self.seconds(ticks)
        for b in data:
            for frame in self.fw.parser.feed(bytes((b,))):
                if self.fw.apply(frame, t, counts) and frame.command == p.CMD_CONFIGURE:
                    rate = int(self.fw.stream_rate)
                    if rate != self.rate:
                        self.rate, self.start, self.k = rate, t, 0

    def state(self, counts) -> dict:
        fw = self.fw
        return dict(
            flags=fw.flags(), applied=fw.applied_duties(), enabled=fw.bridge_enabled,
            tripped=fw.watchdog_tripped, fault=fw.fault, zeroed=fw.zeroed, referenced=fw.referenced,
            enable_request=fw.enable_request, duty_request=tuple(fw.duty_request), seq=fw.seq,
            offsets=(fw.offsets[0] & 0xFFFF, fw.offsets[1] & 0xFFFF), registers=fw.registers(counts),
            stream_rate=int(fw.stream_rate), watchdog_ms=int(fw.watchdog_s * 1000),
            accepted=fw.frames_accepted, rejected=fw.frames_rejected, trips=fw.watchdog_trips,
            last_rejection=rejection_code(fw.last_rejection), rx_frames=fw.parser.frames,
            crc_errors=fw.parser.crc_errors, garbage=fw.parser.garbage_bytes, buffered=bytes(fw.parser.buffer),
            compact=fw.compact, overlapped=fw.parser.overlapped, c_frames=fw.parser.compact.frames,
            c_crc_errors=fw.parser.compact.crc_errors, c_garbage=fw.parser.compact.garbage_bytes,
            c_buffered=bytes(fw.parser.compact.buffer), c_locked=fw.parser.compact.locked,
            c_last_seq=fw.parser.compact.last_seq if fw.parser.compact.locked else None,
            c_anchor=fw.parser.compact.anchor_seq)

    def deadline_ticks(self):
        d = self.fw.watchdog_deadline()
        return None if d is None else d * self.tps

    def sample_ticks(self):
        s = self.next_sample()
        return None if s is None else s * self.tps


class CoreBoard:
    """The C core, driven as a HAL drives it: bytes one by one, polls until nothing is due."""

    def __init__(self, lib, tps: int, max_rate: int):
        self.lib = lib
        self.board = firmware_c.BoardC()
        self.b = ctypes.pointer(self.board)
        lib.board_init(self.b, tps, max_rate)
        self.frames = (firmware_c.HostFrameC * 2)()
        self.out = (ctypes.c_uint8 * 10)()

    def poll(self, ticks: int, counts) -> list:
        frames = []
        while True:
            n = self.lib.board_poll(self.b, ticks % WRAP, counts[0] & 0xFFFF, counts[1] & 0xFFFF, self.out)
            if not n:
                return frames
            frames.append(bytes(self.out[:n]))
            assert len(frames) < 100000

    def receive(self, data: bytes, ticks: int, counts):
        for byte in data:
            for k in range(self.lib.board_receive(self.b, byte, self.frames)):
                self.lib.board_apply(self.b, ctypes.byref(self.frames[k]), ticks % WRAP, counts[0] & 0xFFFF,
                                     counts[1] & 0xFFFF)

    def state(self, counts) -> dict:
        lib, b, s = self.lib, self.b, self.board
        c1, c2 = counts[0] & 0xFFFF, counts[1] & 0xFFFF
        return dict(
            flags=lib.board_flags(b), applied=(lib.board_applied_duty(b, 0), lib.board_applied_duty(b, 1)),
            enabled=bool(lib.board_bridge_enabled(b)), tripped=bool(s.watchdog_tripped), fault=bool(s.fault),
            zeroed=bool(s.zeroed), referenced=bool(s.referenced), enable_request=bool(s.enable_request),
            duty_request=tuple(s.duty_request), seq=s.seq, offsets=tuple(s.offset),
            registers=(lib.board_register(b, 0, c1), lib.board_register(b, 1, c2)),
            stream_rate=s.stream_rate, watchdog_ms=s.watchdog_ms, accepted=s.frames_accepted,
            rejected=s.frames_rejected, trips=s.watchdog_trips, last_rejection=s.last_rejection,
            rx_frames=s.rx.frames, crc_errors=s.rx.crc_errors, garbage=s.rx.garbage_bytes,
            buffered=bytes(s.rx.buf[:s.rx.len]), compact=bool(s.compact), overlapped=s.overlapped,
            c_frames=s.crx.frames, c_crc_errors=s.crx.crc_errors, c_garbage=s.crx.garbage_bytes,
            c_buffered=bytes(s.crx.buf[:s.crx.len]), c_locked=bool(s.crx.locked),
            c_last_seq=s.crx.last_seq if s.crx.locked else None,
            c_anchor=s.crx.anchor_seq if s.crx.anchored else None)

    def deadline_ticks(self, ticks: int):
        """Exact deadline (ticks, Fraction) mod 2^32, or None when not armed."""
        s = self.board
        if not s.drive_seen or s.watchdog_tripped:
            return None
        return Fraction(s.last_drive + s.watchdog_floor) + Fraction(s.watchdog_rem, 1000)

    def sample_ticks(self):
        s = self.board
        if s.stream_rate == 0:
            return None
        return Fraction(s.sample_base) + Fraction(s.sample_rem, s.stream_rate)


def same_mod_wrap(a, b) -> bool:
    if a is None or b is None:
        return a is None and b is None
    d = a - b
    return d.denominator == 1 and d.numerator % WRAP == 0


# ----------------------------------------------------------------------------- streams

duty = st.one_of(st.integers(-2047, 2047), st.sampled_from([-2048, 2048, -32768, 32767, 0, 2047, -2047]))
seq = st.integers(0, 255)
drive = st.builds(lambda s, d1, d2, en: p.encode_host(s, p.CMD_DRIVE, int(en), d1 & 0xFFFF, d2 & 0xFFFF),
                  seq, duty, duty, st.booleans())
zero = st.builds(p.encode_zero, seq)
configure = st.builds(lambda s, fl, r, w: p.encode_host(s, p.CMD_CONFIGURE, fl, r, w), seq,
                      st.sampled_from([0, 0, 0, p.CONFIGURE_COMPACT, p.CONFIGURE_COMPACT, 2, 3, 15]),
                      st.one_of(st.sampled_from([0, 1, 3, 50, 100, 500, 1000, 1152, 2048, 2304]),
                                st.integers(0, 65535)),
                      st.one_of(st.integers(1, 300), st.sampled_from([0, 1, 65535]), st.integers(0, 65535)))
odd_frame = st.builds(p.encode_host, seq, st.integers(0, 15), st.integers(0, 15), st.integers(0, 0xFFFF),
                      st.integers(0, 0xFFFF))
compact_drives = st.builds(
    lambda s0, duties, en: b"".join(cp.encode_compact_drive(s0 + k, d1, d2, en) for k, (d1, d2) in enumerate(duties)),
    st.integers(0, 15), st.lists(st.tuples(st.integers(-2047, 2047), st.integers(-2047, 2047)), min_size=1,
                                 max_size=6), st.booleans())
# a 9-byte frame and compact DRIVEs that go on from its SEQ: the anchor rule (PROTOCOL.md)
anchored_drives = st.builds(
    lambda first, duties, en: first + b"".join(
        cp.encode_compact_drive(first[1] + 1 + k, d1, d2, en) for k, (d1, d2) in enumerate(duties)),
    st.one_of(drive, zero, configure),
    st.lists(st.tuples(st.integers(-2047, 2047), st.integers(-2047, 2047)), min_size=1, max_size=3), st.booleans())
good = st.one_of(drive, drive, zero, configure, odd_frame, compact_drives, compact_drives, anchored_drives)


@st.composite
def damaged(draw):
    """A frame with flipped bits, a lost byte, an inserted byte, or cut short."""
    f = bytearray(draw(good))
    how = draw(st.sampled_from(["flip", "lose", "insert", "cut"]))
    if how == "flip":
        for _ in range(draw(st.integers(1, 3))):
            i = draw(st.integers(0, len(f) - 1))
            f[i] ^= 1 << draw(st.integers(0, 7))
    elif how == "lose":
        del f[draw(st.integers(0, len(f) - 1))]
    elif how == "insert":
        f.insert(draw(st.integers(0, len(f))), draw(st.sampled_from([p.HOST_SYNC, 0x00, 0xFF])))
    else:
        f = f[:draw(st.integers(1, len(f) - 1))]
    return bytes(f)


garbage = st.one_of(st.binary(max_size=12),
                    st.lists(st.sampled_from([p.HOST_SYNC, p.BOARD_SYNC, 0x00, 0x11, 0x30]), max_size=12).map(bytes))
chunk = st.lists(st.one_of(good, good, damaged(), garbage), min_size=1, max_size=4).map(b"".join)

# Steps.  ("wait", dt): time advances dt microseconds (in whole ticks) then the board polls; ("at", "deadline"|"sample", off):
# time advances to the reference's next watchdog deadline / sample time + off ticks (if ahead, by 0.2 s at most).
step = st.one_of(
    st.tuples(st.just("bytes"), chunk),
    st.tuples(st.just("bytes_bytewise"), chunk),
    st.tuples(st.just("wait"), st.one_of(st.integers(0, 3), st.integers(0, 2000), st.integers(0, 150_000))),  # us
    st.tuples(st.just("at"), st.sampled_from(["deadline", "sample"]), st.integers(-1, 1)),
    st.tuples(st.just("move"), st.integers(-5000, 5000), st.integers(-70000, 70000)),
    st.tuples(st.just("fault")),
    st.tuples(st.just("reset")),
)
setup = st.tuples(st.sampled_from([1000, 32768, 1_000_000, 3_685_000, 7_370_000, 60_000_000]),
                  st.sampled_from([1152, 2304, 4608]),
                  st.one_of(st.integers(0, WRAP - 1), st.integers(WRAP - 200_000, WRAP - 1)),
                  st.integers(-10**6, 10**6), st.integers(-10**6, 10**6))


def run_both(lib, tps, max_rate, t0, c1, c2, steps):
    """Run the steps on both boards; check bytes and state after each.  Returns both boards."""
    # Sample rates x ticks: keep the number of frames per poll bounded in slow clocks.
    ref, core = ReferenceBoard(tps, max_rate), CoreBoard(lib, tps, max_rate)
    now, counts = t0, [c1, c2]
    for i, s in enumerate(steps):
        kind = s[0]
        sent_ref, sent_core = [], []
        if kind in ("bytes", "bytes_bytewise"):
            sent_ref += ref.poll(now, counts)
            sent_core += core.poll(now, counts)
            if kind == "bytes":
                ref.receive(s[1], now, counts)
                core.receive(s[1], now, counts)
            else:                                   # one byte per tick, polls between
                for b in s[1]:
                    ref.receive(bytes([b]), now, counts)
                    core.receive(bytes([b]), now, counts)
                    now += 1
                    sent_ref += ref.poll(now, counts)
                    sent_core += core.poll(now, counts)
        elif kind == "ticks":
            now += s[1]
        elif kind == "wait":                        # s[1] microseconds
            now += s[1] * tps // 1_000_000
        elif kind == "at":
            target = ref.deadline_ticks() if s[1] == "deadline" else ref.sample_ticks()
            if target is not None:
                t = math.floor(target) + s[2]
                if now < t <= now + tps // 5:       # at most 0.2 s ahead: bounded frames, < 2^31 ticks
                    now = t
        elif kind == "move":
            counts = [counts[0] + s[1], counts[1] + s[2]]
        elif kind == "fault":
            ref.fw.inject_fault()
            lib.board_fault(core.b)
        elif kind == "reset":
            ref, core = ReferenceBoard(tps, max_rate), CoreBoard(lib, tps, max_rate)
        sent_ref += ref.poll(now, counts)
        sent_core += core.poll(now, counts)
        where = f"step {i} {s!r} at tick {now}"
        assert sent_core == sent_ref, f"{where}: frames sent differ"
        assert core.state(counts) == ref.state(counts), f"{where}: states differ"
        assert same_mod_wrap(core.deadline_ticks(now), ref.deadline_ticks()), f"{where}: watchdog deadlines differ"
        assert same_mod_wrap(core.sample_ticks(), ref.sample_ticks()), f"{where}: next sample times differ"
        wd, smp = ref.deadline_ticks(), ref.sample_ticks()
        c_now = now % WRAP
        assert lib.board_watchdog_remaining(core.b, c_now) == (0xFFFFFFFF if wd is None else max(0, math.ceil(wd) - now))
        assert lib.board_sample_remaining(core.b, c_now) == (0xFFFFFFFF if smp is None else max(0, math.ceil(smp) - now))
    return ref, core


# ----------------------------------------------------------------------------- the tests

@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(setup=setup, steps=st.lists(step, min_size=1, max_size=40))
def test_core_and_reference_send_the_same_bytes_and_keep_the_same_state(lib, setup, steps):
    run_both(lib, *setup, steps)


def handshake(seq0=0, rate=1000, watchdog_ms=20):
    return [("bytes", p.encode_drive(seq0, 0, 0, False)), ("bytes", p.encode_configure(seq0 + 1, rate, watchdog_ms)),
            ("bytes", p.encode_zero(seq0 + 2))]


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(tps=st.sampled_from([1000, 1_000_000, 3_685_000]), t0=st.integers(0, WRAP - 1),
       rate=st.sampled_from([1, 7, 1000, 1152, 2048]), watchdog_ms=st.integers(1, 40),
       drives=st.lists(st.tuples(st.integers(-2047, 2047), st.integers(0, 60_000)), min_size=1, max_size=15),
       offsets=st.lists(st.integers(-1, 1), min_size=15, max_size=15))
def test_watchdog_expiries_at_and_around_the_deadline(lib, tps, t0, rate, watchdog_ms, drives, offsets):
    """A streaming, referenced board driven at random intervals, with steps landing exactly on,
    one tick before or one tick after the watchdog deadline and the next sample."""
    steps = handshake(rate=rate, watchdog_ms=watchdog_ms)
    for (d, dt), off in zip(drives, offsets):
        steps += [("bytes", p.encode_drive(1, d, 0, True)), ("wait", dt),
                  ("at", "deadline", off), ("at", "sample", off)]
    ref, core = run_both(lib, tps, 65535, t0, 0, 0, steps)
    assert ref.fw.frames_accepted == 3 + len(drives)


@settings(max_examples=100, deadline=None)
@given(t0=st.integers(0, WRAP - 1), n=st.integers(1, 3000), rate=st.integers(1, 2304),
       tps=st.sampled_from([32768, 1_000_000, 3_685_000, 29_480_000]))
def test_schedule_is_exact_over_many_periods(lib, t0, n, rate, tps):
    """After n periods of any rate the core has sent exactly the frames due by then (no drift).
    One poll after the whole wait: the core must be polled at least every 2^31 ticks."""
    wait_ticks = min(n * tps // rate, 2**31 - 1)
    steps = [("bytes", p.encode_configure(0, rate, 100)), ("wait", wait_ticks * 1_000_000 // tps)]
    ref, core = run_both(lib, tps, 65535, t0, 0, 0, steps)
    waited = (wait_ticks * 1_000_000 // tps) * tps // 1_000_000
    due = waited * rate // tps + 1                     # samples at 0, 1/rate, ... up to the wait
    assert ref.k == due and core.board.seq == due % 256


def sub_tick_cases(sample_first: bool):
    """(rate, watchdog ms, drive tick, k) where sample k and the watchdog deadline fall in the same
    tick of a 32768 Hz clock, the sample before (sample_first) or after the deadline."""
    tps = 32768
    for rate in range(1, 40):
        for ms in range(1, 40):
            for drive_tick in range(0, 200, 7):
                d = drive_tick + Fraction(ms * tps, 1000)
                for k in range(1, 12):
                    t = Fraction(k * tps, rate)
                    if t.denominator == 1 or d.denominator == 1 or t <= drive_tick:
                        continue
                    if math.floor(t) == math.floor(d) and ((t < d) if sample_first else (t > d)):
                        yield rate, ms, drive_tick, k


@pytest.mark.parametrize("sample_first", [True, False])
def test_a_sample_and_the_deadline_in_the_same_tick_keep_their_exact_order(lib, sample_first):
    rate, ms, drive_tick, k = next(sub_tick_cases(sample_first))
    steps = [("bytes", p.encode_configure(0, rate, ms)), ("ticks", drive_tick),
             ("bytes", p.encode_drive(1, 0, 0, False)), ("at", "deadline", 1)]
    ref, core = run_both(lib, 32768, 65535, 0, 0, 0, steps)
    # the last frame is sample k: latched before the deadline, it shows the watchdog untripped
    last = p.decode_board(ref.sent[-1])
    assert last.seq == k and last.watchdog == (not sample_first)


# ----------------------------------------------------------------------------- fixed examples

def test_crc_check_value_and_the_protocol_examples(lib):
    assert firmware_c.crc16(b"123456789") == 0x29B1
    for hexframe in ("5a 07 11 00 04 00 00 52 9d", "5a 08 10 01 f8 00 00 dd 48", "5a 09 20 00 00 00 00 a8 41",
                     "5a 0a 30 e8 03 64 00 fd 6c", "a5 2a 34 12 fe ff 9c 1f 47 09", "a5 2b 00 00 00 00 00 a0 6f 5a"):
        assert firmware_c.crc16(bytes.fromhex(hexframe)) == 0, hexframe


def test_board_frames_of_the_protocol_examples(lib):
    core = CoreBoard(lib, 1_000_000, 65535)
    core.board.seq = 43
    core.receive(p.encode_zero(9), 0, (0, 0))
    assert core.poll(0, (0, 0)) == []                       # not streaming at power-up
    out = (ctypes.c_uint8 * 10)()
    lib.board_latch(core.b, 0, 0, out)
    assert bytes(out) == bytes.fromhex("a5 2b 00 00 00 00 00 a0 6f 5a")


def test_enable_refused_until_zero_then_duty_applied_and_watchdog_trips_on_the_tick(lib):
    core = CoreBoard(lib, 1000, 65535)                       # 1 ms ticks
    core.receive(p.encode_configure(0, 0, 20), 0, (0, 0))
    core.receive(p.encode_drive(1, 1500, 0, True), 1, (0, 0))
    assert not lib.board_bridge_enabled(core.b)
    core.receive(p.encode_zero(2), 2, (0, 0))
    core.receive(p.encode_drive(3, 1500, -7, True), 3, (0, 0))
    assert (lib.board_applied_duty(core.b, 0), lib.board_applied_duty(core.b, 1)) == (1500, -7)
    core.poll(22, (0, 0))
    assert lib.board_applied_duty(core.b, 0) == 1500
    core.poll(23, (0, 0))
    assert lib.board_applied_duty(core.b, 0) == 0 and lib.board_flags(core.b) & p.FLAG_WATCHDOG
    assert lib.board_bridge_enabled(core.b)                  # braking, still enabled


def test_resynchronises_after_a_lost_byte_on_the_next_frame(lib):
    core = CoreBoard(lib, 1000, 65535)
    cut = p.encode_drive(1, 100, 0, False)[:-1]             # lost its last byte
    core.receive(cut + p.encode_zero(2), 0, (0, 0))
    assert core.board.referenced and core.board.rx.frames == 1 and core.board.rx.crc_errors >= 1


def test_the_emulator_facade_behaves_as_the_reference(lib):
    """CBoardFirmware (what board_emulator --firmware c runs) against BoardFirmware on the same calls."""
    py, c = BoardFirmware(max_stream_rate=1152), firmware_c.CBoardFirmware(max_stream_rate=1152)
    script = [(0.0, p.encode_drive(0, 0, 0, False)), (0.01, p.encode_configure(1, 2048, 20)),
              (0.02, p.encode_zero(2)), (0.03, p.encode_drive(3, 900, 5, True)), (0.031, b"\x5a\x00garbage"),
              (0.04, p.encode_host(4, p.CMD_DRIVE, 1, 2048, 0))]
    for t, data in script:
        for fw in (py, c):
            for frame, _ in fw.parser.feed_with_ends(data):
                fw.apply(frame, 100.0 + t, (10, 20))
        assert (c.flags(), c.applied_duties(), c.stream_rate, c.frames_accepted, c.frames_rejected,
                c.parser.crc_errors) == (py.flags(), py.applied_duties(), py.stream_rate, py.frames_accepted,
                                         py.frames_rejected, py.parser.crc_errors)
    assert c.stream_rate == 1152
    assert c.watchdog_deadline() == pytest.approx(py.watchdog_deadline(), abs=1e-6)
    assert not c.check_watchdog(100.0495) and c.check_watchdog(100.05) and py.check_watchdog(100.05)
    assert c.board_frame((11, 19)) == py.board_frame((11, 19))
    c.inject_fault()
    py.inject_fault()
    assert c.flags() == py.flags() and not c.bridge_enabled


def test_the_binding_refuses_a_missing_library_with_one_line(tmp_path):
    with pytest.raises(firmware_c.FirmwareLibraryError, match="does not exist"):
        firmware_c.load_library(tmp_path / "nope.so")


# ----------------------------------------------------------------------------- the HAL's arithmetic

FCY = 7_370_000 * 16 // 4          # FRC x PLL16 / 4 clocks per instruction


@pytest.mark.parametrize("baud", [9600, 57600, 115200, 230400, 460800, 921600])
def test_uart_brg_is_the_nearest_divider_and_its_error_is_exact(lib, baud):
    brg = lib.uart_brg(FCY, baud)
    error = lambda b: abs(Fraction(FCY, 16 * (b + 1)) - baud)   # noqa: E731
    assert all(error(brg) <= error(b) for b in (brg - 1, brg + 1) if b >= 0)
    exact_ppm = (Fraction(FCY, 16 * (brg + 1)) / baud - 1) * 10**6
    assert abs(lib.uart_error_ppm(FCY, baud) - exact_ppm) <= Fraction(1, 2)
    assert lib.max_stream_rate(FCY, baud) == math.floor(Fraction(FCY, 16 * (brg + 1)) / 100)


def test_the_three_line_rates_are_within_a_tenth_of_a_percent(lib):
    assert [lib.uart_brg(FCY, b) for b in (115200, 230400, 460800)] == [15, 7, 3]
    assert all(abs(lib.uart_error_ppm(FCY, b)) < 1000 for b in (115200, 230400, 460800))
    assert lib.uart_brg(FCY, 10) == 0xFFFF and lib.max_stream_rate(FCY, 10) == 0   # no divider that slow


def test_pwm_compare_spans_the_11_bit_period_symmetrically(lib):
    values = [lib.pwm_compare(d) for d in range(0, 2048)]
    assert values[0] == 0 and values[2047] == 2048 > 2047          # 2047: above PR2, always on
    assert all(b - a in (1, 2) for a, b in zip(values, values[1:]))  # monotone, no code skipped twice
    assert all(lib.pwm_compare(-d) == lib.pwm_compare(d) for d in range(0, 2048, 7))
    assert lib.pwm_compare(-32768) == lib.pwm_compare(32767) == 2048   # out of range is clipped


# ----------------------------------------------------------------------------- compact frames on the board

def compact_drive_ending_in_sync(seq):
    """A compact DRIVE whose CRC-8 byte happens to be 0x5A, the 9-byte frames' SYNC."""
    for d in range(-2047, 2048):
        f = cp.encode_compact_drive(seq, d, 0, False)
        if f[-1] == p.HOST_SYNC:
            return f
    raise AssertionError("no such duty")


def test_a_9_byte_frame_that_begins_inside_a_compact_frame_is_refused(lib):
    """The bytes after a compact DRIVE ending in 0x5A complete a valid ZERO from that 0x5A: it
    was never sent as such, and the board must not apply it (overlap rule); a ZERO sent
    after the compact frames is applied."""
    first = cp.encode_compact_drive(3, 100, 0, False)
    second = compact_drive_ending_in_sync(4)
    zero = p.encode_zero(7)
    ghost = second + zero[1:]                     # SYNC = the compact frame's last byte
    assert p.crc16(bytes([p.HOST_SYNC]) + zero[1:]) == 0
    compact_mode = p.encode_host(9, p.CMD_CONFIGURE, p.CONFIGURE_COMPACT, 0, 100)
    ref, core = run_both(lib, 1_000_000, 1152, 0, 5, 5, [("bytes", compact_mode + first + ghost)])
    assert ref.fw.parser.overlapped == 1 and core.board.overlapped == 1
    assert not ref.fw.referenced and not core.board.referenced
    ref, core = run_both(lib, 1_000_000, 1152, 0, 5, 5, [("bytes", compact_mode + first + second + zero)])
    assert ref.fw.referenced and core.board.referenced and core.board.overlapped == 0


def test_compact_drives_count_only_in_compact_mode(lib):
    """Off compact mode the compact receiver does not run (on 9-byte traffic it would find a
    false pair now and then); the same bytes after a CONFIGURE with COMPACT are DRIVEs."""
    drives = b"".join(cp.encode_compact_drive(k, 0, 0, False) for k in range(4))
    ref, core = run_both(lib, 1_000_000, 1152, 0, 0, 0, [("bytes", drives)])
    assert ref.fw.frames_accepted == core.board.frames_accepted == 0 and core.board.watchdog_tripped
    compact_mode = p.encode_host(9, p.CMD_CONFIGURE, p.CONFIGURE_COMPACT, 0, 100)
    ref, core = run_both(lib, 1_000_000, 1152, 0, 0, 0, [("bytes", compact_mode + drives)])
    assert ref.fw.frames_accepted == core.board.frames_accepted == 5 and not core.board.watchdog_tripped


def test_compact_mode_streams_5_byte_frames_at_up_to_twice_the_rate(lib):
    steps = [("bytes", p.encode_host(0, p.CMD_CONFIGURE, p.CONFIGURE_COMPACT, 2048, 100)), ("wait", 10_000)]
    ref, core = run_both(lib, 1_000_000, 1152, 0, 4097, 70000, steps)
    assert core.board.stream_rate == 2048 == int(ref.fw.stream_rate)      # 2 x 1152 = 2304 allowed
    frame = ref.sent[-1]
    assert len(frame) == 5
    f = cp.decode_compact_board(frame)
    assert (f.count1, f.count2) == (4097 & 0xFFF, 70000 & 0xFFF) and f.watchdog


@pytest.mark.parametrize("firmware", ["python", "c"])
def test_the_emulator_times_compact_frames_on_the_line_by_their_length(lib, firmware):
    """A compact board frame takes 5 byte times on the wire, so 2048 Hz fits 115200 baud."""
    from underact_board_driver.emulator.board import BoardEmulator
    from underact_board_driver.emulator.link import LinkFaults
    from underact_board_driver.emulator.trace import Trace
    from underact_board_driver.encoders import EncoderGeometry
    emu = BoardEmulator(None, 115200, 8192.0, EncoderGeometry(1072, 4), EncoderGeometry(1024, 4), LinkFaults(),
                        LinkFaults(), trace=Trace(None), firmware=firmware)
    emu.plant.t = 0.0
    emu.deliver(0.0, p.decode_host(p.encode_host(0, p.CMD_CONFIGURE, p.CONFIGURE_COMPACT, 2048, 100)))
    assert emu.stream_rate == 2048
    for k in range(2048):                       # one second of samples
        emu.sample(k / 2048)
    assert all(len(frame) == 5 for _, frame in emu.line.tx)
    assert emu.line.tx[-1][0] == pytest.approx(2047 / 2048 + 50 / 115200)   # never queued behind the line
