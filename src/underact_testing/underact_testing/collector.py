"""Collector: a node in the test process that keeps every message of the topics it is given,
with its arrival time, in arrival order; optionally publishes (a probe).

It replaces three copies of the same job (the graph tests' collector, the player test's
listener and the board pty tests' probe).  Topics are subscribed reliable with a deep
history, so a test process that falls behind loses nothing.  With `states_last` (the
default), joint_states is subscribed only once every other topic is matched and has had a
settle time: a lockstep plant counts this reader among those it waits for, so it cannot
start before the collector hears everything.
"""
from __future__ import annotations

import threading
import time

from underact_core.interfaces import stamp_to_ns
from underact_ros.qos import reliable_qos

STATES = "joint_states"


class Collector:
    def __init__(self, topics: dict, name: str = "test_collector", match_timeout: float = 20.0,
                 qos: dict | None = None, states_last: bool = True, depth: int = 100000, publish: dict | None = None):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        if not rclpy.ok():
            rclpy.init()
        self.node = rclpy.create_node(name)
        self.topics = dict(topics)
        self.qos = dict(qos or {})
        self.depth = depth
        self.messages = {topic: [] for topic in topics}
        self.arrivals = {topic: [] for topic in topics}       # time.monotonic() of each message
        self.sent = {topic: [] for topic in topics}           # its writer's source timestamp, ns
        self.lock = threading.Lock()
        self.subs = {}
        self.publishers = {topic: self.node.create_publisher(msg_type, topic, self.qos.get(topic) or reliable_qos())
                           for topic, msg_type in (publish or {}).items()}
        gated = states_last and STATES in self.topics
        for topic, msg_type in self.topics.items():
            if gated and topic == STATES:
                continue
            self.subs[topic] = self._subscribe(topic, msg_type)
        self.match_deadline = time.monotonic() + match_timeout
        self.matched_at = None
        self.timer = self.node.create_timer(0.02, self._open_states) if gated else None
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.stop_flag = False
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    # ------------------------------------------------------------------ subscribing
    def _subscribe(self, topic, msg_type):
        return self.node.create_subscription(msg_type, topic, lambda m, info, t=topic: self._keep(t, m, info),
                                             self.qos.get(topic) or reliable_qos(self.depth))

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
            self.subs[STATES] = self._subscribe(STATES, self.topics[STATES])

    def _keep(self, topic, msg, info):
        now = time.monotonic()
        with self.lock:
            self.messages[topic].append(msg)
            self.arrivals[topic].append(now)
            self.sent[topic].append(info["source_timestamp"])

    def _spin(self):
        while not self.stop_flag:
            self.executor.spin_once(timeout_sec=0.05)

    # ------------------------------------------------------------------ publishing (a probe)
    def publisher(self, topic):
        """The publisher made for `topic` (given as `publish` when the collector was made:
        entities are made before the spin thread starts, since making one while another thread
        spins the node can deadlock rclpy)."""
        return self.publishers[topic]

    # ------------------------------------------------------------------ the graph
    def reads(self, node_name: str, topic: str) -> bool:
        """Whether the graph, as this node has discovered it, shows `node_name` subscribed to
        `topic` (an absolute name)."""
        return any(i.node_name == node_name for i in self.node.get_subscriptions_info_by_topic(topic))

    # ------------------------------------------------------------------ reading
    def count(self, topic=None) -> int:
        with self.lock:
            if topic is not None:
                return len(self.messages[topic])
            return sum(len(v) for v in self.messages.values())

    def received(self, topic, start: int = 0) -> list:
        """A copy of the messages of `topic` so far, from the `start`-th on."""
        with self.lock:
            return self.messages[topic][start:]

    def sent_at(self, topic) -> list:
        """The source timestamp (ns, the writer's system clock at publish) of each message of
        `topic` so far: when it was sent, however late this reader took it."""
        with self.lock:
            return list(self.sent[topic])

    def timed(self, topic, start: int = 0) -> list:
        """[(arrival monotonic time, message)] of `topic` so far, from the `start`-th on (a
        reader that polls keeps its place, so each look costs what is new, not all so far)."""
        with self.lock:
            return list(zip(self.arrivals[topic][start:], self.messages[topic][start:]))

    def states(self):
        """[(stamp_ns, (q1, dq1, q2, dq2), effort1)] of joint_states in arrival order."""
        return [(stamp_to_ns(m.header.stamp), (m.position[0], m.velocity[0], m.position[1], m.velocity[1]),
                 m.effort[0]) for m in self.received(STATES)] if STATES in self.messages else []

    def wait_quiet(self, quiet: float = 1.0, timeout: float = 60.0):
        """Until no message has arrived for `quiet` s (at most `timeout` s): a loaded machine's
        callbacks may still be working through what the graph sent."""
        last, quiet_since, deadline = -1, time.monotonic(), time.monotonic() + timeout
        while time.monotonic() < deadline:
            count = self.count()
            if count != last:
                last, quiet_since = count, time.monotonic()
            elif time.monotonic() - quiet_since >= quiet:
                return
            time.sleep(0.05)

    def close(self):
        self.stop_flag = True
        self.thread.join(timeout=2)
        self.executor.remove_node(self.node)
        self.node.destroy_node()
