"""Helpers for tests that run the real multi-process graph: a collector node in the test
process that records what the graph publishes, and a runner around the bringup's
ProcessGroup.  Processes inherit the test run's ROS_DOMAIN_ID (see conftest.py)."""
from __future__ import annotations

import threading
import time

import rclpy
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from underact_bringup.processes import ProcessGroup
from underact_core.interfaces import stamp_to_ns
from underact_core.node_support import reliable_qos


class Collector:
    """Subscribes topics in the test process and keeps every message with its arrival order."""

    def __init__(self, topics: dict, name="test_collector", match_timeout=20.0):
        if not rclpy.ok():
            rclpy.init()
        self.node = rclpy.create_node(name)
        self.messages = {topic: [] for topic in topics}
        self.lock = threading.Lock()
        self.topics = dict(topics)
        self.pending = {}
        self.subs = {}
        for topic, msg_type in topics.items():
            if topic == "joint_states":
                continue
            self.subs[topic] = self._subscribe(topic, msg_type)
        # Subscribe joint_states only once every other topic is matched: the lockstep plant
        # counts us among its readers, so it cannot start before we hear everything.
        self.match_deadline = time.monotonic() + match_timeout
        self.matched_at = None
        self.timer = self.node.create_timer(0.02, self._open_states)
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.stop_flag = False
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _subscribe(self, topic, msg_type):
        # a deep reader history: a test process that falls behind must not lose samples
        return self.node.create_subscription(msg_type, topic, lambda m, t=topic: self._keep(t, m),
                                             reliable_qos(100000))

    def _open_states(self):
        # A reader that sees a writer is not yet seen by it: samples sent before the writer
        # matches us are lost.  Wait a settle time after our side matched (1 s: under load
        # a lockstep run lost its first samples with less).
        now = time.monotonic()
        matched = all(s.get_publisher_count() >= 1 for s in self.subs.values())
        if matched and self.matched_at is None:
            self.matched_at = now
        if (matched and now - self.matched_at >= 1.0) or now > self.match_deadline:
            self.timer.cancel()
            if "joint_states" in self.topics:
                self.subs["joint_states"] = self._subscribe("joint_states", self.topics["joint_states"])

    def _keep(self, topic, msg):
        with self.lock:
            self.messages[topic].append(msg)

    def _spin(self):
        while not self.stop_flag:
            self.executor.spin_once(timeout_sec=0.05)

    def close(self):
        self.stop_flag = True
        self.thread.join(timeout=2)
        self.executor.remove_node(self.node)
        self.node.destroy_node()

    def states(self):
        """[(stamp_ns, (q1, dq1, q2, dq2), effort1)] of joint_states in arrival order."""
        return [(stamp_to_ns(m.header.stamp), (m.position[0], m.velocity[0], m.position[1], m.velocity[1]),
                 m.effort[0]) for m in self.messages.get("joint_states", [])]


def wait_for(predicate, timeout=20.0, poll=0.02) -> bool:
    """Poll predicate until it is true (True) or timeout seconds pass (False)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(poll)
    return False


def run_specs(specs, topics=None, timeout=120.0):
    """Run the graph until the required node exits; returns (returncodes, collector, group)."""
    collector = Collector(topics or {"joint_states": JointState, "torque_command": Float64})
    group = ProcessGroup(output=None)
    try:
        for spec in specs:
            group.start(spec)
        ended = group.wait_required(timeout)
        assert ended is not None, "graph run did not finish in time:\n" + "\n".join(
            f"[{k}] " + "\n".join(v[-20:]) for k, v in group.lines.items())
        # The plant ends once its samples are acknowledged by the readers' DDS layer; on a
        # loaded machine the collector's callbacks can still be working through them.  Wait
        # until no message has arrived for 1 s (at most 60 s).
        last, quiet_since, deadline = -1, time.monotonic(), time.monotonic() + 60.0
        while time.monotonic() < deadline:
            with collector.lock:
                count = sum(len(v) for v in collector.messages.values())
            if count != last:
                last, quiet_since = count, time.monotonic()
            elif time.monotonic() - quiet_since >= 1.0:
                break
            time.sleep(0.05)
    finally:
        group.stop()
        collector.close()
    return group.returncodes(), collector, group
