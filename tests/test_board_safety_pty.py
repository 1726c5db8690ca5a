"""Issue 8: the real board_driver node over a pty against a scripted board that sends
CRC-valid but wrong frames (tests/scripted_board.py).  One test per fault of the issue.

The node runs in this process on a virtual clock, stepped with the board from one event to
the next (scripted_board.SteppedDriver), so every verdict is independent of the machine's
speed and load: assertions are on the DRIVE frames the driver writes (ENABLE bit and duty),
on what it publishes (joint_states, board/status, diagnostics) and on its log, and timing is
asserted exactly, in virtual time.
"""
import math
import re
from pathlib import Path

import pytest

pytestmark = pytest.mark.pty

rclpy = pytest.importorskip("rclpy")

from diagnostic_msgs.msg import DiagnosticStatus             # noqa: E402

from underact_core.model import DCMotor                      # noqa: E402
from underact_board_driver import protocol as p              # noqa: E402
from underact_board_driver.drive import duty_for_torque      # noqa: E402
from underact_board_driver.encoders import SHOULDER_ENCODER  # noqa: E402

from scripted_board import FORMS, SteppedDriver              # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
DRIVER_CONFIG = ROOT / "config" / "board_driver.yaml"
MOTOR = DCMotor()
RAD_PER_COUNT = SHOULDER_ENCODER.radians_per_count
PERIOD = 1e-3
COMMAND_TIMEOUT = 0.05
REHOME = "fault: encoder reference lost"


@pytest.fixture(scope="module")
def ros():
    mine = not rclpy.ok()
    if mine:
        rclpy.init()
    yield
    if mine:
        rclpy.shutdown()


class Rig(SteppedDriver):
    def __init__(self, tmp_path, wiring=False, params=None, **kwargs):
        # the scripted counts follow no arm, so the S6 checks (counts against the arm model)
        # are off except in the tests of the wiring faults, whose scripts follow the model
        params = {"wiring.enabled": "true" if wiring else "false", **(params or {})}
        super().__init__(str(tmp_path / "board"), DRIVER_CONFIG, params=params, **kwargs)

    def wait_running(self, torque=0.0, drives=20):
        """Until the driver runs and the board has applied `drives` DRIVE frames with ENABLE."""
        self.torque = torque
        ok = self.run_until(lambda: len([r for r in self.board.records() if r.applied and r.frame.enable]) >= drives
                            and self.status and self.status[-1] == "running", 20.0)
        assert ok, f"the driver never ran: {self.status}\n{self.log()}"

    def wait_diag(self, predicate, within=10.0):
        ok = self.run_until(lambda: predicate(self.last_diag()), within)
        assert ok, f"diagnostics never showed it: {self.last_diag()}\n{self.log()}"


@pytest.fixture(params=FORMS)
def rig(ros, tmp_path, request):
    """A rig per form: every safety test runs against the graph's board_driver node and the
    realtime process's board node alike."""
    made = []

    def make(**kwargs):
        r = Rig(tmp_path, form=request.param, **kwargs)
        made.append(r)
        return r
    yield make
    for r in made:
        r.close()


def duty(torque, speed=0.0):
    return duty_for_torque(MOTOR, torque, speed)


def play_for(r, label, script, frames, **kwargs):
    """Play `script` for `frames` board frames, then normal frames again."""
    r.board.play(label, script, **kwargs)
    assert r.run_until(lambda: len(r.board.frames_sent(label)) >= frames, 20.0), f"the board did not play {label}"
    r.board.play(label + "/after")


