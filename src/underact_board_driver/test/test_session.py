"""The driver's protocol logic (BoardSession) against the board's (BoardFirmware) and the arm,
in simulated time: handshake, angles, commands, watchdogs, gaps, resets, faults, shutdown;
and, at the end, the same for the compact frame set (PROTOCOL.md): handshake on 10-byte
frames, then 5-byte frames each way at 2048 Hz over 115200 baud, the 12-bit counters
continued to the full count, the inferred duty, gaps, resets."""
import math

import pytest

from underact_board_driver import compact as c
from underact_board_driver import protocol as p
from underact_board_driver.drive import CommandError
from underact_board_driver.emulator.plant import ArmPlant
from underact_board_driver.encoders import ELBOW_ENCODER, SHOULDER_ENCODER
from underact_board_driver.firmware import BoardFirmware
from underact_board_driver.session import CONFIGURE, RUN, SWITCH, BoardSession, SessionConfig
from underact_core.errors import ParameterError

pytestmark = pytest.mark.unit

TICK = 1e-4


class Loop:
    """Session <-> board firmware + arm, no wire delay, time advanced in TICK steps."""

    def __init__(self, config=SessionConfig(), x0=(0.0, 0.0, 0.0, 0.0)):
        self.s = BoardSession(config)
        self.fw = BoardFirmware()
        self.plant = ArmPlant(8192, x0)
        self.t = 0.0
        self.next_sample = None
        self.samples = []
        self.sent = []                     # (time, HostFrame) of every frame the session wrote
        self.truth = []                    # (time, x) at each sample
        self.board_link = True             # False: board frames are lost on the way
        self.host_parser = p.host_parser()

    def counts(self):
        x = self.plant.x
        return (SHOULDER_ENCODER.counts(x[0]), ELBOW_ENCODER.counts(x[2]))

    def to_board(self, data):
        if not data:
            return
        frames = self.host_parser.feed(data)
        self.sent += [(self.t, f) for f in frames]
        self.plant.advance(self.t)
        if any(f.command == p.CMD_ZERO for f in frames):
            self.zero_pose = self.plant.x
        self.fw.receive(data, self.t, self.counts())
        self.plant.set_drive(self.fw.applied_duties()[0], self.fw.bridge_enabled)
        if self.fw.stream_rate and self.next_sample is None:
            self.next_sample = self.t

    def connect(self):
        self.to_board(self.s.connect(self.t))

    def run(self, duration, torque=None, command_period=1e-3):
        """torque(t) -> N m or None (no command) every command_period."""
        end = self.t + duration
        next_command = self.t
        while self.t < end - 1e-12:
            self.t += TICK
            t = self.t
            if self.fw.check_watchdog(t):
                self.plant.advance(t)
                self.plant.set_drive(0, self.fw.bridge_enabled)
            self.plant.advance(t)
            if self.next_sample is not None and t >= self.next_sample - 1e-9:
                self.next_sample += 1.0 / self.fw.stream_rate
                frame = self.fw.board_frame(self.counts())
                self.truth.append((t, self.plant.x))
                if self.board_link:
                    self.samples += self.s.receive(frame, t)
            if torque is not None and t >= next_command - 1e-9:
                next_command += command_period
                tau = torque(t)
                if tau is not None:
                    self.to_board(self.s.command(tau, t))
            self.to_board(self.s.poll(t))

    def within_one_count(self, samples):
        """Each sample's angles within one encoder count of the arm's at that time."""
        truth = dict(self.truth)
        for s in samples:
            x = truth[s.time]
            assert abs(s.x[0] - x[0]) <= SHOULDER_ENCODER.radians_per_count + 1e-12, s.time
            assert abs(s.x[2] - x[2]) <= ELBOW_ENCODER.radians_per_count + 1e-12, s.time

    def drives(self, since=0.0):
        return [(t, f) for t, f in self.sent if f.command == p.CMD_DRIVE and t >= since]


