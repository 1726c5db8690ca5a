"""Declarative parameter tables: one Param row per parameter a node has.

A row says what the parameter is (name, kind, default, bounds, description).  Declaring a
node's table (`declare_parameters`) gives every parameter a ParameterDescriptor with that
description and its bounds as `additional_constraints`, so the describe_parameters service
(`ros2 param describe`, `underact param describe`) says what each one is.  The same row
checks a value: at start an invalid value is a ParameterError (one line naming the
parameter: the node stops with exit code 2), at run time a set outside the bounds is
refused with that line as the reason.  Once the node runs (`mark_running`, which spin_node
calls when the node is built), a set of a row not marked `runtime` is refused with
"<name> cannot change while running": a node that would not apply it must not answer
"successful".

Parameters are declared with dynamic typing, so a params file may write 1 where 1.0 is
meant; the row does the type check itself and names the parameter when it fails.
"""
from __future__ import annotations

import array
import math
from dataclasses import dataclass, fields

from underact_core.errors import ParameterError

KINDS = ("float", "int", "bool", "string", "float_list", "string_list")


@dataclass(frozen=True)
class Param:
    name: str
    default: object
    description: str
    kind: str = ""                # one of KINDS; "" = from the default
    low: float | None = None      # value >= low (> low with low_open)
    high: float | None = None     # value <= high (< high with high_open)
    low_open: bool = False
    high_open: bool = False
    choices: tuple = ()           # string (or int) parameters: the allowed values
    length: int | None = None     # float_list: exactly this many finite numbers
    nonempty: bool = False        # string: must not be empty
    finite: bool = True           # float: False lets +-inf through (e.g. "no limit")
    runtime: bool = False         # the node applies a set of it while it runs (else refused then)

    def __post_init__(self):
        if not self.kind:
            object.__setattr__(self, "kind", _kind_of(self.default))
        if self.kind not in KINDS:
            raise ValueError(f"Param {self.name}: kind {self.kind!r} is not one of {KINDS}")

    # ------------------------------------------------------------------ what it may be
    def constraint(self) -> str:
        """The rule a value must follow, as the tail of 'must be ...'."""
        if self.choices:
            return f"one of {list(self.choices)}"
        if self.kind == "bool":
            return "true or false"
        if self.kind == "string":
            return "a non-empty string" if self.nonempty else "a string"
        if self.kind == "string_list":
            return "a list of strings"
        if self.kind == "float_list":
            return f"a list of {self.length} finite numbers" if self.length else "a list of finite numbers"
        noun = "a whole number" if self.kind == "int" else ("a finite number" if self.finite else "a number")
        bounds = []
        if self.low is not None:
            bounds.append(f"> {self.low:g}" if self.low_open else f">= {self.low:g}")
        if self.high is not None:
            bounds.append(f"< {self.high:g}" if self.high_open else f"<= {self.high:g}")
        return noun + (" " + " and ".join(bounds) if bounds else "")

    def check(self, value):
        """The value, normalised to the kind (float, int, tuple, ...), or ParameterError."""
        shown = list(value) if isinstance(value, (tuple, array.array)) else value   # rclpy gives arrays
        bad = ParameterError(f"parameter {self.name} must be {self.constraint()}, got {shown!r}")
        if self.kind == "bool":
            if not isinstance(value, bool):
                raise bad
            return value
        if self.kind == "string":
            if not isinstance(value, str) or (self.nonempty and not value) or (self.choices and value not in self.choices):
                raise bad
            return value
        if self.kind == "string_list":
            if value is None:
                return []
            if isinstance(value, str) or not all(isinstance(v, str) for v in value):
                raise bad
            return list(value)
        if self.kind == "float_list":
            try:
                values = tuple(float(v) for v in value)
            except (TypeError, ValueError):
                raise bad from None
            if isinstance(value, str) or (self.length is not None and len(values) != self.length) or not all(
                    math.isfinite(v) for v in values):
                raise bad
            return values
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise bad
        if self.kind == "int":
            if isinstance(value, float) and not value.is_integer():
                raise bad
            value = int(value)
        else:
            value = float(value)
            if math.isnan(value) or (self.finite and not math.isfinite(value)):
                raise bad
        if self.choices and value not in self.choices:
            raise bad
        if self.low is not None and (value <= self.low if self.low_open else value < self.low):
            raise bad
        if self.high is not None and (value >= self.high if self.high_open else value > self.high):
            raise bad
        return value

    # ------------------------------------------------------------------ for rclpy
    def declared_default(self):
        if self.kind == "float":
            return float(self.default)
        if self.kind == "int":
            return int(self.default)
        if self.kind == "float_list":
            return [float(v) for v in self.default]
        if self.kind == "string_list":
            return list(self.default)
        return self.default

    def descriptor(self):
        from rcl_interfaces.msg import ParameterDescriptor
        if self.kind == "string_list":
            # declared as a string array, statically typed (an empty list has no type to infer)
            return ParameterDescriptor(name=self.name, description=self.description,
                                       additional_constraints=self.constraint())
        return ParameterDescriptor(name=self.name, description=self.description,
                                   additional_constraints=self.constraint(), dynamic_typing=True)


def _kind_of(default) -> str:
    if isinstance(default, bool):
        return "bool"
    if isinstance(default, int):
        return "int"
    if isinstance(default, float):
        return "float"
    if isinstance(default, str):
        return "string"
    if isinstance(default, (list, tuple)):
        return "string_list" if default and all(isinstance(v, str) for v in default) else "float_list"
    raise ValueError(f"no parameter kind for a default of {default!r}")