# ---------------------------------------------------------------------------------- 1
def test_encoder_glitch_is_dropped_and_a_run_of_them_rezeroes_with_the_motor_off(rig):
    r = rig()
    board = r.board
    r.wait_running(torque=0.0)
    t_start = r.now

    def one_glitch(j, f):
        if j == 0:
            f["count1"] = (f["count1"] + 30000) & 0xFFFF
        return [p.encode_board(**f)]
    play_for(r, "one", one_glitch, 200)
    r.wait_diag(lambda d: d.get("implausible_frames") == "1")
    assert r.last_diag()["reference_losses"] == "0"              # one glitch is not a lost reference

    def runaway(j, f):                                           # 30000 counts per frame for 0.3 s
        f["count1"] = (f["count1"] + 30000 * (j + 1)) & 0xFFFF
        return [p.encode_board(**f)]
    play_for(r, "runaway", runaway, 300)
    r.wait_diag(lambda d: int(d.get("reference_losses", 0)) >= 1)
    # zeroed again, but the angles now count from wherever the arm stood: no driving toward
    # a target until the user re-homes the arm, and the status says so
    assert r.run_until(lambda: r.status[-1].startswith(REHOME), 10.0), r.status
    r.run_for(0.5)
    assert r.status[-1].startswith(REHOME) and "board/reset" in r.status[-1]
    assert r.diagnostics[-1][0] == DiagnosticStatus.ERROR

    after = [rec for rec in board.records() if rec.t >= t_start]
    assert after and not any(rec.drives_motor for rec in after), \
        [(rec.label, rec.frame.enable, rec.duty) for rec in after if rec.drives_motor][:5]
    assert any(rec.label.startswith("runaway") and rec.is_drive and not rec.frame.enable for rec in after)
    assert any(rec.frame.command == p.CMD_ZERO for rec in board.records(drives_only=False) if rec.t >= t_start)
    # nothing published from an implausible frame: the arm stands still, so do the angles
    states = r.states_since(t_start)
    assert states and max(abs(s[1][0]) for s in states) < 2 * RAD_PER_COUNT
    assert max(abs(s[2][0]) for s in states) < 0.5
    assert any(s.startswith("rezeroing: ") and "implausible" in s for s in r.status), r.status
    lines = [line for line in r.log_lines() if "implausible board frame dropped" in line]
    assert 1 <= len(lines) <= 6, lines                            # throttled, not one per frame
    # re-homed: zeroed at the pose once more, then commands drive again
    board.play("rehomed")
    r.torque = 0.1
    r.node.on_reset()
    assert r.run_until(lambda: r.status[-1] == "running", 10.0), r.status
    assert r.run_until(lambda: any(rec.drives_motor for rec in board.records("rehomed")), 5.0)
    zero = next(rec.t for rec in board.records("rehomed", False) if rec.frame.command == p.CMD_ZERO)
    assert not [rec for rec in board.records("rehomed") if rec.drives_motor and rec.t < zero]


# ---------------------------------------------------------------------------------- 2
def test_board_that_zeroes_itself_midrun_is_rezeroed_not_followed(rig):
    # the arm turns to 6800 counts (9.96 rad) at 5 counts per frame (7.3 rad/s), then stands
    start = {"k": None}
    r = rig(counts_at=lambda k: (0 if start["k"] is None else min(6800, 5 * (k - start["k"])), 0))
    board = r.board
    r.wait_running(torque=0.1)
    start["k"] = board.k
    assert r.run_until(lambda: r.states and abs(r.states[-1][1][0] - 6800 * RAD_PER_COUNT) < 0.01, 10.0)
    r.wait_diag(lambda d: "board_resets" in d)                   # a diagnostics message has come
    resets_before = int(r.last_diag()["board_resets"])
    r.run_for(0.3)
    t_reset = r.now
    board.play("reset")
    board.reset_counters_and_set_zeroed()
    r.wait_diag(lambda d: int(d.get("board_resets", 0)) > resets_before)
    assert r.run_until(lambda: r.status[-1].startswith(REHOME) and r.now - t_reset > 0.5, 10.0), r.status
    r.run_for(0.3)
    drives = [rec for rec in board.records("reset")]
    assert drives and not [rec for rec in drives if rec.drives_motor]      # not re-homed: no driving
    assert any(not rec.frame.enable for rec in drives)          # the motor was switched off
    states = r.states_since(t_reset)
    assert states and max(abs(s[2][0]) for s in states) < 0.5   # no velocity from the jump
    assert all(abs(s[1][0]) < 2 * RAD_PER_COUNT or abs(s[1][0] - 6800 * RAD_PER_COUNT) < 0.01 for s in states)
    assert any(s.startswith("rezeroing: board reset") and "ZEROED" in s for s in r.status), r.status


