"""Controller nodes: one partly stable controller each (underact_core.control_laws).

`collocated_controller` (node controller1, eq. 3.23/3.26) and `noncollocated_controller`
(node controller2, eq. 3.29/3.32).  For every state on joint_states each publishes its
torque on controllerN/torque (Float64) and on controllerN/command: the state it answers
(stamp, position, velocity) with the torque as the shoulder's effort.  The supervisor
decides from that state and pairs the two outputs by its stamp (supervisor_node.py).  A state whose stamp was already answered (the lockstep plant re-sends a sample
when a command got lost) is answered again with the same value, without stepping the
PID integral twice.

Parameters: arm.<field> (the controller's model; may differ from the plant's), kp, kv
(thesis gains by default), ki (0 = PD, the thesis' main design), integral_limit,
control_rate (Hz; the PID integration step), desired_state, compensation_velocity_scale
(0: compensate Coulomb friction with the arm's own law; > 0: with tanh(dq / this)),
rest_speed (shoulder, elbow rad/s: with the arm's own law, a joint with |dq| <= this counts as
at rest; 0 = exactly 0.0, the simulated plant's; on the board path the bringup sets the
deadband of the encoders and the driver's filter, underact_core.sensing.rest_speed,
docs/friction.md "Measured velocities").
The gains and desired_state can be set while the node runs, and take effect from the next
sample; the rest is refused then (runtime_parameters.py).
"""
from __future__ import annotations

from dataclasses import replace

from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from underact_core.control_laws import (COLLOCATED, DEFAULT_INTEGRAL_LIMIT, GAIN_FIELDS, NONCOLLOCATED, THESIS_GAINS,
                                        OuterLoopGains, PartlyStableController)
from underact_core.interfaces import CONTROLLER_COMMAND_TOPIC, CONTROLLER_TORQUE_TOPIC, STATE_TOPIC
from underact_ros import cdr
from underact_ros.messages import accepted_state
from underact_ros.parameters import Param, control_rate_param, declare_arm, declare_parameter, declare_parameters
from underact_ros.qos import reliable_qos
from underact_ros.sample_publisher import SamplePublisher
from underact_ros.spin import spin_node

from .reference_input import ReferenceFollower
from .runtime_parameters import controller_after, follow_sets


COMPENSATION_VELOCITY_SCALE = Param(
    "compensation_velocity_scale", 0.0, "0: compensate Coulomb friction with the arm's own law; eps > 0: with "
    "tanh(dq / eps), for measured velocities (the board path: 0.02)", low=0.0)


REST_SPEED = Param(
    "rest_speed", (0.0, 0.0), "rad/s (shoulder, elbow): with the arm's own Coulomb law, a joint with |dq| <= this "
    "counts as at rest and is compensated for the friction it meets moving as commanded; 0 = exactly at rest "
    "(the simulated plant's exact velocities); the board path: one encoder count through the driver's filter, "
    "(1 - a) rad_per_count / dt", kind="float_list", length=2)


def rest_speed_from_parameters(node) -> tuple:
    """rest_speed, checked (two numbers >= 0): the controller's rest-speed deadband.  Shared
    with the realtime control process."""
    from underact_core.sensing import check_rest_speeds
    return check_rest_speeds(declare_parameter(node, REST_SPEED), "parameter rest_speed")


def gain_parameters(which: int) -> tuple:
    """The outer loop's gains (eqs. 3.26, 3.32); the thesis's PD by default."""
    kp, kv = THESIS_GAINS[which]
    return (Param("kp", kp, "proportional gain of the outer loop, 1/s^2", low=0.0, runtime=True),
            Param("kv", kv, "velocity gain of the outer loop, 1/s", low=0.0, runtime=True),
            Param("ki", 0.0, "integral gain, 1/s^3; 0 = the thesis's PD", low=0.0, runtime=True),
            Param("integral_limit", DEFAULT_INTEGRAL_LIMIT, "clamp of |integral of e dt|, rad s (anti-windup)",
                  low=0.0, runtime=True),
            Param("integral_stuck_speed", 0.0, "> 0: integrate only while |dq_d - dq| is below this, rad/s, "
                  "hold while the joint moves, restart when e changes sign (a breakaway integral); 0: always",
                  low=0.0, runtime=True),
            Param("integral_deadband", 0.0, "with integral_stuck_speed: no integration within this of the "
                  "target, rad", low=0.0, runtime=True))