# ---------------------------------------------------------------------------- declaring

def declare_parameters(node, table) -> dict:
    """Declare every row of `table` on `node`; returns {name: checked value}.

    The first call on a node adds one on-set callback that checks a set against the row of
    each parameter (rows declared by later calls included) and refuses a bad one with the
    one-line reason."""
    rows = getattr(node, "_underact_parameter_rows", None)
    if rows is None:
        rows = node._underact_parameter_rows = {}
        node.add_on_set_parameters_callback(lambda params: _check_set(node, rows, params))
    values = {}
    for row in table:
        rows[row.name] = row
        if row.kind == "string_list" and not row.default:
            from rclpy.parameter import Parameter
            declared = node.declare_parameter(row.name, Parameter.Type.STRING_ARRAY, row.descriptor()).value
        else:
            declared = node.declare_parameter(row.name, row.declared_default(), row.descriptor()).value
        values[row.name] = row.check(declared)
    return values


def declare_parameter(node, row: Param):
    """One row: its checked value."""
    return declare_parameters(node, [row])[row.name]


def mark_running(node):
    """From now on a set of a parameter whose row is not `runtime` is refused."""
    node._underact_running = True


def _check_set(node, rows, params):
    from rcl_interfaces.msg import SetParametersResult
    for p in params:
        row = rows.get(p.name)
        if row is None or not node.has_parameter(p.name):
            continue            # being declared: declare_parameters checks it and names it
        if getattr(node, "_underact_running", False) and not row.runtime:
            return SetParametersResult(successful=False, reason=f"{p.name} cannot change while running")
        try:
            row.check(p.value)
        except ParameterError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
    for check in getattr(node, "_underact_set_checks", ()):
        try:
            check(params)
        except ParameterError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
    return SetParametersResult(successful=True)


def add_set_check(node, check):
    """After the rows' checks pass, `check(params)` may refuse a set by raising ParameterError
    (a node's check of the values together, e.g. its gains: runtime_parameters.py).  Call it
    once the node's table is declared."""
    if getattr(node, "_underact_parameter_rows", None) is None:
        raise RuntimeError("add_set_check before declare_parameters")
    node.__dict__.setdefault("_underact_set_checks", []).append(check)


def model_parameters(prefix: str, defaults) -> list:
    """The rows of a model dataclass (ArmParameters, DCMotor) under `prefix.`: descriptions,
    units and bounds come from the fields' metadata in underact_core.model."""
    rows = []
    for f in fields(defaults):
        meta = f.metadata
        unit = f" ({meta['unit']})" if meta.get("unit") else ""
        rows.append(Param(f"{prefix}.{f.name}", float(getattr(defaults, f.name)),
                          meta.get("description", f.name) + unit, kind="float", low=0.0,
                          low_open=bool(meta.get("positive"))))
    return rows


def declare_model(node, cls, prefix: str, defaults=None):
    """Declare prefix.<field> for every field of a model dataclass and build it."""
    defaults = cls() if defaults is None else defaults
    values = declare_parameters(node, model_parameters(prefix, defaults))
    return cls(**{name.split(".", 1)[1]: value for name, value in values.items()})


def declare_arm(node, prefix: str = "arm", defaults=None):
    """arm.<field> (Table 4.1 defaults): the arm model."""
    from underact_core.model import ArmParameters
    return declare_model(node, ArmParameters, prefix, defaults)


def declare_motor(node, prefix: str = "motor", defaults=None):
    """motor.<field> (Table 5.2 defaults): the DC motor."""
    from underact_core.model import DCMotor
    return declare_model(node, DCMotor, prefix, defaults)


MOTOR_IN_LOOP = Param("motor_in_loop", False,
                      "the Table 5.2 motor (motor.*) between the command and the joint, eqs. 5.5-5.6 "
                      "(the realistic condition set)")


def declare_motor_in_loop(node):
    """motor_in_loop (the `realistic` condition set, config/conditions_realistic.yaml): the
    Table 5.2 motor between the command and the joint (model.integrate, eqs. 5.5-5.6), as a
    DCMotor from motor.*, or None."""
    return declare_motor(node) if declare_parameter(node, MOTOR_IN_LOOP) else None


# Rows several nodes share
def control_rate_param(default: float = 100.0) -> Param:
    return Param("control_rate", default, "control (sample) rate, Hz", low=0.0, low_open=True)


def desired_state_param(default=(0.0, 0.0, 0.0, 0.0)) -> Param:
    return Param("desired_state", tuple(default), "the desired state [q1, dq1, q2, dq2] (rad, rad/s) until a "
                 "reference message says otherwise", kind="float_list", length=4, runtime=True)


# ---------------------------------------------------------------------------- one row on the spot
# For code that declares a parameter outside a table (the realtime control process's own
# options); the value is checked as a row would check it.

def declare(node, name, default, description: str = ""):
    return declare_parameter(node, Param(name, default, description or name))


def declare_float(node, name, default: float, description: str = "") -> float:
    return declare_parameter(node, Param(name, float(default), description or name, kind="float"))


def declare_vector(node, name, default, length: int, description: str = "") -> tuple:
    return declare_parameter(node, Param(name, tuple(default), description or name, kind="float_list", length=length))
