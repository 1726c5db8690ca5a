"""Issue 8: the session's safety rules (S1-S5 in session.py), in simulated time, frame by
frame; and a property test: no sequence of board frames and commands makes the session
emit ENABLE with a duty other than 0 or the motor model's duty for the latest accepted
command at the latest published (plausible) velocity."""
import math

import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from underact_board_driver import protocol as p
from underact_board_driver.drive import CommandError, duty_for_torque
from underact_board_driver.firmware import BoardFirmware
from underact_board_driver.session import CONFIGURE, RUN, ZERO, BoardSession, SessionConfig
from underact_board_driver.wiring import WiringConfig
from underact_core.errors import ParameterError

pytestmark = pytest.mark.unit

# the board's frames are written by hand, with no physics behind them: the S6 checks, which
# hold the counts to the arm model, are off here (their tests are in test_wiring.py)
NO_WIRING = WiringConfig(enabled=False)
CFG = SessionConfig(wiring=NO_WIRING)
RPC1 = CFG.shoulder.radians_per_count
RPC2 = CFG.elbow.radians_per_count


class Bench:
    """A session and a board whose frames the test writes field by field; the board's
    firmware answers the handshake and applies what the session sends."""

    def __init__(self, config=CFG):
        self.c = config
        self.s = BoardSession(config)
        self.fw = BoardFirmware()
        self.t = 0.0
        self.raw = [0, 0]                # true counter registers the next frame shows, before overrides
        self.sent = []                   # (t, HostFrame)
        self.samples = []
        self.parser = p.host_parser()

    def take(self, data):
        for f in self.parser.feed(data or b""):
            self.sent.append((self.t, f))
            self.fw.apply(f, self.t, (0, 0))
            if f.command == p.CMD_ZERO:
                self.raw = [0, 0]

    def frame(self, dt=None, **override):
        self.t += self.c.period if dt is None else dt
        fields = dict(seq=self.fw.seq, count1=self.raw[0] & 0xFFFF, count2=self.raw[1] & 0xFFFF,
                      duty=self.fw.applied_duties()[0], flags=self.fw.flags())
        self.fw.seq = (self.fw.seq + 1) & 0xFF
        fields.update(override)
        got = self.s.receive(p.encode_board(**fields), self.t)
        self.samples += got
        self.take(self.s.poll(self.t))
        return got

    def command(self, torque):
        self.take(self.s.command(torque, self.t))

    def drives(self, since=0.0):
        return [f for t, f in self.sent if f.command == p.CMD_DRIVE and t >= since]

    def start(self, torque=0.1, frames=5):
        self.take(self.s.connect(self.t))
        for _ in range(20):
            self.frame()
            if self.s.state == RUN and self.samples:
                break
        assert self.s.state == RUN and self.samples
        for _ in range(frames):
            self.command(torque)
            self.frame()
        return self


def expected_duty(torque, speed=0.0):
    return duty_for_torque(CFG.motor, max(-CFG.torque_limit, min(CFG.torque_limit, torque)),
                           max(-CFG.speed_limits[0], min(CFG.speed_limits[0], speed)))


# --------------------------------------------------------------------------- configuration
@pytest.mark.parametrize("kwargs, words", [
    ({"link_timeout": 0.25}, "must not exceed board_watchdog"),
    ({"max_command": 1.0}, "max_command"),
    ({"speed_limits": (62.8, -1.0)}, "speed_limits"),
    ({"speed_limits": (3e4, 200.0)}, "16-bit"),
    ({"implausible_limit": 0}, "implausible_limit"),
    ({"sample_margin": 0.2}, "sample_margin")])
def test_unsafe_configuration_is_refused_in_one_line(kwargs, words):
    with pytest.raises(ParameterError) as e:
        SessionConfig(**kwargs)
    assert words in str(e.value) and "\n" not in str(e.value)


