"""board_driver against board_emulator over a real pty (pyserial on the driver side).

The emulator's trace is the truth (the arm's state at each sample, each host frame the
board applied, in time.monotonic seconds shared by all processes); a probe node in this
process publishes torque commands and reads what the driver publishes.
"""
import contextlib
import math
import signal
import threading
import time
from pathlib import Path

import pytest

pytestmark = [pytest.mark.graph, pytest.mark.pty]

rclpy = pytest.importorskip("rclpy")

from std_msgs.msg import Float64                             # noqa: E402

from underact_board_driver.encoders import ELBOW_ENCODER, SHOULDER_ENCODER  # noqa: E402
from underact_board_driver.emulator.trace import read_trace
from underact_testing.board import EmulatorProcess, board_probe_collector
from underact_testing.waiting import wait_for  # noqa: E402
from underact_board_driver.protocol import CMD_DRIVE          # noqa: E402
from underact_bringup.processes import NodeSpec, ProcessGroup  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
DRIVER_CONFIG = ROOT / "config" / "board_driver.yaml"
PERIOD = 1e-3


class Probe:
    """Publishes torque_command; a Collector keeps joint_states, board/status and diagnostics,
    which this reads as tuples (converted once each, as they come)."""

    def __init__(self):
        self.collector = board_probe_collector("board_test_probe")
        self.pub = self.collector.publisher("torque_command")
        self.lock = threading.Lock()
        self._states, self._status = [], []
        self.last_publish = None

    @staticmethod
    def _state(arrival, msg):
        # last: the driver's stamp on the monotonic clock (this process may take a message
        # late when its threads are starved; the stamp says when the driver published it)
        stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9 - (time.time() - time.monotonic())
        return (arrival, tuple(msg.position), tuple(msg.velocity), tuple(msg.effort), tuple(msg.name), stamp)

    def _converted(self, done, topic, convert):
        with self.lock:
            new = self.collector.timed(topic, len(done))
            done.extend(convert(t, m) for t, m in new)
            return done

    @property
    def states(self):
        """(monotonic receive time, position, velocity, effort, names, driver stamp) per joint_states."""
        return self._converted(self._states, "joint_states", self._state)

    @property
    def status(self):
        return self._converted(self._status, "board/status", lambda t, m: (t, m.data))

    @property
    def diagnostics(self):
        received = self.collector.received("diagnostics", max(0, self.collector.count("diagnostics") - 1))
        return {kv.key: kv.value for kv in received[-1].status[0].values} if received else None

    def publish(self, torque):
        self.pub.publish(Float64(data=float(torque)))
        self.last_publish = time.monotonic()

    def stream(self, torque_of_t, duration, rate=200.0):
        """Publish torque_of_t(elapsed) at `rate` for `duration` seconds (blocking)."""
        t0 = time.monotonic()
        k = 0
        while True:
            now = time.monotonic()
            if now - t0 >= duration:
                return
            self.publish(torque_of_t(now - t0))
            k += 1
            time.sleep(max(0.0, t0 + k / rate - time.monotonic()))

    def stream_until(self, torque_of_t, done, timeout, rate=200.0) -> bool:
        """Publish torque_of_t(elapsed) at `rate` until done() or `timeout` s; returns done()."""
        t0 = time.monotonic()
        k = 0
        while not done():
            if time.monotonic() - t0 >= timeout:
                return done()
            self.publish(torque_of_t(time.monotonic() - t0))
            k += 1
            time.sleep(max(0.0, t0 + k / rate - time.monotonic()))
        return True

    @contextlib.contextmanager
    def commanding(self, torque, period):
        """Publish `torque` every `period` s from a thread while the block runs."""
        stop = threading.Event()

        def keep_commanding():
            while not stop.is_set():
                self.publish(torque)
                time.sleep(period)
        commander = threading.Thread(target=keep_commanding)
        commander.start()
        try:
            yield
        finally:
            stop.set()
            commander.join()

    def latest(self):
        states = self.states
        return states[-1] if states else None

    def states_since(self, t):
        return [s for s in self.states if s[0] >= t]

    def close(self):
        self.collector.close()


