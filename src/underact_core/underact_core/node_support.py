"""Thin ROS 2 plumbing shared by every node: parameters, messages, start and stop.

Everything physical or algorithmic lives in the ROS-free modules next to this one.
"""
from __future__ import annotations

import math
import sys

from .interfaces import JOINT_NAMES, MessageError, stamp_to_ns, state_from_arrays
from .model import ArmParameters, DCMotor
from .errors import ParameterError


def declare(node, name, default):
    """Declare a parameter with a default and return its value.

    Dynamic typing lets a params file write 1 where 1.0 is meant; the declare_* helpers
    then check the type themselves and fail with one line naming the parameter.
    """
    from rcl_interfaces.msg import ParameterDescriptor
    return node.declare_parameter(name, default, ParameterDescriptor(dynamic_typing=True)).value


def declare_float(node, name, default: float) -> float:
    value = declare(node, name, float(default))
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f"parameter {name} must be a number, got {value!r}")
    return float(value)


def declare_vector(node, name, default, length: int) -> tuple:
    value = declare(node, name, [float(v) for v in default])
    try:
        values = tuple(float(v) for v in value)
    except (TypeError, ValueError):
        raise ParameterError(f"parameter {name} must be a list of {length} numbers, got {value!r}")
    if len(values) != length or not all(math.isfinite(v) for v in values):
        raise ParameterError(f"parameter {name} must be a list of {length} finite numbers, got {list(values)}")
    return values


def declare_arm(node, prefix: str = "arm", defaults: ArmParameters = ArmParameters()) -> ArmParameters:
    """Declare arm.<field> parameters (Table 4.1 defaults) and build the model from them."""
    values = {name: declare_float(node, f"{prefix}.{name}", default)
              for name, default in defaults.as_dict().items()}
    return ArmParameters(**values)


def declare_motor(node, prefix: str = "motor", defaults: DCMotor = DCMotor()) -> DCMotor:
    values = {name: declare_float(node, f"{prefix}.{name}", default)
              for name, default in defaults.as_dict().items()}
    return DCMotor(**values)


def joint_state(stamp_ns: int, x, effort1: float, names=JOINT_NAMES):
    from sensor_msgs.msg import JointState
    msg = JointState()
    msg.header.stamp.sec = stamp_ns // 1_000_000_000
    msg.header.stamp.nanosec = stamp_ns % 1_000_000_000
    msg.name = list(names)
    msg.position = [float(x[0]), float(x[2])]
    msg.velocity = [float(x[1]), float(x[3])]
    msg.effort = [float(effort1), 0.0]
    return msg


def state_of(msg) -> tuple:
    """(stamp_ns, x) from a JointState, or MessageError."""
    return stamp_to_ns(msg.header.stamp), state_from_arrays(msg.name, msg.position, msg.velocity)


def declare_motor_in_loop(node):
    """motor_in_loop (the `realistic` condition set, config/conditions_realistic.yaml): the
    Table 5.2 motor between the command and the joint (model.integrate, eqs. 5.5-5.6), as a
    DCMotor from motor.*, or None."""
    value = declare(node, "motor_in_loop", False)
    if not isinstance(value, bool):
        raise ParameterError(f"parameter motor_in_loop must be true or false, got {value!r}")
    return declare_motor(node) if value else None


def accepted_state(node, msg, topic: str = "joint_states"):
    """(stamp_ns, x) of a JointState, or None after a warning that says what is wrong."""
    try:
        return state_of(msg)
    except MessageError as exc:
        node.get_logger().warning(f"{topic} rejected: {exc}")
        return None


def reliable_qos(depth: int = 5000, latched: bool = False):
    """Reliable, keep-last `depth`.  The deep default matters for publishers: a reliable
    writer overwrites samples a slow reader (a recorder, a test collector) has not yet
    acknowledged once its history is full, so 5000 samples (5 s at 1 kHz) of slack keep
    a reader that falls behind for a while from losing anything."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


class stop_on_signals:
    """Context manager: SIGINT and SIGTERM set the yielded threading.Event instead of
    letting rclpy tear the context down under running callbacks.  Use with
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO), spin while the event is
    clear, then close the node and shut rclpy down."""

    def __enter__(self):
        import signal
        import threading
        self.stop = threading.Event()
        self.previous = {sig: signal.signal(sig, lambda signum, frame: self.stop.set())
                         for sig in (signal.SIGINT, signal.SIGTERM)}
        return self.stop

    def __exit__(self, *exc):
        import signal
        for sig, handler in self.previous.items():
            signal.signal(sig, handler)
        return False


def make_executor():
    """rclpy's EventsExecutor (its per-callback cost is a fraction of the
    SingleThreadedExecutor's, which matters at 1-2 kHz); UNDERACT_EXECUTOR=single, or an
    rclpy without it, gives the SingleThreadedExecutor."""
    import os
    if os.environ.get("UNDERACT_EXECUTOR", "events") == "events":
        try:
            from rclpy.experimental import EventsExecutor
            return EventsExecutor()
        except ImportError:
            pass
    from rclpy.executors import SingleThreadedExecutor
    return SingleThreadedExecutor()


def run_until_done(node, executor, stop=None) -> int:
    """Spin until the context ends, node.done, or `stop` (SIGINT/SIGTERM) is set; then
    node.close() if it has one (the board driver: duty 0, bridge off), however this ends,
    an exception in a callback included, which then propagates.  Returns node.exit_code."""
    import rclpy
    try:
        while (rclpy.ok(context=node.context) and not getattr(node, "done", False)
               and not (stop is not None and stop.is_set())):
            executor.spin_once(timeout_sec=0.1)
        return getattr(node, "exit_code", 0)
    finally:
        close = getattr(node, "close", None)
        if close is not None:
            close()


def spin_node(make_node, args=None) -> int:
    """Start rclpy, build the node, spin until Ctrl-C, SIGTERM or node.done; return exit code.

    A ParameterError while building the node is one line on stderr and exit code 2.
    SIGINT and SIGTERM are handled here, not by rclpy: they stop the spin loop, and only
    then are the node closed and the context shut down, so no callback ever runs against
    a context that is already gone.
    """
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.signals import SignalHandlerOptions

    signals = stop_on_signals()
    stop = signals.__enter__()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    code = 0
    try:
        try:
            node = make_node()
        except ParameterError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        executor = make_executor()
        executor.add_node(node)
        code = run_until_done(node, executor, stop)
        executor.remove_node(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
        signals.__exit__()
    return code


__all__ = ["declare", "declare_float", "declare_vector", "declare_arm", "declare_motor", "declare_motor_in_loop",
           "joint_state",
           "state_of", "accepted_state", "reliable_qos", "make_executor", "run_until_done", "spin_node",
           "stop_on_signals", "MessageError", "ParameterError"]
