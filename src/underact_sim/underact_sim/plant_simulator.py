"""Plant simulator node: the arm of underact_core.model (stick-slip Coulomb friction, RK4 with
friction events located inside the step), optionally behind the Table 5.2 motor
(`motor_in_loop`, the `realistic` condition set: config/conditions_realistic.yaml).

The plant itself is underact_core.hardware.SimulatedHardware (state, saturation, rejected
commands, RK4 periods and steps); this node moves its samples and commands over ROS.

Publishes the state on `joint_states` once per control period and applies the latest
`torque_command` (saturated at torque_limit).  Two clock modes:

- lockstep: sample k is published (with /clock = t_k) and the plant waits for the one
  command computed from it, then integrates one control period and publishes sample k+1.
  Deterministic, and as fast as the graph answers.  Before sample 0 it waits until
  `lockstep_subscribers` readers are matched on joint_states and a publisher on
  torque_command, plus `start_delay` seconds for discovery to settle.  If no command comes
  within `lockstep_timeout` s it publishes the same sample again (same stamp; the
  controllers and the supervisor answer a stamp only once).
- realtime: a wall-clock loop; every physics step uses the latest command (zero-order
  hold, like a real plant: a command acts from the first physics step after it arrives),
  and every control period the state is published; its effort is the mean torque applied
  over the period that ended.  It measures the state-to-command
  latency (first command after each sample) and the share of periods whose command came
  after the next sample was due ("late"), and writes them to `timing_report` if given.
"""
from __future__ import annotations

import json
import math
import sys
import threading
import time

from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from underact_core.closed_loop import Rates, STALL_TORQUE, steps_for
from underact_core.interfaces import COMMAND_TOPIC, STATE_TOPIC, MessageError, sample_time_ns
from underact_core.hardware import HardwareError, SimulatedHardware
from underact_ros import cdr
from underact_ros.parameters import Param, control_rate_param, declare_arm, declare_motor_in_loop, declare_parameters
from underact_ros.qos import reliable_qos
from underact_ros.sample_publisher import SamplePublisher
from underact_ros.spin import spin_node

CLOCK_MODES = ("lockstep", "realtime")

PARAMETERS = (
    control_rate_param(100.0),
    Param("physics_rate", 1000.0, "physics (RK4) rate, Hz; an integer multiple of control_rate",
          low=0.0, low_open=True),
    Param("clock_mode", "lockstep", "lockstep: each sample waits for its command (sim time on /clock); "
          "realtime: the wall clock drives the physics", choices=CLOCK_MODES),
    Param("initial_state", (0.0, 0.0, 0.0, 0.0), "the arm's state at t = 0 [q1, dq1, q2, dq2] (rad, rad/s)",
          kind="float_list", length=4),
    Param("duration", 30.0, "s of arm time after which the run ends; 0 = until stopped", low=0.0),
    Param("torque_limit", STALL_TORQUE, "saturation of the applied torque, N m; 0 = no limit", low=0.0,
          finite=False),
    Param("lockstep_subscribers", 2.0, "lockstep: readers on joint_states to wait for before sample 0", low=0.0),
    Param("lockstep_timeout", 2.0, "lockstep: s without a command after which the sample is sent again",
          low=0.0, low_open=True),
    Param("start_delay", 0.5, "s of discovery settling after the readiness barrier", low=0.0),
    Param("timing_report", "", "realtime: write the latency figures to this JSON file; empty = none"),
)


