"""Issue 8: the real board_driver node over a pty against a scripted board that sends
CRC-valid but wrong frames (tests/scripted_board.py).  One test per fault of the issue.

Assertions are on the DRIVE frames the driver writes (ENABLE bit and duty), on what it
publishes (joint_states, board/status, diagnostics) and on its log, never on timing:
waits are generous timeouts for things to happen.  The scripted arm stands still unless a
test moves it, so the duty the motor model gives for a command is known exactly.
"""
import re
import threading
import time
from pathlib import Path

import pytest

rclpy = pytest.importorskip("rclpy")

from std_msgs.msg import Float64                             # noqa: E402
from diagnostic_msgs.msg import DiagnosticStatus             # noqa: E402

from underact_core.model import DCMotor                      # noqa: E402
from underact_board_driver import protocol as p              # noqa: E402
from underact_board_driver.drive import duty_for_torque      # noqa: E402
from underact_board_driver.encoders import SHOULDER_ENCODER  # noqa: E402
from underact_testing.board import board_probe_collector
from underact_testing.waiting import wait_for          # noqa: E402
from underact_bringup.processes import NodeSpec, ProcessGroup  # noqa: E402

from scripted_board import ScriptedBoard                     # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
DRIVER_CONFIG = ROOT / "config" / "board_driver.yaml"
MOTOR = DCMotor()
RAD_PER_COUNT = SHOULDER_ENCODER.radians_per_count


class Probe:
    """Publishes torque_command at 200 Hz from a thread; a Collector keeps what the driver
    publishes, which this reads as tuples (converted once each, as they come)."""

    def __init__(self):
        self.collector = board_probe_collector("safety_test_probe")
        self.pub = self.collector.publisher("torque_command")
        self.lock = threading.Lock()
        self._seen = {"joint_states": [], "board/status": [], "diagnostics": []}
        self.torque = None
        self.running = True
        self.thread = threading.Thread(target=self.command_loop, daemon=True)
        self.thread.start()

    def command_loop(self):
        while self.running:
            if self.torque is not None:
                self.pub.publish(Float64(data=float(self.torque)))
            time.sleep(0.005)

    _CONVERT = {
        # last: the driver's stamp on the monotonic clock (when the driver published it; this
        # process may take a message late when its threads are starved)
        "joint_states": lambda t, m: (t, tuple(m.position), tuple(m.velocity), tuple(m.effort),
                                      m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 - (time.time() - time.monotonic())),
        "board/status": lambda t, m: m.data,
        "diagnostics": lambda t, m: (m.status[0].level, {kv.key: kv.value for kv in m.status[0].values}),
    }

    def _converted(self, topic):
        with self.lock:
            done = self._seen[topic]
            done.extend(self._CONVERT[topic](t, m) for t, m in self.collector.timed(topic, len(done)))
            return done

    @property
    def states(self):
        """(receive time, position, velocity, effort, driver stamp) per joint_states."""
        return self._converted("joint_states")

    @property
    def status(self):
        """board/status texts."""
        return self._converted("board/status")

    @property
    def diagnostics(self):
        """(level, values) per diagnostics message."""
        return self._converted("diagnostics")

    def states_since(self, t):
        return [s for s in self.states if s[0] >= t]

    def last_diag(self):
        diagnostics = self.diagnostics
        return diagnostics[-1][1] if diagnostics else {}

    def levels_since(self, n):
        return [lvl for lvl, _ in self.diagnostics[n:]]

    def close(self):
        self.running = False
        self.thread.join(timeout=2)
        self.collector.close()


@pytest.fixture(scope="module")
def ros():
    mine = not rclpy.ok()
    if mine:
        rclpy.init()
    yield
    if mine:
        rclpy.shutdown()