def test_board_that_restarts_and_keeps_streaming_is_noticed_and_rezeroed(rig):
    r = rig()
    board = r.board
    r.wait_running(torque=0.1)
    r.wait_diag(lambda d: bool(d))      # diagnostics are flowing before the fault
    n_diag = len(r.diagnostics)
    board.play("restart")
    board.restart_keep_streaming()
    r.wait_diag(lambda d: int(d.get("board_resets", 0)) >= 1)
    assert r.run_until(lambda: any(rec.frame.command == p.CMD_ZERO for rec in board.records("restart", False)), 10.0)
    assert r.run_until(lambda: r.status[-1].startswith(REHOME), 10.0), r.status
    r.run_for(0.3)
    assert not [rec for rec in board.records("restart") if rec.frame.enable]   # not re-homed: bridge off
    r.node.on_reset()
    assert r.run_until(lambda: r.status[-1] == "running", 10.0), r.status
    assert r.run_until(lambda: any(rec.applied and rec.frame.enable for rec in board.records("restart")), 10.0)
    recs = board.records("restart", drives_only=False)
    first_off = next(i for i, rec in enumerate(recs) if rec.is_drive and not rec.frame.enable)
    zero = next(i for i, rec in enumerate(recs) if rec.frame.command == p.CMD_ZERO)
    assert first_off < zero
    assert not [rec for rec in recs[first_off:zero] if rec.is_drive and rec.frame.enable]   # no ENABLE until ZERO
    assert any(s.startswith("rezeroing: board reset") and "ENABLED" in s for s in r.status), r.status
    r.run_for(0.3)                      # the next diagnostics message reports the error
    assert DiagnosticStatus.ERROR in r.levels_since(n_diag)


# ---------------------------------------------------------------------------------- 3
def test_first_drive_after_a_gap_is_duty_zero_not_the_duty_from_before(rig):
    r = rig()
    board = r.board
    r.wait_running(torque=0.3)
    assert r.run_until(lambda: any(rec.duty == duty(0.3) for rec in board.records()), 5.0)
    r.torque = 0.0
    play_for(r, "silent", lambda j, f: [], 500)             # 0.5 s without frames, 0 N m commanded
    assert r.run_until(lambda: len(board.records("silent/after")) >= 20, 10.0), r.log()
    back = board.records("silent/after")
    assert not back[0].frame.enable or back[0].duty == 0
    assert not [rec.duty for rec in back if rec.drives_motor]
    r.run_for(0.3)
    assert int(r.last_diag().get("gaps", 0)) >= 1


def test_duty_zero_once_no_frame_came_for_a_period_plus_the_margin(rig):
    r = rig()
    board = r.board
    r.wait_running(torque=0.3)
    play_for(r, "silent", lambda j, f: [], 300)
    last_frame = board.frames_sent("silent")[0].t - PERIOD     # the last intact frame before the silence
    margin = r.node.config.sample_margin
    silent = board.records("silent")
    driving = [rec for rec in silent if rec.drives_motor]
    # the held duty until one period plus the margin after the last frame, then duty 0, exactly
    assert driving and driving[-1].t <= last_frame + PERIOD + margin + 1e-4
    after = [rec for rec in silent if rec.is_drive and rec.t > last_frame + PERIOD + margin + 2e-4]
    assert after and not [rec for rec in after if rec.drives_motor]


