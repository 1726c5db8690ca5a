"""Reference node: publishes the desired state on `reference` (transient local).

`desired_state` = [qd1, dqd1, qd2, dqd2] is a parameter; setting it at run time
(`ros2 param set /reference desired_state "[1.0, 0.0, -1.0, 0.0]"`) publishes the new
reference, which every control node follows.  Any other publisher on `reference` (for
example `ros2 topic pub --once /reference sensor_msgs/msg/JointState ...`) works too.
"""
from __future__ import annotations

import math

from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from sensor_msgs.msg import JointState

from underact_core.interfaces import REFERENCE_TOPIC
from underact_core.node_support import declare_vector, reliable_qos, spin_node

from .reference_input import reference_message


def desired_state_error(value) -> str | None:
    """Why a value is not a valid desired state, or None."""
    try:
        values = [float(v) for v in value]
    except (TypeError, ValueError):
        return f"desired_state must be a list of 4 numbers, got {value!r}"
    if len(values) != 4 or not all(math.isfinite(v) for v in values):
        return f"desired_state must be a list of 4 finite numbers, got {values}"
    return None


class ReferenceNode(Node):
    def __init__(self):
        super().__init__("reference")
        self.desired = declare_vector(self, "desired_state", (0.0, 0.0, 0.0, 0.0), 4)
        self.pub = self.create_publisher(JointState, REFERENCE_TOPIC, reliable_qos(1, latched=True))
        self.add_on_set_parameters_callback(self.check)
        self.add_post_set_parameters_callback(self.changed)
        self.publish()

    def check(self, params):
        for p in params:
            if p.name == "desired_state":
                why = desired_state_error(p.value)
                if why:
                    return SetParametersResult(successful=False, reason=why)
        return SetParametersResult(successful=True)

    def changed(self, params):
        for p in params:
            if p.name == "desired_state":
                self.desired = tuple(float(v) for v in p.value)
                self.publish()

    def publish(self):
        msg = reference_message(self.desired)
        msg.header.stamp = self.get_clock().now().to_msg()
        self.pub.publish(msg)
        self.get_logger().info(f"reference {list(self.desired)}")


def main(args=None):
    raise SystemExit(spin_node(ReferenceNode, args))