def controller_model_from_parameters(node):
    """The controller's model: arm.* and compensation_velocity_scale.  On the hardware path the
    velocities are filtered encoder differences, never exactly at rest: the exact sign would
    switch the compensation on their noise, so there the controllers keep the regularised law
    (compensation_velocity_scale > 0).  Shared with the realtime control process."""
    model = declare_arm(node)
    scale = declare_parameter(node, COMPENSATION_VELOCITY_SCALE)
    return replace(model, coulomb_velocity_scale=scale) if scale > 0 else model


class ControllerNode(Node):
    def __init__(self, which: int):
        super().__init__(f"controller{which}")
        self.which = which
        p = declare_parameters(self, gain_parameters(which) + (control_rate_param(100.0),))
        gains = OuterLoopGains(**{name: p[name] for name in GAIN_FIELDS})
        self.dt = 1.0 / p["control_rate"]
        self.controller = PartlyStableController(which, controller_model_from_parameters(self), gains,
                                                 rest_speed=rest_speed_from_parameters(self))
        self.reference = ReferenceFollower(self)
        self.last_stamp = None
        self.last_torque = 0.0
        # published only while a reader is matched (sample_publisher.py): the torque topic
        # is for people and recorders, the command for the supervisor
        self.torque_out = SamplePublisher(
            self.create_publisher(Float64, CONTROLLER_TORQUE_TOPIC.format(which), reliable_qos()))
        self.command_out = SamplePublisher(
            self.create_publisher(JointState, CONTROLLER_COMMAND_TOPIC.format(which), reliable_qos()))
        # raw: the state is read from its bytes and the outputs published as bytes (cdr.py),
        # rclpy's conversion of each message being most of a node's time per sample
        self.create_subscription(JointState, STATE_TOPIC, self.on_state, reliable_qos(), raw=True)
        # a set parameter is checked here and applied after it is stored (runtime_parameters.py):
        # the executor runs these between two samples' callbacks
        follow_sets(self, lambda params: controller_after(self.controller.gains, params), self.apply_parameters)
        kind = "collocated" if which == COLLOCATED else "non-collocated"
        self.get_logger().info(f"{kind} PFL, kp {gains.kp:g} kv {gains.kv:g} ki {gains.ki:g}, "
                               f"rest speed {self.controller.rest_speed[0]:.4g} / {self.controller.rest_speed[1]:.4g} "
                               f"rad/s, desired {list(self.reference.value)}")

    def apply_parameters(self, gains, desired):
        if gains != self.controller.gains:
            self.controller.gains = gains          # the integral state is kept
            self.get_logger().info(f"gains now kp {gains.kp:g} kv {gains.kv:g} ki {gains.ki:g}")
        if desired is not None:
            self.reference.set(desired)

    def on_state(self, data: bytes):
        sample = accepted_state(self, data)
        if sample is None:
            return
        stamp, x = sample
        if stamp != self.last_stamp:
            desired = self.reference.value_for(stamp)     # the supervisor's announcement in force at it
            self.last_torque = float(self.controller.torque(x, desired, self.dt))
            self.last_stamp = stamp
        self.command_out.publish(cdr.joint_state(stamp, x, self.last_torque))
        if self.torque_out.readers():
            self.torque_out.send(cdr.float64(self.last_torque))


def collocated_main(args=None):
    raise SystemExit(spin_node(lambda: ControllerNode(COLLOCATED), args))


def noncollocated_main(args=None):
    raise SystemExit(spin_node(lambda: ControllerNode(NONCOLLOCATED), args))
