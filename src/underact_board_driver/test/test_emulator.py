"""The board emulator: its arm, its fault injection, its command line, and the board's side of
the protocol on a real pty read by pyserial (no ROS here)."""
import os
import signal
import subprocess
import sys
import time

import pytest

from underact_board_driver import protocol as p
from underact_board_driver.emulator.link import LinkFaults
from underact_board_driver.emulator.plant import ArmPlant
from underact_core.model import PROTOTYPE_MOTOR

pytestmark = [pytest.mark.graph, pytest.mark.pty]


def test_full_duty_spins_the_shoulder_to_the_free_run_speed():
    plant = ArmPlant(8192)
    plant.set_drive(p.DUTY_FULL_SCALE, True)
    plant.advance(1.0)
    m = PROTOTYPE_MOTOR
    free_run = m.supply_voltage / (m.ke * m.gear_ratio)      # no friction on joint 1
    assert plant.x[1] == pytest.approx(free_run, rel=0.02)


def test_disabled_bridge_coasts_and_duty_zero_brakes():
    coast, brake = ArmPlant(8192, (0.0, 10.0, 0.0, 0.0)), ArmPlant(8192, (0.0, 10.0, 0.0, 0.0))
    coast.set_drive(0, False)
    brake.set_drive(0, True)
    coast.advance(0.3)
    brake.advance(0.3)
    assert abs(brake.x[1]) < 0.1 * abs(coast.x[1])
    assert abs(coast.x[1]) > 5.0