class Rig:
    def __init__(self, tmp_path, probe, counts_at=lambda k: (0, 0)):
        self.probe = probe
        self.board = ScriptedBoard(str(tmp_path / "board"), counts_at)
        self.group = ProcessGroup(output=open(tmp_path / "driver.log", "w"))
        self.group.start(NodeSpec("underact_board_driver", "board_driver", params_files=[DRIVER_CONFIG],
                                  params={"port": self.board.link, "diagnostics_period": 0.25}))

    def log_lines(self):
        return list(self.group.lines.get("board_driver", []))

    def log(self):
        return "\n".join(self.log_lines())

    def wait_running(self, torque=0.0, drives=20):
        """Until the driver runs and the board has applied `drives` DRIVE frames with ENABLE."""
        self.probe.torque = torque
        ok = wait_for(lambda: len([r for r in self.board.records() if r.applied and r.frame.enable]) >= drives
                        and self.probe.status and self.probe.status[-1] == "running", 20.0)
        assert ok, f"the driver never ran: {self.probe.status}\n{self.log()}"

    def wait_diag(self, predicate, timeout=10.0):
        ok = wait_for(lambda: predicate(self.probe.last_diag()), timeout)
        assert ok, f"diagnostics never showed it: {self.probe.last_diag()}\n{self.log()}"

    def stop(self):
        self.probe.torque = None
        self.group.stop()
        self.board.close()


@pytest.fixture
def rig(ros, tmp_path):
    made = []

    def make(**kwargs):
        probe = Probe()
        r = Rig(tmp_path, probe, **kwargs)
        made.append(r)
        return r
    yield make
    for r in made:
        r.stop()
        r.probe.close()


def duty(torque, speed=0.0):
    return duty_for_torque(MOTOR, torque, speed)


def play_for(board, label, script, frames, **kwargs):
    """Play `script` for `frames` board frames, then normal frames again."""
    board.play(label, script, **kwargs)
    assert wait_for(lambda: len(board.frames_sent(label)) >= frames, 20.0), f"the board did not play {label}"
    board.play(label + "/after")


# ---------------------------------------------------------------------------------- 1
def test_encoder_glitch_is_dropped_and_a_run_of_them_rezeroes_with_the_motor_off(rig):
    r = rig()
    board, probe = r.board, r.probe
    r.wait_running(torque=0.0)
    t_start = time.monotonic()

    def one_glitch(j, f):
        if j == 0:
            f["count1"] = (f["count1"] + 30000) & 0xFFFF
        return [p.encode_board(**f)]
    play_for(board, "one", one_glitch, 200)
    r.wait_diag(lambda d: d.get("implausible_frames") == "1")
    assert r.probe.last_diag()["reference_losses"] == "0"        # one glitch is not a lost reference

    def runaway(j, f):                                           # 30000 counts per frame for 0.3 s
        f["count1"] = (f["count1"] + 30000 * (j + 1)) & 0xFFFF
        return [p.encode_board(**f)]
    play_for(board, "runaway", runaway, 300)
    r.wait_diag(lambda d: int(d.get("reference_losses", 0)) >= 1)
    assert wait_for(lambda: probe.status[-1] == "running", 10.0), probe.status
    time.sleep(0.3)

    after = [rec for rec in board.records() if rec.t >= t_start]
    assert after and not any(rec.drives_motor for rec in after), \
        [(rec.label, rec.frame.enable, rec.duty) for rec in after if rec.drives_motor][:5]
    assert any(rec.label.startswith("runaway") and rec.is_drive and not rec.frame.enable for rec in after)
    assert any(rec.frame.command == p.CMD_ZERO for rec in board.records(drives_only=False) if rec.t >= t_start)
    # nothing published from an implausible frame: the arm stands still, so do the angles
    states = probe.states_since(t_start)
    assert states and max(abs(s[1][0]) for s in states) < 2 * RAD_PER_COUNT
    assert max(abs(s[2][0]) for s in states) < 0.5
    assert any(s.startswith("rezeroing: ") and "implausible" in s for s in probe.status), probe.status
    lines = [line for line in r.log_lines() if "implausible board frame dropped" in line]
    assert 1 <= len(lines) <= 6, lines                            # throttled, not one per frame


