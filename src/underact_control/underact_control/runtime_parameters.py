"""What a parameter set on a running controller or supervisor changes: one rule for both forms.

`ros2 param set /controller1 kp 60.0` reaches a node of the separate-process graph
(controller_node, supervisor_node) or a node of the realtime control process
(underact_realtime.control_loop); in both it takes effect at a sample boundary and is
refused, with the reason, where it cannot:

- the outer-loop gains (kp, kv, ki, integral_limit, integral_stuck_speed, integral_deadband)
  and the switching rule's fields take effect from the next sample; a controller keeps its
  integral state;
- desired_state becomes the node's desired state (in the control process, the loop's);
- every other parameter (the model arm.*, control_rate, compensation_velocity_scale, rest_speed,
  switching_rule, ...) is fixed once the node runs: its row is not marked `runtime`, and
  underact_ros.parameters refuses a set of it with "<name> cannot change while running".

Parameters are (name, value) pairs, rclpy's Parameter objects or plain tuples.  Each function
returns the new value, or raises ParameterError naming what is wrong.
"""
from __future__ import annotations

import math
from dataclasses import fields, replace

from underact_core.control_laws import GAIN_FIELDS, OuterLoopGains
from underact_core.errors import ParameterError
from underact_core.switched_controller import SwitchedController
from underact_core.switching import SwitchingConfig

SWITCHING_FIELDS = tuple(f.name for f in fields(SwitchingConfig))


def _pairs(params):
    for p in params:
        if isinstance(p, tuple):
            yield p
        else:
            yield p.name, p.value


def _number(value, name) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ParameterError(f"parameter {name} must be a finite number, got {value!r}")
    return float(value)


def gains_after(gains: OuterLoopGains, params) -> OuterLoopGains:
    """The controller's gains once `params` are set."""
    changed = {name: _number(value, name) for name, value in _pairs(params) if name in GAIN_FIELDS}
    return replace(gains, **changed) if changed else gains


def switching_after(config: SwitchingConfig, params) -> SwitchingConfig:
    """The supervisor's rule once `params` are set.  Under the improved preset a set field
    replaces the preset's value, as at start-up."""
    changed = {name: _number(value, name) for name, value in _pairs(params) if name in SWITCHING_FIELDS}
    return replace(config, **changed) if changed else config


def desired_after(params):
    """The desired state [q1, dq1, q2, dq2] that `params` set, or None if they set none."""
    value = None
    for name, v in _pairs(params):
        if name == "desired_state":
            value = SwitchedController._state(v, "parameter desired_state")
    return value


def controller_after(gains: OuterLoopGains, params) -> tuple:
    """(gains, desired state or None) once `params` are set on a controller node."""
    return gains_after(gains, params), desired_after(params)


def supervisor_after(config: SwitchingConfig, params) -> tuple:
    """(switching rule, desired state or None) once `params` are set on the supervisor."""
    return switching_after(config, params), desired_after(params)


def follow_sets(node, after, apply):
    """Sets of the node's runtime parameters: `after(params)` is checked once the rows' own
    checks pass (a ParameterError refuses the set with its line), and `apply(*after(params))`
    runs once the values are stored; the executor calls both between two samples."""
    from underact_ros.parameters import add_set_check
    add_set_check(node, after)
    node.add_post_set_parameters_callback(lambda params: apply(*after(params)))
