"""player: republish a bag on its original topics with its original timing.

Messages are sent as they were recorded (serialized, never decoded), each at
start + (log_time - first log_time - offset) / rate, with the QoS the recorded publishers
offered (reliable / transient local only if all of them did, as rosbag2 plays).

/clock: a bag that holds a /clock topic (a lockstep run) replays it like any topic; for any
other bag the player publishes /clock itself, `--clock-rate` times a second, carrying the
bag's receive time, so nodes with use_sim_time follow the replay.  --no-clock turns both off.

Paced replay (--pace-by TOPIC): after each message the player also waits (up to
--pace-timeout s) until one more message has arrived on TOPIC, the answer of the nodes
under test, so a fast recording (a lockstep run steps in about 1 ms) replays into slower
processes without their dropping samples; the recorded timing stays a lower bound.

usage: player BAG [--rate F] [--start-offset S] [--loop] [--topics T ...] [--remap FROM:=TO ...]
                  [--clock-rate HZ | --no-clock] [--wait-subscribers N] [--wait-for TOPIC ...]
                  [--pace-by TOPIC [--pace-timeout S]] [--delay S] [--wait-for-all-acked MS]
                  [--ros-args ...]

Before it exits the player waits until every reliable subscriber has acknowledged every
message (--wait-for-all-acked, 2000 ms by default, 0 for as long as it takes, as in
rosbag2), and says so on stderr when one had not.
"""
from __future__ import annotations

import argparse
import sys
import time

from underact_ros.spin import ros_session

from .bagfile import BagError
from .qos import playback_profile, profiles_from_yaml
from .reader import bag_info, iter_raw

CLOCK_TOPIC = "/clock"


def parse_remaps(items) -> dict:
    out = {}
    for item in items or []:
        if ":=" not in item:
            raise ValueError(f"remap {item!r} must be FROM:=TO")
        src, dst = item.split(":=", 1)
        if not src or not dst:
            raise ValueError(f"remap {item!r} must be FROM:=TO")
        out[src if src.startswith("/") else "/" + src] = dst if dst.startswith("/") else "/" + dst
    return out


def select_topics(bag_topics, wanted) -> list:
    """The bag's topics to play; names may be given with or without the leading '/'."""
    if not wanted:
        return sorted(bag_topics)
    chosen = []
    for name in wanted:
        full = name if name.startswith("/") else "/" + name
        if full not in bag_topics:
            raise ValueError(f"topic {name} is not in the bag (it has {', '.join(sorted(bag_topics))})")
        chosen.append(full)
    return chosen