def test_handshake_disables_configures_zeroes_then_runs():
    loop = Loop()
    loop.connect()
    loop.run(0.02)
    names = [f.name for _, f in loop.sent[:3]]
    assert names == ["DRIVE", "CONFIGURE", "ZERO"]
    assert not loop.sent[0][1].enable
    assert loop.sent[1][1].arg0 == 1000 and loop.sent[1][1].arg1 == 100
    assert loop.s.state == RUN and loop.s.referenced
    assert loop.samples and loop.samples[0].x == (0.0, 0.0, 0.0, 0.0)


def test_angles_follow_the_arm_within_one_count():
    loop = Loop()
    loop.connect()
    loop.run(1.5, torque=lambda t: 0.3 if t < 0.8 else -0.3)
    truth = dict(loop.truth)
    assert len(loop.samples) > 1400
    loop.within_one_count(loop.samples)
    assert max(abs(s.x[0]) for s in loop.samples) > 3.0       # it did move
    mid = [s for s in loop.samples if 0.5 < s.time < 0.8]
    v_err = [abs(s.x[1] - truth[s.time][1]) for s in mid]
    assert sum(v_err) / len(v_err) < 0.1 * max(abs(truth[s.time][1]) for s in mid)


def test_effort_is_the_torque_of_the_applied_duty():
    loop = Loop()
    loop.connect()
    loop.run(0.3, torque=lambda t: 0.2)
    s = loop.samples[-1]
    assert s.effort == pytest.approx(0.2, abs=0.01)
    loop.run(0.2, torque=lambda t: None)          # commands stop: duty 0, braking torque only
    s = loop.samples[-1]
    assert s.frame.duty == 0 and s.effort == pytest.approx(
        SessionConfig().motor.link_torque(0.0, s.x[1]))


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, "x"])
def test_non_finite_command_is_refused_and_changes_nothing(bad):
    loop = Loop()
    loop.connect()
    loop.run(0.05, torque=lambda t: 0.1)
    duty = loop.s.duty
    n = len(loop.sent)
    with pytest.raises(CommandError):
        loop.s.command(bad, loop.t)
    assert loop.s.duty == duty and len(loop.sent) == n and loop.s.stats.commands_rejected == 1
    loop.run(0.2)
    assert all(abs(f.signed_args()[0]) <= p.DUTY_FULL_SCALE for _, f in loop.drives())


def test_command_timeout_sends_duty_zero_at_the_deadline():
    loop = Loop()
    loop.connect()
    loop.run(0.3, torque=lambda t: 0.2 if t < 0.2 else None)
    last_command = max(t for t, f in loop.drives() if f.signed_args()[0] != 0 and t < 0.2 + 1e-9)
    zero = [t for t, f in loop.drives(since=last_command) if f.signed_args()[0] == 0]
    assert zero, "duty 0 was never sent"
    c = SessionConfig()
    # sent one host frame time and half a period early, so that the board has it by the timeout
    expected = c.command_timeout - c.host_frame_time - 0.5 * c.period
    assert expected - 1e-9 <= zero[0] - last_command <= expected + TICK
    assert loop.s.stats.command_timeouts == 1 and loop.s.stats.board_watchdog_trips == 0


def test_keepalive_keeps_the_board_watchdog_quiet_without_commands():
    loop = Loop()
    loop.connect()
    loop.run(1.0)
    c = SessionConfig()
    gaps = [b - a for (a, _), (b, _) in zip(loop.drives(0.05), loop.drives(0.05)[1:])]
    assert max(gaps) <= c.keepalive + TICK
    assert loop.fw.watchdog_trips == 0 and all(f.signed_args()[0] == 0 for _, f in loop.drives())


def test_drive_frames_never_come_closer_than_a_host_frame_time():
    loop = Loop()
    loop.connect()
    loop.run(0.05)
    t = loop.t
    first = loop.s.command(0.1, t)
    second = loop.s.command(0.2, t + 1e-4)
    assert first and not second
    assert loop.s.poll(t + 2e-4) == b""
    late = loop.s.poll(t + SessionConfig().host_frame_time)
    f = p.decode_host(late)
    assert f.command == p.CMD_DRIVE and f.signed_args()[0] == loop.s.duty != 0


