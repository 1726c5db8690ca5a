"""`underact node list|info`, after ros2node's verbs and output."""
from __future__ import annotations

from .cli_node import DEFAULT_SPIN_TIME, SETTLE_LIMIT, cli_node, discover, fully_qualified, hidden, node_names, spin_for, split_node_name
from .topic import CliError


def cmd_list(args):
    with cli_node(args.ros_args) as node:
        discover(node, args.spin_time)
        names = node_names(node, include_hidden=args.all)
        if args.count_nodes:
            print(len(names))
        else:
            for name in names:
                print(name)
    return 0


def _section(title, entries):
    print(f"  {title}:")
    lines = [f"    {name}: {', '.join(types)}" for name, types in sorted(entries) if not hidden(name)]
    print("\n".join(lines))     # an empty section is an empty line, as in ros2 node info


def cmd_info(args):
    from rclpy.action import get_action_client_names_and_types_by_node, get_action_server_names_and_types_by_node
    full = fully_qualified(args.node_name)
    with cli_node(args.ros_args) as node:
        spin_for(node, args.spin_time + SETTLE_LIMIT, until=lambda: full in node_names(node, include_hidden=True))
        if full not in node_names(node, include_hidden=True):
            raise CliError(f"Unable to find node '{full}'")
        namespace, name = split_node_name(full)
        discover(node, args.spin_time)   # the node's endpoints arrive with their own discovery data
        print(full)
        _section("Subscribers", node.get_subscriber_names_and_types_by_node(name, namespace))
        _section("Publishers", node.get_publisher_names_and_types_by_node(name, namespace))
        _section("Service Servers", node.get_service_names_and_types_by_node(name, namespace))
        _section("Service Clients", node.get_client_names_and_types_by_node(name, namespace))
        _section("Action Servers", get_action_server_names_and_types_by_node(node, name, namespace))
        _section("Action Clients", get_action_client_names_and_types_by_node(node, name, namespace))
    return 0


def add_parser(subparsers):
    parser = subparsers.add_parser("node", help="Various node related sub-commands")
    verbs = parser.add_subparsers(dest="verb", metavar="Commands")
    verbs.required = True
    p = verbs.add_parser("list", help="Output a list of available nodes")
    p.add_argument("-a", "--all", action="store_true", help="Display all nodes even hidden ones")
    p.add_argument("-c", "--count-nodes", action="store_true", help="Only display the number of nodes discovered")
    p.add_argument("--spin-time", type=float, default=DEFAULT_SPIN_TIME)
    p.set_defaults(func=cmd_list)
    p = verbs.add_parser("info", help="Output information about a node")
    p.add_argument("node_name", help="Node name to request information")
    p.add_argument("--spin-time", type=float, default=DEFAULT_SPIN_TIME)
    p.set_defaults(func=cmd_info)
