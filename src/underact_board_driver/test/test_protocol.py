"""The wire format: round trips, error detection, resynchronisation, link capacity."""
import itertools
import os
import random
import re

import pytest

from underact_board_driver import protocol as p

pytestmark = pytest.mark.unit


def test_crc_is_ccitt_false():
    assert p.crc16(b"123456789") == 0x29B1
    assert p.crc16(b"") == 0xFFFF


@pytest.mark.parametrize("frame", [
    p.encode_drive(0, 0, 0, False), p.encode_drive(255, 2047, -2047, True), p.encode_zero(17),
    p.encode_configure(3, 2048, 100), p.encode_board(9, 0xFFFF, 0, -2047, 0xF)],
    ids=["drive off", "drive full", "zero", "configure", "board"])
def test_crc_over_a_whole_good_frame_is_zero(frame):
    assert p.frame_is_intact(frame)
    assert p.crc16(frame[:-2]) == int.from_bytes(frame[-2:], "big")


def test_frame_lengths_and_sync_bytes():
    assert len(p.encode_drive(1, 5, -5)) == p.HOST_FRAME_BYTES == 9
    assert len(p.encode_board(1, 2, 3, 4, 5)) == p.BOARD_FRAME_BYTES == 10
    assert p.encode_zero(0)[0] == p.HOST_SYNC and p.encode_board(0, 0, 0, 0, 0)[0] == p.BOARD_SYNC


def test_host_frames_round_trip():
    rng = random.Random(1)
    for _ in range(2000):
        seq = rng.randrange(256)
        d1 = rng.randint(-2047, 2047)
        d2 = rng.randint(-2047, 2047)
        enable = rng.random() < 0.5
        f = p.decode_host(p.encode_drive(seq, d1, d2, enable))
        assert (f.seq, f.command, f.enable, f.signed_args()) == (seq, p.CMD_DRIVE, enable, (d1, d2))
        assert p.host_frame_problem(f) is None
    f = p.decode_host(p.encode_configure(200, 65535, 1))
    assert (f.seq, f.command, f.arg0, f.arg1) == (200, p.CMD_CONFIGURE, 65535, 1)
    f = p.decode_host(p.encode_zero(5))
    assert (f.seq, f.command, f.arg0, f.arg1, f.flags) == (5, p.CMD_ZERO, 0, 0, 0)


def test_board_frames_round_trip():
    rng = random.Random(2)
    cases = [(0, 0, 0, 0, 0), (255, 0xFFFF, 0xFFFF, 2047, 15), (1, 0x8000, 0x7FFF, -2047, 0), (2, 1, 2, -1, 9)]
    cases += [(rng.randrange(256), rng.randrange(65536), rng.randrange(65536), rng.randint(-2047, 2047),
               rng.randrange(16)) for _ in range(2000)]
    for seq, c1, c2, duty, flags in cases:
        f = p.decode_board(p.encode_board(seq, c1, c2, duty, flags))
        assert (f.seq, f.count1, f.count2, f.duty, f.flags) == (seq, c1, c2, duty, flags)
    f = p.decode_board(p.encode_board(0, 0, 0, 0, p.FLAG_ENABLED | p.FLAG_FAULT))
    assert f.enabled and f.fault and not f.watchdog and not f.zeroed


@pytest.mark.parametrize("call", [
    lambda: p.encode_drive(0, 2048, 0), lambda: p.encode_drive(0, 0, -2048), lambda: p.encode_drive(256, 0, 0),
    lambda: p.encode_drive(0, 1.5, 0), lambda: p.encode_drive(0, float("nan"), 0),
    lambda: p.encode_configure(0, 70000, 100), lambda: p.encode_configure(0, 1000, 0),
    lambda: p.encode_board(0, 65536, 0, 0, 0), lambda: p.encode_board(0, 0, 0, 3000, 0)])
def test_values_that_do_not_fit_are_refused(call):
    with pytest.raises(p.ProtocolError):
        call()


