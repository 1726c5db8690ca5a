"""The parameter reference, docs/reference/parameters.md, written from the nodes' Param tables.

    python -m underact_bringup.param_reference            # write the page
    python -m underact_bringup.param_reference --check    # exit 1, one line, if the page is stale

One section per node, as `ros2 node list` names it, with the executable that starts it and a
table of its parameters (name, type, default, constraint, settable while running,
description), rows in the order the node declares them.  The graph nodes declare every
parameter from a table (underact_ros.parameters.Param rows): the page shows those rows.  The
realtime control process (underact_realtime.control_loop) declares its own options one by
one; those are read from its source with `ast` and listed as not from a table.

Importing the node modules starts nothing: no rclpy context, no ROS graph.
"""
from __future__ import annotations

import argparse
import ast
import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

WORKSPACE = Path(__file__).resolve().parents[3]
PAGE = WORKSPACE / "docs" / "reference" / "parameters.md"
COMMAND = "python -m underact_bringup.param_reference"


@dataclass(frozen=True)
class NodeEntry:
    name: str                      # as `ros2 node list` shows it, without the slash
    package: str
    executable: str
    rows: Callable[[], list]       # the node's Param rows, in declaration order (read when called)
    note: str = ""


def arm_rows() -> list:
    from underact_core.model import ArmParameters
    from underact_ros.parameters import model_parameters
    return model_parameters("arm", ArmParameters())


def motor_rows() -> list:
    from underact_core.model import DCMotor
    from underact_ros.parameters import model_parameters
    return model_parameters("motor", DCMotor())


def plant_simulator_rows() -> list:
    from underact_ros.parameters import MOTOR_IN_LOOP
    from underact_sim import plant_simulator
    return arm_rows() + list(plant_simulator.PARAMETERS) + [MOTOR_IN_LOOP] + motor_rows()


def controller_rows(which: int) -> Callable[[], list]:
    def rows():
        from underact_control import controller_node
        from underact_ros.parameters import control_rate_param, desired_state_param
        return (list(controller_node.gain_parameters(which)) + [control_rate_param(100.0)] + arm_rows()
                + [controller_node.COMPENSATION_VELOCITY_SCALE, controller_node.REST_SPEED, desired_state_param()])
    return rows


def supervisor_rows() -> list:
    from underact_control import supervisor_node
    from underact_ros.parameters import desired_state_param
    return list(supervisor_node.switching_parameters()) + [desired_state_param(), supervisor_node.REFERENCE_LEAD]


def reference_rows() -> list:
    from underact_ros.parameters import desired_state_param
    return [desired_state_param()]


def trajectory_controller_rows() -> list:
    from underact_control import trajectory_node
    from underact_ros.parameters import desired_state_param
    return arm_rows() + list(trajectory_node.TRAJECTORY_PARAMETERS) + [desired_state_param()]


def board_driver_rows() -> list:
    from underact_board_driver import driver_node
    return list(driver_node.session_parameters()) + motor_rows() + list(driver_node.NODE_PARAMETERS)


def recorder_rows() -> list:
    from underact_bag import recorder
    return list(recorder.PARAMETERS)


def foxglove_bridge_rows() -> list:
    from underact_foxglove import bridge
    return list(bridge.PARAMETERS)


