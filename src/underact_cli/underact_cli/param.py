"""`underact param list|get|set|describe|dump`, over the nodes' standard rcl_interfaces
parameter services (`<node>/list_parameters`, `get_parameters`, `set_parameters`,
`describe_parameters`), after ros2param's verbs and output."""
from __future__ import annotations

import sys

import yaml

from .cli_node import DEFAULT_SPIN_TIME, SETTLE_LIMIT, cli_node, discover, fully_qualified, node_names, spin_for
from .topic import CliError

SERVICE_TIMEOUT = 10.0   # s to wait for a node's parameter service (a loaded machine answers late)


def _call(node, srv_type, service, request, timeout):
    client = node.create_client(srv_type, service)
    try:
        if not client.wait_for_service(timeout_sec=timeout):
            raise CliError(f"Node not found or its parameter service {service} does not answer")
        future = client.call_async(request)
        spin_for(node, timeout, until=future.done)
        if not future.done() or future.result() is None:
            raise CliError(f"no answer from {service} within {timeout:g} s")
        return future.result()
    finally:
        node.destroy_client(client)


def list_names(node, full, timeout, prefixes=()):
    from rcl_interfaces.srv import ListParameters
    result = _call(node, ListParameters, f"{full}/list_parameters",
                   ListParameters.Request(prefixes=list(prefixes), depth=0), timeout)
    return sorted(result.result.names)


def get_values(node, full, names, timeout):
    from rcl_interfaces.srv import GetParameters
    result = _call(node, GetParameters, f"{full}/get_parameters", GetParameters.Request(names=list(names)), timeout)
    return list(result.values)


def python_value(value):
    """(label, value) of an rcl_interfaces ParameterValue, with ros2param's labels."""
    from rcl_interfaces.msg import ParameterType as T
    table = {
        T.PARAMETER_BOOL: ("Boolean value is:", lambda v: v.bool_value),
        T.PARAMETER_INTEGER: ("Integer value is:", lambda v: v.integer_value),
        T.PARAMETER_DOUBLE: ("Double value is:", lambda v: v.double_value),
        T.PARAMETER_STRING: ("String value is:", lambda v: v.string_value),
        T.PARAMETER_BYTE_ARRAY: ("Byte values are:", lambda v: [int.from_bytes(b, "little") if isinstance(b, bytes) else int(b)
                                                                for b in v.byte_array_value]),
        T.PARAMETER_BOOL_ARRAY: ("Boolean values are:", lambda v: list(v.bool_array_value)),
        T.PARAMETER_INTEGER_ARRAY: ("Integer values are:", lambda v: list(v.integer_array_value)),
        T.PARAMETER_DOUBLE_ARRAY: ("Double values are:", lambda v: list(v.double_array_value)),
        T.PARAMETER_STRING_ARRAY: ("String values are:", lambda v: list(v.string_array_value)),
    }
    if value.type not in table:
        return "Parameter not set.", None
    label, get = table[value.type]
    return label, get(value)


def parameter_value(text: str):
    """A ParameterValue from a command-line string, typed as ros2param does (YAML)."""
    from rcl_interfaces.msg import ParameterType as T, ParameterValue
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError:
        value = text
    out = ParameterValue()
    if isinstance(value, bool):
        out.type, out.bool_value = T.PARAMETER_BOOL, value
    elif isinstance(value, int):
        out.type, out.integer_value = T.PARAMETER_INTEGER, value
    elif isinstance(value, float):
        out.type, out.double_value = T.PARAMETER_DOUBLE, value
    elif isinstance(value, list):
        if value and all(isinstance(v, bool) for v in value):
            out.type, out.bool_array_value = T.PARAMETER_BOOL_ARRAY, value
        elif value and all(isinstance(v, int) and not isinstance(v, bool) for v in value):
            out.type, out.integer_array_value = T.PARAMETER_INTEGER_ARRAY, value
        elif value and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
            out.type, out.double_array_value = T.PARAMETER_DOUBLE_ARRAY, [float(v) for v in value]
        elif all(isinstance(v, str) for v in value):
            out.type, out.string_array_value = T.PARAMETER_STRING_ARRAY, value
        else:
            raise CliError(f"the values of {text!r} are not all of one type (bool, integer, double or string)")
    elif value is None:
        out.type, out.string_value = T.PARAMETER_STRING, text
    else:
        out.type, out.string_value = T.PARAMETER_STRING, value if isinstance(value, str) else text
    return out


def _node(node, name, args):
    full = fully_qualified(name)
    spin_for(node, args.spin_time + SETTLE_LIMIT, until=lambda: full in node_names(node, include_hidden=True))
    if full not in node_names(node, include_hidden=True):
        raise CliError(f"Node not found: {full}")
    return full


def cmd_list(args):
    with cli_node(args.ros_args) as node:
        if args.node_name:
            targets = [_node(node, args.node_name, args)]
        else:
            discover(node, args.spin_time)
            targets = node_names(node)
        for full in targets:
            try:
                names = list_names(node, full, args.timeout, args.param_prefixes)
            except CliError as exc:
                if args.node_name:
                    raise
                print(f"{full}: {exc}", file=sys.stderr)
                continue
            if not args.node_name:
                print(f"{full}:")
            for name in names:
                print(f"  {name}")
    return 0


