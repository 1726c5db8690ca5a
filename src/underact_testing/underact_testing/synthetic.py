"""A publisher of the graph's topics for the recorder's tests and benchmarks, with values that
are known functions of the sample index.

  python -m underact_testing.synthetic publish --rate 1000 --duration 5 [--wait-subscribers 1]
publishes every graph topic once per sample (reference once, latched) and prints, as one
JSON line on stdout, how many messages it published on each topic.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time

from underact_core import interfaces as itf

FLOAT_TOPICS = (itf.COMMAND_TOPIC, itf.CONTROLLER_TORQUE_TOPIC.format(1), itf.CONTROLLER_TORQUE_TOPIC.format(2),
                itf.ACTIVE_TOPIC, itf.ENERGY_TOPIC.format(1), itf.ENERGY_TOPIC.format(2))
STATE_TOPICS = (itf.STATE_TOPIC, itf.CONTROLLER_COMMAND_TOPIC.format(1), itf.CONTROLLER_COMMAND_TOPIC.format(2))


def float_value(topic: str, k: int) -> float:
    """The value published on a Float64 topic at sample k."""
    return FLOAT_TOPICS.index(topic) * 1000.0 + k * 0.5 + 0.125


def state_value(topic: str, k: int) -> tuple:
    """(position, velocity, effort) lists published on a JointState topic at sample k."""
    i = STATE_TOPICS.index(topic)
    return ([math.sin(k * 1e-3) + i, k * 1e-3], [math.cos(k * 1e-3), -k * 1e-3 - i], [0.25 * k, 0.0])


def stamp_ns(k: int, rate: float) -> int:
    return itf.sample_time_ns(k, rate)


EXTRA_TOPIC = "extra/status"   # not a graph topic: found by the recorder's discovery
PUBLISHED_LINE = "published every message; waiting for acknowledgements"   # on stdout, before the counts


def extra_value(k: int) -> str:
    return f"status {k}"


def publish(rate: float, duration: float, wait_subscribers: int = 1, wait_timeout: float = 20.0,
            topics=None, extra: bool = False, wait_on=None) -> dict:
    import rclpy
    from rclpy.node import Node
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64
    from underact_ros.messages import joint_state
    from underact_ros.qos import quick_acknowledgements, reliable_qos

    quick_acknowledgements()
    rclpy.init()
    node = Node("synthetic_graph")
    # Every message of the run fits in the writers' history, so a reliable writer never
    # overwrites a sample a slow (CPU-starved) reader has not acknowledged yet: what the
    # reader gets does not depend on how busy the machine is, only on the reader.
    depth = max(1000, int(round(duration * rate)) + 1)
    wanted = set(topics) if topics else set(FLOAT_TOPICS + STATE_TOPICS + (itf.REFERENCE_TOPIC,))
    pubs = {}
    for t in FLOAT_TOPICS:
        if t in wanted:
            pubs[t] = node.create_publisher(Float64, t, reliable_qos(depth))
    for t in STATE_TOPICS:
        if t in wanted:
            pubs[t] = node.create_publisher(JointState, t, reliable_qos(depth))
    if extra:
        from std_msgs.msg import String
        pubs[EXTRA_TOPIC] = node.create_publisher(String, EXTRA_TOPIC, reliable_qos(depth))
        extra_msg = String()
    counts = {t: 0 for t in pubs}
    if itf.REFERENCE_TOPIC in wanted:
        ref_pub = node.create_publisher(JointState, itf.REFERENCE_TOPIC, reliable_qos(1, latched=True))
        ref = JointState(name=list(itf.JOINT_NAMES), position=[0.5, -0.25], velocity=[0.0, 0.0])
        ref_pub.publish(ref)
        counts[itf.REFERENCE_TOPIC] = 1
    deadline = time.monotonic() + wait_timeout
    waited = [p for t, p in pubs.items() if not wait_on or t in wait_on]
    while any(p.get_subscription_count() < wait_subscribers for p in waited):
        if time.monotonic() > deadline:
            print("error: subscribers did not appear", file=sys.stderr)
            break
        rclpy.spin_once(node, timeout_sec=0.02)
    n = int(round(duration * rate))
    t0 = time.monotonic()
    msg_f = Float64()
    for k in range(n):
        target = t0 + k / rate
        delay = target - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        for t in FLOAT_TOPICS:
            if t in pubs:
                msg_f.data = float_value(t, k)
                pubs[t].publish(msg_f)
                counts[t] += 1
        if extra and k % 10 == 0:
            extra_msg.data = extra_value(k)
            pubs[EXTRA_TOPIC].publish(extra_msg)
            counts[EXTRA_TOPIC] += 1
        s = stamp_ns(k, rate)
        for t in STATE_TOPICS:
            if t in pubs:
                pos, vel, eff = state_value(t, k)
                m = joint_state(s, (pos[0], vel[0], pos[1], vel[1]), eff[0])
                pubs[t].publish(m)
                counts[t] += 1
    # said before the acknowledgements are awaited: a test can act once every message is out,
    # and knows the counts even if this process does not live through the waiting and the
    # shutdown (main prints them again at the end)
    print(PUBLISHED_LINE, flush=True)
    print(json.dumps(counts), flush=True)
    from rclpy.duration import Duration
    for p in pubs.values():  # reliable delivery finishes before the publishers go away
        p.wait_for_all_acked(Duration(seconds=60.0))
    node.destroy_node()
    rclpy.shutdown()
    return counts


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m underact_testing.synthetic")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("publish")
    p.add_argument("--rate", type=float, default=1000.0)
    p.add_argument("--duration", type=float, default=5.0)
    p.add_argument("--wait-subscribers", type=int, default=1)
    p.add_argument("--topics", nargs="*")
    p.add_argument("--wait-on", nargs="*", help="topics whose subscribers to wait for (default all)")
    p.add_argument("--extra", action="store_true", help=f"also publish {EXTRA_TOPIC} (std_msgs/String) every 10 samples")
    args = parser.parse_args(argv)
    counts = publish(args.rate, args.duration, args.wait_subscribers, topics=args.topics, extra=args.extra,
                     wait_on=args.wait_on)
    print(json.dumps(counts), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