# ---------------------------------------------------------------------------------- 4
def test_no_drive_while_blind_inside_noise(rig):
    r = rig()
    board = r.board
    r.wait_running(torque=0.3)
    noise = bytes([0x00, 0x5A, 0xFF, 0x13, 0x37, 0x42, 0x00, 0x99, 0x01, 0x02])   # no 0xA5: never a frame

    def noisy(j, f):
        return [p.encode_board(**f)] if j % 240 == 0 else [noise]   # one intact frame every 240 ms
    play_for(r, "noise", noisy, 1500)
    sent = board.frames_sent("noise")
    second_intact = next(f for f in sent if f.j == 240)
    during = board.records("noise")
    # after the board sent the second intact frame of the noise, the newest sample the driver
    # can have had is 240 ms old, or a lone frame that no second frame confirmed: duty 0 (the
    # old driver, with link_timeout 250 ms, kept driving the held duty through all of it)
    late = [rec for rec in during if rec.intact_before > second_intact.intact_before]
    assert late and not [(rec.frame.enable, rec.duty) for rec in late if rec.drives_motor]
    assert any(not rec.drives_motor for rec in late if rec.is_drive and rec.frame.enable)   # kept alive at 0


# ---------------------------------------------------------------------------------- 5
def test_commands_beyond_max_command_are_refused_and_within_it_clamped(rig):
    step = -34           # the arm turns backwards at 34 counts per frame: -49.8 rad/s (plausible: < 62.8)
    speed = step * RAD_PER_COUNT * 1000.0
    r = rig(counts_at=lambda k: (step * k, 0))
    board = r.board
    r.wait_running(torque=0.0)
    board.play("huge")
    r.torque = 1e308
    r.wait_diag(lambda d: int(d.get("commands_out_of_range", 0)) >= 50)
    huge = board.records("huge")
    # refused: the held 0 N m (its duty at this speed) until the command timeout, then 0
    assert huge and not [rec.duty for rec in huge if rec.drives_motor and rec.duty != duty(0.0, speed)]
    assert not [rec for rec in huge if rec.frame.enable and rec.duty == p.DUTY_FULL_SCALE]
    board.play("ten")
    r.torque = 10.0                    # within max_command (13.4 N m), beyond torque_limit (2.68 N m)
    assert r.run_until(lambda: len(board.records("ten")) >= 50, 10.0)
    clamped = duty(2.68, speed)
    ten = [rec.duty for rec in board.records("ten")[10:] if rec.drives_motor]
    assert ten and all(abs(d - clamped) <= 3 for d in ten), (clamped, ten[:10])
    assert clamped < p.DUTY_FULL_SCALE - 100 and duty(10.0, speed) == p.DUTY_FULL_SCALE   # the clamp shows
    # effort = the torque of the duty the board applied: never beyond the limit (unclamped, duty
    # 2047 at this speed is 3.03 N m), and at it once the board applies the clamped duty
    mark = r.now
    r.run_for(0.2)
    efforts = [s[3][0] for s in r.states_since(mark)]
    assert len(efforts) >= 150 and max(efforts) < 2.68 + 0.01, max(efforts)
    assert all(abs(e - 2.68) < 0.01 for e in efforts), efforts[:10]
    r.wait_diag(lambda d: int(d.get("commands_clamped", 0)) >= 1)


# ---------------------------------------------------------------------------------- 6
def test_watchdog_stuck_while_driving_is_an_error(rig):
    r = rig()
    board = r.board
    r.wait_running(torque=0.2)

    def stuck(j, f):
        f["flags"] |= p.FLAG_WATCHDOG
        f["duty"] = 0
        return [p.encode_board(**f)]
    board.play("stuck", stuck)
    r.wait_diag(lambda d: int(d.get("host_link_failures", 0)) >= 1)
    assert r.run_until(lambda: r.status[-1].startswith("fault: ") and "host->board" in r.status[-1], 5.0), r.status
    assert r.run_until(lambda: r.diagnostics[-1][0] == DiagnosticStatus.ERROR, 5.0)
    board.play("cleared")
    assert r.run_until(lambda: r.status[-1] == "running", 10.0), r.status


