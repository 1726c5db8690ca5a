"""`underact topic list|info|echo|hz|pub`, after ros2topic's verbs and output."""
from __future__ import annotations

import math
import signal
import sys
import time

from .cli_node import DEFAULT_SPIN_TIME, SETTLE_LIMIT, cli_node, discover, hidden, spin_for
from .msgyaml import MessageTypeError, echo_text, get_message, message_from_yaml


class CliError(RuntimeError):
    """One line for the user; exit code 1."""


def _stop_flag():
    stop = []
    signal.signal(signal.SIGINT, lambda *_: stop.append("SIGINT"))
    signal.signal(signal.SIGTERM, lambda *_: stop.append("SIGTERM"))
    return stop


def topic_names_and_types(node, include_hidden=False):
    return sorted((name, types) for name, types in node.get_topic_names_and_types()
                  if include_hidden or not hidden(name))


def resolve(node, topic: str) -> str:
    return node.resolve_topic_name(topic)


def topic_type(node, topic, spin_time, wait=False, stop=None):
    """The one type of topic, from discovery (waiting up to spin_time, or forever when wait)."""
    found = {}

    def known():
        for name, types in node.get_topic_names_and_types():
            if name == topic:
                found["types"] = types
                return True
        return False
    deadline = time.monotonic() + spin_time
    while not known():
        if stop:
            return None
        if not wait and time.monotonic() > deadline:
            return None
        spin_for(node, 0.1)
    types = found["types"]
    if len(types) > 1:
        raise CliError(f"topic {topic} has more than one type ({', '.join(types)}); give the type")
    return types[0]


# --- list / info ---------------------------------------------------------------------------

def cmd_list(args):
    with cli_node(args.ros_args) as node:
        discover(node, args.spin_time)
        topics = topic_names_and_types(node, args.include_hidden_topics)
        if args.count_topics:
            print(len(topics))
            return 0
        for name, types in topics:
            print(f"{name} [{', '.join(types)}]" if args.show_types else name)
    return 0


def cmd_info(args):
    with cli_node(args.ros_args) as node:
        topic = resolve(node, args.topic_name)
        spin_for(node, args.spin_time + SETTLE_LIMIT,
                 until=lambda: any(n == topic for n, _ in node.get_topic_names_and_types()))
        discover(node, args.spin_time)   # its endpoints, all of them
        types = dict(node.get_topic_names_and_types()).get(topic)
        if not types:
            raise CliError(f"Unknown topic '{topic}'")
        publishers = node.get_publishers_info_by_topic(topic)
        subscriptions = node.get_subscriptions_info_by_topic(topic)
        subscriptions = [s for s in subscriptions if not hidden(s.node_namespace.rstrip("/") + "/" + s.node_name)]
        publishers = [p for p in publishers if not hidden(p.node_namespace.rstrip("/") + "/" + p.node_name)]
        print(f"Type: {'; '.join(types)}")
        if args.verbose:
            print(f"\nPublisher count: {len(publishers)}\n")
            for info in publishers:
                print(f"{info}\n")
            print(f"Subscription count: {len(subscriptions)}\n")
            for info in subscriptions:
                print(f"{info}\n")
        else:
            print(f"Publisher count: {len(publishers)}")
            print(f"Subscription count: {len(subscriptions)}")
    return 0


# --- QoS as ros2topic chooses it --------------------------------------------------------------

def _qos(node, topic, args, for_publisher=False):
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    reliability = getattr(args, "qos_reliability", None)
    durability = getattr(args, "qos_durability", None)
    depth = getattr(args, "qos_depth", None) or 10
    if not for_publisher:
        offered = [i.qos_profile for i in node.get_publishers_info_by_topic(topic)]
        if reliability is None:   # reliable only if every publisher offers it (ros2topic's choose_qos)
            reliability = "reliable" if offered and all(
                p.reliability == ReliabilityPolicy.RELIABLE for p in offered) else "best_effort"
        if durability is None:
            durability = "transient_local" if offered and all(
                p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in offered) else "volatile"
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE if (reliability or "reliable") == "reliable"
                      else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if durability == "transient_local"
                      else DurabilityPolicy.VOLATILE)


# --- echo ------------------------------------------------------------------------------------

