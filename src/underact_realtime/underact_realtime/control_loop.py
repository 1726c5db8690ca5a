"""control_loop: the realtime control process.

One process holds the hardware (simulated plant or serial board), both controllers and the
supervisor, and runs read -> both controllers -> supervisor -> write at the hardware rate
(loop.ControlLoop).  The pieces keep their identities: each is an rclpy node of its own
name in this process (plant_simulator or board_driver, controller1, controller2,
supervisor), declaring its own parameters, so the same parameter files (keyed by node
name) configure both forms, `ros2 param set /controller1 kp 60.0` works, and each node
publishes its own topics:

  plant_simulator | board_driver   joint_states
  controller1, controller2         controllerN/torque
  supervisor                       torque_command, supervisor/active_controller,
                                   supervisor/energy1, supervisor/energy2
  (controllerN/command, the graph's pairing plumbing, is not needed in one process and is
  not published: no duplicate messages)

Nothing is published from the loop: each cycle appends its numbers to a queue, and a side
thread serializes them (cdr.py, once per message), publishes the bytes, and, if asked,
hands the same bytes to a recording process of its own (underact_bag.recording_process),
which writes them to MCAP (underact_bag.bagfile, the recorder's conventions): writing MCAP
in this process would hold the GIL the loop waits for.
Parameter changes and `reference` messages are queued and applied at a cycle boundary.

Parameters of node control_loop:
  hardware           sim (default) | board
  clock_mode         lockstep | realtime; default: the plant_simulator's clock_mode
                     (board: always paced by the board)
  publish_decimation publish every Nth sample (1); recording always takes every sample
  record             MCAP path ('' = no recording), record_topics (default: every topic
                     above), scenario, run_metadata (JSON, as the recorder's)
  wait_for_subscribers  readers of joint_states to wait for before sample 0 (0)
  start_delay        s after they matched (0.5)
  sched_priority     SCHED_FIFO priority of the loop thread (80; 0 = do not ask)
  cpu_affinity       CPU of this process in real time with SCHED_FIFO (its threads share the
                     loop's GIL); its recording process runs on the other CPUs (-1 = do not
                     pin, the default; bringup gives the realtime form the last CPU:
                     underact_ros/cpu_affinity.py)
  min_free_mb        MiB: the recording does not start with less free on its disk, and stops
                     (one ERROR line at once, the bag closed and valid, exit code 3 at the end;
                     the loop runs on) when less is left (16, the recorder's)
  timing_report      JSON file for the loop's timing figures ('' = none)
  figures_report     JSON file for the run's figures (underact_core.metrics.run_figures of every
                     sample: final error, settling, overshoot, switches, peak torque), which it
                     also logs at the end ('' = log only)
  max_queue          samples the side thread may fall behind before the realtime loop
                     drops a sample's messages (counted; lockstep waits instead) (20000)
  excitation         '' (default: the switched controller) or a FourierExcitation as JSON
                     (underact_core.excitation, FourierExcitation.to_json): the loop then runs
                     the excitation in place of both controllers and the supervisor, node
                     `excitation` publishes torque_command (the excitation's torque of each
                     sample, clipped to its torque limit), and only joint_states and
                     torque_command are published and recorded (`bringup --excitation`)
  controller         switched (default: controller1, controller2 and supervisor) or trajectory: the
                     loop runs underact_core.tracking's TrajectoryController in place of both
                     controllers and the supervisor; node `trajectory_controller` (the graph node's
                     Param table: plan_file, torque_limit, conditions, arm.*, desired_state) publishes
                     torque_command and trajectory/desired, takes /reference, and only those and
                     joint_states are published and recorded (`bringup --controller trajectory`).
                     The plan is made (or plan_file's loaded) before the hardware starts, from the
                     state of sample 0: the simulator's initial_state, the origin on the board (its
                     handshake zeroes the encoders of an arm at rest), so the loop never waits for a
                     solver at its first sample.  A new reference replans in a thread while the pose
                     is held in real time, within its sample in virtual time (lockstep, board time:
                     deterministic).  Recording, the plan in use is saved beside the bag as
                     <bag without .mcap>.plan.npz and its metadata (Plan.metadata(), the file, how it
                     was made) is the bag's record underact.plan
"""
from __future__ import annotations

import collections
import json
import math
import os
import sys
import threading
import time

from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from underact_core.closed_loop import Rates, steps_for
from underact_core.control_laws import COLLOCATED, GAIN_FIELDS, NONCOLLOCATED, OuterLoopGains
from underact_core.hardware import SimulatedHardware
from underact_core.interfaces import (ACTIVE_TOPIC, COMMAND_TOPIC, CONTROLLER_TORQUE_TOPIC, ENERGY_TOPIC, STATE_TOPIC,
                                      TRAJECTORY_DESIRED_TOPIC)
from underact_core.errors import ParameterError
from underact_ros.parameters import (Param, declare, declare_arm, declare_float, declare_motor_in_loop,
                                     declare_parameters, declare_parameter, desired_state_param,
                                     mark_running)
from underact_ros.cpu_affinity import NO_PINNING, checked_cpu, pin_loop
from underact_ros.qos import quick_acknowledgements, reliable_qos
from underact_ros.sample_publisher import SamplePublisher
from underact_ros.spin import freeze_startup_objects, make_executor, stop_on_signals
from underact_control.controller_node import (controller_model_from_parameters, gain_parameters,
                                               rest_speed_from_parameters)