def _message_class(type_name):
    from underact_ros.messages import message_class
    return message_class(type_name)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="player", description="Replay a bag on its original topics.")
    parser.add_argument("bag")
    parser.add_argument("--rate", type=float, default=1.0, help="speed factor (default 1: recorded timing)")
    parser.add_argument("--start-offset", type=float, default=0.0, help="s into the bag to start from")
    parser.add_argument("--loop", action="store_true", help="play again and again until stopped")
    parser.add_argument("--topics", nargs="+", help="play only these topics")
    parser.add_argument("--remap", nargs="+", default=[], metavar="FROM:=TO", help="publish FROM on TO")
    parser.add_argument("--clock-rate", type=float, default=100.0, help="Hz of the generated /clock (default 100)")
    parser.add_argument("--no-clock", action="store_true", help="publish no /clock at all")
    parser.add_argument("--wait-subscribers", type=int, default=0,
                        help="wait until every played topic has this many subscribers before starting")
    parser.add_argument("--wait-for", nargs="+", default=[], metavar="TOPIC",
                        help="wait until these topics have a publisher (e.g. a node's output) before starting")
    parser.add_argument("--wait-timeout", type=float, default=30.0, help="s to wait for the above (default 30)")
    parser.add_argument("--pace-by", metavar="TOPIC",
                        help="after each message, wait for one more message on TOPIC (the answer of the nodes fed)")
    parser.add_argument("--pace-timeout", type=float, default=2.0, help="s to wait for each answer (default 2)")
    parser.add_argument("--delay", type=float, default=0.0, help="s to sleep before playing")
    parser.add_argument("--wait-for-all-acked", type=float, default=2000.0, metavar="MS",
                        help="ms to wait at the end until every reliable subscriber has acknowledged "
                             "every message (default 2000; 0: no limit)")
    parser.add_argument("--quiet", action="store_true")
    return parser


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    ros_args = []
    if "--ros-args" in argv:
        i = argv.index("--ros-args")
        argv, ros_args = argv[:i], argv[i:]
    args = build_parser().parse_args(argv)
    try:
        if not args.rate > 0:
            raise ValueError(f"--rate must be positive, got {args.rate:g}")
        if args.wait_for_all_acked < 0:
            raise ValueError(f"--wait-for-all-acked must not be negative, got {args.wait_for_all_acked:g}")
        if args.start_offset < 0:
            raise ValueError(f"--start-offset must not be negative, got {args.start_offset:g}")
        if not args.clock_rate > 0:
            raise ValueError(f"--clock-rate must be positive, got {args.clock_rate:g}")
        remaps = parse_remaps(args.remap)
        info = bag_info(args.bag)
        topics = select_topics(info.topics, args.topics)
        classes = {t: _message_class(info.topics[t]["type"]) for t in topics}
    except (ValueError, BagError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except Exception as exc:  # e.g. a type that is not installed
        print(f"error: {exc}", file=sys.stderr)
        return 2

    with ros_session(["player", *ros_args]) as stop:
        return _play(args, info, topics, classes, remaps, stop)


def _play(args, info, topics, classes, remaps, stop) -> int:
    import rclpy
    node = rclpy.create_node("player")
    try:
        publishers = {}
        for t in topics:
            qos = playback_profile(profiles_from_yaml(info.topics[t]["offered_qos_profiles"]))
            publishers[t] = node.create_publisher(classes[t], remaps.get(t, t), qos)
        clock_pub = None
        generate_clock = not args.no_clock and CLOCK_TOPIC not in topics
        if generate_clock:
            from rosgraph_msgs.msg import Clock
            from underact_ros.qos import reliable_qos
            clock_pub = node.create_publisher(Clock, CLOCK_TOPIC, reliable_qos(10))
        if args.pace_by:
            args.pace_by = args.pace_by if args.pace_by.startswith("/") else "/" + args.pace_by
            args.wait_for = list(args.wait_for) + [args.pace_by]
        if not _wait_ready(node, publishers, args, stop):
            return 1
        pace = _Pace(node, args.pace_by, args.pace_timeout) if args.pace_by else None
        if args.delay > 0:
            _sleep(args.delay, stop)
        sent = 0
        while not stop.is_set():
            sent += _play_once(node, info, topics, publishers, clock_pub, args, stop, pace)
            if not args.loop:
                break
        # reliable delivery is done only when the readers have acknowledged: wait for it
        # before the publishers go away (a negative Duration is rmw's "no limit")
        limit = rclpy.duration.Duration(nanoseconds=int(args.wait_for_all_acked * 1e6)
                                        if args.wait_for_all_acked > 0 else -1)
        unacked = [t for t, pub in publishers.items() if not pub.wait_for_all_acked(limit)]
        if unacked:
            print(f"player: warning: not every subscriber acknowledged every message on {', '.join(unacked)} "
                  f"within {args.wait_for_all_acked:g} ms", file=sys.stderr)
        if not args.quiet:
            late = f"; {pace.missed} answers on {args.pace_by} did not come in time" if pace and pace.missed else ""
            print(f"player: {sent} messages sent from {args.bag}{late}", file=sys.stderr)
        return 0
    finally:
        node.destroy_node()


def _sleep(seconds, stop):
    end = time.monotonic() + seconds
    while not stop.is_set() and time.monotonic() < end:
        time.sleep(min(0.05, max(0.0, end - time.monotonic())))


def _wait_ready(node, publishers, args, stop) -> bool:
    import rclpy
    deadline = time.monotonic() + args.wait_timeout
    wanted = [w if w.startswith("/") else "/" + w for w in args.wait_for]
    while not stop.is_set():
        ok = all(p.get_subscription_count() >= args.wait_subscribers for p in publishers.values())
        ok = ok and all(len(node.get_publishers_info_by_topic(w)) > 0 for w in wanted)
        if ok:
            return True
        if time.monotonic() > deadline:
            print(f"error: subscribers or publishers to wait for did not appear within {args.wait_timeout:g} s",
                  file=sys.stderr)
            return False
        rclpy.spin_once(node, timeout_sec=0.02)
    return False


class _Pace:
    """Counts the messages on the topic that answers each played message."""

    def __init__(self, node, topic, timeout):
        from underact_ros.messages import message_class

        from .qos import subscription_qos
        types = dict(node.get_topic_names_and_types()).get(topic)
        if not types:
            raise BagError(f"--pace-by topic {topic} has no publisher")
        self.node = node
        self.timeout = timeout
        self.count = 0
        self.missed = 0
        self.sub = node.create_subscription(message_class(types[0]), topic, self._on, subscription_qos(1000), raw=True)

    def _on(self, _data):
        self.count += 1

    def wait_for_answer(self, before: int, stop):
        import rclpy
        deadline = time.monotonic() + self.timeout
        while not stop.is_set() and self.count <= before:
            if time.monotonic() > deadline:
                self.missed += 1
                return
            rclpy.spin_once(self.node, timeout_sec=0.01)


def _play_once(node, info, topics, publishers, clock_pub, args, stop, pace=None) -> int:
    from rosgraph_msgs.msg import Clock

    first = info.start_ns
    offset_ns = int(round(args.start_offset * 1e9))
    start = time.monotonic()
    clock_period = 1.0 / args.clock_rate
    next_clock = 0.0
    sent = 0

    def publish_clock(bag_ns):
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = divmod(int(bag_ns), 1_000_000_000)
        clock_pub.publish(msg)

    for schema, channel, message in iter_raw(args.bag, topics):
        if stop.is_set():
            break
        rel = message.log_time - first - offset_ns
        if rel < 0:
            continue
        due = rel * 1e-9 / args.rate
        while True:
            now = time.monotonic() - start
            if clock_pub is not None and now >= next_clock:
                publish_clock(first + offset_ns + int(now * args.rate * 1e9))
                next_clock += clock_period
            wait = due - now
            if wait <= 0 or stop.is_set():
                break
            limit = wait if clock_pub is None else min(wait, max(0.0, next_clock - now))
            time.sleep(min(limit, 0.05))
        if stop.is_set():
            break
        before = pace.count if pace else 0
        publishers[channel.topic].publish(bytes(message.data))
        sent += 1
        if pace is not None:
            pace.wait_for_answer(before, stop)
            start_shift = (time.monotonic() - start) - due
            if start_shift > 0:
                start += start_shift  # the recorded spacing resumes after the answer
    if clock_pub is not None and not stop.is_set():
        publish_clock(first + offset_ns + int((time.monotonic() - start) * args.rate * 1e9))
    return sent


if __name__ == "__main__":
    sys.exit(main())