# ---------------------------------------------------------------------------------- 2
def test_board_that_zeroes_itself_midrun_is_rezeroed_not_followed(rig):
    # the arm turns to 6800 counts (9.96 rad) at 5 counts per frame (7.3 rad/s), then stands
    start = {"k": None}
    r = rig(counts_at=lambda k: (0 if start["k"] is None else min(6800, 5 * (k - start["k"])), 0))
    board, probe = r.board, r.probe
    r.wait_running(torque=0.1)
    start["k"] = board.k
    assert wait_for(lambda: probe.states and abs(probe.states[-1][1][0] - 6800 * RAD_PER_COUNT) < 0.01, 10.0)
    r.wait_diag(lambda d: "board_resets" in d)                   # a diagnostics message has come
    resets_before = int(r.probe.last_diag()["board_resets"])
    time.sleep(0.3)
    t_reset = time.monotonic()
    board.play("reset")
    board.reset_counters_and_set_zeroed()
    r.wait_diag(lambda d: int(d.get("board_resets", 0)) > resets_before)
    assert wait_for(lambda: probe.status[-1] == "running" and time.monotonic() - t_reset > 0.5, 10.0), probe.status
    time.sleep(0.3)
    expected = duty(0.1)
    drives = [rec for rec in board.records("reset")]
    wrong = [(rec.frame.enable, rec.duty) for rec in drives if rec.drives_motor and rec.duty != expected]
    assert drives and not wrong, wrong[:5]
    assert any(not rec.frame.enable for rec in drives)          # the motor was switched off
    states = probe.states_since(t_reset)
    assert states and max(abs(s[2][0]) for s in states) < 0.5   # no velocity from the jump
    assert all(abs(s[1][0]) < 2 * RAD_PER_COUNT or abs(s[1][0] - 6800 * RAD_PER_COUNT) < 0.01 for s in states)
    assert any(s.startswith("rezeroing: board reset") and "ZEROED" in s for s in probe.status), probe.status


def test_board_that_restarts_and_keeps_streaming_is_noticed_and_rezeroed(rig):
    r = rig()
    board, probe = r.board, r.probe
    r.wait_running(torque=0.1)
    r.wait_diag(lambda d: bool(d))      # diagnostics are flowing to the probe before the fault
    n_diag = len(probe.diagnostics)
    board.play("restart")
    board.restart_keep_streaming()
    r.wait_diag(lambda d: int(d.get("board_resets", 0)) >= 1)
    assert wait_for(lambda: any(rec.frame.command == p.CMD_ZERO for rec in board.records("restart", False)), 10.0)
    assert wait_for(lambda: probe.status[-1] == "running", 10.0), probe.status
    assert wait_for(lambda: any(rec.applied and rec.frame.enable for rec in board.records("restart")), 10.0)
    recs = board.records("restart", drives_only=False)
    first_off = next(i for i, rec in enumerate(recs) if rec.is_drive and not rec.frame.enable)
    zero = next(i for i, rec in enumerate(recs) if rec.frame.command == p.CMD_ZERO)
    assert first_off < zero
    assert not [rec for rec in recs[first_off:zero] if rec.is_drive and rec.frame.enable]   # no ENABLE until ZERO
    assert any(s.startswith("rezeroing: board reset") and "ENABLED" in s for s in probe.status), probe.status
    assert DiagnosticStatus.ERROR in probe.levels_since(n_diag)


# ---------------------------------------------------------------------------------- 3
def test_first_drive_after_a_gap_is_duty_zero_not_the_duty_from_before(rig):
    r = rig()
    board, probe = r.board, r.probe
    r.wait_running(torque=0.3)
    assert wait_for(lambda: any(rec.duty == duty(0.3) for rec in board.records()), 5.0)
    probe.torque = 0.0
    play_for(board, "silent", lambda j, f: [], 500)         # 0.5 s without frames, 0 N m commanded
    assert wait_for(lambda: len(board.records("silent/after")) >= 20, 10.0), r.log()
    back = board.records("silent/after")
    assert not back[0].frame.enable or back[0].duty == 0
    assert not [rec.duty for rec in back if rec.drives_motor]
    assert int(probe.last_diag().get("gaps", 0)) >= 1


