"""Supervisor node: picks controller 1 or 2 from the joint error energies (eqs. 3.35-3.37).

The switching rule and the pairing are underact_core's (switching.Supervisor and
switched_controller.CommandPairing), the same objects the in-process loop and the realtime
control process use through SwitchedController.

Pairing rule.  A decision is made once per state sample, from that sample's energies, and
the command sent to the plant is the chosen controller's output computed from that same
sample: both are keyed by the JointState stamp.  The supervisor does not read joint_states:
each controllerN/command carries the state it answers (stamp, position, velocity) with the
output as the shoulder's effort.  The first command of a stamp brings the decision; the
command to the plant goes out as soon as the chosen controller's output is here, exactly
once per stamp.  A stamp older than one decided already is not decided again (the
supervisor's rule only moves forward in time); an output whose stamp has no decision waits
(a bounded number of stamps); a newer answered stamp drops everything older.  Reading the
state from the commands saves the graph one of its six deliveries per sample (README, "The
control process on a CPU of its own, and the state through the commands").

A non-finite controller output is never forwarded: the last valid command is sent instead
and the event is logged.

Parameters: desired_state, switching_rule ("thesis" or "improved"), and the rule's fields
hysteresis_ratio, hysteresis_band, min_dwell, terminal_radius, ...  With "thesis" they are the
optional brakes of eq. 3.37 (all 0 by default: exactly eq. 3.37).  With "improved" the preset
applies, and a field given other than its default replaces the preset's value (e.g.
terminal_radius for the encoders' resolution on the board, README).  The rule's fields and
desired_state can be set while the node runs, and take effect from the next sample;
switching_rule is refused then (runtime_parameters.py).
"""
from __future__ import annotations

import math
from dataclasses import fields, replace

from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from underact_core.interfaces import (ACTIVE_TOPIC, COMMAND_TOPIC, CONTROLLER_COMMAND_TOPIC, ENERGY_TOPIC,
                                      MessageError, state_from_arrays)
from underact_ros import cdr
from underact_ros.parameters import Param, declare_parameter, declare_parameters, desired_state_param
from underact_ros.qos import reliable_qos
from underact_ros.sample_publisher import SamplePublisher
from underact_ros.spin import spin_node
from underact_core.switched_controller import CommandPairing  # noqa: F401  (the pairing lives in core)
from underact_core.switching import SWITCHING_RULES, Supervisor, SwitchingConfig

from .reference_input import ANNOUNCED_REFERENCE_TOPIC, ReferenceInput, announcement_message, announcement_qos
from .reference_sync import ReferencePlan, ReferenceTimeline, applied_line
from .runtime_parameters import SWITCHING_FIELDS, follow_sets, supervisor_after

_SWITCHING_DESCRIPTIONS = {
    "hysteresis_ratio": "switch only when the other energy exceeds (1 + this) times the active one's "
                        "(0: eq. 3.37)",
    "hysteresis_band": "... and by more than this, rad^2 (0: eq. 3.37)",
    "min_dwell": "s the active controller is kept at least (0: none)",
    "terminal_radius": "rad: with the elbow's error inside it (and the shoulder's inside "
                       "terminal_shoulder_radius) controller 1 is held (0: no terminal phase)",
    "terminal_exit_ratio": "leave the terminal phase outside this ratio times terminal_radius",
    "terminal_shoulder_radius": "rad: the shoulder's entry radius of the terminal phase (0: terminal_radius)",
    "velocity_weight1": "E1 = e1^2 + w1 de1^2 (1: eq. 3.36)",
    "velocity_weight2": "E2 = e2^2 + w2 de2^2 (1: eq. 3.36)",
}


REFERENCE_LEAD = Param(
    "reference_lead", 0.0, "s from the sample at which the supervisor takes a new /reference to the first sample "
    "it applies to.  0: the next sample, and the supervisor sends the command of the sample it took it at only "
    "once every reader of supervisor/reference has acknowledged it (lockstep: every node from the same sample); "
    "> 0: no wait (realtime: every node from the same sample as long as each has it within this time)", low=0.0)
ACK_TIMEOUT_S = 5.0      # the longest the lockstep supervisor waits for its announcement's acknowledgements


