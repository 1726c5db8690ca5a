"""Controller nodes: one partly stable controller each (underact_core.control_laws).

`collocated_controller` (node controller1, eq. 3.23/3.26) and `noncollocated_controller`
(node controller2, eq. 3.29/3.32).  For every state on joint_states each publishes its
torque on controllerN/torque (Float64) and the same value on controllerN/command, a
JointState stamped with the state's stamp, by which the supervisor pairs it with the
state.  A state whose stamp was already answered (the lockstep plant re-sends a sample
when a command got lost) is answered again with the same value, without stepping the
PID integral twice.

Parameters: arm.<field> (the controller's model; may differ from the plant's), kp, kv
(thesis gains by default), ki (0 = PD, the thesis' main design), integral_limit,
control_rate (Hz; the PID integration step), desired_state, compensation_velocity_scale
(0: compensate Coulomb friction with the arm's own law; > 0: with tanh(dq / this), for
measured velocities: the board path sets 0.02, docs/friction.md section 7).
"""
from __future__ import annotations

from dataclasses import replace

from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from underact_core.control_laws import (COLLOCATED, DEFAULT_INTEGRAL_LIMIT, NONCOLLOCATED, THESIS_GAINS, OuterLoopGains,
                                        PartlyStableController)
from underact_core.interfaces import CONTROLLER_COMMAND_TOPIC, CONTROLLER_TORQUE_TOPIC, STATE_TOPIC
from underact_core.errors import ParameterError
from underact_core.node_support import accepted_state, declare_arm, declare_float, reliable_qos, spin_node

from .reference_input import ReferenceFollower


def controller_model_from_parameters(node):
    """The controller's model: arm.* and compensation_velocity_scale.  On the hardware path the
    velocities are filtered encoder differences, never exactly at rest: the exact sign would
    switch the compensation on their noise, so there the controllers keep the regularised law
    (compensation_velocity_scale > 0).  Shared with the realtime control process."""
    model = declare_arm(node)
    scale = declare_float(node, "compensation_velocity_scale", 0.0)
    if scale < 0:
        raise ParameterError(f"parameter compensation_velocity_scale must be >= 0, got {scale!r}")
    return replace(model, coulomb_velocity_scale=scale) if scale > 0 else model


class ControllerNode(Node):
    def __init__(self, which: int):
        super().__init__(f"controller{which}")
        self.which = which
        kp, kv = THESIS_GAINS[which]
        gains = OuterLoopGains(kp=declare_float(self, "kp", kp), kv=declare_float(self, "kv", kv),
                               ki=declare_float(self, "ki", 0.0),
                               integral_limit=declare_float(self, "integral_limit", DEFAULT_INTEGRAL_LIMIT))
        rate = declare_float(self, "control_rate", 100.0)
        if rate <= 0:
            raise ParameterError(f"parameter control_rate must be positive, got {rate!r}")
        self.dt = 1.0 / rate
        self.controller = PartlyStableController(which, controller_model_from_parameters(self), gains)
        self.reference = ReferenceFollower(self)
        self.last_stamp = None
        self.last_torque = 0.0
        self.torque_pub = self.create_publisher(Float64, CONTROLLER_TORQUE_TOPIC.format(which), reliable_qos())
        self.command_pub = self.create_publisher(JointState, CONTROLLER_COMMAND_TOPIC.format(which), reliable_qos())
        self.create_subscription(JointState, STATE_TOPIC, self.on_state, reliable_qos())
        kind = "collocated" if which == COLLOCATED else "non-collocated"
        self.get_logger().info(f"{kind} PFL, kp {gains.kp:g} kv {gains.kv:g} ki {gains.ki:g}, "
                               f"desired {list(self.reference.value)}")

    def on_state(self, msg):
        sample = accepted_state(self, msg)
        if sample is None:
            return
        stamp, x = sample
        if stamp != self.last_stamp:
            self.last_torque = self.controller.torque(x, self.reference.value, self.dt)
            self.last_stamp = stamp
        out = JointState()
        out.header.stamp = msg.header.stamp
        out.name = ["shoulder"]
        out.effort = [self.last_torque]
        self.command_pub.publish(out)
        self.torque_pub.publish(Float64(data=self.last_torque))


def collocated_main(args=None):
    raise SystemExit(spin_node(lambda: ControllerNode(COLLOCATED), args))


def noncollocated_main(args=None):
    raise SystemExit(spin_node(lambda: ControllerNode(NONCOLLOCATED), args))