def test_silent_link_stops_the_motor_and_resumes_the_count():
    loop = Loop()
    loop.connect()
    loop.run(0.4, torque=lambda t: 0.3)
    loop.board_link = False
    t_cut = loop.t
    loop.run(0.5, torque=lambda t: 0.3)
    assert loop.s.state == CONFIGURE and loop.s.stats.gaps == 1
    during = loop.drives(since=t_cut + SessionConfig().link_timeout + 1e-3)
    assert during == []                                      # no DRIVE while the link is silent
    assert loop.fw.watchdog_tripped and loop.fw.applied_duties() == (0, 0)
    loop.board_link = True
    loop.run(0.3, torque=lambda t: 0.3)
    assert loop.s.state == RUN and loop.s.stats.resumes == 1 and loop.s.stats.rezeroes == 0
    assert loop.s.stats.board_watchdog_trips == 1           # the board stopped the motor meanwhile
    truth = dict(loop.truth)
    last = loop.samples[-1]
    assert abs(last.x[0] - truth[last.time][0]) <= SHOULDER_ENCODER.radians_per_count + 1e-12


def test_a_reset_board_is_zeroed_again():
    loop = Loop()
    loop.connect()
    loop.run(0.3, torque=lambda t: 0.3)
    loop.fw = BoardFirmware()                  # power cycle: not streaming, counters 0
    loop.next_sample = None
    loop.run(0.6, torque=lambda t: None)
    assert loop.s.state == RUN and loop.s.stats.rezeroes == 1
    events = [e.text for e in loop.s.drain_events()]
    assert any("lost its state" in e for e in events)
    truth = dict(loop.truth)
    s = loop.samples[-1]
    assert abs(s.x[0] - (truth[s.time][0] - loop.zero_pose[0])) <= 2 * SHOULDER_ENCODER.radians_per_count
    assert abs(s.x[2] - (truth[s.time][2] - loop.zero_pose[2])) <= 2 * ELBOW_ENCODER.radians_per_count


def test_reconnect_does_not_disable_first_and_continues():
    loop = Loop()
    loop.connect()
    loop.run(0.3, torque=lambda t: 0.2)
    loop.s.disconnect(loop.t)
    n = len(loop.sent)
    loop.connect()
    assert [f.name for _, f in loop.sent[n:]] == ["CONFIGURE"]
    loop.run(0.1, torque=lambda t: 0.2)
    assert loop.s.state == RUN and loop.s.stats.resumes == 1


def test_fault_latches_the_bridge_off():
    loop = Loop()
    loop.connect()
    loop.run(0.2, torque=lambda t: 0.3)
    loop.fw.inject_fault()
    t_fault = loop.t
    loop.run(0.3, torque=lambda t: 0.3)
    after = loop.drives(since=t_fault + 2e-3)      # the next board frame tells the session
    assert after and all(not f.enable for _, f in after)
    assert not loop.fw.fault and not loop.fw.bridge_enabled       # acknowledged, and stays off
    assert loop.s.stats.faults == 1 and loop.samples[-1].effort == 0.0


def test_shutdown_brakes_then_disables_then_stops_streaming():
    loop = Loop()
    loop.connect()
    loop.run(0.1, torque=lambda t: 0.3)
    frames = p.host_parser().feed(loop.s.shutdown_bytes())
    assert [(f.name, f.enable, f.signed_args()[0]) for f in frames[:3]] == [
        ("DRIVE", True, 0), ("DRIVE", False, 0), ("DRIVE", False, 0)]
    assert frames[3].name == "CONFIGURE" and frames[3].arg0 == 0


@pytest.mark.parametrize("kwargs, words", [
    ({"stream_rate": 2048.0}, "230400"),
    ({"stream_rate": 1000.5}, "whole number"),
    ({"stream_rate": 1000.0, "baud": 57600}, "57600 baud"),
    ({"link_timeout": 0.001}, "link_timeout"),
    ({"command_timeout": 0.0}, "command_timeout"),
    ({"board_watchdog": 100.0}, "board_watchdog")])
