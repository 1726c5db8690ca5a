"""board_driver: the ROS 2 node between the graph and the dsPIC board on a serial port.

It stands where the simulator's plant stands: it publishes joint_states (shoulder, elbow;
positions from the encoder counts, velocities from the filtered difference, effort = the
link torque of the duty the board reports) and subscribes torque_command, which becomes a
PWM duty through the DC motor model.  All protocol and safety logic is in session.py; the
port, the session's lock, stamps and health are hardware.BoardHardware's, the same object
the realtime control process drives; this node only moves its samples, commands, status
and diagnostics over ROS.

Threads: one I/O thread waits on the port (BoardHardware.wait_step) and publishes each
sample as it arrives; torque commands and board/reset come on the executor thread.  The
hardware's lock keeps them apart.

Topics (relative names)
  joint_states   sensor_msgs/JointState        out, one per good board frame
  torque_command std_msgs/Float64              in (N m at the shoulder)
  diagnostics    diagnostic_msgs/DiagnosticArray  out, every diagnostics_period
  board/status   std_msgs/String (latched)     out, on every change of the link's state
  board/reset    std_msgs/Empty                in: the user re-homed the arm (BoardSession.reset:
                                               S6 faults cleared, encoders zeroed at the pose)

Clock modes (parameter clock_mode)
  realtime  (default) the board streams on its own clock; samples are stamped with the
            node's clock at the moment the counts were latched.
  lockstep  for board_emulator --clock lockstep: the board advances one period per DRIVE, and
            the session sends one DRIVE per torque command (session.py).  Samples are stamped
            with board time, k / stream_rate (k counts board sequence numbers, gaps included).
            As the lockstep plant does, the node opens the port only when
            `lockstep_subscribers` readers of joint_states and a torque_command publisher are
            matched, plus `start_delay` seconds, so the first sample is not lost.
"""
from __future__ import annotations

import sys
import threading
import time

from rclpy.node import Node
from std_msgs.msg import Empty, Float64, String
from sensor_msgs.msg import JointState
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from underact_core.interfaces import COMMAND_TOPIC, STATE_TOPIC, MessageError
from underact_core.errors import ParameterError
from underact_ros import cdr
from underact_ros.parameters import Param, declare_motor, declare_parameters
from underact_ros.qos import reliable_qos
from underact_ros.sample_publisher import SamplePublisher
from underact_ros.spin import spin_node

from .encoders import EncoderGeometry
from .hardware import BoardHardware
from .session import ERROR, FREE_RUN_RPM, RPM, SPEED_MARGIN, WARN, SessionConfig
from . import wiring

CLOCK_MODES = ("realtime", "lockstep")
FRAME_SETS = ("full", "compact")
DIAGNOSTICS_TOPIC = "diagnostics"
STATUS_TOPIC = "board/status"
RESET_TOPIC = "board/reset"


def _positive(name, default, description):
    return Param(name, float(default), description, low=0.0, low_open=True)