def test_a_toggling_watchdog_is_logged_once_a_second_with_a_count(rig):
    r = rig()
    r.wait_running(torque=0.2)

    def toggling(j, f):
        if j % 2 == 0:
            f["flags"] |= p.FLAG_WATCHDOG
            f["duty"] = 0
        return [p.encode_board(**f)]
    t0 = r.now
    play_for(r, "toggle", toggling, 1000)
    r.wait_diag(lambda d: int(d.get("board_watchdog_trips", 0)) >= 500)
    r.run_for(1.2)
    seconds = r.now - t0
    lines = [line for line in r.log_lines() if "board watchdog tripped" in line]
    # log_throttle 1 s: a line a second at most (not one per trip, 500 a second)
    assert 1 <= len(lines) <= seconds / 1.0 + 1, (seconds, lines)
    assert any(re.search(r"\(\d\d+ more in the", line) for line in lines), lines     # with a count
    assert any(s.startswith("degraded: board watchdog") for s in r.status), r.status


# ---------------------------------------------------------------------------------- 7
def test_duplicates_and_backward_steps_are_dropped_and_the_velocity_stays_right(rig):
    step = 5
    r = rig(counts_at=lambda k: (step * k, 0))
    r.wait_running(torque=0.0)
    speed = step * RAD_PER_COUNT * 1000.0                       # 7.33 rad/s
    r.run_for(0.3)

    def duplicates(j, f):
        frame = p.encode_board(**f)
        return [frame, frame] if j % 10 == 0 else [frame]
    t0 = r.now
    play_for(r, "dup", duplicates, 300)
    sent = {}

    def backward(j, f):
        sent[j] = dict(f)
        frame = p.encode_board(**f)
        if j % 50 == 10:
            return [frame, p.encode_board(**sent[j - 5])]          # a frame from 5 ms ago
        return [frame]
    play_for(r, "back", backward, 500)
    r.run_for(0.3)
    states = r.states_since(t0)
    positions = [s[1][0] for s in states]
    assert len(states) > 1000 and all(b > a for a, b in zip(positions, positions[1:])), "a frame was published twice"
    # a duplicate or backward step taken for 255 lost frames would give dt 256 ms and most
    # velocities far too low; every one is the arm's speed
    velocities = [s[2][0] for s in states]
    assert all(abs(v - speed) < 0.01 * speed for v in velocities), (speed, min(velocities), max(velocities))
    d = r.last_diag()
    assert int(d["duplicate_frames"]) >= 30 and int(d["out_of_order_frames"]) >= 10
    assert int(d["dropped_frames"]) == 0


def test_a_board_streaming_three_times_too_fast_is_flagged_and_the_motor_is_off(rig):
    r = rig(counts_at=lambda k: (k, 0))                          # one count per frame
    board = r.board
    r.wait_running(torque=0.2)
    board.play("fast", rate_factor=3.0)                          # 3000 frames/s: 3 counts per ms, 4.4 rad/s
    r.wait_diag(lambda d: int(d.get("rate_mismatches", 0)) >= 1)
    assert r.run_until(lambda: r.status[-1].startswith("fault: board streams"), 5.0), r.status
    t_flag = r.now
    r.run_for(1.3)                # a whole rate window at 3x: the velocity's dt is the observed one
    late = [rec for rec in board.records("fast") if rec.t > t_flag]
    assert late and not [rec for rec in late if rec.drives_motor]
    assert any(rec.frame.command == p.CMD_CONFIGURE for rec in board.records("fast", drives_only=False))
    # one count per frame, so the speed is the frame rate in counts/s: dt is 1 / the observed
    # rate, not the configured 1 ms (which would give 1.47 rad/s)
    observed = float(r.last_diag()["observed_stream_rate_hz"])
    assert abs(observed - 3000.0) < 30.0, observed
    velocities = [s[2][0] for s in r.states_since(r.now - 0.3)]
    assert velocities and all(abs(v - observed * RAD_PER_COUNT) < 0.02 * observed * RAD_PER_COUNT
                              for v in velocities), (observed * RAD_PER_COUNT, velocities[:5])


