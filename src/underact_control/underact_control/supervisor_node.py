"""Supervisor node: picks controller 1 or 2 from the joint error energies (eqs. 3.35-3.37).

The switching rule and the pairing are underact_core's (switching.Supervisor and
switched_controller.CommandPairing), the same objects the in-process loop and the realtime
control process use through SwitchedController.

Pairing rule.  A decision is made once per state sample, from that sample's energies, and
the command sent to the plant is the chosen controller's output computed from that same
sample: both are keyed by the JointState stamp (controllers copy the state's stamp into
controllerN/command).  Outputs and states may arrive in either order; the command goes
out as soon as both halves of a pair are here, exactly once per stamp.  An output whose
stamp matches no decision yet waits (a bounded number of stamps); a newer answered stamp
drops everything older.

A non-finite controller output is never forwarded: the last valid command is sent instead
and the event is logged.

Parameters: desired_state, hysteresis_ratio, hysteresis_band, min_dwell (all 0 by default:
exactly the thesis rule).
"""
from __future__ import annotations

import math

from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from underact_core.interfaces import (ACTIVE_TOPIC, COMMAND_TOPIC, CONTROLLER_COMMAND_TOPIC, ENERGY_TOPIC,
                                      STATE_TOPIC, stamp_to_ns)
from underact_core.node_support import accepted_state, declare_float, reliable_qos, spin_node
from underact_core.switched_controller import CommandPairing  # noqa: F401  (the pairing lives in core)
from underact_core.switching import Supervisor, SwitchingConfig

from .reference_input import ReferenceFollower

class SupervisorNode(Node):
    def __init__(self):
        super().__init__("supervisor")
        self.logic = Supervisor(SwitchingConfig(
            hysteresis_ratio=declare_float(self, "hysteresis_ratio", 0.0),
            hysteresis_band=declare_float(self, "hysteresis_band", 0.0),
            min_dwell=declare_float(self, "min_dwell", 0.0)))
        self.reference = ReferenceFollower(self)
        self.pairing = CommandPairing()
        self.last_valid = 0.0
        self.command_pub = None   # created once both controllers are matched, see below
        self.active_pub = self.create_publisher(Float64, ACTIVE_TOPIC, reliable_qos())
        self.energy_pubs = [self.create_publisher(Float64, ENERGY_TOPIC.format(i), reliable_qos()) for i in (1, 2)]
        self.create_subscription(JointState, STATE_TOPIC, self.on_state, reliable_qos())
        self.output_subs = [
            self.create_subscription(JointState, CONTROLLER_COMMAND_TOPIC.format(which),
                                     lambda msg, w=which: self.on_output(w, msg), reliable_qos())
            for which in (1, 2)]
        # Readiness barrier: the torque_command publisher appears only once both controllers'
        # outputs are matched, so a plant that waits for it starts only when the whole
        # control path can answer.
        self.ready_timer = self.create_timer(0.02, self.open_command_output)
        c = self.logic.config
        self.get_logger().info(f"switching: hysteresis ratio {c.hysteresis_ratio:g} band {c.hysteresis_band:g}, "
                               f"min dwell {c.min_dwell:g} s")

    def open_command_output(self):
        if all(sub.get_publisher_count() >= 1 for sub in self.output_subs):
            self.command_pub = self.create_publisher(Float64, COMMAND_TOPIC, reliable_qos())
            self.ready_timer.cancel()
            self.get_logger().info("both controllers matched; torque_command open")

    def on_state(self, msg):
        sample = accepted_state(self, msg)
        if sample is None:
            return
        stamp, x = sample
        if stamp in self.pairing.answered or stamp in self.pairing.decisions:
            return  # a re-sent sample: decided already
        previous = self.logic.active
        active = self.logic.select(stamp * 1e-9, x, self.reference.value)
        if previous is not None and active != previous:
            self.get_logger().debug(f"switch to controller {active} (E1 {self.logic.energies[0]:.4g}, "
                                    f"E2 {self.logic.energies[1]:.4g})")
        energies = self.logic.energies
        self.send(self.pairing.add_decision(stamp, active))
        # after the command (if it could go already): keep the diagnostics off the
        # state-to-command path where possible
        self.active_pub.publish(Float64(data=float(active)))
        for pub, e in zip(self.energy_pubs, energies):
            pub.publish(Float64(data=e))

    def on_output(self, which, msg):
        if len(msg.effort) != 1:
            self.get_logger().warning(f"controller{which}/command rejected: effort must have 1 entry, got {len(msg.effort)}")
            return
        self.send(self.pairing.add_output(which, stamp_to_ns(msg.header.stamp), msg.effort[0]))

    def send(self, torque):
        if torque is None:
            return
        if self.command_pub is None:
            self.get_logger().warning("a command is ready before both controllers matched; dropped")
            return
        if not math.isfinite(torque):
            self.get_logger().error(f"controller output {torque!r} is not finite; sending the last valid command "
                                    f"{self.last_valid:g} N m instead")
            torque = self.last_valid
        self.last_valid = torque
        self.command_pub.publish(Float64(data=float(torque)))


def main(args=None):
    raise SystemExit(spin_node(SupervisorNode, args))
