"""The one way every underact node starts, spins and stops.

`spin_node(make_node)` is the whole life of a node process: rclpy up with our own signal
handling, the node built (a ParameterError, or another error the caller names, is one line
on stderr and exit code 2), spun until Ctrl-C, SIGTERM, node.done or the context ends, then
`after_stop` (the recorder drains its queues there), node.close() however this ends, an
exception included (the board driver: duty 0, bridge off), and rclpy down.  Returns the
process exit code (node.exit_code, 0 if it has none).

`ros_session()` is the part of it a program without a node class uses (the player): rclpy
up, SIGINT/SIGTERM set the yielded Event instead of tearing the context down under running
callbacks, rclpy down at the end.  `private_context_nodes()` makes nodes in a context of
their own, and tears them and it down at the end.
"""
from __future__ import annotations

import contextlib
import gc
import os
import signal
import sys
import threading

from underact_core.errors import ParameterError

from .parameters import mark_running
from .qos import quick_acknowledgements


class stop_on_signals:
    """Context manager: SIGINT and SIGTERM set the yielded threading.Event instead of
    letting rclpy tear the context down under running callbacks."""

    def __enter__(self):
        self.stop = threading.Event()
        self.previous = {sig: signal.signal(sig, lambda signum, frame: self.stop.set())
                         for sig in (signal.SIGINT, signal.SIGTERM)}
        return self.stop

    def __exit__(self, *exc):
        for sig, handler in self.previous.items():
            signal.signal(sig, handler)
        return False


def freeze_startup_objects():
    """Collect once, then move every object that exists now (rclpy, numpy, the nodes: they
    live as long as the process) out of the cyclic collector's way.  Its full passes over
    them were about a tenth of a graph node's CPU per sample (README)."""
    gc.collect()
    gc.freeze()


def make_executor():
    """rclpy's EventsExecutor (its per-callback cost is a fraction of the
    SingleThreadedExecutor's, which matters at 1-2 kHz); UNDERACT_EXECUTOR=single, or an
    rclpy without it, gives the SingleThreadedExecutor."""
    if os.environ.get("UNDERACT_EXECUTOR", "events") == "events":
        try:
            from rclpy.experimental import EventsExecutor
            return EventsExecutor()
        except ImportError:
            pass
    return single_threaded_executor()


def single_threaded_executor():
    from rclpy.executors import SingleThreadedExecutor
    return SingleThreadedExecutor()


@contextlib.contextmanager
def ros_session(args=None):
    """rclpy initialised with our signal handling; yields the stop Event."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    with stop_on_signals() as stop:
        quick_acknowledgements()
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        try:
            yield stop
        finally:
            if rclpy.ok():
                rclpy.shutdown()


@contextlib.contextmanager
def private_context_nodes():
    """Nodes in an rclpy context of their own, apart from the default one (the parameter
    tests make throw-away nodes this way): yields make(name, **create_node keywords); at the
    end every node made is destroyed and the context shut down."""
    import rclpy
    context = rclpy.context.Context()
    rclpy.init(context=context)
    nodes = []

    def make(name, **kwargs):
        node = rclpy.create_node(name, context=context, **kwargs)
        nodes.append(node)
        return node
    try:
        yield make
    finally:
        for node in nodes:
            node.destroy_node()
        rclpy.shutdown(context=context)


def run_until_done(node, executor, stop=None, after_stop=None) -> int:
    """Spin until the context ends, node.done, or `stop` (SIGINT/SIGTERM) is set; then
    after_stop(node, executor) if given; then node.close() if it has one, however this ends,
    an exception in a callback included, which then propagates.  Returns node.exit_code."""
    import rclpy
    from rclpy.executors import Executor
    from rclpy.task import Future
    # rclpy's EventsExecutor (C++, not an rclpy.executors.Executor) is given up to 0.1 s of
    # callbacks per call and dispatches them without coming back here: a lockstep graph node
    # spent 10-25 % less CPU per sample than with spin_once per callback (README).  The
    # Python executors do the same work per callback either way, and more for a future
    # (a done-callback added each time), so they keep spin_once.  A fresh future each call:
    # an executor adds a done-callback to the one it is given.
    in_cpp = not isinstance(executor, Executor)
    try:
        while (rclpy.ok(context=node.context) and not getattr(node, "done", False)
               and not (stop is not None and stop.is_set())):
            if in_cpp:
                executor.spin_until_future_complete(Future(), timeout_sec=0.1)
            else:
                executor.spin_once(timeout_sec=0.1)
        if after_stop is not None:
            after_stop(node, executor)
        return getattr(node, "exit_code", 0)
    finally:
        close = getattr(node, "close", None)
        if close is not None:
            close()


def help_requested(args=None, doc: str | None = None, prog: str | None = None) -> bool:
    """Whether -h/--help comes before --ros-args in the command line; if so, print the
    executable's help (its usage and `doc`, the node module's docstring) to stdout."""
    import os
    argv = list(sys.argv if args is None else args)
    mine = argv[1:argv.index("--ros-args")] if "--ros-args" in argv else argv[1:]
    if not any(a in ("-h", "--help") for a in mine):
        return False
    prog = prog or os.path.basename(argv[0] if argv else "node")
    print(f"usage: {prog} [-h] [--ros-args [-p NAME:=VALUE ...] [--params-file FILE] [-r __node:=NAME] ...]\n")
    if doc:
        print(doc.strip() + "\n")
    print("Every parameter, with its bounds: docs/reference/parameters.md, or `underact param describe NODE NAME` "
          "(`ros2 param describe`) while the node runs.  Ctrl-C or SIGTERM stops it.")
    return True


def _doc_of(make_node) -> str | None:
    module = sys.modules.get(getattr(make_node, "__module__", "") or "")
    return getattr(module, "__doc__", None)


def spin_node(make_node, args=None, *, errors=(ParameterError,), executor=make_executor, after_stop=None) -> int:
    """Start rclpy, build the node, spin it until it is done (see the module); return the
    exit code.  `errors`: the exceptions of building the node that are bad input (one line,
    exit code 2); `executor`: a factory; `after_stop(node, executor)`: work after the stop."""
    from rclpy.executors import ExternalShutdownException
    if help_requested(args, _doc_of(make_node)):
        return 0
    node = None
    code = 0
    with ros_session(args) as stop:
        try:
            try:
                node = make_node()
            except errors as exc:
                print(f"error: {exc}", file=sys.stderr)
                return 2
            mark_running(node)       # a set of a parameter the node would not apply is refused now
            spinner = executor()
            spinner.add_node(node)
            freeze_startup_objects()
            code = run_until_done(node, spinner, stop, after_stop)
            spinner.remove_node(node)
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        finally:
            if node is not None:
                node.destroy_node()
    return code