from underact_control.runtime_parameters import controller_after, follow_sets, supervisor_after
from underact_control.supervisor_node import describe_switching, switching_config_from_parameters
from underact_core.switched_controller import SwitchedController
from underact_core.excitation import ExcitationController

from underact_bag.recording_process import EXIT_RECORDING_CUT_SHORT, RecordingError, RecordingProcess
from underact_ros import cdr
from .loop import ControlLoop

# lockstep (the side publisher runs in the loop's thread): hand the packed messages to the
# recording process in batches of about this size
INLINE_HAND_OVER_BYTES = 64 * 1024

# every topic the process publishes, by relative name
LOOP_TOPICS = (STATE_TOPIC, COMMAND_TOPIC, CONTROLLER_TORQUE_TOPIC.format(1), CONTROLLER_TORQUE_TOPIC.format(2),
               ACTIVE_TOPIC, ENERGY_TOPIC.format(1), ENERGY_TOPIC.format(2))



def declare_string(node, name, default) -> str:
    value = declare(node, name, default)
    if not isinstance(value, str):
        raise ParameterError(f"parameter {name} must be a string, got {value!r}")
    return value


def declare_count(node, name, default, low=0) -> int:
    value = declare(node, name, default)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or value != int(value) or value < low:
        raise ParameterError(f"parameter {name} must be a whole number >= {low}, got {value!r}")
    return int(value)


# ----------------------------------------------------------------------------- the nodes
class ControllerParameters(Node):
    """controllerN: its parameters (the graph's controller node's) and its torque topic."""

    def __init__(self, which: int, loop_ref):
        super().__init__(f"controller{which}")
        self.which = which
        self.loop_ref = loop_ref
        p = declare_parameters(self, gain_parameters(which))    # the graph's controller node's table
        self.gains = OuterLoopGains(**{name: p[name] for name in GAIN_FIELDS})
        self.control_rate = declare_float(self, "control_rate", 0.0)
        self.arm = controller_model_from_parameters(self)
        self.rest_speed = rest_speed_from_parameters(self)
        self.desired = declare_parameter(self, desired_state_param())     # the graph node's row
        self.torque_pub = self.create_publisher(Float64, CONTROLLER_TORQUE_TOPIC.format(which), reliable_qos())
        follow_sets(self, lambda params: controller_after(self.gains, params), self.apply_parameters)

    def apply_parameters(self, gains, reference):
        loop = self.loop_ref()
        if gains != self.gains:
            self.gains = gains
            if loop is not None:
                loop.submit(lambda c, w=self.which, g=gains: c.set_gains(w, g))
        if reference is not None and loop is not None:
            loop.submit(lambda c, r=reference: c.set_reference(r))


class SupervisorParameters(Node):
    """supervisor: the switching rule's parameters, the reference topic, its outputs."""

    def __init__(self, loop_ref):
        super().__init__("supervisor")
        self.loop_ref = loop_ref
        self.config = switching_config_from_parameters(self)
        self.get_logger().info(describe_switching(self.config))
        self.desired = declare_parameter(self, desired_state_param())     # the graph node's row
        self.command_pub = self.create_publisher(Float64, COMMAND_TOPIC, reliable_qos())
        self.active_pub = self.create_publisher(Float64, ACTIVE_TOPIC, reliable_qos())
        self.energy_pubs = [self.create_publisher(Float64, ENERGY_TOPIC.format(i), reliable_qos()) for i in (1, 2)]
        # /reference as a user publishes it (the ros2 CLI's default QoS, latched, best effort),
        # applied at a cycle boundary and logged off the loop (underact_control/reference_input.py)
        from underact_control.reference_input import ReferenceInput, log_reference_notices
        self.reference_notices = collections.deque()
        self.reference_input = ReferenceInput(self, self.on_reference)
        self.create_timer(0.1, lambda: log_reference_notices(self, self.reference_notices))
        follow_sets(self, lambda params: supervisor_after(self.config, params), self.apply_parameters)

    def on_reference(self, value):
        from underact_control.reference_input import reference_change
        loop = self.loop_ref()
        if loop is not None:
            loop.submit(reference_change(value, self.reference_notices))

    def apply_parameters(self, config, reference):
        loop = self.loop_ref()
        if config != self.config:
            self.config = config
            if loop is not None:
                loop.submit(lambda c, s=config: c.set_switching(s))
        if reference is not None and loop is not None:
            loop.submit(lambda c, r=reference: c.set_reference(r))


class SimulatedPlantNode(Node):
    """plant_simulator: the plant node's Param table (underact_sim.plant_simulator.PARAMETERS,
    arm.*, motor_in_loop), the simulated hardware and joint_states.  In real time the plant
    keeps the board's rules (REALTIME_PLANT_PARAMETERS): duty 0 once no command came for
    command_timeout, and it says so."""

    def __init__(self):
        super().__init__("plant_simulator")
        from underact_sim.plant_simulator import PARAMETERS
        arm = declare_arm(self)
        p = declare_parameters(self, PARAMETERS)
        q = declare_parameters(self, REALTIME_PLANT_PARAMETERS)
        rates = Rates(p["control_rate"], p["physics_rate"])
        self.clock_mode = p["clock_mode"]
        duration = p["duration"]
        self.steps = steps_for(duration, rates.control_rate) if duration > 0 else None
        self.hardware = SimulatedHardware(arm, rates.control_rate, rates.physics_rate, p["initial_state"],
                                          p["torque_limit"], declare_motor_in_loop(self),
                                          command_timeout=q["command_timeout"] or None)
        log = self.get_logger()
        self.hardware.on_timeout = lambda text: log.warning(text)
        self.state_pub = self.create_publisher(JointState, STATE_TOPIC, reliable_qos())