@pytest.fixture(scope="module")
def ros():
    mine = not rclpy.ok()      # other test modules may have left the default context running
    if mine:
        rclpy.init()
    yield
    if mine:
        rclpy.shutdown()


@pytest.fixture
def probe(ros):
    p = Probe()
    yield p
    p.close()


class Rig:
    """Emulator + driver processes in a temporary directory."""

    def __init__(self, tmp_path, emulator_args=(), driver_params=None):
        self.dir = tmp_path
        self.link = str(tmp_path / "board")
        self.trace_path = str(tmp_path / "emulator.csv")
        self.drive_log = str(tmp_path / "driver.csv")
        self.emulator = EmulatorProcess(self.link, self.trace_path, *emulator_args)
        self.group = ProcessGroup(output=open(tmp_path / "processes.log", "w"))
        params = {"port": self.link, "trace_file": self.drive_log, "log_period": 1.0}
        params.update(driver_params or {})
        self.driver_spec = NodeSpec("underact_board_driver", "board_driver", params_files=[DRIVER_CONFIG],
                                    params=params)
        self.driver = self.group.start(self.driver_spec)

    def trace(self):
        return read_trace(self.trace_path)

    def log(self):
        return "\n".join(self.group.lines.get("board_driver", [])) + "\n" + "\n".join(self.emulator.lines)

    def stop(self):
        self.group.stop()
        self.emulator.stop()


@pytest.fixture
def rig_factory(tmp_path):
    rigs = []

    def make(**kwargs):
        r = Rig(tmp_path, **kwargs)
        rigs.append(r)
        return r
    yield make
    for r in rigs:
        r.stop()


def wait_for_states(probe, rig, timeout=15.0):
    assert wait_for(lambda: len(probe.states) > 50, timeout), "no joint_states from the driver\n" + rig.log()


def left_safe(trace) -> bool:
    """The board's last host frame is a duty-0 DRIVE with the bridge off, and its newest
    sample shows duty 0 with the bridge off."""
    drives = [a for a in trace.applied if a.command == CMD_DRIVE]
    return (bool(drives) and drives[-1].duty == 0 and not drives[-1].flags & 1
            and bool(trace.samples) and trace.samples[-1].duty == 0 and not trace.samples[-1].flags & 1)


def applied_a_duty(trace, since: float = -math.inf) -> bool:
    """Whether the board applied a DRIVE with ENABLE and a duty other than 0 after `since`
    (a starved driver may send duty 0 for a while: no fresh sample)."""
    return any(a.command == CMD_DRIVE and a.flags & 1 and a.duty != 0 and a.t > since for a in trace.applied)


def first_enabled_drive(trace) -> float:
    """When the board first applied a DRIVE with ENABLE: the driver was running from then on."""
    return next(a.t for a in trace.applied if a.command == CMD_DRIVE and a.flags & 1)


def settle(probe, rig, quiet=0.3, timeout=15.0):
    """Stop commanding (the driver's watchdog then brakes) and wait until both joints are still."""
    def still():
        latest = probe.latest()
        return latest is not None and max(abs(v) for v in latest[2]) < 0.05
    assert wait_for(still, timeout), f"still moving: {probe.latest()}\n{rig.log()}"
    time.sleep(quiet)