def switching_parameters() -> tuple:
    """switching_rule and the thesis rule's optional brakes, one row each (SwitchingConfig's
    fields and defaults)."""
    rows = [Param("switching_rule", "thesis", "thesis: eq. 3.37 with the options below; improved: the preset "
                  "of underact_core.switching, where an option below given other than its default replaces "
                  "the preset's value", choices=tuple(SWITCHING_RULES))]
    for f in fields(SwitchingConfig):
        rows.append(Param(f.name, float(getattr(SwitchingConfig(), f.name)),
                          _SWITCHING_DESCRIPTIONS.get(f.name, f"SwitchingConfig.{f.name}"), kind="float",
                          low=1.0 if f.name == "terminal_exit_ratio" else 0.0, runtime=True))
    return tuple(rows)


def switching_config_from_parameters(node) -> SwitchingConfig:
    """switching_rule "thesis": eq. 3.37, with the optional brakes (SwitchingConfig's fields,
    all 0 by default) as given.  "improved": the preset of underact_core.switching
    (docs/friction.md), with each field given other than its default in place of the preset's
    (a running control process already takes a set field that way).  The supervisor node and
    the realtime control process's supervisor both read their rule here.  The fields'
    parameters then hold the values in force, so `ros2 param get` shows the preset's."""
    p = declare_parameters(node, switching_parameters())
    config = switching_config(p["switching_rule"], {name: p[name] for name in SWITCHING_FIELDS})
    in_force = [Parameter(name, value=float(getattr(config, name))) for name in SWITCHING_FIELDS
                if getattr(config, name) != p[name]]
    if in_force:
        node.set_parameters(in_force)
    return config


def describe_switching(c: SwitchingConfig) -> str:
    """The rule a supervisor runs, as its start-up log line says it."""
    return (f"switching: hysteresis ratio {c.hysteresis_ratio:g} (x{c.hysteresis_scale_to_noncollocated:g} into "
            f"controller 2) band {c.hysteresis_band:g}, min dwell {c.min_dwell:g} s, terminal radius "
            f"{c.terminal_radius:g} rad (shoulder {c.terminal_shoulder_radius:g}), velocity weights "
            f"{c.velocity_weight1:g} {c.velocity_weight2:g}")


def switching_config(rule: str, values: dict) -> SwitchingConfig:
    """The rule's SwitchingConfig from the supervisor's field values (switching_config_from_parameters)."""
    if rule == "thesis":
        return SwitchingConfig(**values)
    defaults = SwitchingConfig()
    return replace(SWITCHING_RULES[rule], **{name: v for name, v in values.items() if v != getattr(defaults, name)})