def cmd_echo(args):
    stop = _stop_flag()
    with cli_node(args.ros_args) as node:
        topic = resolve(node, args.topic_name)
        type_name = args.message_type
        if not type_name:
            type_name = topic_type(node, topic, args.spin_time + SETTLE_LIMIT)
            if type_name is None:
                raise CliError(f"topic [{topic}] does not appear to be published yet; "
                               "could not determine its type (give it: underact topic echo TOPIC TYPE)")
        cls = get_message(type_name)
        received = []

        def on_message(msg):
            if args.once and received:
                return
            try:
                text = echo_text(msg, args.field, None if args.full_length else args.truncate_length,
                                 args.no_arr, args.no_str, args.flow_style)
            except MessageTypeError as exc:
                stop.append(str(exc))
                return
            sys.stdout.write(text + "---\n")
            sys.stdout.flush()
            received.append(1)

        # the publishers' QoS, for a subscription that matches them all: a latched topic's
        # sample is only had with transient_local, so wait (a little) for a publisher to be known
        spin_for(node, 5.0, until=lambda: node.count_publishers(topic) > 0)
        spin_for(node, 0.1)
        node.create_subscription(cls, topic, on_message, _qos(node, topic, args))
        deadline = time.monotonic() + args.timeout if args.timeout else None
        import rclpy
        while not stop and not (args.once and received):
            if deadline and time.monotonic() > deadline:
                raise CliError(f"no message on {topic} within {args.timeout:g} s")
            rclpy.spin_once(node, timeout_sec=0.05)
        if stop and stop[0] not in ("SIGINT", "SIGTERM"):
            raise CliError(stop[0])
    return 0


# --- hz --------------------------------------------------------------------------------------

def rate_figures(times):
    """(average rate, min, max, std dev of the periods, window) of arrival times in s, as ros2 hz."""
    periods = [b - a for a, b in zip(times, times[1:])]
    if not periods:
        return None
    mean = sum(periods) / len(periods)
    if mean <= 0:
        return None
    std = math.sqrt(sum((p - mean) ** 2 for p in periods) / len(periods))
    return 1.0 / mean, min(periods), max(periods), std, len(periods) + 1


def cmd_hz(args):
    stop = _stop_flag()
    import rclpy
    with cli_node(args.ros_args) as node:
        topic = resolve(node, args.topic_name)
        type_name = topic_type(node, topic, args.spin_time, wait=True, stop=stop)
        if type_name is None:
            return 0
        times = []

        def on_message(_raw):
            now = node.get_clock().now().nanoseconds
            if now == 0:      # use_sim_time and no /clock yet: no time to give it
                return
            times.append(now * 1e-9)
            if len(times) > args.window:
                del times[0]
        node.create_subscription(get_message(type_name), topic, on_message, _qos(node, topic, args), raw=True)
        next_report = time.monotonic() + 1.0
        reports = 0
        while not stop:
            rclpy.spin_once(node, timeout_sec=0.05)
            if time.monotonic() >= next_report:
                next_report += 1.0
                figures = rate_figures(times)
                if figures is None:
                    print("no new messages", flush=True)
                    continue
                rate, low, high, std, window = figures
                print(f"average rate: {rate:.3f}\n\tmin: {low:.3f}s max: {high:.3f}s std dev: {std:.5f}s "
                      f"window: {window}", flush=True)
                reports += 1
                if args.reports and reports >= args.reports:
                    break
    return 0


# --- pub -------------------------------------------------------------------------------------

def cmd_pub(args):
    stop = _stop_flag()
    import rclpy
    cls = get_message(args.message_type)
    msg = message_from_yaml(args.message_type, args.values)
    times = 1 if args.once else args.times
    wait_subscribers = args.wait_matching_subscriptions
    if wait_subscribers is None:
        wait_subscribers = 1 if times else 0
    with cli_node(args.ros_args) as node:
        topic = resolve(node, args.topic_name)
        publisher = node.create_publisher(cls, topic, _qos(node, topic, args, for_publisher=True))
        if wait_subscribers:
            print(f"Waiting for at least {wait_subscribers} matching subscription(s)...", flush=True)
            while not stop and publisher.get_subscription_count() < wait_subscribers:
                rclpy.spin_once(node, timeout_sec=0.05)
        print("publisher: beginning loop", flush=True)
        count = 0
        period = 1.0 / args.rate if args.rate > 0 else None
        next_time = time.monotonic()
        while not stop:
            publisher.publish(msg)
            count += 1
            if args.print and count % args.print == 0:
                print(f"publishing #{count}: {msg}\n", flush=True)
            if times and count >= times:
                break
            next_time += period
            while not stop and time.monotonic() < next_time:
                rclpy.spin_once(node, timeout_sec=max(0.0, min(0.05, next_time - time.monotonic())))
        # reliable readers have the messages once they acknowledged them (at most 5 s: a reader
        # that went away meanwhile must not hold the command), then ros2's --keep-alive
        from rclpy.duration import Duration
        publisher.wait_for_all_acked(Duration(seconds=5.0))
        spin_for(node, args.keep_alive)
    return 0