def graph_nodes() -> list:
    from underact_core.control_laws import COLLOCATED, NONCOLLOCATED
    return [
        NodeEntry("plant_simulator", "underact_sim", "plant_simulator", plant_simulator_rows,
                  "The `motor.*` rows are declared only with `motor_in_loop` true."),
        NodeEntry(f"controller{COLLOCATED}", "underact_control", "collocated_controller", controller_rows(COLLOCATED)),
        NodeEntry(f"controller{NONCOLLOCATED}", "underact_control", "noncollocated_controller",
                  controller_rows(NONCOLLOCATED)),
        NodeEntry("supervisor", "underact_control", "supervisor", supervisor_rows,
                  "With `switching_rule` improved, a rule field left at its default takes the preset's value, "
                  "and the node then sets the parameter to it."),
        NodeEntry("reference", "underact_control", "reference", reference_rows),
        NodeEntry("trajectory_controller", "underact_control", "trajectory_controller", trajectory_controller_rows,
                  "In place of controller1, controller2 and supervisor (`bringup --controller trajectory`); the "
                  "realtime control process's `trajectory_controller` node declares the same rows."),
        NodeEntry("board_driver", "underact_board_driver", "board_driver", board_driver_rows),
        NodeEntry("recorder", "underact_bag", "recorder", recorder_rows),
        NodeEntry("foxglove_bridge", "underact_foxglove", "foxglove_bridge", foxglove_bridge_rows),
    ]


# ---------------------------------------------------------------------------- the control process
# The realtime control process's one-off declarations: underact_ros.parameters' helpers and the
# module's own wrappers around `declare`, by the name of the function called.
ONE_OFF = {"declare": "", "declare_float": "float", "declare_vector": "float_list",
           "declare_string": "string", "declare_count": "int"}


@dataclass(frozen=True)
class OneOff:
    name: str
    kind: str
    default: object
    constraint: str


@dataclass(frozen=True)
class ProcessNode:
    name: str
    one_offs: tuple               # OneOff, in source order
    table_calls: tuple            # source text of the calls that declare table rows


def _node_name(cls: ast.ClassDef) -> str | None:
    """The name a class's node gets: super().__init__("name") or Node("name") inside it."""
    for node in ast.walk(cls):
        if not isinstance(node, ast.Call) or not node.args:
            continue
        f = node.func
        is_init = isinstance(f, ast.Attribute) and f.attr == "__init__"
        is_node = isinstance(f, ast.Name) and f.id == "Node"
        if not (is_init or is_node):
            continue
        arg = node.args[0]
        if isinstance(arg, ast.Constant) and isinstance(arg.value, str):
            return arg.value
        if isinstance(arg, ast.JoinedStr):    # f"controller{which}"
            return "".join(v.value if isinstance(v, ast.Constant) else "N" for v in arg.values)
    return None


def control_process_nodes(module) -> list:
    """The nodes of the control process, from the source of `module` (control_loop)."""
    from underact_ros.parameters import Param
    tree = ast.parse(Path(module.__file__).read_text())
    nodes = []
    for cls in (n for n in tree.body if isinstance(n, ast.ClassDef)):
        name = _node_name(cls)
        if name is None:
            continue
        one_offs, table_calls = [], []
        calls = sorted((n for n in ast.walk(cls) if isinstance(n, ast.Call) and isinstance(n.func, ast.Name)),
                       key=lambda n: (n.lineno, n.col_offset))
        for call in calls:
            fn = call.func.id
            if fn in ONE_OFF and len(call.args) >= 3 and isinstance(call.args[1], ast.Constant):
                pname = call.args[1].value
                default = eval(compile(ast.Expression(call.args[2]), module.__file__, "eval"), vars(module))
                if fn == "declare_count":
                    low = next((ast.literal_eval(k.value) for k in call.keywords if k.arg == "low"), 0)
                    one_offs.append(OneOff(pname, "int", int(default), f"a whole number >= {low}"))
                elif fn == "declare_string":
                    one_offs.append(OneOff(pname, "string", default, "a string"))
                else:
                    extra = {"length": ast.literal_eval(call.args[3])} if fn == "declare_vector" else {}
                    kind = ONE_OFF[fn] or ""
                    value = tuple(default) if kind == "float_list" else (float(default) if kind == "float" else default)
                    row = Param(pname, value, pname, kind=kind, **extra)
                    one_offs.append(OneOff(pname, row.kind, row.default, row.constraint()))
            elif fn not in ONE_OFF and (fn.startswith("declare") or fn.endswith("_from_parameters")):
                table_calls.append(ast.unparse(call))
        nodes.append(ProcessNode(name, tuple(one_offs), tuple(dict.fromkeys(table_calls))))
    return sorted(nodes, key=lambda n: n.name != "control_loop")     # the process's own node first


