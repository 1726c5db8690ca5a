"""`underact bag info|play|record`, with ros2bag's options and `info` output, over our own
tools (underact_bag's reader, player and recorder)."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

from .topic import CliError


def format_size(size: int) -> str:
    """rosbag2's bag size: B, KiB, MiB, GiB with one decimal."""
    value = float(size)
    for unit in ("B", "KiB", "MiB", "GiB"):
        if value < 1024 or unit == "GiB":
            return f"{int(value)} B" if unit == "B" else f"{value:.1f} {unit}"
        value /= 1024


def format_time(ns: int) -> str:
    seconds, rest = divmod(int(ns), 1_000_000_000)
    stamp = time.strftime("%b %e %Y %H:%M:%S", time.localtime(seconds))
    return f"{stamp}.{rest:09d} ({seconds}.{rest:09d})"


def format_duration(ns: int) -> str:
    seconds, rest = divmod(int(ns), 1_000_000_000)
    return f"{seconds}.{rest:09d}s"


def info_text(path: str) -> str:
    """What `ros2 bag info PATH` prints, for a bag directory or a bare MCAP file."""
    from underact_bag.reader import bag_info
    info = bag_info(path)
    files = info.files or [path]
    indent = " " * 19
    lines = [""]
    lines.append("Files:             " + f"\n{indent}".join(os.path.basename(f) for f in files))
    lines.append("Bag size:          " + format_size(sum(os.path.getsize(f) for f in files)))
    lines.append("Storage id:        mcap")
    distro = (info.rosbag2 or {}).get("ros_distro") or info.metadata.get("rosbag2", {}).get("ROS_DISTRO", "")
    lines.append("ROS Distro:        " + distro)
    duration = info.end_ns - info.start_ns if info.message_count else 0
    lines.append("Duration:          " + format_duration(duration))
    lines.append("Start:             " + format_time(info.start_ns))
    lines.append("End:               " + format_time(info.end_ns))
    lines.append("Messages:          " + str(info.message_count))
    topic_lines = [f"Topic: {name} | Type: {entry['type']} | Count: {entry['count']} | Serialization Format: cdr"
                   for name, entry in sorted(info.topics.items())]
    lines.append("Topic information: " + f"\n{indent}".join(topic_lines))
    lines.append("Service:           0")
    lines.append("Service information: ")
    return "\n".join(lines) + "\n"


def cmd_info(args):
    from underact_bag.bagfile import BagError
    try:
        sys.stdout.write(info_text(args.bag_path))
        from underact_bag.reader import bag_info
        if not bag_info(args.bag_path).complete:
            print(f"note: {args.bag_path} was not closed cleanly (no summary): counts are of its complete chunks; "
                  "bag_recover makes it complete", file=sys.stderr)
    except BagError as exc:
        raise CliError(str(exc))
    return 0


def cmd_play(args):
    from underact_bag import player
    from underact_bag.bagfile import BagError
    from underact_bag.reader import bag_info
    argv = [args.bag_path, "--rate", str(args.rate), "--start-offset", str(args.start_offset)]
    if args.topics:
        argv += ["--topics", *args.topics]
    if args.loop:
        argv.append("--loop")
    if args.remap:
        argv += ["--remap", *args.remap]
    if args.clock is not None:
        argv += ["--clock-rate", str(args.clock)]
    else:
        # ros2 bag play publishes /clock only with --clock; a recorded /clock plays like any topic
        try:
            has_clock = "/clock" in bag_info(args.bag_path).topics
        except BagError as exc:
            raise CliError(str(exc))
        if not has_clock:
            argv.append("--no-clock")
    if args.delay:
        argv += ["--delay", str(args.delay)]
    if args.wait_for_all_acked is not None:
        argv += ["--wait-for-all-acked", str(args.wait_for_all_acked)]
    if args.wait_subscribers:
        argv += ["--wait-subscribers", str(args.wait_subscribers)]
    if args.ros_args:
        argv += ["--ros-args", *args.ros_args]
    return player.main(argv)