# ---------------------------------------------------------------------------------- 4
def test_no_drive_while_blind_inside_noise(rig):
    r = rig()
    board, probe = r.board, r.probe
    r.wait_running(torque=0.3)
    noise = bytes([0x00, 0x5A, 0xFF, 0x13, 0x37, 0x42, 0x00, 0x99, 0x01, 0x02])   # no 0xA5: never a frame

    def noisy(j, f):
        return [p.encode_board(**f)] if j % 240 == 0 else [noise]   # one intact frame every 240 ms
    play_for(board, "noise", noisy, 1500)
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
    board, probe = r.board, r.probe
    r.wait_running(torque=0.0)
    board.play("huge")
    probe.torque = 1e308
    r.wait_diag(lambda d: int(d.get("commands_out_of_range", 0)) >= 50)
    huge = board.records("huge")
    # refused: the held 0 N m (its duty at this speed) until the command timeout, then 0
    assert huge and not [rec.duty for rec in huge if rec.drives_motor and rec.duty != duty(0.0, speed)]
    assert not [rec for rec in huge if rec.frame.enable and rec.duty == p.DUTY_FULL_SCALE]
    board.play("ten")
    probe.torque = 10.0                # within max_command (13.4 N m), beyond torque_limit (2.68 N m)
    assert wait_for(lambda: len(board.records("ten")) >= 50, 10.0)
    clamped = duty(2.68, speed)
    ten = [rec.duty for rec in board.records("ten")[10:] if rec.drives_motor]
    assert ten and all(abs(d - clamped) <= 3 for d in ten), (clamped, ten[:10])
    assert clamped < p.DUTY_FULL_SCALE - 100 and duty(10.0, speed) == p.DUTY_FULL_SCALE   # the clamp shows
    # effort = the torque of the duty the board applied: never beyond the limit (unclamped, duty
    # 2047 at this speed is 3.03 N m), and at it while the board applies the driver's duty (on a
    # starved machine the board's watchdog may zero some)
    # the states the driver stamped after that (this process may take older ones late)
    mark = time.monotonic()
    assert wait_for(lambda: len([s for s in probe.states if s[4] >= mark]) >= 100, 10.0)
    efforts = [s[3][0] for s in probe.states if s[4] >= mark]
    assert efforts and max(efforts) < 2.68 + 0.01, max(efforts)
    assert sum(1 for e in efforts if abs(e - 2.68) < 0.01) > len(efforts) / 2, efforts[:10]
    r.wait_diag(lambda d: int(d.get("commands_clamped", 0)) >= 1)


# ---------------------------------------------------------------------------------- 6
def test_watchdog_stuck_while_driving_is_an_error(rig):
    r = rig()
    board, probe = r.board, r.probe
    r.wait_running(torque=0.2)

    def stuck(j, f):
        f["flags"] |= p.FLAG_WATCHDOG
        f["duty"] = 0
        return [p.encode_board(**f)]
    board.play("stuck", stuck)
    r.wait_diag(lambda d: int(d.get("host_link_failures", 0)) >= 1)
    assert wait_for(lambda: probe.status[-1].startswith("fault: ") and "host->board" in probe.status[-1], 5.0), \
        probe.status
    assert wait_for(lambda: probe.diagnostics[-1][0] == DiagnosticStatus.ERROR, 5.0)
    board.play("cleared")
    assert wait_for(lambda: probe.status[-1] == "running", 10.0), probe.status


def test_a_toggling_watchdog_is_logged_once_a_second_with_a_count(rig):
    r = rig()
    board, probe = r.board, r.probe
    r.wait_running(torque=0.2)

    def toggling(j, f):
        if j % 2 == 0:
            f["flags"] |= p.FLAG_WATCHDOG
            f["duty"] = 0
        return [p.encode_board(**f)]
    t0 = time.monotonic()
    play_for(board, "toggle", toggling, 1000)
    r.wait_diag(lambda d: int(d.get("board_watchdog_trips", 0)) >= 400)
    time.sleep(1.2)
    seconds = time.monotonic() - t0
    lines = [line for line in r.log_lines() if "board watchdog tripped" in line]
    # log_throttle 1 s: a line a second at most (the old driver wrote one per trip, 500 a second)
    assert 1 <= len(lines) <= seconds / 1.0 + 2, (seconds, lines)
    assert any(re.search(r"\(\d\d+ more in the", line) for line in lines), lines     # with a count
    assert any(s.startswith("degraded: board watchdog") for s in probe.status), probe.status