def test_default_limits_come_from_the_free_run_speed():
    assert CFG.speed_limits[0] == pytest.approx(150 * 2 * math.pi / 60 * 4.0)        # 62.8 rad/s
    assert CFG.speed_limits[0] > 12.0 / (CFG.motor.ke * CFG.motor.gear_ratio)        # over Table 5.2's 44.8
    assert CFG.link_timeout <= CFG.board_watchdog and CFG.max_command == pytest.approx(5 * CFG.torque_limit)
    assert CFG.torque_limit == pytest.approx(2 * CFG.motor.link_torque(CFG.motor.supply_voltage, 0.0), abs=0.01)


# --------------------------------------------------------------------------- S1 plausibility
def test_a_counter_jump_is_dropped_and_a_run_of_them_rezeroes_with_the_motor_off():
    b = Bench().start()
    n = len(b.samples)
    assert b.frame(count1=30000) == []                      # dropped, not published
    assert b.s.stats.implausible_frames == 1 and b.s.state == RUN
    b.frame()
    assert len(b.samples) == n + 1 and b.samples[-1].x[1] == pytest.approx(0.0, abs=1e-9)
    since = b.t
    for k in range(CFG.implausible_limit):
        assert b.frame(count1=(30000 * (k + 1)) & 0xFFFF) == []
    assert b.s.state == ZERO and b.s.stats.reference_losses == 1
    first = b.drives(since)[0]
    assert not first.enable                                 # motor off at once
    b.frame(count1=30000 * 9 & 0xFFFF)                      # the board shows the bridge off, ZEROED clear
    assert [f.name for t, f in b.sent if t >= since][-1] == "ZERO"
    b.frame()                                               # ZEROED: angles count from here
    assert b.s.state == RUN
    b.frame()
    assert b.samples[-1].x[0] == 0.0
    assert all(f.enable is False or f.signed_args()[0] == 0 for f in b.drives(since))
    assert any("reference lost" in e.text for e in b.s.drain_events())


def test_a_step_just_within_the_limit_is_accepted():
    b = Bench().start()
    limit_counts = int(CFG.speed_limits[0] * CFG.period / RPC1)      # 42 counts in 1 ms
    b.raw[0] += limit_counts
    assert b.frame() and b.s.stats.implausible_frames == 0
    b.raw[0] += limit_counts + 3
    assert b.frame() == [] and b.s.stats.implausible_frames == 1


# --------------------------------------------------------------------------- S2 board state
def test_zeroed_unasked_is_a_board_reset():
    b = Bench().start()
    for _ in range(20):
        b.raw[0] += 20
        b.frame()
    since = b.t
    assert b.frame(count1=0, flags=b.fw.flags() | p.FLAG_ZEROED) == []
    assert b.s.state == ZERO and b.s.stats.board_resets == 1 and not b.drives(since)[0].enable
    assert "ZEROED" in b.s.status()[2]


def test_enabled_lost_without_fault_is_a_board_reset():
    b = Bench().start()
    assert b.frame(flags=0) == []
    assert b.s.state == ZERO and b.s.stats.board_resets == 1
    level, word, detail = b.s.status()
    assert (level, word) == ("error", "rezeroing") and "ENABLED" in detail


def test_watchdog_set_while_drive_frames_go_out_is_a_dead_host_link():
    b = Bench().start()
    for _ in range(700):
        b.frame(flags=b.fw.flags() | p.FLAG_WATCHDOG, duty=0)
    assert b.s.host_link_dead and b.s.stats.host_link_failures == 1
    assert b.s.status()[:2] == ("error", "fault") and "host->board" in b.s.status()[2]
    b.frame()
    assert not b.s.host_link_dead


