"""Reference node: publishes the desired state on `reference` (transient local).

`desired_state` = [qd1, dqd1, qd2, dqd2] is a parameter; setting it at run time
(`ros2 param set /reference desired_state "[1.0, 0.0, -1.0, 0.0]"`) publishes the new
reference.  The supervisor takes it and announces it to both controllers with the sample
from which all three apply it (reference_input.py, docs/design.md).  Any other publisher on
`reference`, with any QoS (for example `ros2 topic pub --once /reference
sensor_msgs/msg/JointState ...` with its defaults), works too.
"""
from __future__ import annotations

from rclpy.node import Node
from sensor_msgs.msg import JointState

from underact_core.interfaces import REFERENCE_TOPIC
from underact_ros.parameters import declare_parameter, desired_state_param
from underact_ros.qos import reliable_qos
from underact_ros.spin import spin_node

from .reference_input import reference_message


class ReferenceNode(Node):
    def __init__(self):
        super().__init__("reference")
        # a set outside the row (not 4 finite numbers) is refused by the table's check
        self.desired = declare_parameter(self, desired_state_param())
        self.pub = self.create_publisher(JointState, REFERENCE_TOPIC, reliable_qos(1, latched=True))
        self.add_post_set_parameters_callback(self.changed)
        self.publish()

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