def default_record_name() -> str:
    """rosbag2's default: rosbag2_YYYY_MM_DD-HH_MM_SS in the current directory."""
    return time.strftime("rosbag2_%Y_%m_%d-%H_%M_%S")


def recorder_command(args) -> list:
    from underact_bringup.processes import executable_path, param_value
    if not args.all and not args.topics:
        raise CliError("need topics to record, or -a/--all")
    if args.storage != "mcap":
        raise CliError(f"storage {args.storage!r} is not available; only mcap")
    output = os.path.abspath(args.output or default_record_name())
    params = {"output": output, "max_bag_size": int(args.max_bag_size),
              "max_bag_duration": float(args.max_bag_duration)}
    if args.topics and not args.all:
        params["topics"] = list(args.topics)
    command = [executable_path("underact_bag", "recorder"), "--ros-args"]
    for key, value in params.items():
        command += ["-p", f"{key}:={param_value(value)}"]
    return command + list(args.ros_args or [])


def cmd_record(args):
    command = recorder_command(args)
    proc = subprocess.Popen(command)
    forward = lambda sig, _frame: proc.send_signal(sig)   # noqa: E731 -- Ctrl-C stops the recorder cleanly
    signal.signal(signal.SIGINT, forward)
    signal.signal(signal.SIGTERM, forward)
    return proc.wait()


def add_parser(subparsers):
    parser = subparsers.add_parser("bag", help="Various rosbag related sub-commands")
    verbs = parser.add_subparsers(dest="verb", metavar="Commands")
    verbs.required = True
    p = verbs.add_parser("info", help="Print information about a bag to the screen")
    p.add_argument("bag_path", help="Bag to open (a bag directory or an .mcap file)")
    p.set_defaults(func=cmd_info)

    p = verbs.add_parser("play", help="Play back ROS data from a bag")
    p.add_argument("bag_path", help="Bag to open (a bag directory or an .mcap file)")
    p.add_argument("-r", "--rate", type=float, default=1.0, help="rate at which to play back messages")
    p.add_argument("--topics", nargs="+", default=[], help="topics to replay (default: all)")
    p.add_argument("-l", "--loop", action="store_true", help="enables loop playback")
    p.add_argument("-m", "--remap", nargs="+", default=[], help="list of topics to be remapped: FROM:=TO")
    p.add_argument("--clock", type=float, nargs="?", const=40.0, default=None,
                   help="publish /clock at this frequency in Hz (default 40 when given)")
    p.add_argument("--start-offset", type=float, default=0.0, help="start the playback this many seconds into the bag")
    p.add_argument("-d", "--delay", type=float, default=0.0, help="sleep this many seconds before play")
    p.add_argument("--wait-for-all-acked", type=float, default=None, metavar="TIMEOUT",
                   help="ms to wait at the end until every reliable subscriber has acknowledged every "
                        "message (0: no limit; default: the player's 2000)")
    p.add_argument("--wait-subscribers", type=int, default=0, metavar="N",
                   help="(not in ros2) start only when every played topic has N subscribers")
    p.set_defaults(func=cmd_play)

    p = verbs.add_parser("record", help="Record ROS data to a bag")
    p.add_argument("topics", nargs="*", help="List of topics to record")
    p.add_argument("-a", "--all", action="store_true", help="Record all topics")
    p.add_argument("-o", "--output", help="Destination of the bagfile to create (default rosbag2_<date>-<time>)")
    p.add_argument("-s", "--storage", default="mcap", help="Storage identifier (only mcap)")
    p.add_argument("-b", "--max-bag-size", type=int, default=0,
                   help="Maximum size in bytes before the bagfile will be split (default 0: no split)")
    p.add_argument("-d", "--max-bag-duration", type=float, default=0.0,
                   help="Maximum duration in seconds before the bagfile will be split (default 0: no split)")
    p.set_defaults(func=cmd_record)