# ---------------------------------------------------------------------------------- the command watchdog
def test_command_watchdog_sends_duty_zero_to_reach_the_board_by_the_timeout(rig):
    r = rig()
    board = r.board
    r.wait_running(torque=0.05)
    r.run_for(0.4)
    # non-finite commands are refused: they neither reach the board nor keep the motor going
    for k in range(60):                                   # 0.3 s of NaN, +inf, -inf every 5 ms
        r.torque = (math.nan, math.inf, -math.inf)[k % 3]
        r.run_for(r.command_period)
    last_command = max(t for t, torque in r.commands if math.isfinite(torque))
    drives = board.records()
    zero = next(rec for rec in drives if rec.t > last_command and rec.duty == 0)
    late = zero.t - last_command
    # sent one host frame time and half a period before the timeout, so that at 115200 baud the
    # board has it by then; exactly then, in virtual time
    frame_time = r.node.config.host_frame_time
    assert abs(late - (COMMAND_TIMEOUT - frame_time - 0.5 * PERIOD)) < 1e-6, late
    assert late + frame_time <= COMMAND_TIMEOUT
    assert not [rec for rec in drives if rec.t > zero.t and rec.duty != 0]
    assert not [rec for rec in drives if last_command < rec.t < zero.t and rec.duty == 0]   # it drove until then
    # keep-alive frames: the board's own watchdog never tripped while the driver drove
    assert board.fw.watchdog_trips == 0
    r.run_for(0.3)
    d = r.last_diag()
    assert int(d["commands_rejected"]) >= 50 and int(d["command_timeouts"]) == 1, d
    assert abs(float(d["frame_rate_hz"]) - 1000.0) < 5.0 and d["bad_frames"] == "0"


# ---------------------------------------------------------------------------------- S6 wiring faults
# The faults that run a motor away on a first bring-up (session.py S6, wiring.py).  Each:
# the shoulder commanded 0.3 N m, motor off (DRIVE without ENABLE) within 0.5 s of board
# time, one ERROR line naming the likely cause, board/status "fault: ...", diagnostics
# ERROR, no ENABLE again until board/reset; and the same status text in both forms.
SEEN_STATUS = {}
M11 = 0.0                                       # set below: the shoulder's inertia, elbow straight


def _m11():
    from underact_core.model import PROTOTYPE_ARM, mass_matrix
    return mass_matrix(PROTOTYPE_ARM, 0.0)[0]


def _counts(q):
    return math.floor(q / RAD_PER_COUNT)


def wiring_fault(r, label, script=None, torque=0.3):
    """Start the fault at the next frame, commanding `torque`; returns (the virtual time it
    started, the diagnostics count then)."""
    board = r.board
    r.wait_running(torque=0.0)
    r.run_for(0.2)
    n_diag = len(r.diagnostics)
    t0 = r.now
    board.play(label, script) if script else board.play(label)
    r.torque = torque
    return t0, n_diag


def assert_off_and_latched(r, label, t0, n_diag, words, cause, kind):
    board = r.board
    assert r.run_until(lambda: any(rec.is_drive and not rec.frame.enable for rec in board.records(label)), 0.5), \
        f"motor still on 0.5 s after the fault\n{r.log()}"
    off = next(rec.t for rec in board.records(label) if rec.is_drive and not rec.frame.enable)
    assert off - t0 <= 0.5
    r.run_for(0.6)                                           # a diagnostics message or two, and no re-enable
    assert not [rec for rec in board.records(label) if rec.t > off and rec.frame.enable]
    errors = [text for _, level, text in r.events if level == "error" and words in text]
    assert len(errors) == 1 and cause in errors[0], r.log()
    status = r.status[-1]
    assert status.startswith("fault: ") and words in status, r.status
    assert DiagnosticStatus.ERROR in r.levels_since(n_diag) and r.diagnostics[-1][0] == DiagnosticStatus.ERROR
    assert int(r.last_diag()[kind]) == 1 and int(r.last_diag()["wiring_faults"]) == 1
    other = SEEN_STATUS.setdefault(label, (r.form, status))
    assert other[1] == status, f"{other[0]}: {other[1]!r}\n{r.form}: {status!r}"     # one text, both forms
    return off