# the realtime form's plant, beyond the graph plant's table: the board's command timeout
REALTIME_PLANT_PARAMETERS = (
    Param("command_timeout", 0.05, "realtime: s without a command (a loop that misses its periods) after "
          "which the plant applies duty 0, as the board's driver does (0 = hold the torque)", low=0.0),
)


class BoardNode(Node):
    """board_driver: the board driver's Param tables (driver_node.session_parameters,
    NODE_PARAMETERS), its BoardHardware, joint_states, and board/status, diagnostics and
    board/reset, from the executor thread through BoardHardware.health() and reset(), which
    take the session's lock (the loop thread holds it for each frame and command)."""

    def __init__(self, stop, clock=time.monotonic, **node_options):
        super().__init__("board_driver", **node_options)
        from diagnostic_msgs.msg import DiagnosticArray
        from std_msgs.msg import Empty, String
        from underact_board_driver.driver_node import (DIAGNOSTICS_TOPIC, NODE_PARAMETERS, RESET_TOPIC, STATUS_TOPIC,
                                                       config_from_parameters, make_hardware)
        config = config_from_parameters(self)
        p = declare_parameters(self, NODE_PARAMETERS)
        self.clock_mode = "hardware"
        self.virtual_time = config.lockstep      # board_emulator --clock lockstep: board time
        duration = p["duration"]
        self.steps = steps_for(duration, config.stream_rate) if duration > 0 else None
        self.hardware = make_hardware(self, config, p, stop, clock)
        self.state_pub = self.create_publisher(JointState, STATE_TOPIC, reliable_qos())
        self.status_pub = self.create_publisher(String, STATUS_TOPIC, reliable_qos(depth=10, latched=True))
        self.diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, reliable_qos(depth=10))
        self.create_subscription(Empty, RESET_TOPIC, self.on_reset, reliable_qos())
        self.status = None
        self.create_timer(p["diagnostics_period"], self.publish_health)
        self.create_timer(0.02, self.publish_status)

    def publish_status(self):
        text = self.hardware.status()[1]
        if text != self.status:
            from std_msgs.msg import String
            self.status = text
            self.status_pub.publish(String(data=text))

    def on_reset(self, msg=None):
        self.hardware.reset()
        self.publish_status()

    def publish_health(self):
        from underact_board_driver.driver_node import diagnostics_message
        health = self.hardware.health()
        if health.status != self.status:
            from std_msgs.msg import String
            self.status = health.status
            self.status_pub.publish(String(data=health.status))
        self.diag_pub.publish(diagnostics_message(self, health, self.hardware.port.path,
                                                  "board_driver: serial link"))


# the excitation (`bringup --excitation`) publishes the sample and the torque only
EXCITATION_TOPICS = (STATE_TOPIC, COMMAND_TOPIC)


def excitation_of(text: str):
    """The FourierExcitation of parameter excitation's JSON, None for ''; ParameterError, one line."""
    if not text:
        return None
    from underact_core.excitation import ExcitationError, FourierExcitation
    try:
        return FourierExcitation.from_json(text)
    except ExcitationError as exc:
        raise ParameterError(f"parameter excitation: {exc}") from None


class ExcitationNode(Node):
    """excitation: in place of controller1, controller2 and supervisor, the node that publishes
    torque_command, the excitation's torque of each sample (underact_core.excitation)."""

    def __init__(self, excitation, rate: float):
        super().__init__("excitation")
        self.excitation = excitation
        self.command_pub = self.create_publisher(Float64, COMMAND_TOPIC, reliable_qos())
        self.get_logger().info(
            f"excitation in place of the controllers and the supervisor: {len(excitation.sine)} harmonics of "
            f"{1.0 / excitation.period:g} Hz, peak feedforward {excitation.peak_feedforward():.3g} N m, hold "
            f"kp {excitation.hold_kp:g} N m/rad kd {excitation.hold_kd:g} N m s/rad, clipped to "
            f"{excitation.torque_limit:g} N m, at {rate:g} Hz")

    def report(self, peaks: dict):
        self.get_logger().info(f"excitation: peak torque {peaks['torque']:.3f} N m (limit "
                               f"{self.excitation.torque_limit:g}), shoulder {peaks['shoulder_speed']:.2f} rad/s, "
                               f"elbow {peaks['elbow_speed']:.2f} rad/s")


# the trajectory controller (`bringup --controller trajectory`) publishes the sample, the torque
# and its plan's desired state
TRAJECTORY_TOPICS = (STATE_TOPIC, COMMAND_TOPIC, TRAJECTORY_DESIRED_TOPIC)
CONTROLLERS = ("switched", "trajectory")