class SupervisorNode(Node):
    def __init__(self):
        super().__init__("supervisor")
        self.logic = Supervisor(switching_config_from_parameters(self))
        # one reference for the whole graph (docs/design.md): the supervisor takes /reference,
        # and announces each new desired state with the first sample it applies to
        desired = declare_parameter(self, desired_state_param())
        self.lead_ns = int(round(declare_parameter(self, REFERENCE_LEAD) * 1e9))
        self.plan = ReferencePlan(desired)
        self.timeline = ReferenceTimeline(desired)
        self.announce_out = self.create_publisher(JointState, ANNOUNCED_REFERENCE_TOPIC, announcement_qos())
        self.pairing = CommandPairing()
        self.last_decided = None   # the newest stamp decided
        self.last_valid = 0.0
        self.command_out = None   # created once both controllers are matched, see below
        # the diagnostics are published only while a reader is matched (sample_publisher.py)
        self.active_out = SamplePublisher(self.create_publisher(Float64, ACTIVE_TOPIC, reliable_qos()))
        self.energy_outs = [SamplePublisher(self.create_publisher(Float64, ENERGY_TOPIC.format(i), reliable_qos()))
                            for i in (1, 2)]
        # raw subscriptions and serialized publishing (cdr.py), as in the controller nodes; the
        # state comes with the controllers' commands (see the pairing rule above)
        self.output_subs = [
            self.create_subscription(JointState, CONTROLLER_COMMAND_TOPIC.format(which),
                                     lambda data, w=which: self.on_output(w, data), reliable_qos(), raw=True)
            for which in (1, 2)]
        # Readiness barrier: the torque_command publisher appears only once both controllers'
        # outputs are matched, so a plant that waits for it starts only when the whole
        # control path can answer.
        self.ready_timer = self.create_timer(0.02, self.open_command_output)
        self.reference_input = ReferenceInput(self, self.on_reference)
        # set parameters: checked, then applied between two samples (runtime_parameters.py)
        follow_sets(self, lambda params: supervisor_after(self.logic.config, params), self.apply_parameters)
        self.get_logger().info(describe_switching(self.logic.config))

    def apply_parameters(self, config, desired):
        if config != self.logic.config:
            self.logic.config = config
            self.get_logger().info(describe_switching(config))
        if desired is not None:       # this node's own parameter: this node only
            if tuple(desired) != self.timeline.value:
                self.get_logger().info(f"desired state now {list(desired)} (this node's desired_state)")
            self.timeline.override(desired)

    def on_reference(self, value):
        """A new desired state on /reference: announced at the next sample decided (or at once
        while no sample can flow yet: the command output is not open)."""
        if not self.plan.propose(value):
            return
        if self.command_out is None:
            self.announce(None)
        else:
            self.get_logger().info(f"reference {list(value)} taken; it applies from the sample after the next one "
                                   f"decided" + (f" + {self.lead_ns * 1e-9:g} s" if self.lead_ns else ""))

    def announce(self, after_ns):
        """The pending desired state to every consumer, from the first sample after `after_ns`
        (+ reference_lead); with no lead, wait until every reader holds it."""
        ann = self.plan.announce(after_ns, self.lead_ns)
        if ann is None:
            return
        self.timeline.add(ann)
        self.announce_out.publish(announcement_message(ann))
        self.get_logger().info(f"reference {ann.seq} {list(ann.value)} announced, from stamp {ann.from_ns} ns")
        if after_ns is not None and self.lead_ns == 0:
            from rclpy.duration import Duration
            if not self.announce_out.wait_for_all_acked(Duration(seconds=ACK_TIMEOUT_S)):
                self.get_logger().warning(f"reference {ann.seq}: not every reader of {ANNOUNCED_REFERENCE_TOPIC} "
                                          f"acknowledged it within {ACK_TIMEOUT_S:g} s; a controller may apply it late")

    def controllers_hear_announcements(self) -> bool:
        """Whether every node that publishes a controller's command reads supervisor/reference."""
        readers = {(i.node_namespace, i.node_name)
                   for i in self.get_subscriptions_info_by_topic(self.announce_out.topic_name)}
        writers = {(i.node_namespace, i.node_name) for sub in self.output_subs
                   for i in self.get_publishers_info_by_topic(sub.topic_name)}
        return bool(writers) and writers <= readers

    def open_command_output(self):
        if all(sub.get_publisher_count() >= 1 for sub in self.output_subs) and self.controllers_hear_announcements():
            self.command_out = SamplePublisher(self.create_publisher(Float64, COMMAND_TOPIC, reliable_qos()))
            self.ready_timer.cancel()
            self.get_logger().info("both controllers matched; torque_command open")

    def decide(self, stamp, x) -> int:
        """The decision for the state x sampled at `stamp`."""
        if self.plan.pending is not None:
            self.announce(stamp)      # before this sample's command: the next sample is not out yet
        self.last_decided = stamp
        desired, applied = self.timeline.value_at(stamp)
        if applied is not None:
            self.get_logger().info(applied_line(applied, stamp))
        previous = self.logic.active
        active = self.logic.select(stamp * 1e-9, x, desired)
        if previous is not None and active != previous:
            self.get_logger().debug(f"switch to controller {active} (E1 {self.logic.energies[0]:.4g}, "
                                    f"E2 {self.logic.energies[1]:.4g})")
        self.send(self.pairing.add_decision(stamp, active))
        return active

    def publish_diagnostics(self, active):
        f = cdr.float64
        if self.active_out.readers():
            self.active_out.send(f(float(active)))
        for out, e in zip(self.energy_outs, self.logic.energies):
            if out.readers():
                out.send(f(float(e)))

    def on_output(self, which, data: bytes):
        try:
            stamp, names, position, velocity, effort = cdr.read_joint_state(data)
            x = state_from_arrays(names, position, velocity)
            if not effort:
                raise MessageError("effort is empty: it carries the controller's output")
        except MessageError as exc:
            self.get_logger().warning(f"controller{which}/command rejected: {exc}")
            return
        active = self.decide(stamp, x) if self.last_decided is None or stamp > self.last_decided else None
        self.send(self.pairing.add_output(which, stamp, effort[0]))
        if active is not None:      # after the command: the diagnostics stay off the state-to-command path
            self.publish_diagnostics(active)

    def send(self, torque):
        if torque is None:
            return
        if self.command_out is None:
            self.get_logger().warning("a command is ready before both controllers matched; dropped")
            return
        if not math.isfinite(torque):
            self.get_logger().error(f"controller output {torque!r} is not finite; sending the last valid command "
                                    f"{self.last_valid:g} N m instead")
            torque = self.last_valid
        self.last_valid = torque
        self.command_out.publish(cdr.float64(float(torque)))


def main(args=None):
    raise SystemExit(spin_node(SupervisorNode, args))