def session_parameters() -> tuple:
    """The rows of SessionConfig (the board session's rules), defaults from SessionConfig();
    SessionConfig itself checks how they fit together (the link budget, the timeouts)."""
    d = SessionConfig()
    return (
        Param("encoder.ppr", (1072.0, 1024.0), "encoder pulses per revolution: shoulder at the gearbox "
              "output (16 ppr x 67), elbow", kind="float_list", length=2),
        Param("encoder.quadrature", 4, "counts per encoder line", choices=(1, 2, 4)),
        Param("encoder.direction", (1.0, 1.0), "+1 or -1 per joint: sign of counts vs joint angle",
              kind="float_list", length=2),
        Param("stream_rate", 1000.0, "board frames per second (whole Hz); refused if the baud cannot carry it",
              low=0.0, low_open=True),
        Param("frame_set", "full", "full: 10-byte board frames, 9-byte host frames; compact: 5-byte frames each "
              "way after a handshake on full ones (PROTOCOL.md), 2048 Hz fits 115200 baud",
              choices=FRAME_SETS),
        Param("clock_mode", "realtime", "realtime: a real board's timing; lockstep: one DRIVE frame per torque "
              "command, for board_emulator --clock lockstep", choices=CLOCK_MODES),
        _positive("plausibility.free_run_rpm", FREE_RUN_RPM, "motor free-run speed at the gearbox output, rpm"),
        _positive("plausibility.speed_margin", SPEED_MARGIN, "shoulder speed limit = free_run_rpm x this"),
        Param("baud", 115200, "line rate, 8N1", low=1),
        Param("board_watchdog", 0.1, "s without a DRIVE frame after which the board forces duty 0 (sent in "
              "CONFIGURE)", low=0.001, high=65.535),
        _positive("command_timeout", 0.05, "s without torque_command after which the driver sends duty 0"),
        Param("velocity_cutoff_hz", 50.0, "first-order low-pass of the difference quotient, Hz; 0 = raw", low=0.0),
        _positive("handshake_timeout", 0.2, "s before CONFIGURE or ZERO is sent again"),
        _positive("link_timeout", d.link_timeout, "s without an accepted frame while running = a gap: motor off, "
                  "handshake again (at most board_watchdog)"),
        _positive("plausibility.elbow_speed", d.speed_limits[1], "rad/s, the passive elbow's speed limit"),
        Param("plausibility.implausible_limit", d.implausible_limit, "implausible frames in a row after which "
              "the reference is lost: motor off, ZERO again", low=1),
        _positive("sample_margin", d.sample_margin, "s: no accepted frame for one period + this, and every "
                  "DRIVE carries duty 0"),
        _positive("torque_limit", d.torque_limit, "N m: commands are clamped to +-this"),
        _positive("max_command", d.max_command, "N m: a command beyond +-this is refused and counted"),
        _positive("rate_window", d.rate_window, "s over which the board's stream rate is measured"),
        _positive("rate_tolerance", d.rate_tolerance, "observed / configured rate above this: motor off; below "
                  "1/this: flagged"),
        _positive("log_throttle", d.log_throttle, "s: repeats of one kind of event are summed into one line per "
                  "this"),
        Param("wiring.enabled", True, "S6: the wiring and feedback checks (frozen encoder, reversed sign, duty "
              "not applied); off only for a board whose counts follow no arm (a test's script)"),
        _positive("wiring.friction_torque", wiring.FRICTION_TORQUE, "N m: the most friction the shoulder may have "
                  "(the model has none): the frozen-encoder and sign checks allow this"),
        _positive("wiring.frozen_counts", wiring.FROZEN_COUNTS, "counts the model's slowest arm must have moved "
                  "on a standing shoulder count for a frozen encoder"),
        _positive("wiring.reverse_time", wiring.REVERSE_TIME, "s the shoulder's motion must fall short of the "
                  "applied torque beyond friction and the model before the motor goes off"),
        Param("wiring.duty_frames", wiring.DUTY_FRAMES, "full frames in a row whose reported duty is none the "
              "driver sent before the motor goes off", low=1),
    )


NODE_PARAMETERS = (
    Param("port", "/dev/ttyUSB0", "serial device of the board (or board_emulator's --link or --socket path)",
          nonempty=True),
    _positive("write_timeout", 0.05, "s: a write that blocks longer is dropped (the board's watchdog covers it)"),
    _positive("reconnect_interval", 0.5, "s between attempts to reopen a lost port"),
    _positive("log_period", 10.0, "s between link summaries in the log"),
    _positive("diagnostics_period", 1.0, "s between diagnostics messages"),
    Param("trace_file", "", "CSV of the DRIVE frames sent (seq, command time, send time, board seq); "
          "empty = none"),
    Param("lockstep_subscribers", 2, "lockstep: readers on joint_states to wait for before the port is opened",
          low=0),
    Param("start_delay", 0.5, "lockstep: s of discovery settling after the readiness barrier"),
    Param("duration", 0.0, "s of board time after which the run ends (duty 0, bridge off, exit 0); "
          "0 = until stopped", low=0.0),
)