class TrajectoryParameters(Node):
    """trajectory_controller: in place of controller1, controller2 and supervisor, the node of
    the TrajectoryController the loop runs: the graph node's parameters
    (underact_control.trajectory_node), torque_command, trajectory/desired, and /reference as
    the supervisor takes it (queued, applied at a cycle boundary, logged off the loop)."""

    def __init__(self, loop_ref):
        super().__init__("trajectory_controller")
        from underact_control.reference_input import ReferenceInput, log_reference_notices
        from underact_control.trajectory_node import declare_trajectory
        self.loop_ref = loop_ref
        self.setup = declare_trajectory(self)
        self.command_pub = self.create_publisher(Float64, COMMAND_TOPIC, reliable_qos())
        self.desired_pub = self.create_publisher(JointState, TRAJECTORY_DESIRED_TOPIC, reliable_qos())
        self.reference_notices = collections.deque()
        self.reference_input = ReferenceInput(self, self.on_reference)
        self.create_timer(0.1, lambda: log_reference_notices(self, self.reference_notices, "trajectory_controller"))
        self.tracker = None             # the loop's GuardedTracker (ControlProcess.make_plan)
        self.reported = (None, "")      # the plan and the planning error last logged
        self.create_timer(0.1, self.log_tracker)
        from underact_control.runtime_parameters import desired_after
        from underact_ros.parameters import add_set_check
        add_set_check(self, desired_after)
        self.add_post_set_parameters_callback(lambda params: self.on_reference(desired_after(params)))

    def on_reference(self, value):
        from underact_control.reference_input import reference_change
        loop = self.loop_ref()
        if value is not None and loop is not None:
            loop.submit(reference_change(value, self.reference_notices))

    def log_tracker(self):
        """New plans (a replan), failed plans: one line each, off the loop."""
        t = self.tracker
        if t is None:
            return
        from underact_control.trajectory_node import describe_plan
        log = self.get_logger()
        while t.errors:
            log.error(t.errors.popleft())
        plan, error = t.plan, t.planning_error
        if plan is not None and plan is not self.reported[0]:
            if self.reported[0] is not None:
                log.info(f"replanned: {describe_plan(plan)}")
            self.reported = (plan, self.reported[1])
        if error and error != self.reported[1]:
            log.warning(f"a plan failed: {error}")
            self.reported = (self.reported[0], error)


# ----------------------------------------------------------------------------- beside the loop
class SidePublisher:
    """The loop's sink: takes each cycle's numbers, and in its own thread serializes them
    once, publishes the bytes (every `decimation`th sample) and records them (every sample).

    The side thread is not woken per sample: it sleeps `drain_period` s, then takes whatever
    the loop queued.  A threading.Event set by every cycle cost the GIL more than the
    publishing did (its Condition machinery runs in Python, in both threads: py-spy --gil on
    the board path at 2048 Hz); a sleep releases the GIL with no Python around it."""

    def __init__(self, topics: dict, decimation: int, max_queue: int, bag=None, recorded=(), log=None,
                 ack_every: int = 0, inline: bool = False, drain_period: float = 0.001, desired=None):
        # each topic published only while a reader is matched (sample_publisher.py): with
        # none, as in a lockstep run or beside the recording process, the 7 publishes would
        # cost CPU at every sample for no reader
        self.outs = {topic: SamplePublisher(pub) for topic, pub in topics.items()}
        # inline (virtual time only): publish in the caller's thread, no hand-over; nothing
        # waits on the wall clock there, and two threads taking turns on the GIL cost more
        self.inline = inline
        # lockstep: every ack_every samples wait until every reader acknowledged, so a slow
        # reader never falls further behind than the writers' history (5000) and loses nothing
        self.ack_every = ack_every
        self.decimation = decimation
        self.max_queue = max_queue
        self.bag = bag
        self.recorded = set(recorded)
        self.log = log
        self.queue = collections.deque()
        self.drain_period = drain_period
        # the trajectory controller: desired(stamp) -> (plan's state, feedforward) or None, for
        # trajectory/desired (computed here, off the loop, only when published or recorded)
        self.desired = desired
        self.closing = False
        self.dropped = 0
        self.published = 0
        self.taken = 0
        self.bag_error = None
        self.last_k = None
        self.cpu_ns = 0
        self.record_cpu_ns = 0
        from underact_bag.signals import SampleSignals
        self.samples = SampleSignals()        # every sample taken, for the run's figures
        self.thread = threading.Thread(target=self._run, name="loop-publisher", daemon=True)
        if not inline:          # inline, the loop's thread does it all
            self.thread.start()

    # the loop's side: cheap and never blocking
    def put(self, k, sample, output, t_read, t_done):
        if self.inline:
            t = time.thread_time_ns()
            self._one(k, sample, output)
            self.cpu_ns += time.thread_time_ns() - t
            return
        if len(self.queue) >= self.max_queue:
            self.dropped += 1
            return
        self.queue.append((k, sample, output))

    def backlog(self) -> int:
        return len(self.queue)

    # the side thread
    def _run(self):
        q = self.queue
        while True:
            closing = self.closing           # read before the drain: what came before it is taken
            time.sleep(self.drain_period)
            t = time.thread_time_ns()
            if q:
                while q:
                    self._one(*q.popleft())
                self._hand_over()
            self.cpu_ns += time.thread_time_ns() - t
            if closing and not q:
                return

    def _one(self, k, sample, output):
        """One sample's messages, each serialized only if it is published to a matched
        reader now or recorded."""
        self.taken += 1
        self.last_k = k
        self.samples.add(sample.stamp, sample.x, sample.effort, None if output is None else output.active,
                         None if output is None else output.command)
        publishing = k % self.decimation == 0 or output is None
        recording = self.bag is not None and self.bag_error is None
        # in LOOP_TOPICS' order: the sample (None: its JointState), then the cycle's outputs
        values = (None,) if output is None else (None, output.command, output.u1, output.u2, float(output.active),
                                                 output.energies[0], output.energies[1])
        outs, recorded = self.outs, self.recorded
        kept = []
        for topic, value in zip(LOOP_TOPICS, values):
            out = outs.get(topic)
            if out is None:       # not published by this process (the excitation publishes two, the tracker three)
                continue
            send = publishing and out.readers() > 0
            keep = recording and topic in recorded
            if send or keep:
                payload = (cdr.joint_state(sample.stamp, sample.x, sample.effort) if value is None
                           else cdr.float64(value))
                if send:
                    out.send(payload)
                    self.published += 1
                if keep:
                    kept.append((topic, payload))
        desired_out = outs.get(TRAJECTORY_DESIRED_TOPIC)
        if desired_out is not None and output is not None and self.desired is not None:
            send = publishing and desired_out.readers() > 0
            keep = recording and TRAJECTORY_DESIRED_TOPIC in recorded
            desired = self.desired(sample.stamp) if (send or keep) else None
            if desired is not None:
                payload = cdr.joint_state(sample.stamp, desired[0], desired[1])
                if send:
                    desired_out.send(payload)
                    self.published += 1
                if keep:
                    kept.append((TRAJECTORY_DESIRED_TOPIC, payload))
        if publishing and self.ack_every and k % self.ack_every == 0:
            from rclpy.duration import Duration
            for out in self.outs.values():
                out.publisher.wait_for_all_acked(Duration(seconds=5.0))
        if recording:
            t = time.thread_time_ns()
            now = time.time_ns()
            for topic, payload in kept:
                self.bag.write(topic, payload, now, sample.stamp)
            if self.inline and len(self.bag.buffer) >= INLINE_HAND_OVER_BYTES:
                self._hand_over()
            self.record_cpu_ns += time.thread_time_ns() - t

    def _hand_over(self):
        """The packed messages to the recording process, once per batch."""
        if self.bag is None or self.bag_error is not None:
            return
        t = time.thread_time_ns()
        try:
            self.bag.flush()
        except RecordingError as exc:     # stop recording, never the loop; say so now
            self.bag_error = str(exc)
            if self.log:
                self.log(f"recording stopped (noticed at sample {self.last_k}): {exc}; the run goes on "
                         f"unrecorded, the bag holds the samples before")
        self.record_cpu_ns += time.thread_time_ns() - t

    def close(self, timeout=10.0):
        if self.inline:
            self._hand_over()
        self.closing = True
        if self.thread.is_alive():
            self.thread.join(timeout)