def test_bad_configuration_is_one_clear_line(kwargs, words):
    with pytest.raises(ParameterError) as e:
        SessionConfig(**kwargs)
    assert words in str(e.value) and "\n" not in str(e.value)


def test_thesis_rate_at_230400():
    c = SessionConfig(stream_rate=2048.0, baud=230400)
    loop = Loop(c)
    loop.connect()
    loop.run(0.5, torque=lambda t: 0.2, command_period=1 / 2048)
    assert 0.5 * 2048 * 0.95 < len(loop.samples) and loop.s.stats.dropped_frames == 0


def test_a_silent_board_is_reported_after_a_second():
    loop = Loop()
    loop.board_link = False
    loop.fw.stream_rate = 0
    loop.s.connect(0.0)                 # nothing reaches the board, nothing comes back
    t = 0.0
    while t < 1.05:
        t += 0.01
        loop.s.poll(t)
    texts = [e.text for e in loop.s.drain_events()]
    assert any("no answer from the board after 5 tries" in e and "115200 baud" in e for e in texts), texts
    assert loop.s.state == CONFIGURE and loop.s.stats.handshake_retries == 5


def lockstep_session_in_run():
    """A lockstep session through the handshake with hand-made board frames; returns it and
    the time (s) it entered RUN."""
    s = BoardSession(SessionConfig(lockstep=True))
    s.connect(0.0)
    s.receive(p.encode_board(0, 0, 0, 0, p.FLAG_WATCHDOG), 0.001)          # streaming: zero next
    assert p.host_parser().feed(s.poll(0.001))[0].command == p.CMD_ZERO
    s.receive(p.encode_board(1, 0, 0, 0, p.FLAG_WATCHDOG | p.FLAG_ZEROED), 0.002)
    assert s.state == RUN
    return s, 0.002


def test_lockstep_sends_one_drive_per_command_and_nothing_on_its_own():
    """In lockstep the board waits for the host: nothing time-driven may answer for it (no
    DRIVE on entering RUN, no keep-alive, no command timeout, no link timeout)."""
    s, t = lockstep_session_in_run()
    for k in range(1, 2001):                   # 2 s of silence from the graph and the board
        now = t + k * 1e-3
        assert s.poll(now) == b"", now
        assert s.next_deadline(now) >= now
    assert s.state == RUN and s.stats.gaps == 0 and s.stats.command_timeouts == 0
    frames = p.host_parser().feed(s.command(0.2, t + 2.0))
    assert len(frames) == 1 and frames[0].command == p.CMD_DRIVE and frames[0].enable
    assert frames[0].signed_args()[0] == s.duty != 0
    assert s.poll(t + 2.5) == b""               # and no keep-alive after it either


def test_lockstep_fault_is_acknowledged_by_the_next_commands_drive():
    s, t = lockstep_session_in_run()
    s.receive(p.encode_board(2, 0, 0, 0, p.FLAG_FAULT), t + 0.001)
    assert s.fault_latched and s.poll(t + 0.002) == b""
    frames = p.host_parser().feed(s.command(0.5, t + 0.003))
    assert len(frames) == 1 and not frames[0].enable


# ----------------------------------------------------------------------------- compact frames
COMPACT = SessionConfig(compact=True, stream_rate=2048.0, baud=115200)


class CompactLoop(Loop):
    """Loop with the board's log kept, and the size of every write the session makes."""

    def __init__(self, config=COMPACT, x0=(0.0, 0.0, 0.0, 0.0)):
        super().__init__(config, x0)
        self.fw.keep_log = True
        self.writes = []                   # (time, state of the session, bytes)

    def to_board(self, data):
        if data:
            self.writes.append((self.t, self.s.state, bytes(data)))
        super().to_board(data)


def test_configuration_takes_2048_hz_at_115200_only_with_compact_frames():
    assert COMPACT.handshake_rate == 1036              # 90 % of 1152 10-byte frames/s
    assert COMPACT.link_budget().board_utilisation == pytest.approx(2048 / 2304)
    with pytest.raises(ParameterError,
                       match="204800 baud.*or frame_set: compact .5-byte frames, up to 2304 frames/s at 115200"):
        SessionConfig(stream_rate=2048.0, baud=115200)
    with pytest.raises(ParameterError, match="compact frames/s each way.*230400"):
        SessionConfig(compact=True, stream_rate=2400.0, baud=115200)
    with pytest.raises(ParameterError, match="compact must be true or false"):
        SessionConfig(compact="yes")


