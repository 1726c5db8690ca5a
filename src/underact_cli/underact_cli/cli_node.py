"""The short-lived rclpy node behind each verb (ros2cli without its daemon: `--no-daemon`).

It is hidden (its name starts with '_', as ros2cli's own nodes), discovers on the same
LOCALHOST / ROS_DOMAIN_ID rules as every process of the project (the environment decides;
unset ROS_AUTOMATIC_DISCOVERY_RANGE means LOCALHOST here too), and takes `--ros-args` like
any node (e.g. `-p use_sim_time:=true` for `topic hz` on a lockstep graph).
"""
from __future__ import annotations

import os
import time
from contextlib import contextmanager

DEFAULT_SPIN_TIME = 1.0     # s of discovery before a graph query answers (ros2cli: 0.5 s without its daemon)
SETTLE_TIME = 0.5           # ... and then until the graph has not changed for this long
SETTLE_LIMIT = 10.0         # s: at most this much longer


def hidden(name: str) -> bool:
    """ros2cli's rule: a name any of whose tokens starts with '_' is hidden."""
    return any(token.startswith("_") for token in name.split("/") if token)


def fully_qualified(node_name: str) -> str:
    return node_name if node_name.startswith("/") else "/" + node_name


def split_node_name(full: str):
    """('/ns', 'name') of '/ns/name'."""
    full = fully_qualified(full)
    namespace, _, name = full.rpartition("/")
    return namespace or "/", name


@contextmanager
def cli_node(ros_args=(), name="underact_cli"):
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    from underact_ros.qos import quick_acknowledgements
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    quick_acknowledgements()     # the workspace's Fast DDS profile: quick acks, frequent announcements
    args = ["underact", "--ros-args", *ros_args] if ros_args else ["underact"]
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node(f"_{name}_{os.getpid()}", start_parameter_services=False)
    try:
        yield node
    finally:
        node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()


def spin_for(node, seconds: float, until=None):
    """Spin `node` for `seconds` (discovery, answers), or until until() is true."""
    import rclpy
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        if until is not None and until():
            return True
        rclpy.spin_once(node, timeout_sec=min(0.05, max(0.0, deadline - time.monotonic())))
    return until() if until is not None else True


def graph_signature(node):
    nodes = tuple(sorted(node.get_node_names_and_namespaces()))
    # endpoint counts too: a topic appears with its first endpoint, the others trickle in after
    topics = tuple(sorted((name, tuple(types), node.count_publishers(name), node.count_subscribers(name))
                          for name, types in node.get_topic_names_and_types()))
    return nodes, topics


def nodes_without_endpoints(node) -> list:
    """The discovered nodes (but this one) whose /rosout publisher is not known yet: every rclpy
    and rclcpp node has one from its start, so a node without it is one whose endpoints have
    not arrived (DDS announces a participant first and its endpoints after)."""
    from rclpy.node import NodeNameNonExistentError
    own = (node.get_name(), node.get_namespace())
    missing = []
    for name, namespace in node.get_node_names_and_namespaces():
        if (name, namespace) == own:
            continue
        try:
            topics = node.get_publisher_names_and_types_by_node(name, namespace)
        except NodeNameNonExistentError:
            topics = []
        if not any(topic == "/rosout" for topic, _ in topics):
            missing.append(namespace.rstrip("/") + "/" + name)
    return sorted(missing)


def graph_known(node, signature, quiet_s: float) -> bool:
    """The graph as far as discovery gives it: every node has shown its endpoints (its /rosout
    publisher), and nodes and endpoints have not changed for SETTLE_TIME."""
    return quiet_s >= SETTLE_TIME and not nodes_without_endpoints(node)


def discover(node, spin_time: float, warn=True) -> bool:
    """Spin for spin_time, then on until the graph is known (graph_known): each discovered
    node's endpoints have arrived, and nothing changed for SETTLE_TIME.  At most SETTLE_LIMIT
    s more; then one line on stderr names the nodes still without endpoints and the limit, and
    the answer is what is known.  Returns whether the graph was known."""
    import sys

    import rclpy
    start = time.monotonic()
    last_change, signature = start, None
    while True:
        now = time.monotonic()
        current = graph_signature(node)
        if current != signature:
            signature, last_change = current, now
        if now - start >= spin_time:
            if graph_known(node, signature, now - last_change):
                return True
            if now - start >= spin_time + SETTLE_LIMIT:
                missing = nodes_without_endpoints(node)
                if warn and missing:
                    print(f"warning: after {spin_time + SETTLE_LIMIT:g} s (--spin-time {spin_time:g} + "
                          f"{SETTLE_LIMIT:g} s) the endpoints of {', '.join(missing)} are still not known; "
                          f"the answer leaves them out", file=sys.stderr)
                return False
        rclpy.spin_once(node, timeout_sec=0.05)


def node_names(node, include_hidden=False):
    """Fully qualified names of the graph's nodes (sorted, ours and hidden ones left out)."""
    names = set()
    for name, namespace in node.get_node_names_and_namespaces():
        full = (namespace.rstrip("/") + "/" + name)
        if include_hidden or not hidden(full):
            names.add(full)
    return sorted(names)
