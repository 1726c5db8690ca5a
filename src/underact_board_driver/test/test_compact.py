"""The compact frame set (compact.py): codec, error detection, resynchronisation."""
import random
from itertools import combinations

import pytest

from underact_board_driver import compact as c
from underact_board_driver import protocol as p

pytestmark = pytest.mark.unit


def test_round_trips_and_wraps():
    f = c.decode_compact_board(c.encode_compact_board(19, 4096 + 5, -1, p.FLAG_ENABLED | p.FLAG_ZEROED))
    assert (f.seq, f.count1, f.count2, f.enabled, f.zeroed, f.watchdog) == (3, 5, 4095, True, True, False)
    d = c.decode_compact_drive(c.encode_compact_drive(0x25, -2047, 2047, True))
    assert (d.seq, d.command, d.enable, d.signed_args()) == (5, p.CMD_DRIVE, True, (-2047, 2047))
    assert p.host_frame_problem(d) is None
    with pytest.raises(p.ProtocolError):
        c.encode_compact_drive(0, 2048)


def test_the_two_directions_do_not_take_each_others_frames():
    assert c.decode_compact_drive(c.encode_compact_board(1, 2, 3, 4)) is None
    assert c.decode_compact_board(c.encode_compact_drive(1, 2, 3)) is None


@pytest.mark.parametrize("kind", ["board", "host"])
def test_every_1_2_and_3_bit_error_is_detected(kind):
    rng = random.Random(3)
    for k in range(5):
        if kind == "board":
            frame, decode = c.encode_compact_board(k, rng.randrange(4096), rng.randrange(4096), k), c.decode_compact_board
        else:
            frame, decode = c.encode_compact_drive(k, rng.randrange(-2047, 2048), 0), c.decode_compact_drive
        v = int.from_bytes(frame, "big")
        for w in (1, 2, 3):
            for bits in combinations(range(40), w):
                e = sum(1 << b for b in bits)
                assert decode((v ^ e).to_bytes(5, "big")) is None, (kind, k, bits)


def stream(n, start=0, seed=1):
    rng = random.Random(seed)
    return [c.encode_compact_board(k, rng.randrange(4096), rng.randrange(4096), rng.randrange(16))
            for k in range(start, start + n)]


def test_locks_after_two_frames_and_then_takes_every_frame_at_once():
    frames = stream(20)
    parser = c.compact_board_parser()
    out = []
    for i, f in enumerate(frames):
        got = parser.feed(f)
        out += got
        assert len(got) == (0 if i == 0 else 2 if i == 1 else 1)
    assert [c.encode_compact_board(g.seq, g.count1, g.count2, g.flags) for g in out] == frames


@pytest.mark.parametrize("pos", range(5))
def test_a_lost_byte_costs_the_damaged_frame_and_delays_the_next_by_one(pos):
    """True but for about 1 in 256 contents (a misaligned window passing the CRC-8 and SEQ:
    `study compact-frame` measures that rate); these seeded contents are not such."""
    frames = stream(12, seed=pos)
    data = bytearray(b"".join(frames))
    del data[5 * 4 + pos]
    got = [c.encode_compact_board(g.seq, g.count1, g.count2, g.flags)
           for g in c.compact_board_parser().feed(bytes(data))]
    assert got == frames[:4] + frames[5:]


def test_garbage_then_frames_resynchronise():
    rng = random.Random(9)
    garbage = bytes(rng.randrange(256) for _ in range(37))
    frames = stream(10, seed=4)
    parser = c.compact_board_parser()
    got = parser.feed(garbage + b"".join(frames))
    assert [c.encode_compact_board(g.seq, g.count1, g.count2, g.flags) for g in got][-9:] == frames[1:]


def test_step_check_refuses_a_jump_while_locked():
    frames = [c.encode_compact_board(k, 100 + k, 200, 0) for k in range(4)] + [c.encode_compact_board(4, 900, 200, 0)]
    assert len(c.compact_board_parser(max_step=256).feed(b"".join(frames))) == 4
    assert len(c.compact_board_parser().feed(b"".join(frames))) == 5