def config_from_parameters(node) -> SessionConfig:
    p = declare_parameters(node, session_parameters())
    direction = p["encoder.direction"]
    if any(d not in (1.0, -1.0) for d in direction):
        raise ParameterError(f"parameter encoder.direction must be two entries of 1 or -1, got {list(direction)}")
    ppr, quadrature = p["encoder.ppr"], p["encoder.quadrature"]
    shoulder = EncoderGeometry(ppr[0], quadrature, int(direction[0]))
    elbow = EncoderGeometry(ppr[1], quadrature, int(direction[1]))
    motor = declare_motor(node)
    return SessionConfig(
        wiring=wiring.WiringConfig(motor=motor, friction_torque=p["wiring.friction_torque"],
                                   frozen_counts=p["wiring.frozen_counts"], reverse_time=p["wiring.reverse_time"],
                                   duty_frames=p["wiring.duty_frames"], enabled=p["wiring.enabled"]),
        lockstep=p["clock_mode"] == "lockstep",
        compact=p["frame_set"] == "compact",
        stream_rate=p["stream_rate"],
        baud=p["baud"],
        board_watchdog=p["board_watchdog"],
        command_timeout=p["command_timeout"],
        shoulder=shoulder, elbow=elbow,
        velocity_cutoff_hz=p["velocity_cutoff_hz"],
        motor=motor,
        handshake_timeout=p["handshake_timeout"],
        link_timeout=p["link_timeout"],
        speed_limits=(p["plausibility.free_run_rpm"] * RPM * p["plausibility.speed_margin"],
                      p["plausibility.elbow_speed"]),
        implausible_limit=p["plausibility.implausible_limit"],
        sample_margin=p["sample_margin"],
        torque_limit=p["torque_limit"],
        max_command=p["max_command"],
        rate_window=p["rate_window"],
        rate_tolerance=p["rate_tolerance"],
        log_throttle=p["log_throttle"])


def make_hardware(node, config, p, stop=None, clock=time.monotonic, on_events=None) -> BoardHardware:
    """The node's BoardHardware from its NODE_PARAMETERS values `p` (one-line ParameterError
    for a trace file it cannot write); its log goes to the node's logger."""
    log = node.get_logger()

    def say(level, text):     # one call site per severity: rclpy refuses mixing them on one line
        if level == "error":
            log.error(text)
        elif level == "warn":
            log.warning(text)
        else:
            log.info(text)
    try:
        return BoardHardware(config, p["port"], p["write_timeout"], p["reconnect_interval"],
                             trace_file=p["trace_file"], log=say, stop=stop, clock=clock,
                             wall_ns=lambda: node.get_clock().now().nanoseconds, on_events=on_events)
    except OSError as exc:
        raise ParameterError(f"parameter trace_file: cannot write {p['trace_file']}: {exc}") from None


def diagnostics_message(node, health, hardware_id: str, name: str) -> DiagnosticArray:
    """The DiagnosticArray of a BoardHardware.health() (both hosts publish this)."""
    status = DiagnosticStatus(name=name, hardware_id=hardware_id, message=health.status)
    status.level = {ERROR: DiagnosticStatus.ERROR, WARN: DiagnosticStatus.WARN}.get(health.level, DiagnosticStatus.OK)
    status.values = [KeyValue(key=k, value=str(v)) for k, v in health.values.items()]
    msg = DiagnosticArray(status=[status])
    msg.header.stamp = node.get_clock().now().to_msg()
    return msg