def cmd_get(args):
    with cli_node(args.ros_args) as node:
        full = _node(node, args.node_name, args)
        (value,) = get_values(node, full, [args.parameter_name], args.timeout)
        label, data = python_value(value)
        if data is None:
            print(label)
            return 1
        print(data if args.hide_type else f"{label} {data}")
    return 0


def cmd_set(args):
    from rcl_interfaces.msg import Parameter
    from rcl_interfaces.srv import SetParameters
    with cli_node(args.ros_args) as node:
        full = _node(node, args.node_name, args)
        request = SetParameters.Request(parameters=[Parameter(name=args.parameter_name,
                                                              value=parameter_value(args.value))])
        result = _call(node, SetParameters, f"{full}/set_parameters", request, args.timeout).results[0]
        if result.successful:
            print("Set parameter successful" + (f": {result.reason}" if result.reason else ""))
            return 0
        print("Setting parameter failed" + (f": {result.reason}" if result.reason else ""))
        return 1


TYPE_NAMES = {0: "not set", 1: "boolean", 2: "integer", 3: "double", 4: "string", 5: "byte array",
              6: "boolean array", 7: "integer array", 8: "double array", 9: "string array"}


def describe_lines(descriptor, value_type: int) -> list:
    """ros2param's describe layout of one ParameterDescriptor (the type is the value's when
    the parameter is dynamically typed)."""
    d = descriptor
    lines = [f"Parameter name: {d.name}", f"  Type: {TYPE_NAMES.get(d.type or value_type, 'unknown')}"]
    if d.description:
        lines.append(f"  Description: {d.description}")
    constraints = []
    if d.read_only:
        constraints.append("Read only: true")
    for r in d.floating_point_range or d.integer_range:
        constraints += [f"Min value: {r.from_value}", f"Max value: {r.to_value}", f"Step: {r.step}"]
    if d.additional_constraints:
        constraints.append(d.additional_constraints)
    if constraints:
        lines.append("  Constraints:")
        lines += [f"    {c}" for c in constraints]
    return lines


def cmd_describe(args):
    from rcl_interfaces.srv import DescribeParameters
    with cli_node(args.ros_args) as node:
        full = _node(node, args.node_name, args)
        declared = set(list_names(node, full, args.timeout))
        missing = [n for n in args.parameter_names if n not in declared]
        if missing:
            raise CliError(f"Parameter not declared on {full}: {', '.join(missing)}")
        values = get_values(node, full, args.parameter_names, args.timeout)
        result = _call(node, DescribeParameters, f"{full}/describe_parameters",
                       DescribeParameters.Request(names=list(args.parameter_names)), args.timeout)
        for descriptor, value in zip(result.descriptors, values):
            print("\n".join(describe_lines(descriptor, value.type)))
    return 0


def nested(names_values: dict) -> dict:
    """{'a.b': 1, 'c': 2} -> {'a': {'b': 1}, 'c': 2}, as ros2 param dump writes dotted names."""
    out = {}
    for name, value in sorted(names_values.items()):
        here = out
        parts = name.split(".")
        for part in parts[:-1]:
            here = here.setdefault(part, {})
        here[parts[-1]] = value
    return out


def cmd_dump(args):
    with cli_node(args.ros_args) as node:
        full = _node(node, args.node_name, args)
        names = list_names(node, full, args.timeout)
        values = get_values(node, full, names, args.timeout)
        params = {n: python_value(v)[1] for n, v in zip(names, values)}
        text = yaml.safe_dump({full: {"ros__parameters": nested(params)}}, default_flow_style=False, sort_keys=False)
        sys.stdout.write(text)
    return 0


def add_parser(subparsers):
    parser = subparsers.add_parser("param", help="Various param related sub-commands")
    verbs = parser.add_subparsers(dest="verb", metavar="Commands")
    verbs.required = True

    def common(p):
        p.add_argument("--spin-time", type=float, default=DEFAULT_SPIN_TIME)
        p.add_argument("--timeout", type=float, default=SERVICE_TIMEOUT,
                       help=f"seconds to wait for the parameter service (default {SERVICE_TIMEOUT:g})")

    p = verbs.add_parser("list", help="Output a list of available parameters")
    p.add_argument("node_name", nargs="?", help="Name of the ROS node")
    p.add_argument("--param-prefixes", nargs="+", default=[], help="Only list parameters with the provided prefixes")
    common(p)
    p.set_defaults(func=cmd_list)
    p = verbs.add_parser("get", help="Get parameter")
    p.add_argument("node_name", help="Name of the ROS node")
    p.add_argument("parameter_name", help="Name of the parameter")
    p.add_argument("--hide-type", action="store_true", help="Hide the type information")
    common(p)
    p.set_defaults(func=cmd_get)
    p = verbs.add_parser("set", help="Set parameter")
    p.add_argument("node_name", help="Name of the ROS node")
    p.add_argument("parameter_name", help="Name of the parameter")
    p.add_argument("value", help="Value of the parameter (YAML: 1, 1.0, true, text, [1.0, 2.0])")
    common(p)
    p.set_defaults(func=cmd_set)
    p = verbs.add_parser("describe", help="Show descriptive information about declared parameters")
    p.add_argument("node_name", help="Name of the ROS node")
    p.add_argument("parameter_names", nargs="+", help="Names of the parameters")
    common(p)
    p.set_defaults(func=cmd_describe)
    p = verbs.add_parser("dump", help="Show all of the parameters of a node in a YAML file format")
    p.add_argument("node_name", help="Name of the ROS node")
    common(p)
    p.set_defaults(func=cmd_dump)