def test_angles_and_wrap_around_over_many_turns_both_ways(probe, rig_factory):
    rig = rig_factory()
    wait_for_states(probe, rig)
    assert probe.latest()[4] == ("shoulder", "elbow")
    checks = []
    # up past 17 turns (the 16-bit shoulder counter wraps at 15.3), then down below -4 turns:
    # the motor is driven until the driver's angle gets there (a loaded machine only makes it
    # take longer), then braked
    for torque, far_enough in ((10.0, lambda turns: turns > 17.0), (-10.0, lambda turns: turns < -4.0)):
        t_start = time.monotonic()
        reached = lambda: far_enough(probe.latest()[1][0] / (2 * math.pi))
        assert probe.stream_until(lambda t: torque, reached, timeout=30.0), probe.latest()
        settle(probe, rig)
        moving = probe.states_since(t_start)
        # continuity: no 16-bit unwrap error (a jump of 2 pi x 15.3 turns = 96 rad) between two
        # messages.  How far the arm turned between two messages depends on how long a starved
        # driver or probe paused, so no bound on the step can tell.  Its direction can: driven
        # one way (then braked, which overshoots by far less than a radian), the shoulder only
        # turns that way, while an unwrap error on a forward jump (it needs one of over 48 rad,
        # half the counter) reads as a step of at least 48 rad the other way.
        direction = 1.0 if torque > 0 else -1.0
        backwards = [direction * (a[1][0] - b[1][0]) for a, b in zip(moving, moving[1:])]
        assert max(backwards) < 1.0, max(backwards)
        assert direction * (moving[-1][1][0] - moving[0][1][0]) > 2 * math.pi   # it did turn that way
        # at rest, the driver's angles come to equal the board's to 2 counts.  A starved driver
        # may still be reading older frames, so wait for it; a wrong unwrap never agrees.
        # (Judged at one instant, a run beside three other CPU-bound loads once saw the driver
        # 1.35 rad behind.)
        def reading():
            return rig.trace().state_at(time.monotonic()), probe.latest()

        def agree():
            truth, measured = reading()
            return (abs(measured[1][0] - truth.x[0]) <= 2 * SHOULDER_ENCODER.radians_per_count
                    and abs(measured[1][1] - truth.x[2]) <= 2 * ELBOW_ENCODER.radians_per_count)
        assert wait_for(agree, timeout=15.0, poll=0.2), reading()
        truth, measured = reading()
        checks.append((truth.x[0], measured[1][0]))
    turns_up, turns_down = checks[0][0] / (2 * math.pi), checks[1][0] / (2 * math.pi)
    # the 16-bit shoulder counter (15.3 turns at 4288 counts/rev) wrapped going up and coming back down
    assert turns_up > 16.0 and turns_down < -3.0, (turns_up, turns_down)
    raw = [s.counts[0] for s in rig.trace().samples]
    wraps = sum(1 for a, b in zip(raw, raw[1:]) if abs(b - a) > 32768)
    assert wraps >= 2


def test_board_watchdog_stops_the_motor_when_the_driver_dies(probe, rig_factory):
    # (the driver's own command watchdog, timed exactly, is in test_board_safety_pty.py)
    rig = rig_factory()
    wait_for_states(probe, rig)
    t_start = time.monotonic()
    # command until the board has applied a duty, then a little longer, then kill the driver
    assert probe.stream_until(lambda t: 0.05, lambda: applied_a_duty(rig.trace(), t_start), timeout=30.0), rig.log()
    probe.stream(lambda t: 0.05, 0.1)
    rig.driver.send_signal(signal.SIGKILL)      # no chance to clean up
    rig.driver.wait(timeout=5)
    time.sleep(0.3)
    assert wait_for(lambda: rig.trace().watchdog and rig.trace().watchdog[-1] > t_start, 10.0), \
        "the board watchdog never tripped"
    trace = rig.trace()
    last = [a for a in trace.applied if a.command == CMD_DRIVE][-1]
    trips = [w for w in trace.watchdog if w > last.t]
    assert trips, "the board watchdog never tripped"
    assert 0.1 - 2e-6 <= trips[0] - last.t <= 0.1 + PERIOD   # trace times have 1 us resolution
    after = [s for s in trace.samples if s.t > trips[0]]
    assert after and all(s.duty == 0 and s.flags & 2 for s in after)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_signal_to_the_driver_leaves_the_board_at_duty_zero(probe, rig_factory, sig):
    rig = rig_factory()
    wait_for_states(probe, rig)
    t_start = time.monotonic()
    with probe.commanding(0.2, 0.002):
        # driving: the board applied a duty other than 0 (a starved driver may hold duty 0 for
        # a while when it has no fresh sample)
        assert wait_for(lambda: any(s.duty != 0 for s in rig.trace().samples if s.t > t_start), 20.0), rig.log()
        time.sleep(0.2)
        rig.driver.send_signal(sig)
        code = rig.driver.wait(timeout=10)
    assert code == 0, rig.log()
    # last word: duty 0, bridge off (the emulator may take a while to log it on a busy machine)
    assert wait_for(lambda: left_safe(rig.trace()), 15.0), rig.log()
    assert rig.emulator.stop() == 0
    assert "bridge disabled, duty 0" in rig.emulator.summary()
    assert "Traceback" not in rig.log()


