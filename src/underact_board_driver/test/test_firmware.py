"""The board's rules (firmware.BoardFirmware), which the emulator runs."""
import pytest

from underact_board_driver import protocol as p
from underact_board_driver.firmware import BoardFirmware

pytestmark = pytest.mark.unit


def frame_of(fw, counts=(0, 0)):
    return p.decode_board(fw.board_frame(counts))


def test_power_up_state():
    fw = BoardFirmware()
    f = frame_of(fw)
    assert f.watchdog and not f.enabled and not f.zeroed and not f.fault and f.duty == 0
    assert fw.stream_rate == 0.0 and fw.watchdog_s == pytest.approx(0.1)


def referenced_board(**kwargs):
    fw = BoardFirmware(**kwargs)
    fw.receive(p.encode_zero(99), 0.0, (0, 0))
    return fw


def test_enable_is_refused_until_the_counters_were_zeroed():
    fw = BoardFirmware()
    fw.receive(p.encode_drive(1, 1000, 0, True), 0.0, (0, 0))
    assert not fw.bridge_enabled and fw.applied_duties() == (0, 0) and not fw.watchdog_tripped
    fw.receive(p.encode_zero(2), 0.01, (0, 0))
    fw.receive(p.encode_drive(3, 1000, 0, True), 0.02, (0, 0))
    assert fw.bridge_enabled and fw.applied_duties() == (1000, 0)


def test_drive_applies_and_the_watchdog_forces_zero_on_time():
    fw = referenced_board()
    fw.receive(p.encode_configure(0, 1000, 20), 0.0, (0, 0))
    fw.receive(p.encode_drive(1, 1500, -7, True), 1.0, (0, 0))
    assert fw.applied_duties() == (1500, -7) and fw.bridge_enabled
    f = frame_of(fw)
    assert f.duty == 1500 and f.enabled and not f.watchdog
    assert fw.watchdog_deadline() == pytest.approx(1.02)
    assert not fw.check_watchdog(1.0199)
    assert fw.check_watchdog(1.02)
    assert fw.applied_duties() == (0, 0) and fw.bridge_enabled      # braking, still enabled
    f = frame_of(fw)
    assert f.watchdog and f.duty == 0 and f.enabled
    fw.receive(p.encode_drive(2, 300, 0, True), 1.5, (0, 0))
    assert fw.applied_duties() == (300, 0) and not frame_of(fw).watchdog
    assert fw.watchdog_trips == 1


def test_only_drive_feeds_the_watchdog():
    fw = referenced_board()
    fw.receive(p.encode_drive(1, 100, 0, True), 0.0, (0, 0))
    fw.receive(p.encode_zero(2), 0.05, (0, 0))
    fw.receive(p.encode_configure(3, 1000, 100), 0.08, (0, 0))
    assert fw.check_watchdog(0.1)


def test_disable_coasts_and_ignores_duty():
    fw = BoardFirmware()
    fw.receive(p.encode_drive(1, 2000, 0, False), 0.0, (0, 0))
    assert not fw.bridge_enabled and fw.applied_duties() == (0, 0)
    assert not frame_of(fw).enabled


def test_zero_offsets_the_counters_and_flags_until_the_next_drive():
    fw = BoardFirmware()
    assert fw.registers((5, -3)) == (5, 65533)
    fw.receive(p.encode_zero(1), 0.0, (1000, -20))
    f = frame_of(fw, (1003, -25))
    assert (f.count1, f.count2, f.zeroed) == (3, 65531, True)
    fw.receive(p.encode_drive(2, 0, 0, True), 0.1, (1003, -25))
    assert not frame_of(fw, (1003, -25)).zeroed


def test_counters_wrap_at_16_bits():
    fw = BoardFirmware()
    assert fw.registers((65536 + 7, -65536 * 3 - 1)) == (7, 65535)


def test_configure_sets_rate_and_watchdog_and_clamps_the_rate():
    fw = BoardFirmware(max_stream_rate=1152)
    fw.receive(p.encode_configure(1, 2048, 250), 0.0, (0, 0))
    assert fw.stream_rate == 1152 and fw.watchdog_s == pytest.approx(0.25)


def test_fault_latches_until_a_drive_without_enable():
    fw = referenced_board()
    fw.receive(p.encode_drive(1, 800, 0, True), 0.0, (0, 0))
    fw.inject_fault()
    assert fw.applied_duties() == (0, 0) and not fw.bridge_enabled
    fw.receive(p.encode_drive(2, 800, 0, True), 0.01, (0, 0))
    assert frame_of(fw).fault and fw.applied_duties() == (0, 0)
    fw.receive(p.encode_drive(3, 0, 0, False), 0.02, (0, 0))
    assert not frame_of(fw).fault
    fw.receive(p.encode_drive(4, 800, 0, True), 0.03, (0, 0))
    assert fw.applied_duties() == (800, 0)


def test_damaged_and_meaningless_frames_change_nothing():
    fw = referenced_board()
    fw.receive(p.encode_drive(1, 500, 0, True), 0.0, (0, 0))
    good = bytearray(p.encode_drive(2, -2000, 0, True))
    good[4] ^= 0x10
    fw.receive(bytes(good), 0.01, (0, 0))
    fw.receive(p.encode_host(3, p.CMD_DRIVE, 1, 2047 + 5, 0), 0.02, (0, 0))
    assert fw.applied_duties() == (500, 0)
    assert fw.parser.crc_errors == 1 and fw.frames_rejected == 1


def test_sequence_numbers_count_frames_and_wrap():
    fw = BoardFirmware()
    seqs = [frame_of(fw).seq for _ in range(300)]
    assert seqs[:3] == [0, 1, 2] and seqs[255] == 255 and seqs[256] == 0
