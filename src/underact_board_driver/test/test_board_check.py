"""firmware/tools/board_check.py, the bring-up checks, against a board on a virtual clock.

The board is BoardFirmware or the C core (firmware_c.CBoardFirmware) behind a fake serial
port: every read advances the clock by 1 ms and runs the board's watchdog and streaming
schedule up to then; a toy motor makes the shoulder count follow the applied duty.  The
checks' verdicts so do not depend on how busy the machine is.
"""
import importlib.util
import io
from contextlib import redirect_stdout
from pathlib import Path

import pytest

from underact_board_driver import firmware_c
from underact_board_driver import protocol as p
from underact_board_driver.firmware import BoardFirmware

pytestmark = pytest.mark.unit

TOOL = Path(__file__).resolve().parents[3] / "firmware" / "tools" / "board_check.py"


def load_tool():
    spec = importlib.util.spec_from_file_location("board_check", TOOL)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


class VirtualBoard:
    """A serial port with a board behind it, on a virtual clock (1 ms per read)."""

    def __init__(self, firmware, watchdog_early_s=0.0, reverse_motor=False):
        self.fw = firmware
        self.t = 0.0
        self.count = 0.0
        self.rate = 0.0
        self.start = 0.0
        self.k = 0
        self.out = bytearray()
        self.watchdog_early_s = watchdog_early_s   # a broken board: trips this much too soon
        self.sign = -1 if reverse_motor else 1

    def clock(self):
        return self.t

    def counts(self):
        return (int(self.count), 0)

    def write(self, data):
        for frame, _ in self.fw.parser.feed_with_ends(data):
            if self.fw.apply(frame, self.t, self.counts()) and frame.command == p.CMD_CONFIGURE \
                    and self.fw.stream_rate != self.rate:
                self.rate, self.start, self.k = self.fw.stream_rate, self.t, 0

    def flush(self):
        pass

    def read(self, n):
        end = self.t + 0.001
        while True:
            ts = self.start + self.k / self.rate if self.rate > 0 else None
            wd = self.fw.watchdog_deadline()
            if wd is not None:
                wd -= self.watchdog_early_s
            if ts is not None and ts <= end and (wd is None or ts <= wd):
                self.t = max(self.t, ts)
                self.out += self.fw.board_frame(self.counts())
                self.k += 1
            elif wd is not None and wd <= end:
                self.t = max(self.t, wd)
                self.fw.check_watchdog(self.t + self.watchdog_early_s)
            else:
                break
        self.count += self.sign * self.fw.applied_duties()[0] * 0.05     # the toy motor, per ms
        self.t = end
        data, self.out = bytes(self.out), bytearray()
        return data

    def close(self):
        pass


def run(firmware, steps, **board_kwargs):
    tool = load_tool()
    port = VirtualBoard(firmware, **board_kwargs)
    board = tool.Board("virtual", 115200, link=port, clock=port.clock)
    args = tool.build_parser().parse_args(["--port", "virtual", *steps])
    out = io.StringIO()
    with redirect_stdout(out):
        failed = tool.run_steps(board, args)
    return failed, out.getvalue(), port


FIRMWARES = {"python": lambda: BoardFirmware(max_stream_rate=1152),
             "c": lambda: firmware_c.CBoardFirmware(max_stream_rate=1152)}


@pytest.mark.parametrize("firmware", list(FIRMWARES))
def test_the_checks_pass_on_a_good_board(firmware):
    failed, out, port = run(FIRMWARES[firmware](), ["listen", "zero", "duty", "watchdog"])
    assert failed == 0, out
    assert out.count("PASS") == 4
    assert "duty 60 applied" in out and "WATCHDOG seen 1" in out      # 100..199 ms after the last DRIVE
    assert not port.fw.bridge_enabled and port.fw.stream_rate == 0         # left off


def test_a_watchdog_that_trips_early_fails():
    failed, out, _ = run(FIRMWARES["c"](), ["zero", "watchdog"], watchdog_early_s=0.05)
    assert failed == 1 and "FAIL: the watchdog tripped" in out, out


def test_a_motor_wired_the_other_way_fails_the_duty_step():
    failed, out, _ = run(FIRMWARES["c"](), ["duty"], reverse_motor=True)
    assert failed == 1 and "wired the other way round" in out, out


def test_a_board_that_was_used_since_power_up_fails_listen_unless_told():
    fw = FIRMWARES["c"]()
    fw.receive(p.encode_zero(0), 0.0, (0, 0))
    fw.receive(p.encode_drive(1, 0, 0, False), 0.0, (0, 0))
    failed, out, _ = run(fw, ["listen"])
    assert failed == 1 and "fresh from power-up" in out
    fw = FIRMWARES["c"]()
    fw.receive(p.encode_drive(1, 0, 0, False), 0.0, (0, 0))
    failed, out, _ = run(fw, ["--not-fresh", "listen"])
    assert failed == 0, out