def test_disconnect_keeps_the_motor_off_and_the_driver_reconnects(probe, rig_factory):
    rig = rig_factory(emulator_args=("--disconnect-after", "3.0", "--reconnect-after", "1.5"))
    wait_for_states(probe, rig)
    with probe.commanding(0.01, 0.005):
        assert wait_for(lambda: rig.trace().disconnects, 10.0)
        t_cut = rig.trace().disconnects[0]
        assert wait_for(lambda: rig.trace().reconnects, 20.0)
        t_back = rig.trace().reconnects[0]
        assert wait_for(lambda: probe.states_since(t_back + 0.2), 20.0), "no joint_states after reconnect\n" + \
            rig.log()
        time.sleep(0.5)
    assert rig.driver.poll() is None, "the driver died\n" + rig.log()
    trace = rig.trace()
    outage = [s for s in trace.samples if t_cut + 0.1 + PERIOD < s.t < t_back]
    assert outage and all(s.duty == 0 for s in outage)             # the board watchdog stopped the motor
    # the board's watchdog (0.1 s) tripped after the last DRIVE it took before the cut, on the
    # board's clock; that DRIVE is the driver's last one before the cut when the driver kept up,
    # or an earlier one when a starved driver had already fallen silent (the watchdog then
    # tripped before the cut, and the motor was off already)
    last = max(a.t for a in trace.applied if a.command == CMD_DRIVE and a.t <= t_cut)
    trips = [w for w in trace.watchdog if last < w]
    assert trips and trips[0] <= last + 0.1 + PERIOD, (last, trips[:3], t_cut)
    assert last >= first_enabled_drive(trace)
    statuses = [text for t, text in probe.status]
    assert any(s.startswith("disconnected") for s in statuses), statuses
    # (a board watchdog trip on a starved machine shows as "degraded" for a second)
    assert wait_for(lambda: probe.status[-1][1] == "running", 20.0), statuses
    # nothing while unplugged, by the driver's stamps (this process may take messages late
    # while its threads are starved): frames the board sent before the cut may still sit in
    # the pty and be read late by a starved driver, so allow 0.5 s to drain them
    assert not [s for s in list(probe.states) if t_cut + 0.5 < s[5] < t_back]
    # the count continued across the gap: the driver still agrees with the arm.  The arm may be
    # spinning fast here, and the probe's receive time is late by however long the driver or
    # the probe were starved: compare with the true samples within +-50 ms, to 0.2 rad (a lost
    # or re-zeroed count would be off by the whole angle travelled, ~10 rad).  Matched by the
    # driver's stamp: this process's receive time is late by however long it was starved
    latest = probe.latest()
    stamp, angles = latest[5], latest[1]
    # the emulator's trace is read while it runs: wait until it covers the window
    assert wait_for(lambda: rig.trace().samples[-1].t > stamp + 0.05, 10.0)
    near = [s for s in rig.trace().samples if abs(s.t - stamp) < 0.05]
    assert near and min(abs(angles[0] - s.x[0]) for s in near) < 0.2, (angles[0], [s.x[0] for s in near][:5])
    # (a driver starved for 0.1 s has gaps of its own, each resumed the same way)
    assert wait_for(lambda: probe.diagnostics and int(probe.diagnostics.get("resumes", 0)) >= 1, 10.0), \
        probe.diagnostics
    assert int(probe.diagnostics["gaps"]) >= 1 and probe.diagnostics["rezeroes"] == "0"
    resumed = [a for a in trace.applied if a.command == CMD_DRIVE and a.t > t_back]
    assert resumed and any(a.duty != 0 for a in resumed)       # commands flow again


def test_bad_parameters_are_one_line_and_exit_2():
    import subprocess
    from underact_bringup.processes import executable_path
    exe = executable_path("underact_board_driver", "board_driver")
    for params, words in ((["stream_rate:=2048.0"], "use 230400 baud"), (["baud:=57600"], "57600 baud"),
                          (["encoder.quadrature:=3"], "quadrature"), (["command_timeout:=0.0001"], "command_timeout"),
                          (["velocity_cutoff_hz:=-1.0"], "cutoff"),
                          (["link_timeout:=0.25"], "must not exceed board_watchdog"),
                          (["max_command:=1.0"], "max_command")):
        cmd = [exe, "--ros-args", "--params-file", str(DRIVER_CONFIG)]
        for p in params:
            cmd += ["-p", p]
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=30)
        lines = [l for l in r.stderr.splitlines() if l.strip()]
        assert r.returncode == 2 and len(lines) == 1 and words in lines[0] and "Traceback" not in r.stderr, \
            (params, r.stderr)