def test_the_arm_hardly_depends_on_the_physics_rate_because_back_emf_acts_inside_each_step():
    # With the link torque held per step (back-EMF sampled at the step's start), 1024 Hz ended
    # 6e-3 rad and 8192 Hz 7e-4 rad from the converged trajectory; inside the step, 3e-9.
    def run(rate):
        plant = ArmPlant(rate, (0.0, 0.0, 0.3, 0.0))
        plant.set_drive(p.DUTY_FULL_SCALE // 3, True)
        plant.advance(0.3)
        plant.set_drive(-p.DUTY_FULL_SCALE // 2, True)
        plant.advance(0.6)
        return plant.x
    coarse, fine = run(1024), run(65536)
    assert max(abs(a - b) for a, b in zip(coarse, fine)) < 1e-6, (coarse, fine)
    assert abs(fine[1]) > 10.0          # the shoulder is moving fast: back-EMF matters


def test_swapped_motor_leads_reverse_the_torque_and_back_emf_still_brakes():
    right, swapped = ArmPlant(8192), ArmPlant(8192, reversed_leads=True)
    for plant in (right, swapped):
        plant.set_drive(p.DUTY_FULL_SCALE // 2, True)
        plant.advance(0.5)
    assert right.x[1] > 5.0 and swapped.x[1] == pytest.approx(-right.x[1], rel=1e-9)
    swapped.set_drive(0, True)                   # duty 0 brakes either way round
    swapped.advance(0.8)
    assert abs(swapped.x[1]) < 0.1 * abs(right.x[1])


def _wired_board(**faults):
    from underact_board_driver.emulator.board import BoardEmulator, WiringFaults
    from underact_board_driver.emulator.trace import Trace
    from underact_board_driver.encoders import EncoderGeometry
    emu = BoardEmulator(_PendingBytes(b""), 115200, 8192.0, EncoderGeometry(1072, 4), EncoderGeometry(1024, 4),
                        LinkFaults(), LinkFaults(), trace=Trace(None), out=open(os.devnull, "w"),
                        wiring=WiringFaults(**faults))
    emu.deliver(0.0, p.HostFrame(0, p.CMD_ZERO, 0, 0, 0))
    return emu


def _drive(emu, t, duty, enable=True):
    emu.deliver(t, p.HostFrame(1, p.CMD_DRIVE, p.DRIVE_ENABLE if enable else 0, duty & 0xFFFF, 0))


def test_a_frozen_encoder_stops_counting_while_the_arm_moves_on():
    emu = _wired_board(freeze_encoder=0.2)
    _drive(emu, 0.0, 1000)
    emu.plant.advance(0.1)
    moving = emu.counts()[0]
    emu.plant.advance(0.2)
    frozen = emu.counts()[0]
    assert frozen > moving > 0
    q1 = emu.plant.x[0]
    emu.plant.advance(0.5)
    assert emu.plant.x[0] > q1 + 1.0                        # the arm moves on
    assert emu.counts()[0] == frozen                        # its counter does not


def test_a_board_that_ignores_the_duty_applies_and_reports_its_own():
    emu = _wired_board(ignore_duty=1800, ignore_duty_after=0.1)
    _drive(emu, 0.05, 300)
    assert emu.firmware.applied_duties()[0] == 300          # before the fault: the duty sent
    _drive(emu, 0.1, 300)
    assert emu.firmware.applied_duties()[0] == 1800
    assert p.decode_board(emu.latch(0.1)).duty == 1800      # and it reports the duty it applies
    _drive(emu, 0.11, 0, enable=False)                      # ENABLE still acts
    assert emu.firmware.applied_duties()[0] == 0 and not emu.firmware.bridge_enabled


def test_fault_rates_are_what_was_asked():
    f = LinkFaults(flip_rate=0.01, seed=1)
    data = bytes(200000)
    out = f.apply(data)
    assert len(out) == len(data)
    flipped = sum(1 for b in out if b)
    assert flipped == f.flipped and 0.008 < flipped / len(data) < 0.012
    assert all(bin(b).count("1") == 1 for b in out if b)
    d = LinkFaults(drop_rate=0.05, seed=2)
    assert 0.04 < 1 - len(d.apply(data)) / len(data) < 0.06


def run_emulator(*args, timeout=10):
    return subprocess.run([sys.executable, "-m", "underact_board_driver.emulator", *args],
                          capture_output=True, text=True, timeout=timeout)


@pytest.mark.parametrize("args, words", [
    (["--drop-rate", "1.5"], "--drop-rate"),
    (["--baud", "fast"], "--baud"),
    (["--flip-rate", "-0.1"], "--flip-rate"),
    (["--disconnect-after", "2"], "needs --link or --socket"),
    (["--reconnect-after", "2"], "needs --disconnect-after"),
    (["--link", "/nonexistent-dir/x"], "does not exist"),
    (["--socket", "/nonexistent-dir/x.sock", "--duration", "1"], "--socket /nonexistent-dir/x.sock: directory"),
    (["--socket", "/tmp/a.sock", "--link", "/tmp/b"], "not allowed with"),
    (["--initial-state", "1,2,3"], "--initial-state"),
    (["--sched-priority", "100"], "SCHED_FIFO priority 1-99"),
    (["--freeze-encoder", "-1"], "--freeze-encoder"),
    (["--ignore-duty", "3000"], "-2047..2047"),
    (["--ignore-duty", "half"], "--ignore-duty"),
    (["--ignore-duty-after", "1"], "--ignore-duty-after needs --ignore-duty"),
    (["--no-such-option"], "unrecognized"),
    (["--port", "/dev/underact-no-such-port", "--duration", "1"], "cannot open serial port"),
    (["--trace", "/nonexistent-dir/trace.csv"], "trace.csv")])
def test_bad_arguments_give_one_line_and_exit_2(args, words):
    r = run_emulator(*args)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr and words in lines[0], r.stderr


def test_the_emulator_asks_for_sched_fifo_in_real_time_and_says_what_it_got(tmp_path):
    r = run_emulator("--link", str(tmp_path / "board"), "--sched-priority", "50", "--duration", "0.3")
    assert r.returncode == 0, r.stderr
    said = [l for l in r.stdout.splitlines() if "SCHED_FIFO 50" in l]
    assert len(said) == 1
    # root (or CAP_SYS_NICE) gets it; anyone else is told, and the board runs all the same
    assert said[0] == "board emulator: SCHED_FIFO 50" or "refused" in said[0], said
    # in lockstep there is no wall clock to hold: it does not ask
    # (it would say so before the line naming its device; without a host lockstep waits: stop it)
    proc = subprocess.Popen([sys.executable, "-m", "underact_board_driver.emulator", "--link", str(tmp_path / "board2"),
                             "--sched-priority", "50", "--clock", "lockstep"], stdout=subprocess.PIPE, text=True)
    try:
        first = proc.stdout.readline()
    finally:
        proc.send_signal(signal.SIGINT)
        proc.communicate(timeout=30)
    assert "serial device" in first, first


def test_link_that_is_a_regular_file_is_not_replaced(tmp_path):
    f = tmp_path / "precious"
    f.write_text("keep")
    r = run_emulator("--link", str(f))
    assert r.returncode == 2 and "not a symlink" in r.stderr and f.read_text() == "keep"


class EmulatorProcess:
    def __init__(self, tmp_path, *args):
        self.link = str(tmp_path / "board")
        self.proc = subprocess.Popen([sys.executable, "-m", "underact_board_driver.emulator", "--link", self.link,
                                      *args], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        line = self.proc.stdout.readline()
        assert "serial device" in line, line

    def stop(self, sig=signal.SIGTERM):
        self.proc.send_signal(sig)
        out, _ = self.proc.communicate(timeout=30)
        return self.proc.returncode, out


def read_frames(port, seconds):
    parser = p.board_parser()
    frames = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        data = port.read(max(1, port.in_waiting))
        t = time.monotonic()
        frames += [(t, f) for f in parser.feed(data)]
    return frames, parser


def test_emulator_streams_counts_and_enforces_the_watchdog_on_a_pty(tmp_path):
    import serial
    emu = EmulatorProcess(tmp_path, "--trace", str(tmp_path / "trace.csv"))
    emu.trace = str(tmp_path / "trace.csv")
    try:
        port = serial.Serial(emu.link, 115200, timeout=0.01)
        assert read_frames(port, 0.2)[0] == []               # silent until configured
        port.write(p.encode_configure(0, 500, 50) + p.encode_zero(1))
        got = []
        assert wait_for_frames(port, got, 500)
        frames, parser = [(None, f) for f in got], port._test_parser
        assert parser.crc_errors == 0
        assert frames[-1][1].zeroed and frames[-1][1].watchdog and not frames[-1][1].enabled
        seqs = [f.seq for _, f in frames]
        assert all(p.sequence_gap(a, b) == 0 for a, b in zip(seqs, seqs[1:]))
        # full duty, kept alive every 20 ms, until 150 frames (0.3 s of board time) show it
        # applied: the shoulder turns, the applied duty shows
        seq = 2
        got = []
        driven = lambda: [f for f in got if f.enabled and f.duty == p.DUTY_FULL_SCALE and not f.watchdog]
        end = time.monotonic() + 30.0
        while len(driven()) < 150 and time.monotonic() < end:
            port.write(p.encode_drive(seq & 0xFF, p.DUTY_FULL_SCALE, 0, True))
            seq += 1
            t_next = time.monotonic() + 0.02
            while time.monotonic() < t_next:
                got += port._test_parser.feed(port.read(max(1, port.in_waiting)))
        assert len(driven()) >= 150
        # then silence: the watchdog trips and forces duty 0
        after = []
        end = time.monotonic() + 30.0
        while not [f for f in after if f.watchdog] and time.monotonic() < end:
            after += port._test_parser.feed(port.read(max(1, port.in_waiting)))
        tripped = [f for f in after if f.watchdog]
        assert tripped and all(f.duty == 0 for f in tripped)
        # the board tripped 50 ms after the last DRIVE it applied (its own clock, in the trace;
        # this process's receive times would say how busy the machine is, not the board).  The
        # emulator flushes its trace now and then: wait until the trip is in it (a starved
        # emulator can take more than 5 frames to write it)
        from underact_board_driver.emulator.trace import read_trace
        end = time.monotonic() + 30.0
        while not read_trace(emu.trace).watchdog and time.monotonic() < end:
            after += port._test_parser.feed(port.read(max(1, port.in_waiting)))
        board = read_trace(emu.trace)
        last_applied = [a.t for a in board.applied if a.command == p.CMD_DRIVE][-1]
        assert board.watchdog and board.watchdog[-1] - last_applied == pytest.approx(0.05, abs=2e-6)
        counts = p.decode_board(p.encode_board(0, after[-1].count1, 0, 0, 0)).count1
        assert counts > 1000            # more than a quarter turn at 4288 counts/rev
        # streaming at the configured 500 Hz on the board's clock
        times = [smp.t for smp in board.samples[:500]]
        assert all(abs(b - a - 0.002) < 2e-6 for a, b in zip(times, times[1:]))
        port.close()
    finally:
        code, out = emu.stop()
    assert code == 0 and "stopped: bridge enabled, duty 0" in out
    assert not os.path.lexists(emu.link)


def test_wire_timing_follows_the_baud_rate(tmp_path):
    """At 9600 baud a 10-byte frame takes 10.4 ms on the line, so 100 frames/s can not all pass."""
    import serial
    trace = str(tmp_path / "trace.csv")
    emu = EmulatorProcess(tmp_path, "--baud", "9600", "--trace", trace)
    try:
        port = serial.Serial(emu.link, 9600, timeout=0.01)
        port.write(p.encode_configure(0, 500, 100))
        got = []
        assert wait_for_frames(port, got, 50)
        port.close()
    finally:
        emu.stop()
    from underact_board_driver.emulator.trace import read_trace
    times = [smp.t for smp in read_trace(trace).samples[:50]]
    # clamped to 96 frames/s by the line (the board's clock, in its trace)
    assert all(b - a == pytest.approx(1 / 96, abs=2e-6) for a, b in zip(times, times[1:]))
    assert [f.seq for f in got] == list(range(50))


def test_sigint_stops_the_emulator_cleanly(tmp_path):
    emu = EmulatorProcess(tmp_path)
    code, out = emu.stop(signal.SIGINT)
    assert code == 0 and "Traceback" not in out and "stopped" in out


def test_emulator_on_a_given_serial_port(tmp_path):
    """--port: the emulator opens an existing serial device (here the slave of a pty pair whose
    master plays the host)."""
    import tty
    master, slave = os.openpty()
    tty.setraw(slave)
    name = os.ttyname(slave)
    proc = subprocess.Popen([sys.executable, "-m", "underact_board_driver.emulator", "--port", name,
                             "--duration", "2"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        assert "serial device " + name in proc.stdout.readline()
        os.write(master, p.encode_configure(0, 200, 100))
        parser = p.board_parser()
        frames = []
        end = time.monotonic() + 10.0
        while len(frames) < 80 and time.monotonic() < end:
            import select
            if select.select([master], [], [], 0.05)[0]:
                frames += parser.feed(os.read(master, 4096))
        assert len(frames) >= 80 and parser.crc_errors == 0
        assert [f.seq for f in frames[:80]] == list(range(80))
    finally:
        proc.wait(timeout=10)
        os.close(master)
        os.close(slave)
    assert proc.returncode == 0


def test_lockstep_board_sends_one_sample_per_host_frame_and_waits_otherwise(tmp_path):
    """--clock lockstep: CONFIGURE starts streaming with sample 0 at t = 0; then each host
    frame gets exactly one next sample, one period later in the trace; without a host frame
    the board sends nothing, however long the host takes."""
    import serial
    trace = tmp_path / "trace.csv"
    emu = EmulatorProcess(tmp_path, "--clock", "lockstep", "--lockstep-timeout", "60", "--trace", str(trace))
    try:
        port = serial.Serial(emu.link, 115200, timeout=0.01)
        port.write(p.encode_drive(0, 0, 0, False) + p.encode_configure(1, 1000, 100))
        got = []
        for seq, frame in enumerate([p.encode_zero(2)] + [p.encode_drive(3 + k, 300, 0, True) for k in range(20)]):
            assert wait_for_frames(port, got, len(got) + 1), got
            assert read_frames(port, 0.2)[0] == []          # and no more until the host answers
            port.write(frame)
        assert wait_for_frames(port, got, 22)
        port.close()
    finally:
        code, out = emu.stop()
    assert code == 0 and "0 lockstep timeouts" in out
    seqs = [f.seq for f in got]
    assert seqs == list(range(22))
    assert got[1].zeroed and got[-1].enabled and got[-1].duty == 300
    from underact_board_driver.emulator.trace import read_trace
    samples = read_trace(str(trace)).samples
    assert [round(s.t, 6) for s in samples[:22]] == [round(k * 1e-3, 6) for k in range(22)]
    assert samples[21].x[1] > 0.0                           # the DRIVE frames moved the arm


def wait_for_frames(port, got, n, timeout=10.0):
    parser = getattr(port, "_test_parser", None) or p.board_parser()
    port._test_parser = parser
    end = time.monotonic() + timeout
    while len(got) < n and time.monotonic() < end:
        got += parser.feed(port.read(max(1, port.in_waiting)))
    return len(got) >= n


def test_the_event_queue_gives_the_earliest_due_event_and_breaks_ties_by_kind():
    from underact_board_driver.emulator.events import Event, EventQueue
    deadlines = {"sample": 0.3}
    q = EventQueue()
    q.watch(Event.SAMPLE, lambda: deadlines["sample"])
    q.watch(Event.WATCHDOG, lambda: None)                 # no deadline: never due
    q.at(Event.FAULT, 0.3)
    q.at(Event.DISCONNECT, 0.1)
    assert q.pop_due(0.05) is None                        # nothing due yet
    assert q.pop_due(1.0) == (0.1, Event.DISCONNECT)      # a timer is taken once ...
    assert q.pop_due(1.0) == (0.3, Event.SAMPLE)          # ... a watched deadline stays until its owner moves it
    deadlines["sample"] = 0.4
    assert q.pop_due(1.0) == (0.3, Event.FAULT)
    assert q.pop_due(1.0) == (0.4, Event.SAMPLE)
    q.at(Event.RECONNECT, 0.2)
    q.at(Event.RECONNECT, None)                           # cancelled
    deadlines["sample"] = None
    assert q.next() is None


class _PendingBytes:
    """An endpoint holding bytes the host wrote before the emulator was told to stop."""
    path = "pending"

    def __init__(self, data: bytes):
        self.pending = data
        self.written = []

    def describe(self):
        return self.path

    def open(self):
        pass

    def close(self):
        pass

    def read(self, wait):
        data, self.pending = self.pending, b""
        return data

    def write(self, data):
        self.written.append(data)


@pytest.mark.parametrize("clock", ["realtime", "lockstep"])
def test_a_stop_request_still_takes_what_the_host_had_written(clock):
    """A driver that wrote its shutdown and exited just before the emulator was stopped (the
    bringup stops them in that order) must leave the board with what it sent: the bytes
    waiting in the endpoint are applied before the emulator exits, on either clock."""
    from underact_board_driver.emulator.board import BoardEmulator
    from underact_board_driver.emulator.trace import Trace
    from underact_board_driver.encoders import EncoderGeometry
    written = (p.encode_host(0, p.CMD_ZERO, 0, 0, 0)
               + p.encode_host(1, p.CMD_CONFIGURE, 0, 1000, 100))
    emu = BoardEmulator(_PendingBytes(written), 115200, 8192.0, EncoderGeometry(1072, 4), EncoderGeometry(1024, 4),
                        LinkFaults(), LinkFaults(), trace=Trace(None), out=open(os.devnull, "w"))
    emu.stop_requested = True
    if clock == "lockstep":
        emu.run_lockstep()
    else:
        emu.run()
    assert emu.firmware.frames_accepted == 2
    assert emu.stream_rate == 1000