def test_handshake_on_10_byte_frames_then_5_byte_frames_both_ways():
    loop = CompactLoop()
    loop.connect()
    loop.run(0.05)
    first = [(f.name, f.flags, f.arg0) for _, f in loop.sent[:4]]
    assert first == [("DRIVE", 0, 0), ("CONFIGURE", 0, 1036), ("ZERO", 0, 0),
                     ("CONFIGURE", p.CONFIGURE_COMPACT, 2048)]
    assert loop.s.state == RUN and loop.s.frame_mode == "compact" and loop.fw.compact
    assert loop.fw.stream_rate == 2048
    assert loop.samples and loop.samples[0].x == (0.0, 0.0, 0.0, 0.0)
    t0 = loop.t
    loop.run(0.3, torque=lambda t: 0.3)
    running = [d for t, state, d in loop.writes if t > t0]
    assert len(running) > 250 and all(len(d) == c.COMPACT_FRAME_BYTES for d in running)
    # the board took every one of them: the first at once (the CONFIGURE anchored its receiver)
    drives = [f for t, f in loop.fw.log if t > t0 and f.command == p.CMD_DRIVE]
    assert len(drives) == len(running)
    assert loop.fw.applied_duties()[0] == loop.s.duty != 0
    assert loop.s.stats.bad_frames == 0 and loop.s.stats.dropped_frames == 0
    assert 0.29 * 2048 < len(loop.samples) - 1 < 0.36 * 2048


def test_angles_follow_the_arm_within_one_count_across_many_12_bit_wraps():
    loop = CompactLoop()
    loop.connect()
    loop.run(2.0, torque=lambda t: 1.0 if t < 1.2 else -1.0)
    assert len(loop.samples) > 3900
    loop.within_one_count(loop.samples)
    turned = max(abs(s.x[0]) for s in loop.samples) / SHOULDER_ENCODER.radians_per_count
    assert turned > 3 * 4096                 # three times round the 12-bit counter at least


def test_the_duty_is_inferred_as_the_board_applied_it_and_the_effort_from_it():
    loop = CompactLoop()
    applied = {}                               # time -> duty applied when a frame was latched then
    latch = loop.fw.board_frame

    def board_frame(counts):
        applied[loop.t] = loop.fw.applied_duties()[0]
        return latch(counts)
    loop.fw.board_frame = board_frame
    loop.connect()
    loop.run(0.3, torque=lambda t: 0.2)
    running = [s for s in loop.samples if s.time > 0.05]
    assert len(running) > 400 and all(s.frame.duty == applied[s.time] for s in running)
    s = loop.samples[-1]
    assert s.frame.duty != 0 and s.effort == pytest.approx(0.2, abs=0.02)
    loop.run(0.2, torque=lambda t: None)          # commands stop: duty 0, braking torque only
    s = loop.samples[-1]
    assert s.frame.duty == 0 and s.effort == pytest.approx(COMPACT.motor.link_torque(0.0, s.x[1]))


def test_after_a_gap_the_16_bit_counters_are_read_again_so_a_long_way_moved_is_counted():
    loop = CompactLoop()
    loop.connect()
    loop.run(0.3, torque=lambda t: 0.3)
    loop.board_link = False
    n = len(loop.sent)
    loop.run(0.3)
    assert loop.s.state == CONFIGURE and loop.s.stats.gaps == 1
    # meanwhile the arm was turned by hand by 5 rad: 3413 counts, which 12 bits would take for -683
    x = loop.plant.x
    loop.plant.x = (x[0] + 5.0, x[1], x[2] - 2.5, x[3])
    loop.board_link = True
    loop.run(0.2, torque=lambda t: 0.3)
    assert loop.s.state == RUN and loop.s.frame_mode == "compact"
    assert loop.s.stats.resumes == 1 and loop.s.stats.rezeroes == 0
    again = [(f.name, f.flags, f.arg0) for _, f in loop.sent[n:] if f.name == "CONFIGURE"]
    assert again[0] == ("CONFIGURE", 0, 1036) and again[-1] == ("CONFIGURE", p.CONFIGURE_COMPACT, 2048)
    loop.within_one_count(loop.samples[-300:])


