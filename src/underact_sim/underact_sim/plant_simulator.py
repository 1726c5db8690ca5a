"""Plant simulator node: the arm of underact_core.model (stick-slip Coulomb friction, RK4 with
friction events located inside the step), optionally behind the Table 5.2 motor
(`motor_in_loop`, the `realistic` condition set: config/conditions_realistic.yaml).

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
from underact_core.interfaces import COMMAND_TOPIC, STATE_TOPIC, finite_torque, sample_time_ns
from underact_core.model import ParameterError, integrate, saturate
from underact_core.node_support import (declare, declare_arm, declare_float, declare_motor, declare_vector,
                                        joint_state, reliable_qos, spin_node)

CLOCK_MODES = ("lockstep", "realtime")


class PlantSimulator(Node):
    def __init__(self):
        super().__init__("plant_simulator")
        self.arm = declare_arm(self)
        self.rates = Rates(declare_float(self, "control_rate", 100.0), declare_float(self, "physics_rate", 1000.0))
        self.mode = declare(self, "clock_mode", "lockstep")
        if self.mode not in CLOCK_MODES:
            raise ParameterError(f"parameter clock_mode must be one of {list(CLOCK_MODES)}, got {self.mode!r}")
        self.x = declare_vector(self, "initial_state", (0.0, 0.0, 0.0, 0.0), 4)
        duration = declare_float(self, "duration", 30.0)
        self.steps = steps_for(duration, self.rates.control_rate) if duration > 0 else None
        self.torque_limit = declare_float(self, "torque_limit", STALL_TORQUE)
        # The `realistic` condition set (config/conditions_realistic.yaml): the Table 5.2 motor
        # between the command and the joint (model.integrate, eqs. 5.5-5.6).
        motor_in_loop = declare(self, "motor_in_loop", False)
        if not isinstance(motor_in_loop, bool):
            raise ParameterError(f"parameter motor_in_loop must be true or false, got {motor_in_loop!r}")
        self.motor = declare_motor(self) if motor_in_loop else None
        self.min_subscribers = int(declare_float(self, "lockstep_subscribers", 3))
        self.lockstep_timeout = declare_float(self, "lockstep_timeout", 2.0)
        self.start_delay = declare_float(self, "start_delay", 0.5)
        self.timing_report = str(declare(self, "timing_report", ""))

        self.k = 0
        self.applied = 0.0          # torque held over the period that ended at sample k
        self.last_valid = 0.0       # last finite command
        self.rejected = 0
        self.done = False
        self.exit_code = 0

        self.state_pub = self.create_publisher(JointState, STATE_TOPIC, reliable_qos())
        self.command_sub = self.create_subscription(Float64, COMMAND_TOPIC, self.on_command, reliable_qos())
        self.get_logger().info(
            f"{self.mode} plant: control {self.rates.control_rate:g} Hz, physics {self.rates.physics_rate:g} Hz, "
            f"x0 {list(self.x)}, duration {duration:g} s, torque limit {self.torque_limit:g} N m, "
            f"motor {'Table 5.2' if self.motor else 'none'}, Coulomb "
            f"{'tanh' if self.arm.coulomb_velocity_scale > 0 else 'stick-slip'}")
        if self.mode == "lockstep":
            self.clock_pub = self.create_publisher(Clock, "/clock", reliable_qos(10))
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

    # --- commands -----------------------------------------------------------------------
    def valid_command(self, value) -> float:
        if finite_torque(value):
            self.last_valid = float(value)
        else:
            self.rejected += 1
            self.get_logger().error(f"non-finite torque command {value!r} rejected; holding {self.last_valid:g} N m")
        return self.last_valid

    def on_command(self, msg):
        if self.mode == "lockstep":
            if not self.awaiting:
                if not self.done and self.k < (self.steps or math.inf):
                    self.get_logger().warning("torque command arrived while no sample was waiting for one; ignored")
                return
            self.awaiting = False
            self.advance(self.valid_command(msg.data))
        else:
            now = time.perf_counter()
            with self.lock:
                u = self.valid_command(msg.data)
                self.command = u
                if not self.answered:
                    self.answered = True
                    self.latencies.append(now - self.sample_wall)

    # --- lockstep -----------------------------------------------------------------------
    def publish_sample(self):
        stamp = sample_time_ns(self.k, self.rates.control_rate)
        if self.mode == "lockstep":
            clock = Clock()
            clock.clock.sec, clock.clock.nanosec = divmod(stamp, 1_000_000_000)
            self.clock_pub.publish(clock)
        else:
            stamp = self.get_clock().now().nanoseconds
        self.state_pub.publish(joint_state(stamp, self.x, self.applied))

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

    def advance(self, command: float):
        tau = saturate(command, self.torque_limit)
        if self.motor is not None:   # effort: the motor's torque at the sample, as simulate() records
            self.applied = self.motor.link_torque(self.motor.voltage_for_torque(tau, self.x[1]), self.x[1])
        else:
            self.applied = tau
        self.x = integrate(self.arm, self.x, tau, self.rates.physics_dt, self.rates.substeps, self.motor)
        self.k += 1
        if not all(math.isfinite(v) for v in self.x):
            self.get_logger().error(f"state diverged at sample {self.k}: {list(self.x)}")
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
        self.command = 0.0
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
                    self.applied_sum = 0.0
                if self.steps is not None and self.k >= self.steps:
                    break
            with self.lock:
                u = saturate(self.command, self.torque_limit)
            self.x = integrate(self.arm, self.x, u, dt, 1, self.motor)
            self.applied_sum += u
            j += 1
            if j % sub == 0:
                self.k += 1
                self.applied = self.applied_sum / sub   # mean torque over the period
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