def test_toggling_watchdog_is_counted_every_time_and_logged_once_per_second():
    b = Bench().start()
    b.s.drain_events()
    for k in range(1100):                                  # 1.1 s
        b.frame(**({"flags": b.fw.flags() | p.FLAG_WATCHDOG, "duty": 0} if k % 2 else {}))
    lines = [e.text for e in b.s.drain_events() if "board watchdog tripped" in e.text]
    assert b.s.stats.board_watchdog_trips == 550
    assert 1 <= len(lines) <= 2 and any("more in the" in line for line in lines), lines


# --------------------------------------------------------------------------- S3 fresh output
def test_after_a_gap_the_first_drive_is_duty_zero_until_a_new_command():
    b = Bench().start(torque=0.3)
    assert b.drives()[-1].signed_args()[0] == expected_duty(0.3)
    t_cut = b.t
    while b.t < t_cut + 0.5:
        b.t += 0.005
        b.take(b.s.command(0.3, b.t))
        b.take(b.s.poll(b.t))
    assert b.s.state == CONFIGURE
    assert not [f for f in b.drives(t_cut + CFG.link_timeout + 1e-3)]
    since = b.t
    b.frame(dt=0.001)                                       # back, the board kept its state
    b.frame()
    after = b.drives(since)
    assert after and all(f.signed_args()[0] == 0 for f in after)    # no stale 0.3 N m
    b.command(0.3)
    assert b.drives()[-1].signed_args()[0] == expected_duty(0.3)


def test_duty_zero_once_no_frame_came_for_a_period_plus_the_margin():
    b = Bench().start(torque=0.3)
    t_last = b.t
    b.t = t_last + CFG.blind_after - 1e-4
    b.command(0.3)
    assert b.drives()[-1].signed_args()[0] == expected_duty(0.3)
    b.t = t_last + CFG.blind_after + 1e-4
    b.take(b.s.poll(b.t))                                   # the blind spell begins: duty 0 is due now,
    assert b.drives()[-1].signed_args()[0] != 0             # one host frame time after the last DRIVE
    b.t += CFG.host_frame_time
    b.take(b.s.poll(b.t))
    assert b.drives()[-1].enable and b.drives()[-1].signed_args()[0] == 0
    b.t += 0.01
    b.command(0.3)
    assert b.drives()[-1].signed_args()[0] == 0
    b.frame(dt=0.001)
    b.command(0.3)
    assert b.drives()[-1].signed_args()[0] == expected_duty(0.3)


# --------------------------------------------------------------------------- S4 commands
def test_command_beyond_max_command_is_refused_and_within_it_clamped():
    b = Bench().start(torque=0.0)
    with pytest.raises(CommandError, match="max_command"):
        b.command(1e308)
    assert b.s.stats.commands_rejected == 1 and b.s.stats.commands_out_of_range == 1
    assert b.drives()[-1].signed_args()[0] == 0
    for _ in range(60):                                     # turning backwards at 34 counts/ms: 49.8 rad/s
        b.raw[0] -= 34
        b.frame()
        b.command(10.0)
    speed = b.samples[-1].x[1]
    assert speed < -45.0
    assert b.drives()[-1].signed_args()[0] == duty_for_torque(CFG.motor, CFG.torque_limit, speed) < 2000
    assert duty_for_torque(CFG.motor, 10.0, speed) == 2047                # unclamped
    assert b.s.stats.commands_clamped >= 60 and b.s.stats.peak_command == 10.0


def test_back_emf_speed_is_bounded_by_the_plausibility_limit():
    b = Bench().start(torque=0.0)
    b.s.x = (0.0, 500.0, 0.0, 0.0)                          # whatever the estimate says
    assert b.s.shoulder_speed_for_drive() == CFG.speed_limits[0]