def assert_reset_drives_again(r, label):
    board = r.board
    board.play(label + "/reset")
    r.torque = 0.05
    r.node.on_reset()
    assert r.run_until(lambda: any(rec.drives_motor for rec in board.records(label + "/reset")), 2.0), r.log()
    assert not r.status[-1].startswith("fault: ")


def test_a_frozen_shoulder_encoder_turns_the_motor_off(rig):
    r = rig(wiring=True)                              # the counter stands: the arm at rest, then frozen
    t0, n_diag = wiring_fault(r, "frozen")
    assert_off_and_latched(r, "frozen", t0, n_diag, "shoulder encoder frozen", "loose encoder cable",
                           "frozen_encoder")
    # the board reset the fault only by the user's word; the arm stands, so 0.05 N m (under
    # the friction allowance) does not trip it again
    assert_reset_drives_again(r, "frozen")
    r.run_for(0.5)
    assert int(r.last_diag()["wiring_faults"]) == 1


def test_a_shoulder_running_against_its_torque_turns_the_motor_off(rig):
    # motor leads swapped: the arm accelerates backwards at 0.3 N m / m11 until the back-EMF
    # (twice the damping, with the host compensating the wrong way) holds it at 5 rad/s
    start = {"k": None}
    a = 0.3 / _m11()

    def q_at(k):
        if start["k"] is None or k <= start["k"]:
            return 0.0
        t = (k - start["k"]) * PERIOD
        v, t1 = 5.0, 5.0 / a
        return -(0.5 * a * t * t if t < t1 else 0.5 * a * t1 * t1 + v * (t - t1))
    r = rig(wiring=True, counts_at=lambda k: (_counts(q_at(k)), 0))
    t0, n_diag = wiring_fault(r, "reversed")
    start["k"] = r.board.k
    assert_off_and_latched(r, "reversed", t0, n_diag, "shoulder does not follow the applied torque",
                           "motor leads or encoder channels swapped", "reversed_sign")


def test_a_board_that_ignores_the_commanded_duty_turns_the_motor_off(rig):
    # the board applies (and reports) duty 1800 whatever is commanded; the arm follows that duty
    start = {"k": None}
    torque = MOTOR.link_torque(1800 / p.DUTY_FULL_SCALE * MOTOR.supply_voltage, 0.0)
    a = torque / _m11()

    def q_at(k):
        if start["k"] is None or k <= start["k"]:
            return 0.0
        t = (k - start["k"]) * PERIOD
        return 0.5 * a * min(t, 0.02) ** 2 + (a * 0.02) * max(0.0, t - 0.02)

    def ignoring(j, f):
        if f["flags"] & p.FLAG_ENABLED and not f["flags"] & p.FLAG_WATCHDOG:
            f["duty"] = 1800
        return [p.encode_board(**f)]
    r = rig(wiring=True, counts_at=lambda k: (_counts(q_at(k)), 0))
    t0, n_diag = wiring_fault(r, "ignoring", ignoring)
    start["k"] = r.board.k
    off = assert_off_and_latched(r, "ignoring", t0, n_diag, "board reports duty 1800",
                                 "not applying the DRIVE frames", "duty_not_applied")
    assert off - t0 <= 0.05                                   # 10 frames past the latency window


def test_full_frames_of_a_board_that_applies_the_duty_never_trip_the_wiring_checks(rig):
    # the arm at rest under 0.05 N m (below the friction allowance): nothing moves, nothing trips
    r = rig(wiring=True)
    r.wait_running(torque=0.05)
    r.run_for(1.0)
    d = r.last_diag()
    assert int(d["wiring_faults"]) == 0 and r.status[-1] == "running"