def open_bag(path, topics, publishers, node, scenario, run_metadata_text, min_free_mb=16.0, sections_added=None):
    """The recording process for the loop's topics (by relative name), with the recorder's
    metadata records (and `sections_added`: {section: {key: text}}, records underact.<section>,
    e.g. the plan's); ParameterError (one line) when it cannot open the bag."""
    import socket

    from underact_bag.bagfile import DEFAULT_CHUNK_INTERVAL, RECORDER_RECORD, RUN_RECORD_PREFIX
    from underact_bag.graph_topics import GRAPH_TOPICS
    from underact_bag.qos import profiles_to_yaml
    from underact_bag.runinfo import RunMetadataError, parse_run_metadata, software_version
    try:
        sections = parse_run_metadata(run_metadata_text)
    except RunMetadataError as exc:
        raise ParameterError(str(exc)) from None
    metadata = [(RECORDER_RECORD, {
        "node": node.get_fully_qualified_name(), "topics": json.dumps(list(topics)), "record_all": "false",
        "scenario": scenario, "compression": "zstd", "chunk_interval_s": repr(DEFAULT_CHUNK_INTERVAL),
        "in_process": "true: the realtime control process's loop samples, written by its recording process",
        "log_time": "time the loop's side thread took the sample, system clock (ns since the epoch)",
        "publish_time": "header stamp when the type starts with a std_msgs/Header, else the sample stamp",
        "start_time_ns": str(time.time_ns()), "host": socket.gethostname()})]
    sections["software"] = {**software_version(), **sections.get("software", {})}
    sections.update(sections_added or {})
    metadata += [(RUN_RECORD_PREFIX + name, section) for name, section in sections.items()]
    types = {**{t: spec[0] for t, spec in GRAPH_TOPICS.items()}, TRAJECTORY_DESIRED_TOPIC: "sensor_msgs/msg/JointState"}
    channels = [(publishers[t].topic_name, types[t], profiles_to_yaml([publishers[t].qos_profile]))
                for t in topics]
    try:
        return RecordingProcess(path, channels, metadata, keys=topics,   # written by relative name
                                min_free_bytes=int(min_free_mb * 1024 * 1024))
    except RecordingError as exc:
        raise ParameterError(str(exc)) from None