def test_a_reset_board_is_zeroed_on_10_byte_frames_then_runs_compact_again():
    loop = CompactLoop()
    loop.connect()
    loop.run(0.3, torque=lambda t: 0.3)
    loop.fw = BoardFirmware()                  # power cycle: 10-byte frames, not streaming, counters 0
    loop.fw.keep_log = True
    loop.next_sample = None
    loop.run(0.6, torque=lambda t: None)
    assert loop.s.state == RUN and loop.s.stats.rezeroes == 1 and loop.fw.compact
    assert any("lost its state" in e.text for e in loop.s.drain_events())


class NoCompactBoard(BoardFirmware):
    """A board whose firmware lacks the compact set: CONFIGURE flags must be 0."""

    def apply(self, f, now, counts):
        if f.command == p.CMD_CONFIGURE and f.flags:
            self.frames_rejected += 1
            return False
        return super().apply(f, now, counts)


def test_a_board_without_compact_frames_is_named_and_never_driven():
    loop = CompactLoop()
    loop.fw = NoCompactBoard()
    loop.connect()
    loop.run(1.5, torque=lambda t: 0.3)
    assert loop.s.state == SWITCH and loop.samples == []
    assert not any(f.command == p.CMD_DRIVE and f.enable for _, f in loop.sent)
    events = [e.text for e in loop.s.drain_events()]
    assert any("no compact frame from the board after 5 CONFIGUREs with COMPACT" in e for e in events)
    assert loop.s.status()[1] == "connecting"


def test_lockstep_switches_frame_by_frame_and_relocks_on_one_frame_after_a_damaged_one():
    """Lockstep: the board sends one frame and waits, so each frame is answered by one frame,
    and after a damaged frame the next one alone is taken (a pair would never come)."""
    s = BoardSession(SessionConfig(lockstep=True, compact=True, stream_rate=2048.0, baud=115200))
    host = c.BoardReceiver()
    s.connect(0.0)
    s.receive(p.encode_board(0, 0, 0, 0, p.FLAG_WATCHDOG), 0.001)
    assert host.feed(s.poll(0.001))[-1].command == p.CMD_ZERO
    s.receive(p.encode_board(1, 0, 0, 0, p.FLAG_WATCHDOG | p.FLAG_ZEROED), 0.002)
    assert s.state == SWITCH and s.next_deadline(0.002) == 0.002
    configure = host.feed(s.poll(0.002))
    assert [(f.command, f.flags, f.arg0) for f in configure] == [(p.CMD_CONFIGURE, p.CONFIGURE_COMPACT, 2048)]
    assert s.poll(0.0021) == b""                        # one answer per frame
    samples = s.receive(c.encode_compact_board(2, 0, 0, p.FLAG_WATCHDOG | p.FLAG_ZEROED), 0.003)
    assert s.state == RUN and len(samples) == 1           # published at once: the board waits
    out = s.command(0.2, 0.003)
    assert len(out) == 5 and c.decode_compact_drive(out).seq == (configure[0].seq + 1) & 0x0F
    s.receive(c.encode_compact_board(3, 2, 1, p.FLAG_ENABLED), 0.004)
    damaged = bytearray(c.encode_compact_board(4, 4, 2, p.FLAG_ENABLED))
    damaged[1] ^= 0x04
    assert s.receive(bytes(damaged), 0.005) == []
    samples = s.receive(c.encode_compact_board(5, 6, 3, p.FLAG_ENABLED), 0.006)
    assert len(samples) == 1 and samples[0].frame.seq == 5 and s.stats.dropped_frames == 1
    assert samples[0].x[0] == pytest.approx(6 * SHOULDER_ENCODER.radians_per_count)