def test_driver_waits_for_a_port_that_is_not_there_yet(probe, tmp_path):
    link = str(tmp_path / "later")
    group = ProcessGroup(output=open(tmp_path / "processes.log", "w"))
    emulator = None
    try:
        driver = group.start(NodeSpec("underact_board_driver", "board_driver", params_files=[DRIVER_CONFIG],
                                      params={"port": link, "reconnect_interval": 0.2}))
        assert wait_for(lambda: any(t.startswith("disconnected: cannot open") for _, t in probe.status), 15.0), \
            probe.status
        time.sleep(1.0)
        assert driver.poll() is None and not probe.states
        emulator = EmulatorProcess(link, str(tmp_path / "emulator.csv"))
        assert wait_for(lambda: len(probe.states) > 20, 10.0), probe.status
        # (a board watchdog trip on a starved machine shows as "degraded" for a second)
        assert wait_for(lambda: probe.status[-1][1] == "running", 5.0), probe.status
    finally:
        group.stop()
        if emulator:
            emulator.stop()


class InProcessDriver:
    """The driver node in this process (to break it on purpose), run as its main() runs it.
    A context manager: however the test ends, the node is stopped and destroyed on the way
    out, so a failed check never leaves a live board_driver in the graph of later tests."""

    def __init__(self, link):
        from rclpy.parameter import Parameter
        from underact_board_driver.driver_node import BoardDriverNode
        from underact_ros.spin import make_executor, run_until_done
        self.node = BoardDriverNode(parameter_overrides=[Parameter("port", value=link)])
        self.executor = make_executor()
        self.executor.add_node(self.node)
        self.result = None
        self.error = None

        def run():
            try:
                self.result = run_until_done(self.node, self.executor)
            except Exception as exc:
                self.error = exc
        self.thread = threading.Thread(target=run, daemon=True)
        self.thread.start()

    def running(self) -> bool:
        return self.thread.is_alive()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        if self.thread.is_alive():          # a check failed before the node stopped itself
            self.node.done = True
        self.thread.join(timeout=30)
        self.executor.remove_node(self.node)
        self.node.destroy_node()
        self.executor.shutdown(timeout_sec=1.0)
        return False


def _break_and_check(probe, tmp_path, breaker):
    """Drive the board through an in-process driver until it has applied a duty, break the
    driver, and check it stopped by itself leaving the board at duty 0 with the bridge off.
    Every step waits for what it checks (a starved driver only takes longer)."""
    link = str(tmp_path / "board")
    trace_path = str(tmp_path / "emulator.csv")
    emulator = EmulatorProcess(link, trace_path)
    try:
        with InProcessDriver(link) as driver:
            assert wait_for(lambda: len(probe.states) > 50, 30.0)
            with probe.commanding(0.2, 0.005):
                assert wait_for(lambda: applied_a_duty(read_trace(trace_path)), 60.0, poll=0.1)
                breaker(driver.node)
                assert wait_for(lambda: not driver.running(), 30.0)
            assert wait_for(lambda: left_safe(read_trace(trace_path)), 15.0)
        return driver
    finally:
        emulator.stop()


def _raising(method: str):
    """A breaker that makes the session's `method` raise."""
    def breaker(node):
        def broken(*args):
            raise RuntimeError("injected failure")
        setattr(node.session, method, broken)
    return breaker


def test_an_exception_in_the_io_thread_leaves_duty_zero(probe, tmp_path):
    driver = _break_and_check(probe, tmp_path, _raising("receive"))
    assert driver.result == 1 and driver.error is None


def test_an_exception_in_a_callback_leaves_duty_zero(probe, tmp_path):
    driver = _break_and_check(probe, tmp_path, _raising("command"))
    assert isinstance(driver.error, RuntimeError)
