"""underact: ros2cli-style introspection for hosts that have only our install.

    underact topic list [-t] | info TOPIC [-v] | echo TOPIC [TYPE] [--once] [--field F] | hz TOPIC
                 | pub TOPIC TYPE YAML [--once | -t N | -r HZ]
    underact node list | info NODE
    underact param list [NODE] | get NODE NAME | set NODE NAME VALUE | dump NODE
    underact bag info BAG | play BAG [-r RATE] [--topics ...] | record [-a | TOPIC ...] [-o OUT] [-b BYTES] [-d S]

The verbs keep ros2cli's names, options and output formats. Anything after `--ros-args`
goes to the verb's node (e.g. `-p use_sim_time:=true`, `-r __ns:=/arm`). Discovery follows
the environment (ROS_DOMAIN_ID, ROS_AUTOMATIC_DISCOVERY_RANGE, LOCALHOST when unset), as
every process of the project. On a full ROS 2 install, `ros2` itself works as before.
"""
from __future__ import annotations

import argparse
import sys

from . import bag, node, param, topic
from .msgyaml import MessageTypeError
from .topic import CliError


def build_parser():
    parser = argparse.ArgumentParser(prog="underact", description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    commands = parser.add_subparsers(dest="command", metavar="Commands")
    commands.required = True
    topic.add_parser(commands)
    node.add_parser(commands)
    param.add_parser(commands)
    bag.add_parser(commands)
    return parser


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    ros_args = []
    if "--ros-args" in argv:
        at = argv.index("--ros-args")
        argv, ros_args = argv[:at], argv[at + 1:]
    args = build_parser().parse_args(argv)
    args.ros_args = ros_args
    try:
        return args.func(args) or 0
    except (CliError, MessageTypeError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 0
    except BrokenPipeError:   # `underact topic echo ... | head`
        return 0


if __name__ == "__main__":
    sys.exit(main())