# ----------------------------------------------------------------------------- the process
class ControlProcess:
    def __init__(self, stop: threading.Event):
        self.stop = stop
        self.loop = None
        ref = lambda: self.loop   # noqa: E731  (the nodes queue changes on the loop once it exists)
        self.node = Node("control_loop")
        n = self.node
        kind = declare_string(n, "hardware", "sim")
        if kind not in ("sim", "board"):
            raise ParameterError(f"parameter hardware must be 'sim' or 'board', got {kind!r}")
        self.decimation = declare_count(n, "publish_decimation", 1, low=1)
        self.record = declare_string(n, "record", "")
        excitation = excitation_of(declare_string(n, "excitation", ""))
        controller = declare_string(n, "controller", "switched")
        if controller not in CONTROLLERS:
            raise ParameterError(f"parameter controller must be one of {list(CONTROLLERS)}, got {controller!r}")
        if controller == "trajectory" and excitation is not None:
            raise ParameterError("parameter controller trajectory and parameter excitation exclude each other: "
                                 "both replace the switched controller")
        self.controller_kind = controller
        record_topics = list(declare(n, "record_topics", list(LOOP_TOPICS)))
        topics = LOOP_TOPICS
        if excitation is not None:
            topics = EXCITATION_TOPICS
            if record_topics == list(LOOP_TOPICS):      # the default: all the excitation publishes
                record_topics = list(EXCITATION_TOPICS)
        elif controller == "trajectory":
            topics = TRAJECTORY_TOPICS
            if record_topics == list(LOOP_TOPICS):      # the default: all the tracker publishes
                record_topics = list(TRAJECTORY_TOPICS)
        for t in record_topics:
            if t not in topics:
                raise ParameterError(f"parameter record_topics: {t!r} is not one of the loop's topics {list(topics)}")
        self.record_topics = record_topics
        scenario = declare_string(n, "scenario", "run")
        run_metadata = declare_string(n, "run_metadata", "")
        min_free_mb = declare_float(n, "min_free_mb", 16.0)
        if not (math.isfinite(min_free_mb) and min_free_mb >= 0.0):
            raise ParameterError(f"parameter min_free_mb must be a finite number >= 0, got {min_free_mb!r}")
        self.wait_for = declare_count(n, "wait_for_subscribers", 0)
        self.start_delay = declare_float(n, "start_delay", 0.5)
        self.priority = declare_count(n, "sched_priority", 80)
        # a CPU this process cannot pin to: one line now
        self.cpu = checked_cpu(declare(n, "cpu_affinity", NO_PINNING), "parameter cpu_affinity")
        self.timing_report = declare_string(n, "timing_report", "")
        self.figures_report = declare_string(n, "figures_report", "")
        max_queue = declare_count(n, "max_queue", 20000, low=1)
        requested_mode = declare_string(n, "clock_mode", "")

        self.hw_node = SimulatedPlantNode() if kind == "sim" else BoardNode(stop)
        self.hardware = self.hw_node.hardware
        mode = self.hw_node.clock_mode
        if kind == "sim" and requested_mode:
            if requested_mode not in ("lockstep", "realtime"):
                raise ParameterError(f"parameter clock_mode must be 'lockstep' or 'realtime', got {requested_mode!r}")
            mode = requested_mode
        self.mode = mode
        virtual_time = mode == "lockstep" or getattr(self.hw_node, "virtual_time", False)
        rate = self.hardware.rate
        self.excitation = None
        self.trajectory = None
        plan_sections = None
        if controller == "trajectory":
            # in place of both controllers and the supervisor: the tracker of a plan made now
            self.controllers, self.supervisor = [], None
            self.trajectory = TrajectoryParameters(ref)
            plan, plan_sections = self.make_plan(kind, rate, virtual_time)
            publishers = {STATE_TOPIC: self.hw_node.state_pub, COMMAND_TOPIC: self.trajectory.command_pub,
                          TRAJECTORY_DESIRED_TOPIC: self.trajectory.desired_pub}
        elif excitation is not None:
            # in place of both controllers and the supervisor: the excitation's torque of each sample
            self.controllers, self.supervisor = [], None
            self.excitation = ExcitationNode(excitation, rate)
            self.control = ExcitationController(excitation)
            publishers = {STATE_TOPIC: self.hw_node.state_pub, COMMAND_TOPIC: self.excitation.command_pub}
        else:
            self.controllers = [ControllerParameters(w, ref) for w in (COLLOCATED, NONCOLLOCATED)]
            self.supervisor = SupervisorParameters(ref)
            c1, c2 = self.controllers
            for c in self.controllers:
                if c.control_rate and abs(c.control_rate - rate) > 1e-9:
                    c.get_logger().warning(f"control_rate {c.control_rate:g} Hz ignored: the loop runs at the "
                                           f"hardware's {rate:g} Hz")
            if not (c1.desired == c2.desired == self.supervisor.desired):
                raise ParameterError("parameter desired_state must be the same for controller1, controller2 and "
                                     "supervisor in one control process")
            self.control = SwitchedController(c1.arm, c1.gains, c2.gains, self.supervisor.config, rate, c1.desired,
                                              model2=c2.arm, rest_speed=c1.rest_speed, rest_speed2=c2.rest_speed)
            publishers = {STATE_TOPIC: self.hw_node.state_pub,
                          CONTROLLER_TORQUE_TOPIC.format(1): c1.torque_pub, CONTROLLER_TORQUE_TOPIC.format(2): c2.torque_pub,
                          COMMAND_TOPIC: self.supervisor.command_pub, ACTIVE_TOPIC: self.supervisor.active_pub,
                          ENERGY_TOPIC.format(1): self.supervisor.energy_pubs[0],
                          ENERGY_TOPIC.format(2): self.supervisor.energy_pubs[1]}
        self.publishers = publishers
        bag = None
        if self.record:
            saved = None
            if plan_sections is not None:       # the plan beside the bag, and where it is in the bag
                saved = self.save_plan(plan, os.path.abspath(self.record))
                plan_sections["plan"]["file"] = saved
            try:
                bag = open_bag(os.path.abspath(self.record), record_topics, publishers, n, scenario, run_metadata,
                               min_free_mb, plan_sections)
            except ParameterError:
                if saved is not None and saved != os.path.abspath(self.trajectory.setup.plan_file or ""):
                    os.remove(saved)            # no bag: no plan beside it either
                raise
        self.bag = bag
        self.sink = SidePublisher(publishers, self.decimation, max_queue, bag, record_topics,
                                  log=n.get_logger().error, ack_every=500 if virtual_time else 0,
                                  inline=virtual_time,
                                  desired=self.control.desired if self.trajectory is not None else None)
        self.loop = ControlLoop(self.hardware, self.control, self.sink, mode, self.hw_node.steps, stop,
                                wait_for_sink=virtual_time)
        self.virtual_time = virtual_time
        for node in self.nodes:     # from now on only the rows marked runtime may be set
            mark_running(node)
        n.get_logger().info(f"{kind} hardware at {rate:g} Hz, {mode} loop, publishing every {self.decimation} "
                            f"sample(s)" + (f", recording {record_topics} to {bag.path}" if bag else ""))

    def make_plan(self, kind: str, rate: float, virtual_time: bool):
        """The TrajectoryController the loop runs, prepared on the state of sample 0 before the
        hardware starts: (its plan, the plan's metadata sections for the bag)."""
        from underact_core.planning import PlanningError
        from underact_control.trajectory_node import describe_plan, make_tracker, same_state
        node = self.trajectory
        s = node.setup
        log = node.get_logger()
        if abs(s.control_rate - rate) > 1e-9:
            log.warning(f"control_rate {s.control_rate:g} Hz ignored: the loop runs at the hardware's {rate:g} Hz")
        # virtual time (lockstep, board time): a new reference is planned within its sample, so
        # the run does not depend on how long the solver takes; real time: in a thread
        background = s.background and not virtual_time
        tracker = make_tracker(s, rate, background)
        # sample 0's state: the simulator's initial state; on the board the origin (the handshake
        # zeroes the encoders of the arm at rest)
        x0 = tuple(self.hardware.sample().x) if kind == "sim" else (0.0, 0.0, 0.0, 0.0)
        if s.plan is not None and not same_state(tuple(float(v) for v in s.plan.x0), x0, 1e-6):
            log.warning(f"plan_file's plan starts at {[float(v) for v in s.plan.x0]}, the arm at {list(x0)}: "
                        f"tracked from there")
        try:
            plan = tracker.prepare(x0)
        except PlanningError as exc:
            raise ParameterError(f"no plan from {list(x0)} to {list(s.desired)}: {exc}") from None
        self.control = tracker
        node.tracker = tracker          # its errors and new plans are logged by the node, off the loop
        source = f"loaded from {os.path.abspath(s.plan_file)}" if s.plan is not None else "planned at start"
        log.info(f"trajectory controller in place of the controllers and the supervisor at {rate:g} Hz, "
                 f"{describe_plan(plan)} ({source}); new references replanned "
                 + ("in the background, the pose held meanwhile" if background else "within their sample"))
        return plan, {"plan": {**plan.metadata(), "source": source}}

    def save_plan(self, plan, record: str) -> dict:
        """Save the plan beside the recording; the bag record's keys that say where."""
        from underact_control.trajectory_node import plan_path_for
        path = plan_path_for(record)
        if os.path.exists(path) and not (self.trajectory.setup.plan_file and
                                         os.path.abspath(self.trajectory.setup.plan_file) == path):
            raise ParameterError(f"the plan's file {path} beside the recording exists already; choose another "
                                 f"record path")
        try:
            os.makedirs(os.path.dirname(path) or ".", exist_ok=True)
            plan.save(path)
        except OSError as exc:
            raise ParameterError(f"cannot save the plan to {path}: {exc.strerror or exc}") from None
        self.trajectory.get_logger().info(f"plan saved to {path}")
        return path

    @property
    def nodes(self):
        return [n for n in (self.node, self.hw_node, *self.controllers, self.supervisor, self.excitation,
                            self.trajectory) if n is not None]

    def wait_for_readers(self):
        if self.wait_for <= 0:
            return
        pub = self.hw_node.state_pub
        while not self.stop.is_set() and pub.get_subscription_count() < self.wait_for:
            time.sleep(0.02)
        self.stop.wait(self.start_delay)

    def ask_for_realtime(self, helper_threads=()):
        """SCHED_FIFO for this (the loop's) thread; one warning if refused.

        The threads that share the loop's GIL (the side publisher, the executor) get
        SCHED_FIFO too, at a lower priority: a thread holding the GIL must never be
        preempted by other processes while the loop waits for it (priority inversion; on
        the loaded 2-core machine that made whole periods late).  They only block or work
        briefly, so they cannot starve the machine."""
        if self.virtual_time or self.priority <= 0:
            return "SCHED_OTHER (not asked: virtual time)" if self.virtual_time else "SCHED_OTHER (not asked)"
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(self.priority))
            helper = max(1, self.priority - 10)
            for thread in helper_threads:
                if thread is not None and thread.native_id is not None:
                    os.sched_setscheduler(thread.native_id, os.SCHED_FIFO, os.sched_param(helper))
            return f"SCHED_FIFO {self.priority}"
        except (AttributeError, OSError) as exc:
            self.node.get_logger().warning(f"SCHED_FIFO refused ({exc}); the loop runs at normal priority")
            return "SCHED_OTHER (SCHED_FIFO refused)"

    def pin_to_cpu(self, realtime_policy: bool) -> str:
        """This process on cpu_affinity, its recording process off it (cpu_affinity.py).  Not in
        virtual time, where nothing waits for a deadline, and not without SCHED_FIFO: a process
        of normal priority pinned to one CPU waits there behind whatever else runs on it."""
        if self.virtual_time or self.cpu == NO_PINNING:
            return "any CPU"
        if not realtime_policy:
            self.node.get_logger().warning(f"cpu_affinity {self.cpu} not applied: without SCHED_FIFO the loop "
                                           f"would wait behind other processes on that CPU; it runs on any CPU")
            return "any CPU (no SCHED_FIFO)"
        recorder = [self.bag.proc.pid] if self.bag is not None else []
        try:
            return pin_loop(self.cpu, recorder)
        except (OSError, ParameterError) as exc:
            self.node.get_logger().warning(f"cpu_affinity {self.cpu} not applied ({exc}); the loop runs on any CPU")
            return "any CPU (cpu_affinity refused)"

    def run(self, helper_threads=()) -> int:
        self.wait_for_readers()
        if self.stop.is_set():
            return 0
        policy = self.ask_for_realtime([self.sink.thread, *helper_threads])
        policy += ", " + self.pin_to_cpu(policy.startswith("SCHED_FIFO"))
        sys.setswitchinterval(1e-4)     # the loop waits at most this long for the GIL
        freeze_startup_objects()
        t0 = time.perf_counter()
        cpu0 = time.thread_time_ns()
        self.loop.run()
        wall = time.perf_counter() - t0
        loop_cpu = time.thread_time_ns() - cpu0
        if self.sink.inline:
            loop_cpu -= self.sink.cpu_ns         # the publishing done in this thread is counted apart
        try:
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        except (AttributeError, OSError):
            pass
        self.sink.close()
        if self.trajectory is not None:
            self.control.close()        # its planning thread, if a reference was replanned in one
        for pub in self.publishers.values():
            from rclpy.duration import Duration
            pub.wait_for_all_acked(Duration(seconds=2.0))
        recorded = {"messages": 0, "error": None}
        if self.bag is not None:
            recorded = self.bag.finish()
            if recorded.get("error") and recorded["error"] != self.sink.bag_error:
                self.node.get_logger().error(f"recording: {recorded['error']}")
        st = self.loop.stats
        report = {"form": "realtime", "mode": self.mode, "rate": self.hardware.rate, "policy": policy, **st.summary(),
                  "wall_s": wall, "real_time_factor": st.cycles / self.hardware.rate / wall if wall > 0 else math.nan,
                  "loop_cpu_us_per_sample": loop_cpu / 1e3 / max(st.cycles, 1),
                  "publisher_cpu_us_per_sample": (self.sink.cpu_ns - self.sink.record_cpu_ns) / 1e3 / max(st.cycles, 1),
                  "recorder_cpu_us_per_sample": self.sink.record_cpu_ns / 1e3 / max(st.cycles, 1),
                  "messages_published": self.sink.published, "samples_dropped_from_publishing": self.sink.dropped,
                  "messages_recorded": recorded["messages"],
                  "switches": self.control.switches, "final_state": list(getattr(self.hardware, "x", ()))}
        if hasattr(self.hardware, "stats"):
            report["board"] = self.hardware.stats
        log = self.node.get_logger()
        if self.excitation is not None:
            report["excitation_peaks"] = dict(self.control.peaks)
            self.excitation.report(self.control.peaks)
        if self.loop.error:
            log.error(self.loop.error)
        log.info("timing: " + json.dumps(report))
        motor = "duty 0 sent and the bridge disabled" if self.mode == "hardware" else "torque 0"
        log.info(f"stopped after {st.cycles} samples: motor off ({motor})")
        if self.timing_report:
            with open(self.timing_report, "w") as f:
                json.dump(report, f, indent=2)
        self.report_figures(recorded)
        if self.loop.error:
            return 1
        return EXIT_RECORDING_CUT_SHORT if recorded.get("error") else 0

    def report_figures(self, recorded):
        """The run's figures from every sample the loop took: logged, and written to
        figures_report (with the bag's path and what it holds, if recording)."""
        from underact_bag.signals import figures_of
        log = self.node.get_logger()
        try:
            figures = figures_of(self.sink.samples.signals(self.control.reference))
        except ValueError as exc:
            log.warning(f"no figures: {exc}")
            return
        figures["desired_state"] = list(self.control.reference)
        figures["samples"] = len(self.sink.samples)
        if self.bag is not None:
            figures["bag"] = self.bag.path
            figures["bag_messages"] = recorded.get("messages", 0)
            figures["bag_error"] = recorded.get("error")
        log.info("figures: " + json.dumps(figures))
        if self.figures_report:
            try:
                with open(self.figures_report, "w") as f:
                    json.dump(figures, f, indent=2)
            except OSError as exc:
                log.error(f"cannot write figures_report {self.figures_report}: {exc.strerror or exc}")


def main(args=None):
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    from underact_ros.spin import help_requested
    if help_requested(args, __doc__):
        raise SystemExit(0)

    signals = stop_on_signals()
    stop = signals.__enter__()
    quick_acknowledgements()      # lockstep's flow control waits for acknowledgements
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    process = None
    code = 0
    spinning = threading.Event()
    try:
        try:
            process = ControlProcess(stop)
        except ParameterError as exc:
            print(f"error: {exc}", file=sys.stderr)
            code = 2
            return code
        executor = make_executor()
        for node in process.nodes:
            executor.add_node(node)
        spinning.set()

        def spin():
            while spinning.is_set() and rclpy.ok():
                executor.spin_once(timeout_sec=0.05)
        spinner = threading.Thread(target=spin, name="executor", daemon=True)
        spinner.start()       # before the loop asks for SCHED_FIFO: threads inherit the policy
        try:
            code = process.run([spinner])
        finally:
            spinning.clear()
            spinner.join(timeout=2.0)
    finally:
        if process is not None:
            process.hardware.deactivate()       # idempotent: motor off on every way out
            for node in process.nodes:
                node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
        signals.__exit__()
    raise SystemExit(code)