# ---------------------------------------------------------------------------- rendering
def cell(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def shown(value) -> str:
    """A default as a params file would write it."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(shown(v) for v in value) + "]"
    return repr(value)


def code(text: str) -> str:
    return f"`{text}`"


KIND_NAMES = {"float": "float", "int": "int", "bool": "bool", "string": "string",
              "float_list": "float list", "string_list": "string list"}

HEADER = ["| name | type | default | constraint | set while running | description |",
          "|---|---|---|---|---|---|"]


def table_lines(rows) -> list:
    return HEADER + [
        f"| {code(r.name)} | {KIND_NAMES[r.kind]} | {code(cell(shown(r.default)))} | {cell(r.constraint())} | "
        f"{'yes' if r.runtime else 'no'} | {cell(r.description)} |" for r in rows]


def render() -> str:
    from underact_realtime import control_loop
    lines = [
        "# Parameters", "",
        f"Written by `{COMMAND}` from the nodes' `Param` tables (`underact_ros.parameters`); "
        f"`{COMMAND} --check` fails when this page differs from the tables. Do not edit it by hand.", "",
        "Each table lists a node's parameters in the order it declares them. *Constraint* is what a value must "
        "be: a node refuses to start with a value outside it (one line naming the parameter, exit code 2) and "
        "refuses a set outside it while running. *Set while running*: a set of a row marked no is refused once "
        "the node runs (`<name> cannot change while running`). `ros2 param describe /<node> <name>` shows the "
        "same description and constraint.", "",
        "## Graph nodes", ""]
    for entry in graph_nodes():
        lines += [f"### `/{entry.name}`", "", f"Started by `ros2 run {entry.package} {entry.executable}`.", ""]
        if entry.note:
            lines += [entry.note, ""]
        lines += table_lines(entry.rows()) + [""]
    lines += [
        "## The realtime control process", "",
        "Started by `ros2 run underact_realtime control_loop`. One process holds the hardware, both "
        "controllers and the supervisor, each an rclpy node of its own name, so the graph's parameter files "
        "configure it too. Its nodes declare the rows of the tables named below (the graph nodes' rows of the "
        "same functions, above) and, one by one, the options listed here. These one-off options are *not from a "
        "table*: this page reads their names, types and defaults from the source of "
        "`underact_realtime/control_loop.py`; they have no description row, and some get further checks in "
        "that code (the module's docstring says what each is). None can be set while running.", ""]
    for node in control_process_nodes(control_loop):
        lines += [f"### `/{node.name}` (control process)", ""]
        if node.table_calls:
            lines += ["Rows from tables, through " + ", ".join(code(c) for c in node.table_calls) + ".", ""]
        if node.one_offs:
            lines += ["| name | type | default | constraint |", "|---|---|---|---|"]
            lines += [f"| {code(o.name)} | {KIND_NAMES[o.kind]} | {code(cell(shown(o.default)))} | {cell(o.constraint)} |"
                      for o in node.one_offs]
            lines.append("")
    return "\n".join(lines).rstrip("\n") + "\n"


def stale(path: Path) -> bool:
    try:
        return path.read_text() != render()
    except FileNotFoundError:
        return True


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="param_reference", description=__doc__.split("\n\n")[0])
    parser.add_argument("--check", action="store_true", help="exit 1 if the page differs from the tables")
    parser.add_argument("--out", default=str(PAGE), help=f"the page (default {os.path.relpath(PAGE, WORKSPACE)})")
    args = parser.parse_args(argv)
    path = Path(args.out)
    if args.check:
        if stale(path):
            print(f"error: {path} is not what the Param tables give: run {COMMAND}", file=sys.stderr)
            return 1
        return 0
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(render())
    except OSError as exc:
        print(f"error: cannot write {path}: {exc.strerror}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
