"""The desired state every control node shares: a parameter, changeable at run time.

Each control node declares `desired_state` = [qd1, dqd1, qd2, dqd2] and follows the
`reference` topic (sensor_msgs/JointState, transient local): a message there, or a set of the
node's desired_state parameter, replaces the desired state from then on.
"""
from __future__ import annotations

from sensor_msgs.msg import JointState

from underact_core.interfaces import JOINT_NAMES, REFERENCE_TOPIC, MessageError, reference_from_arrays
from underact_ros.parameters import declare_parameter, desired_state_param
from underact_ros.qos import reliable_qos


def reference_message(x_desired) -> JointState:
    msg = JointState()
    msg.name = list(JOINT_NAMES)
    msg.position = [float(x_desired[0]), float(x_desired[2])]
    msg.velocity = [float(x_desired[1]), float(x_desired[3])]
    return msg


class ReferenceFollower:
    """Holds a node's desired state: the parameter first, then the latest topic message."""

    def __init__(self, node):
        self.node = node
        self.value = declare_parameter(node, desired_state_param())
        node.create_subscription(JointState, REFERENCE_TOPIC, self.on_reference, reliable_qos(1, latched=True))

    def on_reference(self, msg):
        try:
            value = reference_from_arrays(msg.name, msg.position, msg.velocity)
        except MessageError as exc:
            self.node.get_logger().warning(f"reference rejected: {exc}")
            return
        self.set(value)

    def set(self, value):
        """A new desired state, from the topic or from the node's desired_state parameter."""
        if value != self.value:
            self.node.get_logger().info(f"desired state now {list(value)}")
        self.value = value
