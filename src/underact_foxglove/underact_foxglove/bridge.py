"""foxglove_bridge: the graph's topics live in Foxglove, over the foxglove-sdk WebSocket server.

Every ROS topic of the graph (or the `topics` listed) becomes a Foxglove channel with
message encoding `cdr` and the type's full `ros2msg` schema (the one our bags carry).
Messages are forwarded as received, serialized, and stamped with their receive time. The
server also carries two channels of its own:

- `/robot_description`: the arm's URDF (underact_description) as a std_msgs/msg/String,
  sent again to each client that subscribes (a late client gets it too). The bridge also
  publishes it on the ROS graph, transient local, as robot_state_publisher does, so that a
  recording made while the bridge runs carries it. The layout's 3D panel draws the URDF
  and moves its joints from `/joint_states` (Foxglove's URDF layer in joint-states mode).

Parameters: the rows of PARAMETERS below (name, default, bounds, description).

Open Foxglove, "Open connection", "Foxglove WebSocket", ws://localhost:8765; then import
the layout src/underact_foxglove/layouts/underact.json.
"""
from __future__ import annotations

import sys
import time

from underact_core.errors import ParameterError
from underact_ros.parameters import Param, declare_parameters
from underact_ros.spin import spin_node

URDF_TOPIC = "/robot_description"

PARAMETERS = (
    Param("host", "127.0.0.1", "interface to listen on (127.0.0.1: loopback only)"),
    Param("port", 8765, "WebSocket port (0 = any free port, logged)", low=0, high=65535),
    Param("topics", [], "topics to forward; empty = every topic the graph has", kind="string_list"),
    Param("urdf", "", "URDF file; empty = the installed underact_description one"),
    Param("discovery_period", 0.5, "s between looks for new topics", low=0.0, low_open=True),
)


def make_bridge_class():
    import foxglove
    from rclpy.node import Node
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from rclpy.serialization import serialize_message
    from std_msgs.msg import String

    from underact_bag.msgdefs import full_definition
    from underact_bag.qos import adapted_qos
    from underact_ros.messages import message_class

    class Listener:
        """Sends the URDF to each client that subscribes to its channel."""

        def __init__(self, bridge):
            self.bridge = bridge

        def on_subscribe(self, client, channel):
            if channel.topic == URDF_TOPIC:
                self.bridge.send_urdf()

        def on_unsubscribe(self, client, channel):
            pass

    class FoxgloveBridge(Node):
        def __init__(self, **kwargs):
            super().__init__("foxglove_bridge", **kwargs)
            p = declare_parameters(self, PARAMETERS)
            host, port = p["host"], p["port"]
            self.wanted = [self.resolve_topic_name(t) for t in p["topics"]]
            urdf_path = p["urdf"]
            discovery_period = p["discovery_period"]
            if not urdf_path:
                from underact_description.urdf import installed_urdf_path
                urdf_path = installed_urdf_path()
            try:
                with open(urdf_path) as f:
                    self.urdf = f.read()
            except OSError as exc:
                raise ParameterError(f"parameter urdf: cannot read {urdf_path}: {exc.strerror}")
            self.channels = {}        # ROS topic -> foxglove Channel
            self.subscriptions_by_topic = {}
            self.forwarded = 0
            self._urdf_channel = foxglove.Channel(
                URDF_TOPIC, message_encoding="cdr",
                schema=foxglove.Schema(name="std_msgs/msg/String", encoding="ros2msg",
                                       data=full_definition("std_msgs/msg/String").encode()))
            self._urdf_data = bytes(serialize_message(String(data=self.urdf)))
            latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                 durability=DurabilityPolicy.TRANSIENT_LOCAL)
            self.create_publisher(String, URDF_TOPIC, latched).publish(String(data=self.urdf))
            try:
                self.server = foxglove.start_server(name="underact", host=host, port=port,
                                                    server_listener=Listener(self))
            except Exception as exc:  # the port is taken, the host is not an interface
                raise ParameterError(f"cannot start the Foxglove server on {host}:{port}: {exc}")
            self.port = self.server.port
            self._discover()
            self.create_timer(float(discovery_period), self._discover)
            self.get_logger().info(f"Foxglove WebSocket server on ws://{host}:{self.port}")

        # --- topics ------------------------------------------------------------------------
        def _discover(self):
            try:
                graph = self.get_topic_names_and_types()
            except Exception:  # the context is going down
                return
            for topic, types in graph:
                if topic in self.subscriptions_by_topic or topic == URDF_TOPIC:
                    continue
                if self.wanted and topic not in self.wanted:
                    continue
                if not self.wanted and any(part.startswith("_") for part in topic.split("/") if part):
                    continue
                if len(types) != 1:
                    continue
                self._forward(topic, types[0])

        def _forward(self, topic, type_name):
            try:
                cls = message_class(type_name)
                definition = full_definition(type_name)
            except (ParameterError, LookupError) as exc:
                self.get_logger().warn(f"not forwarding {topic}: {exc}")
                self.subscriptions_by_topic[topic] = None
                return
            self.channels[topic] = foxglove.Channel(
                topic, message_encoding="cdr",
                schema=foxglove.Schema(name=type_name, encoding="ros2msg", data=definition.encode()))
            profiles = [i.qos_profile for i in self.get_publishers_info_by_topic(topic)]
            self.subscriptions_by_topic[topic] = self.create_subscription(
                cls, topic, lambda data, t=topic: self._on_message(t, data), adapted_qos(profiles, 100), raw=True)

        def _on_message(self, topic, data):
            self.channels[topic].log(bytes(data), log_time=time.time_ns())
            self.forwarded += 1

        def send_urdf(self):
            self._urdf_channel.log(self._urdf_data, log_time=time.time_ns())

        def close(self):
            self.server.stop()

    return FoxgloveBridge


def main(args=None) -> int:
    return spin_node(lambda: make_bridge_class()(), args)


if __name__ == "__main__":
    sys.exit(main())