class PlantSimulator(Node):
    def __init__(self):
        super().__init__("plant_simulator")
        arm = declare_arm(self)
        p = declare_parameters(self, PARAMETERS)
        self.rates = Rates(p["control_rate"], p["physics_rate"])
        self.mode = p["clock_mode"]
        x0 = p["initial_state"]
        duration = p["duration"]
        self.steps = steps_for(duration, self.rates.control_rate) if duration > 0 else None
        self.torque_limit = p["torque_limit"]
        self.motor = declare_motor_in_loop(self)
        self.hardware = SimulatedHardware(arm, self.rates.control_rate, self.rates.physics_rate, x0, self.torque_limit,
                                          self.motor)
        self.min_subscribers = int(p["lockstep_subscribers"])
        self.lockstep_timeout = p["lockstep_timeout"]
        self.start_delay = p["start_delay"]
        self.timing_report = p["timing_report"]

        self.done = False
        self.exit_code = 0

        self.state_pub = self.create_publisher(JointState, STATE_TOPIC, reliable_qos())
        self.state_out = SamplePublisher(self.state_pub)     # only while a reader is matched
        # raw, and the samples published as bytes (cdr.py): no rclpy message conversion per sample
        self.command_sub = self.create_subscription(Float64, COMMAND_TOPIC, self.on_command, reliable_qos(), raw=True)
        self.get_logger().info(
            f"{self.mode} plant: control {self.rates.control_rate:g} Hz, physics {self.rates.physics_rate:g} Hz, "
            f"x0 {list(x0)}, duration {duration:g} s, torque limit {self.torque_limit:g} N m, "
            f"motor {'Table 5.2' if self.motor else 'none'}, Coulomb "
            f"{'tanh' if arm.coulomb_velocity_scale > 0 else 'stick-slip'}")
        if self.mode == "lockstep":
            self.clock_out = SamplePublisher(self.create_publisher(Clock, "/clock", reliable_qos(10)))
            self.awaiting = False
            self.ready_since = None
            self.last_publish_wall = 0.0
            self.timer = self.create_timer(0.02, self.lockstep_watch)
        else:
            self.latencies = []
            self.late = 0
            self.answered = True
            self.sample_wall = 0.0
            self.lock = threading.Lock()
            self.thread = threading.Thread(target=self.realtime_loop, daemon=True)
            self.start_time = None
            self.thread.start()

    # --- the plant's state lives in the hardware ------------------------------------------
    @property
    def k(self) -> int:
        return self.hardware.k

    @property
    def x(self) -> tuple:
        return self.hardware.x

    @property
    def rejected(self) -> int:
        return self.hardware.rejected

    # --- commands -----------------------------------------------------------------------
    def hold_command(self, value):
        if not self.hardware.set_command(value):
            self.get_logger().error(f"non-finite torque command {value!r} rejected; "
                                    f"holding {self.hardware.last_valid:g} N m")

    def on_command(self, data: bytes):
        try:
            value = cdr.read_float64(data)
        except MessageError as exc:
            self.get_logger().error(f"torque_command rejected: {exc}")
            return
        if self.mode == "lockstep":
            if not self.awaiting:
                if not self.done and self.k < (self.steps or math.inf):
                    self.get_logger().warning("torque command arrived while no sample was waiting for one; ignored")
                return
            self.awaiting = False
            self.hold_command(value)
            self.advance()
        else:
            now = time.perf_counter()
            with self.lock:
                self.hold_command(value)
                if not self.answered:
                    self.answered = True
                    self.latencies.append(now - self.sample_wall)

    # --- lockstep -----------------------------------------------------------------------
    def publish_sample(self):
        lockstep = self.mode == "lockstep"
        stamp = sample_time_ns(self.k, self.rates.control_rate) if lockstep else self.get_clock().now().nanoseconds
        self.state_out.publish(cdr.joint_state(stamp, self.hardware.x, self.hardware.applied))
        if lockstep and self.clock_out.readers():   # after the sample, which the controllers wait for
            self.clock_out.send(cdr.clock(stamp))

    def lockstep_watch(self):
        if self.done:
            return
        now = time.monotonic()
        if self.k == 0 and not self.awaiting:
            matched = (self.state_pub.get_subscription_count() >= self.min_subscribers
                       and self.command_sub.get_publisher_count() >= 1)
            if not matched:
                self.ready_since = None
                return
            if self.ready_since is None:
                self.ready_since = now
                self.get_logger().info("graph matched; starting after the settle delay")
            if now - self.ready_since < self.start_delay:
                return
            self.awaiting = True
            self.last_publish_wall = now
            self.first_sample_wall = time.perf_counter()
            self.publish_sample()
            return
        if self.awaiting and now - self.last_publish_wall > self.lockstep_timeout:
            self.get_logger().warning(f"no command for sample {self.k} within {self.lockstep_timeout:g} s; publishing it again")
            self.last_publish_wall = now
            self.publish_sample()

    def advance(self):
        try:
            self.hardware.hold(1)
        except HardwareError as exc:
            self.get_logger().error(str(exc))
            self.finish(1)
            return
        last = self.steps is not None and self.k >= self.steps
        if not last:
            self.awaiting = True
            self.last_publish_wall = time.monotonic()
        self.publish_sample()
        if last:
            wall = time.perf_counter() - self.first_sample_wall
            report = {"clock_mode": "lockstep", "control_rate": self.rates.control_rate, "steps": self.k,
                      "wall_s": wall, "steps_per_s": self.k / wall,
                      "real_time_factor": self.k / wall / self.rates.control_rate}
            self.get_logger().info("timing: " + json.dumps(report))
            self.write_report(report)
            self.finish(0)

    def finish(self, code: int):
        from rclpy.duration import Duration
        self.state_pub.wait_for_all_acked(Duration(seconds=2.0))
        self.get_logger().info(f"run finished after {self.k} control periods; final state {list(self.x)}; "
                               f"{self.rejected} non-finite commands rejected")
        self.exit_code = code
        self.done = True

    # --- realtime -----------------------------------------------------------------------
    def realtime_loop(self):
        # Two threads share the GIL here (this loop and the executor delivering commands);
        # a short switch interval keeps a command from waiting behind a physics step.
        sys.setswitchinterval(1e-4)
        period = self.rates.control_dt
        # wait for the graph like lockstep does, so the first periods are not all "late"
        while not self.done and (self.state_pub.get_subscription_count() < self.min_subscribers
                                 or self.command_sub.get_publisher_count() < 1):
            time.sleep(0.02)
        time.sleep(self.start_delay)
        # The physics runs on the wall clock one RK4 step at a time, each step using the
        # latest command: a command takes effect at the first physics step after it
        # arrives, as on a real plant, not a whole control period later.
        dt = self.rates.physics_dt
        sub = self.rates.substeps
        start = time.perf_counter()
        j = 0  # physics steps done
        while not self.done:
            if j % sub == 0:
                with self.lock:
                    if not self.answered and self.k > 0:
                        self.late += 1
                    self.answered = False
                    self.sample_wall = time.perf_counter()
                    self.publish_sample()
                if self.steps is not None and self.k >= self.steps:
                    break
            with self.lock:
                self.hardware.physics_step()
            j += 1
            if j % sub == 0:
                try:
                    self.hardware.end_period()   # effort = the mean torque over the period
                except HardwareError as exc:
                    self.get_logger().error(str(exc))
                    break
            delay = start + j * dt - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
        time.sleep(2 * period)  # let the last command come back before we judge it
        with self.lock:
            if not self.answered:
                self.late += 1
        self.write_timing_report()
        self.finish(0)

    def write_timing_report(self):
        lat = sorted(self.latencies)
        periods = self.k + 1

        def pct(p):
            return lat[min(len(lat) - 1, int(p * len(lat)))] if lat else math.nan
        report = {"clock_mode": "realtime", "control_rate": self.rates.control_rate, "samples": periods, "answered": len(lat),
                  "late": self.late, "late_share": self.late / periods,
                  "latency_p50_s": pct(0.50), "latency_p99_s": pct(0.99), "latency_max_s": lat[-1] if lat else math.nan}
        self.get_logger().info("timing: " + json.dumps(report))
        self.write_report(report)

    def write_report(self, report):
        if self.timing_report:
            with open(self.timing_report, "w") as f:
                json.dump(report, f, indent=2)


def main(args=None):
    raise SystemExit(spin_node(PlantSimulator, args))


if __name__ == "__main__":
    main()