def add_parser(subparsers):
    parser = subparsers.add_parser("topic", help="Various topic related sub-commands")
    verbs = parser.add_subparsers(dest="verb", metavar="Commands")
    verbs.required = True

    def spin_option(p):
        p.add_argument("--spin-time", type=float, default=DEFAULT_SPIN_TIME,
                       help=f"seconds of discovery before answering (default {DEFAULT_SPIN_TIME:g})")

    p = verbs.add_parser("list", help="Output a list of available topics")
    p.add_argument("-t", "--show-types", action="store_true", help="Additionally show the topic type")
    p.add_argument("-c", "--count-topics", action="store_true", help="Only display the number of topics discovered")
    p.add_argument("--include-hidden-topics", action="store_true", help="Consider hidden topics as well")
    spin_option(p)
    p.set_defaults(func=cmd_list)

    p = verbs.add_parser("info", help="Print information about a topic")
    p.add_argument("topic_name", help="Name of the ROS topic to get info (e.g. '/chatter')")
    p.add_argument("-v", "--verbose", action="store_true",
                   help="Prints detailed information like the node name, node namespace, topic type, "
                        "GUID and QoS Profile of the publishers and subscribers to this topic")
    spin_option(p)
    p.set_defaults(func=cmd_info)

    def qos_options(p):
        p.add_argument("--qos-depth", type=int, default=None, help="Queue size setting to subscribe/publish with")
        p.add_argument("--qos-reliability", choices=("reliable", "best_effort"), default=None)
        p.add_argument("--qos-durability", choices=("volatile", "transient_local"), default=None)

    p = verbs.add_parser("echo", help="Output messages from a topic")
    p.add_argument("topic_name", help="Name of the ROS topic to listen to (e.g. '/chatter')")
    p.add_argument("message_type", nargs="?", help="Type of the ROS message (e.g. 'std_msgs/msg/String')")
    p.add_argument("--once", action="store_true", help="Print the first message received and then exit")
    p.add_argument("--field", help="Echo a selected field of a message, e.g. 'position' or 'header.stamp'")
    p.add_argument("--truncate-length", "-l", type=int, default=128,
                   help="The length to truncate arrays, bytes, and strings to (default: 128)")
    p.add_argument("--full-length", "-f", action="store_true", help="Output all elements for arrays, bytes, strings")
    p.add_argument("--no-arr", action="store_true", help="Don't print array fields of messages")
    p.add_argument("--no-str", action="store_true", help="Don't print string fields of messages")
    p.add_argument("--flow-style", action="store_true", help="Print collections in the block style")
    p.add_argument("--timeout", type=float, default=0.0,
                   help="give up (exit 1) after this many seconds without a message (default 0: wait forever)")
    qos_options(p)
    spin_option(p)
    p.set_defaults(func=cmd_echo)

    p = verbs.add_parser("hz", help="Print the average publishing rate to screen")
    p.add_argument("topic_name", help="Name of the ROS topic to listen to (e.g. '/chatter')")
    p.add_argument("--window", "-w", type=int, default=10000,
                   help="window size, in # of messages, for calculating rate (default: 10000)")
    p.add_argument("--reports", type=int, default=0,
                   help="stop after this many reports (default 0: until Ctrl-C; not in ros2)")
    qos_options(p)
    spin_option(p)
    p.set_defaults(func=cmd_hz)

    p = verbs.add_parser("pub", help="Publish a message to a topic")
    p.add_argument("topic_name", help="Name of the ROS topic to publish to (e.g. '/chatter')")
    p.add_argument("message_type", help="Type of the ROS message (e.g. 'std_msgs/msg/String')")
    p.add_argument("values", nargs="?", default="{}", help="Values to fill the message with in YAML format")
    p.add_argument("-r", "--rate", type=float, default=1.0, help="Publishing rate in Hz (default: 1)")
    p.add_argument("-p", "--print", type=int, default=1, help="Only print every N-th published message (default: 1)")
    group = p.add_mutually_exclusive_group()
    group.add_argument("-1", "--once", action="store_true", help="Publish one message and exit")
    group.add_argument("-t", "--times", type=int, default=0, help="Publish this number of times and then exit")
    p.add_argument("-w", "--wait-matching-subscriptions", type=int, default=None,
                   help="Wait until finding the specified number of matching subscriptions "
                        "(default 1 with --once or --times, else 0)")
    p.add_argument("--keep-alive", type=float, default=0.1,
                   help="Keep publishing node alive for N seconds after the last msg (default: 0.1)")
    qos_options(p)
    p.set_defaults(func=cmd_pub)