class BoardDriverNode(Node):
    """`clock` gives the session's time in seconds (time.monotonic on a real board).  With
    io_thread=False nothing reads the port by itself: whoever made the node opens it with
    try_open() and hands it what it reads with handle_bytes(data, now), on a clock of its own
    (tests/test_board_safety_pty.py steps the driver and a scripted board in virtual time)."""

    def __init__(self, clock=time.monotonic, io_thread: bool = True, **node_options):
        super().__init__("board_driver", **node_options)
        self.clock = clock
        self.config = config_from_parameters(self)
        c = self.config
        p = declare_parameters(self, NODE_PARAMETERS)
        self.stopping = threading.Event()
        self.hardware = make_hardware(self, c, p, self.stopping, clock, lambda events: self.log_events(events))
        self.port = self.hardware.port
        self.session = self.hardware.session
        self.lock = self.hardware.lock
        self.reconnect_interval = p["reconnect_interval"]
        self.log_period = p["log_period"]
        self.done = False
        self.exit_code = 0
        self.closed = False
        self.status = None
        self.last_log = self.clock()
        self.lockstep_subscribers = p["lockstep_subscribers"]
        self.start_delay = p["start_delay"]
        # stop by itself (duty 0, bridge off, exit 0) after this much board time; 0 = run until stopped
        self.duration = p["duration"]
        self.first_stamp = None

        self.state_pub = self.create_publisher(JointState, STATE_TOPIC, reliable_qos())
        self.state_out = SamplePublisher(self.state_pub)     # only while a reader is matched
        self.diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, reliable_qos(depth=10))
        self.status_pub = self.create_publisher(String, STATUS_TOPIC, reliable_qos(depth=10, latched=True))
        # raw, and joint_states published as bytes (underact_ros/cdr.py), as in the graph's nodes
        self.command_sub = self.create_subscription(Float64, COMMAND_TOPIC, self.on_command, reliable_qos(), raw=True)
        self.create_subscription(Empty, RESET_TOPIC, self.on_reset, reliable_qos())
        self.create_timer(p["diagnostics_period"], self.publish_diagnostics)

        frames = "compact frames, " if c.compact else ""
        self.get_logger().info(f"port {self.port.path}; {frames}{c.link_budget().describe()}; "
                               f"board watchdog {c.watchdog_ms} ms, command timeout {c.command_timeout:g} s, "
                               f"velocity filter {c.velocity_cutoff_hz:g} Hz, counts/rev "
                               f"{c.shoulder.counts_per_revolution:g} and {c.elbow.counts_per_revolution:g}")
        self.set_status("connecting", f"opening {self.port.path}")
        self.thread = None
        if io_thread:
            self.thread = threading.Thread(target=self.io_loop, name="board-io", daemon=True)
            self.thread.start()

    # ------------------------------------------------------------------ status and logs
    def set_status(self, status: str, detail: str = ""):
        text = f"{status}: {detail}" if detail else status
        if text == self.status:
            return
        self.status = text
        try:
            self.status_pub.publish(String(data=text))
        except Exception:    # the context may already be shut down while closing
            pass

    def update_status(self):
        self.set_status(self.hardware.status()[1])

    def log_events(self, events):
        log = self.get_logger()
        for e in events:     # one call site per severity: rclpy refuses mixing them on one line
            if e.level == "error":
                log.error(e.text)
            elif e.level == "warn":
                log.warning(e.text)
            else:
                log.info(e.text)

    # ------------------------------------------------------------------ commands
    def on_command(self, data: bytes):
        """A serialized std_msgs/Float64 from torque_command."""
        now = self.clock()
        try:
            torque = cdr.read_float64(data)
        except MessageError as exc:
            self.get_logger().error(f"torque_command rejected: {exc}", throttle_duration_sec=1.0)
            return
        self.hardware.command(torque, now)

    def on_reset(self, msg=None):
        """board/reset: the user re-homed the arm."""
        self.hardware.reset(self.clock())
        self.update_status()

    # ------------------------------------------------------------------ the I/O thread
    def wait_for_the_graph(self):
        """Lockstep: the board answers nothing until the host does, so a sample published
        before its readers match would stall the loop; wait until they are matched."""
        self.set_status("connecting", f"waiting for {self.lockstep_subscribers} joint_states readers and a "
                                      f"torque_command publisher (lockstep)")
        while not self.stopping.is_set():
            if (self.state_pub.get_subscription_count() >= self.lockstep_subscribers
                    and self.command_sub.get_publisher_count() >= 1):
                self.get_logger().info("graph matched; opening the port after the settle delay (lockstep)")
                self.stopping.wait(self.start_delay)
                return
            self.stopping.wait(0.02)

    def io_loop(self):
        try:
            if self.config.lockstep:
                self.wait_for_the_graph()
            while not self.stopping.is_set():
                for s in self.hardware.wait_step(0.01):
                    self.publish_sample(s)
                self.update_status()
        except Exception as exc:
            if self.stopping.is_set() or not self.context.ok():
                return             # shutting down (a signal closed the context): close() makes the board safe
            # a bug: stop the node, whose close() sends duty 0 and disables the bridge
            self.get_logger().fatal(f"board I/O failed: {exc!r}; sending duty 0 and stopping")
            self.exit_code = 1
            self.done = True

    def try_open(self):
        if self.hardware.open_port():
            self.set_status("connecting", f"configuring the board on {self.port.path}")
        else:
            self.update_status()

    def handle_bytes(self, data: bytes, now: float):
        """What was read from the port at `now` (maybe nothing): BoardHardware.handle_bytes,
        the samples published, the status updated."""
        for s in self.hardware.handle_bytes(data, now):
            self.publish_sample(s)
        self.update_status()

    def publish_sample(self, s):
        stamp = self.hardware.stamp(s)
        self.state_out.publish(cdr.joint_state(stamp, s.x, s.effort))
        if self.first_stamp is None:
            self.first_stamp = stamp
        if self.duration > 0.0 and (stamp - self.first_stamp) * 1e-9 >= self.duration and not self.done:
            self.get_logger().info(f"run of {self.duration:g} s complete; stopping")
            self.done = True

    # ------------------------------------------------------------------ diagnostics
    def publish_diagnostics(self):
        now = self.clock()
        health = self.hardware.health(now)
        self.set_status(health.status)
        self.diag_pub.publish(diagnostics_message(self, health, self.port.path, "board_driver: serial link"))
        st = health.values
        if now - self.last_log >= self.log_period:
            self.last_log = now
            self.get_logger().info(
                f"link {self.status}: {st['frame_rate_hz']} frames/s, {st['bad_frames']} bad frames, "
                f"{st['dropped_frames']} dropped, {st['board_watchdog_trips']} board watchdog trips, "
                f"{st['command_timeouts']} command timeouts, {st['commands_rejected']} rejected commands, "
                f"{st['gaps']} gaps, {st['implausible_frames']} implausible frames, {st['duplicate_frames']} "
                f"duplicate and {st['out_of_order_frames']} out-of-order frames, {st['reference_losses']} "
                f"re-zeroes while running, {st['host_link_failures']} host->board failures, "
                f"{st['wiring_faults']} wiring faults")

    # ------------------------------------------------------------------ shutdown
    def close(self):
        """Duty 0, bridge off, streaming off; called on every way out (spin_node's finally)."""
        if self.closed:
            return
        self.closed = True
        self.stopping.set()
        if self.thread is not None:
            self.thread.join(timeout=2.0)
        self.hardware.deactivate()
        st = self.session.stats
        text = (f"stopped: sent duty 0 and disabled the bridge; {st.frames} frames, {st.bad_frames} bad, "
                f"{st.dropped_frames} dropped, {st.board_watchdog_trips} board watchdog trips, "
                f"{st.command_timeouts} command timeouts; safety: {st.implausible_frames} implausible frames, "
                f"{st.reference_losses} re-zeroes while running, {st.commands_out_of_range} commands beyond "
                f"max_command, {st.commands_clamped} clamped (peak {st.peak_command:.3f} N m), {st.blind_spells} "
                f"blind spells, {st.rate_mismatches} rate mismatches, {st.host_link_failures} host->board failures, "
                f"{st.wiring_faults} wiring faults")
        if self.context.ok():
            self.get_logger().info(text)
        else:    # after a signal the context is gone and so is /rosout: say it on stderr
            print(f"[board_driver] {text}", file=sys.stderr, flush=True)


def spin(args=None) -> int:
    """The node's life as `ros2 run` gives it: underact_ros.spin.spin_node (one-line
    ParameterError and exit 2; SIGINT/SIGTERM stop the loop before the context goes;
    close(), i.e. duty 0 and bridge off, on every way out, an exception included)."""
    return spin_node(BoardDriverNode, args)


def main(args=None):
    raise SystemExit(spin(args))
