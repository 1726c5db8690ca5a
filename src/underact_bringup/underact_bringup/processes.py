"""Find executables the way `ros2 run` does and run a group of node processes.

`ros2 run PKG EXE` looks PKG up in the ament index (AMENT_PREFIX_PATH) and runs
<prefix>/lib/PKG/EXE; `executable_path` does the same, so what works here works with
`ros2 run` on a full ROS 2 install.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field


class LaunchError(RuntimeError):
    """A node that cannot be started; the text says which and why."""


def how_it_ended(returncode: int | None) -> str:
    """'exited with code N' or 'was killed by SIGKILL' (a Popen returncode)."""
    if returncode is None:
        return "is still running"
    if returncode < 0:
        try:
            name = signal.Signals(-returncode).name
        except ValueError:
            name = f"signal {-returncode}"
        return f"was killed by {name}"
    return f"exited with code {returncode}"


def executable_path(package: str, executable: str) -> str:
    from ament_index_python.packages import PackageNotFoundError, get_package_prefix
    try:
        prefix = get_package_prefix(package)
    except PackageNotFoundError:
        raise LaunchError(f"package {package!r} is not in the ament index (is the workspace built and sourced?)")
    path = os.path.join(prefix, "lib", package, executable)
    if not os.access(path, os.X_OK):
        raise LaunchError(f"package {package!r} has no executable {executable!r} under {prefix}/lib/{package}")
    return path


def param_value(value) -> str:
    """A value as `-p name:=value` wants it (YAML); floats keep their point."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, int):
        return str(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(param_value(v) for v in value) + "]"
    return json.dumps(str(value))


def graph_environment(base=None) -> dict:
    """The environment for graph processes: loopback-only discovery unless the user chose."""
    env = dict(os.environ if base is None else base)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env["PYTHONUNBUFFERED"] = "1"
    env.setdefault("RCUTILS_COLORIZED_OUTPUT", "0")
    return env


@dataclass
class NodeSpec:
    package: str
    executable: str
    name: str | None = None
    params: dict = field(default_factory=dict)
    params_files: list = field(default_factory=list)
    remaps: dict = field(default_factory=dict)
    args: list = field(default_factory=list)
    required: bool = False   # the run ends when a required node exits
    ros: bool = True         # False: a plain program (no --ros-args), e.g. the board emulator

    @property
    def label(self) -> str:
        return self.name or self.executable

    def command(self) -> list:
        if not self.ros:
            return [executable_path(self.package, self.executable), *[str(a) for a in self.args]]
        cmd = [executable_path(self.package, self.executable), *self.args, "--ros-args"]
        if self.name:
            cmd += ["-r", f"__node:={self.name}"]
        for path in self.params_files:
            cmd += ["--params-file", str(path)]
        for key, value in self.params.items():
            cmd += ["-p", f"{key}:={param_value(value)}"]
        for src, dst in self.remaps.items():
            cmd += ["-r", f"{src}:={dst}"]
        return cmd

    def ros2_run_line(self) -> str:
        """The same start as a `ros2 run` command line, for the README and logs."""
        import shlex
        cmd = self.command()
        return " ".join(["ros2", "run", self.package, self.executable] + [shlex.quote(c) for c in cmd[1:]])


class ProcessGroup:
    """Separate processes with their output streamed line by line as `[label] line`."""

    def __init__(self, env=None, output=sys.stdout, keep_lines: bool = True):
        """output: where the prefixed log lines go (None: kept in .lines only)."""
        self.env = graph_environment(env)
        self.output = output
        self.keep_lines = keep_lines
        self.procs: dict = {}
        self.specs: dict = {}
        self.lines: dict = {}
        self.escalated: dict = {}     # label -> the signal stop() had to escalate to
        self._threads = []
        self._write_lock = threading.Lock()

    def start(self, spec: NodeSpec) -> subprocess.Popen:
        if spec.label in self.procs:
            raise LaunchError(f"two nodes are labelled {spec.label!r}")
        proc = subprocess.Popen(spec.command(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL, env=self.env, start_new_session=True)
        self.procs[spec.label] = proc
        self.specs[spec.label] = spec
        self.lines[spec.label] = []
        t = threading.Thread(target=self._pump, args=(spec.label, proc), daemon=True)
        t.start()
        self._threads.append(t)
        return proc

    def _pump(self, label, proc):
        for raw in iter(proc.stdout.readline, b""):
            line = raw.decode(errors="replace").rstrip("\n")
            if self.keep_lines:
                self.lines[label].append(line)
            if self.output:
                with self._write_lock:
                    print(f"[{label}] {line}", file=self.output, flush=True)
        proc.stdout.close()

    def running(self, label) -> bool:
        return self.procs[label].poll() is None

    def wait_required(self, timeout: float | None = None, stop=None, any_node: bool = False) -> str | None:
        """Block until a required node exits (or any node, if none is required or `any_node`),
        or timeout, or `stop` (a threading.Event) is set.

        Returns the label of the node that ended, or None on timeout or stop.
        """
        labels = ([k for k, s in self.specs.items() if s.required] if not any_node else []) or list(self.procs)
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            for label in labels:
                if self.procs[label].poll() is not None:
                    return label
            if deadline is not None and time.monotonic() > deadline:
                return None
            if stop is None:
                time.sleep(0.05)
            elif stop.wait(0.05):
                return None

    def stop(self, sig=signal.SIGINT, timeout: float = 5.0, order=None, only=None):
        """Signal every live process (in `order` first, if given; or just those in `only`),
        wait for them, and escalate to SIGTERM and SIGKILL for any that stay."""
        labels = list(order or []) + [k for k in self.procs if k not in (order or [])]
        if only is not None:
            labels = [k for k in labels if k in only]
        for label in labels:
            proc = self.procs[label]
            if proc.poll() is None:
                try:
                    proc.send_signal(sig)
                except ProcessLookupError:
                    pass
        deadline = time.monotonic() + timeout
        procs = [self.procs[k] for k in labels]
        for escalate in (signal.SIGTERM, signal.SIGKILL):
            for proc in procs:
                remaining = max(0.0, deadline - time.monotonic())
                try:
                    proc.wait(timeout=remaining)
                except subprocess.TimeoutExpired:
                    pass
            alive = [p for p in procs if p.poll() is None]
            if not alive:
                break
            for label, p in zip(labels, procs):
                if p.poll() is None:
                    self.escalated[label] = escalate.name
                    p.send_signal(escalate)
            deadline = time.monotonic() + 2.0
        if only is None:
            for t in self._threads:
                t.join(timeout=1.0)

    def returncodes(self) -> dict:
        return {k: p.poll() for k, p in self.procs.items()}

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()
        return False