# --------------------------------------------------------------------------- S5 sequence and rate
def test_duplicate_is_dropped_and_a_backward_step_is_not_255_lost_frames():
    b = Bench().start()
    for _ in range(50):
        b.raw[0] += 5
        b.frame()
    v = b.samples[-1].x[1]
    seq = b.fw.seq
    n = len(b.samples)
    b.t += 1e-4
    assert b.s.receive(p.encode_board(seq=(seq - 1) & 0xFF, count1=b.raw[0] & 0xFFFF, count2=0, duty=0,
                                      flags=b.fw.flags()), b.t) == []
    assert b.s.stats.duplicate_frames == 1
    assert b.s.receive(p.encode_board(seq=(seq - 6) & 0xFF, count1=(b.raw[0] - 25) & 0xFFFF, count2=0, duty=0,
                                      flags=b.fw.flags()), b.t) == []
    assert b.s.stats.out_of_order_frames == 1 and b.s.stats.dropped_frames == 0
    b.raw[0] += 5
    b.frame()
    assert len(b.samples) == n + 1 and b.samples[-1].x[1] == pytest.approx(v, rel=0.01)
    assert b.s.stats.dropped_frames == 0


def test_a_board_that_starts_its_sequence_again_is_followed():
    b = Bench().start()
    b.fw.seq = 200
    b.frame()
    b.frame()
    assert b.s.stats.sequence_restarts == 1 and b.s.state == RUN


def test_a_board_streaming_five_times_too_fast_is_flagged_and_driven_off():
    b = Bench().start(torque=0.2)
    t0 = b.t
    while b.t < t0 + 2.5:
        b.raw[0] += 1                                       # 1 count per frame at 5 kHz: 7.3 rad/s
        b.frame(dt=CFG.period / 5)
        b.command(0.2)
    assert b.s.rate_wrong and b.s.stats.rate_mismatches == 1
    assert b.s.observed_rate == pytest.approx(5000, rel=0.01)
    assert b.samples[-1].x[1] == pytest.approx(5000 * RPC1, rel=0.02)
    assert not b.drives()[-1].enable
    assert b.s.status()[1] == "fault" and "5000 frames/s" in b.s.status()[2]


# --------------------------------------------------------------------------- the property
frame_action = st.tuples(
    st.just("frame"),
    st.sampled_from([1, 1, 1, 1, 0, 2, 3, -1, -4, 128, 200]),                       # sequence step
    st.one_of(st.integers(-3, 3), st.integers(-60, 60), st.integers(-40000, 40000)),  # counter 1 step
    st.one_of(st.integers(-3, 3), st.integers(-40000, 40000)),                      # counter 2 step
    st.one_of(st.none(), st.integers(0, 15)),                                       # flags (None: the board's)
    st.integers(-2047, 2047),                                                       # reported duty
    st.sampled_from([0.0, 1e-4, 1e-3, 1e-3, 2e-3, 0.02, 0.05, 0.3]))                # time step
command_action = st.tuples(
    st.just("command"),
    st.one_of(st.floats(-10.0, 10.0), st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -7.0, 0.0])),
    st.sampled_from([0.0, 1e-4, 1e-3, 0.01, 0.06]))
poll_action = st.tuples(st.just("poll"), st.sampled_from([1e-4, 1e-3, 0.01, 0.04, 0.2]))
gap_action = st.tuples(st.just("gap"))


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.one_of(frame_action, command_action, poll_action, gap_action), min_size=1, max_size=120),
       st.sampled_from([0.0, 0.3, -0.5]))