def test_capacity_2048_hz_fits_115200_baud_both_ways():
    rows = {b: rate for b, _, rate in c.compact_capacity_table()}
    assert rows[115200] == pytest.approx(2304) and 2048 / rows[115200] == pytest.approx(0.8889, abs=1e-4)


# ----------------------------------------------------------------------------- anchors
def _board_in_compact_mode(configure_seq=7):
    from underact_board_driver.firmware import BoardFirmware
    fw = BoardFirmware()
    fw.receive(p.encode_configure(configure_seq, 2048, 100, compact=True), 0.0, (0, 0))
    assert fw.compact
    return fw


def test_a_compact_drive_right_after_the_configure_that_turns_compact_on_is_taken_alone():
    fw = _board_in_compact_mode(7)
    fw.receive(p.encode_zero(8), 0.0, (0, 0))
    applied = fw.receive(c.encode_compact_drive(9, 300, 0, True), 0.001, (0, 0))
    assert [(f.seq, f.signed_args()) for f in applied] == [(9, (300, 0))]
    assert fw.applied_duties() == (300, 0)


def test_a_9_byte_frame_anchors_the_next_compact_drive_only_with_the_next_seq():
    fw = _board_in_compact_mode(7)
    fw.receive(p.encode_zero(8), 0.0, (0, 0))
    # the next SEQ after the ZERO (8) is 9: a compact DRIVE with SEQ 11 is not taken alone ...
    assert fw.receive(c.encode_compact_drive(11, 300, 0, True), 0.001, (0, 0)) == []
    # ... it needs the frame after it (the hunting rule), then both are taken
    applied = fw.receive(c.encode_compact_drive(12, 400, 0, True), 0.002, (0, 0))
    assert [f.seq for f in applied] == [11, 12]
    # a 9-byte DRIVE (SEQ 40) anchors again: compact 41 is taken at once
    fw.receive(p.encode_drive(40, 0, 0, True), 0.003, (0, 0))
    applied = fw.receive(c.encode_compact_drive(41, -500, 0, True), 0.004, (0, 0))
    assert [(f.seq, f.signed_args()[0]) for f in applied] == [(9, -500)]
    assert fw.applied_duties() == (-500, 0)


def test_the_host_parser_can_take_one_frame_alone_by_a_rule_and_stay_dormant_unless_anchored():
    alone = c.CompactParser(c.decode_compact_board, lambda f: f.seq,
                            alone=lambda last, f: (f.seq - last.seq) & 0x0F in (1, 2))
    alone.anchor(0)
    assert [f.seq for f in alone.feed(c.encode_compact_board(0, 10, 10, 0))] == [0]
    assert [f.seq for f in alone.feed(c.encode_compact_board(1, 11, 11, 0))] == [1]
    pair = c.encode_compact_board(0, 10, 10, 0) + c.encode_compact_board(1, 11, 11, 0)
    damaged = bytearray(c.encode_compact_board(2, 12, 12, 0))
    damaged[2] ^= 0x10
    # frame 2 damaged: frame 3 alone, the last 5 bytes fed, is taken by the rule (a pair would need frame 4)
    got = alone.feed(bytes(damaged) + c.encode_compact_board(3, 13, 13, 0))
    assert [f.seq for f in got] == [3]
    # a window that checks but is not the last 5 bytes fed is not taken alone
    damaged = bytearray(c.encode_compact_board(4, 14, 14, 0))
    damaged[0] ^= 0x01
    assert alone.feed(bytes(damaged) + c.encode_compact_board(5, 15, 15, 0)[:3]) == []
    assert [f.seq for f in alone.feed(c.encode_compact_board(5, 15, 15, 0)[3:])] == [5]
    strict = c.CompactParser(c.decode_compact_board, lambda f: f.seq)
    strict.feed(pair)
    assert strict.feed(bytes(damaged) + c.encode_compact_board(3, 13, 13, 0)) == []
    dormant = c.CompactParser(c.decode_compact_board, lambda f: f.seq)
    dormant.hunting = False
    assert dormant.feed(pair * 3) == []
    dormant.anchor(5)
    got = dormant.feed(c.encode_compact_board(5, 1, 2, 0) + c.encode_compact_board(6, 1, 2, 0))
    assert [f.seq for f in got] == [5, 6]