# ---------------------------------------------------------------------------------- 7
def test_duplicates_and_backward_steps_are_dropped_and_the_velocity_stays_right(rig):
    step = 5
    r = rig(counts_at=lambda k: (step * k, 0))
    board, probe = r.board, r.probe
    r.wait_running(torque=0.0)
    speed = step * RAD_PER_COUNT * 1000.0                       # 7.33 rad/s
    time.sleep(0.3)

    def duplicates(j, f):
        frame = p.encode_board(**f)
        return [frame, frame] if j % 10 == 0 else [frame]
    t0 = time.monotonic()
    play_for(board, "dup", duplicates, 300)
    sent = {}

    def backward(j, f):
        sent[j] = dict(f)
        frame = p.encode_board(**f)
        if j % 50 == 10:
            return [frame, p.encode_board(**sent[j - 5])]          # a frame from 5 ms ago
        return [frame]
    play_for(board, "back", backward, 500)
    time.sleep(0.3)
    states = probe.states_since(t0 + 0.05)
    positions = [s[1][0] for s in states]
    assert len(states) > 200 and all(b > a for a, b in zip(positions, positions[1:])), "a frame was published twice"
    # the old driver took each duplicate and backward step for 255 lost frames: dt 256 ms and
    # most velocities far too low.  (A starved driver that read no frame for 100 ms starts
    # its estimate again, so a few may be low here too.)
    velocities = [s[2][0] for s in states]
    right = [v for v in velocities if abs(v - speed) < 0.15 * speed]
    assert len(right) > 0.9 * len(velocities), (speed, len(right), len(velocities))
    assert max(velocities) < 1.15 * speed
    d = probe.last_diag()
    assert int(d["duplicate_frames"]) >= 30 and int(d["out_of_order_frames"]) >= 10
    assert int(d["dropped_frames"]) == 0


def test_a_board_streaming_three_times_too_fast_is_flagged_and_the_motor_is_off(rig):
    r = rig(counts_at=lambda k: (k, 0))                          # one count per frame
    board, probe = r.board, r.probe
    r.wait_running(torque=0.2)
    board.play("fast", rate_factor=3.0)                          # 3000 frames/s: 3 counts per ms, 4.4 rad/s
    r.wait_diag(lambda d: int(d.get("rate_mismatches", 0)) >= 1)
    assert wait_for(lambda: probe.status[-1].startswith("fault: board streams"), 5.0), probe.status
    t_flag = time.monotonic()
    time.sleep(1.3)               # a whole rate window at 3x: the velocity's dt is the observed one
    late = [rec for rec in board.records("fast") if rec.t > t_flag]
    assert late and not [rec for rec in late if rec.drives_motor]
    assert any(rec.frame.command == p.CMD_CONFIGURE for rec in board.records("fast", drives_only=False))
    # one count per frame, so the speed is the frame rate in counts/s: the old driver took
    # each frame for 1 ms (1.47 rad/s); now dt is 1 / the observed rate.  (On a starved
    # machine the driver may read fewer frames per second than the board sends.)
    observed = float(probe.last_diag()["observed_stream_rate_hz"])
    assert observed > 1500.0
    speed = observed * RAD_PER_COUNT
    # (a driver starved for part of a rate window sees a lower rate there: wait for a window
    # in which it reads the board at full speed, rather than judging one snapshot)
    def mean_velocity():
        velocities = [s[2][0] for s in probe.states_since(time.monotonic() - 0.3)]
        return sum(velocities) / len(velocities) if velocities else 0.0
    assert wait_for(lambda: 0.8 * speed < mean_velocity() < 1.2 * speed, 10.0), (speed, mean_velocity())