def test_no_frames_and_commands_make_it_drive_other_than_the_model_says(actions, first_torque):
    b = Bench().start(torque=first_torque)
    s, c = b.s, b.c
    state = {"torque": first_torque, "command_time": b.t, "published": b.samples[-1], "checked": len(b.sent)}

    def check():
        for t, f in b.sent[state["checked"]:]:
            if f.command != p.CMD_DRIVE or not f.enable or f.signed_args()[0] == 0:
                continue
            last = state["published"]
            duty = expected_duty(state["torque"], last.x[1])
            assert f.signed_args()[0] == duty, (f, state["torque"], last.x)
            assert t - state["command_time"] < c.command_timeout          # a live command
            assert t - last.time <= c.blind_after + 1e-12                  # a fresh sample
        state["checked"] = len(b.sent)

    seq, raw = b.fw.seq, list(b.raw)
    for a in actions:
        if a[0] == "frame":
            _, step, d1, d2, flags, duty, dt = a
            seq = (seq + step) & 0xFF
            raw = [(raw[0] + d1) & 0xFFFF, (raw[1] + d2) & 0xFFFF]
            b.t += dt
            board_flags = b.fw.flags() if flags is None else flags
            for sample in s.receive(p.encode_board(seq, raw[0], raw[1], duty, board_flags), b.t):
                # published: plausible speeds only (filtered difference of accepted steps)
                assert abs(sample.x[1]) <= c.speed_limits[0] + RPC1 * c.stream_rate + 1e-9
                assert abs(sample.x[3]) <= c.speed_limits[1] + RPC2 * c.stream_rate + 1e-9
                state["published"] = sample
            b.take(s.poll(b.t))
        elif a[0] == "command":
            _, torque, dt = a
            b.t += dt
            try:
                out = s.command(torque, b.t)
            except CommandError:
                out = b""
            else:
                state["torque"], state["command_time"] = torque, b.t
            b.take(out)
        elif a[0] == "poll":
            b.t += a[1]
            b.take(s.poll(b.t))
        else:
            s.disconnect(b.t)
            b.t += 0.01
            b.take(s.connect(b.t))
        check()


def test_in_lockstep_a_refused_command_still_gets_its_drive_so_the_board_advances():
    b = Bench(SessionConfig(lockstep=True, wiring=NO_WIRING)).start(torque=0.3)
    n = len(b.drives())
    for bad in (1e308, math.nan):
        with pytest.raises(CommandError):
            b.command(bad)
        b.t += 0.002
        b.take(b.s.poll(b.t))
        assert len(b.drives()) == n + 1 and b.drives()[-1].signed_args()[0] == expected_duty(0.3)
        n += 1


# --------------------------------------------------------------------------- S6 duty check, starved host
# the friction allowance so large that the frozen-encoder and reversed-sign checks cannot trip
# on these hand-written frames: only the duty check is left to judge them
DUTY_ONLY = WiringConfig(friction_torque=1e3)


def run_with_a_stalled_reader(stall=(100, 220), frames=400, ignore_from=None):
    """The board streams `frames` frames, one per period of board (= host) time; the host's
    reader stalls over the frames `stall` and then reads them in one burst, while commands
    keep coming (every 5 frames, alternating between two torques) and their DRIVEs reach the
    board at once.  From frame `ignore_from` on the board reports duty 1800 whatever it got."""
    b = Bench(SessionConfig(wiring=DUTY_ONLY)).start(torque=0.2)
    queue = []
    for k in range(frames):
        b.t += CFG.period
        duty = b.fw.applied_duties()[0] if ignore_from is None or k < ignore_from else 1800
        queue.append(p.encode_board(seq=b.fw.seq, count1=0, count2=0, duty=duty, flags=b.fw.flags()))
        b.fw.seq = (b.fw.seq + 1) & 0xFF
        if not stall[0] <= k < stall[1]:
            for data in queue:
                b.samples += b.s.receive(data, b.t)
            queue.clear()
        b.take(b.s.poll(b.t))
        if k % 5 == 0:
            b.command(0.3 if (k // 5) % 2 else -0.3)
    return b


def test_a_starved_reader_catching_up_is_no_duty_mismatch():
    b = run_with_a_stalled_reader()
    assert b.s.wiring_fault is None, b.s.wiring_fault
    assert b.s.stats.duty_not_applied == 0 and b.s.state == RUN


def test_a_board_that_ignores_the_duty_still_trips_after_a_starved_reader():
    b = run_with_a_stalled_reader(ignore_from=300)
    assert b.s.stats.duty_not_applied == 1 and "not applying the DRIVE frames" in b.s.wiring_fault