def test_board_rejects_intact_frames_with_bad_meaning():
    bad = [p.encode_host(0, p.CMD_DRIVE, 0x2, 0, 0), p.encode_host(0, p.CMD_DRIVE, 1, 2048, 0),
           p.encode_host(0, p.CMD_DRIVE, 1, 0, (-3000) & 0xFFFF), p.encode_host(0, p.CMD_ZERO, 0, 1, 0),
           p.encode_host(0, p.CMD_CONFIGURE, 0, 1000, 0), p.encode_host(0, 0x7, 0, 0, 0),
           p.encode_host(0, p.CMD_ZERO, 1, 0, 0)]
    for frame in bad:
        assert p.frame_is_intact(frame)
        assert p.host_frame_problem(p.decode_host(frame)) is not None


def _flip(frame: bytes, bits) -> bytes:
    b = bytearray(frame)
    for bit in bits:
        b[bit // 8] ^= 1 << (bit % 8)
    return bytes(b)


def test_every_single_bit_error_is_detected_in_many_frames():
    rng = random.Random(3)
    frames = [p.encode_board(rng.randrange(256), rng.randrange(65536), rng.randrange(65536),
                             rng.randint(-2047, 2047), rng.randrange(16)) for _ in range(200)]
    frames += [p.encode_drive(rng.randrange(256), rng.randint(-2047, 2047), rng.randint(-2047, 2047),
                              rng.random() < 0.5) for _ in range(200)]
    for frame in frames:
        for bit in range(8 * len(frame)):
            assert not p.frame_is_intact(_flip(frame, [bit]))


@pytest.mark.parametrize("frame", [p.encode_board(77, 0x1234, 0xFEDC, -1000, p.FLAG_ENABLED),
                                   p.encode_drive(200, 1500, -3, True)], ids=["board frame", "host frame"])
def test_every_double_and_triple_bit_error_is_detected(frame):
    n = 8 * len(frame)
    for k in (2, 3):
        for bits in itertools.combinations(range(n), k):
            assert not p.frame_is_intact(_flip(frame, bits)), bits


def _board_frames(n, rng):
    return [p.encode_board(i & 0xFF, rng.randrange(65536), rng.randrange(65536), rng.randint(-2047, 2047),
                           rng.randrange(16)) for i in range(n)]


def _feed_in_chunks(parser, data, rng):
    out = []
    i = 0
    while i < len(data):
        k = rng.randint(1, 25)
        out += parser.feed(data[i:i + k])
        i += k
    return out


def test_random_garbage_between_frames_loses_no_frame():
    rng = random.Random(4)
    frames = _board_frames(3000, rng)
    stream = bytearray()
    garbage = 0
    for f in frames:
        if rng.random() < 0.3:
            g = bytes(rng.randrange(256) for _ in range(rng.randint(1, 30)))
            stream += g
            garbage += len(g)
        stream += f
    parser = p.board_parser()
    got = _feed_in_chunks(parser, bytes(stream), rng)
    assert [p.encode_board(g.seq, g.count1, g.count2, g.duty, g.flags) for g in got] == frames
    assert parser.frames == len(frames)
    assert parser.garbage_bytes + parser.crc_errors <= garbage   # every skipped byte was garbage


def test_damaged_frames_are_the_only_ones_lost():
    """Flipped bits, dropped bytes and cut frames amid garbage: all and only the intact frames come out."""
    rng = random.Random(5)
    frames = _board_frames(3000, rng)
    stream = bytearray()
    intact = []
    damaged = 0
    for f in frames:
        r = rng.random()
        if r < 0.05:
            f2 = _flip(f, [rng.randrange(80)])               # one flipped bit
        elif r < 0.10:
            k = rng.randrange(10)
            f2 = f[:k] + f[k + 1:]                          # one byte lost
        elif r < 0.13:
            f2 = f[:rng.randint(1, 9)]                      # cut short
        else:
            f2 = f
        if f2 == f:
            intact.append(f)
        else:
            damaged += 1
        if rng.random() < 0.1:
            stream += bytes(rng.randrange(256) for _ in range(rng.randint(1, 12)))
        stream += f2
    parser = p.board_parser()
    got = _feed_in_chunks(parser, bytes(stream), rng)
    assert [p.encode_board(g.seq, g.count1, g.count2, g.duty, g.flags) for g in got] == intact
    assert damaged > 300 and parser.crc_errors >= 1


def test_byte_by_byte_feeding_gives_the_same_frames():
    rng = random.Random(6)
    frames = _board_frames(50, rng)
    data = b"".join(frames)
    parser = p.board_parser()
    got = []
    for b in data:
        got += parser.feed(bytes([b]))
    assert len(got) == 50 and parser.crc_errors == 0 and parser.garbage_bytes == 0


def test_host_parser_finds_host_frames_only():
    parser = p.host_parser()
    data = p.encode_board(1, 2, 3, 4, 0) + p.encode_drive(9, 100, 0) + p.encode_zero(10)
    got = parser.feed(data)
    assert [(f.seq, f.command) for f in got] == [(9, p.CMD_DRIVE), (10, p.CMD_ZERO)]


def test_sequence_gap_wraps():
    assert p.sequence_gap(5, 6) == 0
    assert p.sequence_gap(255, 0) == 0
    assert p.sequence_gap(250, 3) == 8
    assert p.sequence_gap(7, 7) == 255


def test_link_capacity_numbers():
    assert p.max_frame_rate(115200, 10) == pytest.approx(1152.0)
    assert p.max_frame_rate(115200, 9) == pytest.approx(1280.0)
    assert p.frame_time(115200, 10) == pytest.approx(10 * 10 / 115200)
    b = p.link_budget(1000, 115200)
    assert b.board_utilisation == pytest.approx(1000 / 1152) and b.host_utilisation == pytest.approx(1000 / 1280)
    assert p.link_budget(2048, 230400).board_utilisation == pytest.approx(2048 / 2304)
    assert p.minimum_baud(2048) == pytest.approx(204800)


@pytest.mark.parametrize("rate, baud", [(2048, 115200), (1153, 115200), (1000, 57600), (5000, 460800)])
def test_link_refuses_a_rate_it_cannot_carry(rate, baud):
    with pytest.raises(p.LinkCapacityError) as e:
        p.link_budget(rate, baud)
    text = str(e.value)
    assert f"{baud} baud" in text and "\n" not in text and "frames/s" in text


def test_refusal_names_the_baud_that_would_do():
    with pytest.raises(p.LinkCapacityError, match="use 230400 baud"):
        p.link_budget(2048, 115200)
    with pytest.raises(p.LinkCapacityError, match="needs 100000 baud; use 115200"):
        p.link_budget(1000, 57600)


def test_protocol_md_capacity_table_matches_the_code():
    path = os.path.join(os.path.dirname(__file__), "..", "PROTOCOL.md")
    text = open(path).read()
    rows = re.findall(r"^\| (\d+) \| (\d+) \| (\d+) \| (\d+) \| ([^|]+) \| ([^|]+) \|$", text, re.M)
    assert len(rows) >= 5
    for baud, bps, board_max, host_max, at1k, at2k in rows:
        baud = int(baud)
        assert int(bps) == p.bytes_per_second(baud)
        assert int(board_max) == int(p.max_frame_rate(baud, p.BOARD_FRAME_BYTES))
        assert int(host_max) == int(p.max_frame_rate(baud, p.HOST_FRAME_BYTES))
        for rate, cell in ((1000, at1k), (2048, at2k)):
            try:
                budget = p.link_budget(rate, baud)
            except p.LinkCapacityError:
                assert cell.strip() == "too fast"
                continue
            assert cell.strip() == f"{budget.board_utilisation:.1%} / {budget.host_utilisation:.1%}".replace(
                "%", " %")


def test_frame_ends_are_reported_where_the_last_byte_was():
    rng = random.Random(8)
    frames = _board_frames(40, rng)
    stream = b"\x00\x01" + b"".join(frames[:3]) + b"\xa5\x07" + b"".join(frames[3:])
    parser = p.board_parser()
    ends = []
    offset = 0
    for k in (5, 17, 1, 300, 1000):
        chunk = stream[offset:offset + k]
        ends += [offset + e for _, e in parser.feed_with_ends(chunk)]
        offset += k
    expected = []
    pos = 2
    for i, f in enumerate(frames):
        if i == 3:
            pos += 2
        pos += len(f)
        expected.append(pos - 1)
    assert ends == expected
