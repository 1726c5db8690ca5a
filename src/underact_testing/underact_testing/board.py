"""The board path under test: the driver against the emulator, as processes.

The emulator's --trace CSV (see emulator/trace.py) is the
ground truth: the arm's true state at every sample, and every host frame the board applied,
with time.monotonic() stamps, which every process on the machine shares.
"""
from __future__ import annotations

import os
import signal
import subprocess
import threading
import time

from underact_board_driver.emulator.trace import TraceData, last_sample_time, read_trace
from underact_board_driver.protocol import CMD_DRIVE

from .waiting import wait_for


def read_drive_log(path: str) -> list:
    """The driver's trace_file: (host seq, command time or None, send time, board seq or None)
    per DRIVE frame."""
    rows = []
    with open(path) as f:
        for line in f:
            parts = line.strip().split(",")
            if len(parts) != 4:
                continue
            try:
                rows.append((int(parts[0]), float(parts[1]) if parts[1] else None, float(parts[2]),
                             int(parts[3]) if parts[3] else None))
            except ValueError:
                continue
    return rows


def match_commands(drive_log: list, trace: "TraceData", window: float = 0.05) -> list:
    """(command time, board-applied time, latched time of the sample the command followed or None)
    for every commanded DRIVE frame that the board applied.

    Host and board sequence numbers wrap at 256 (every 0.1-0.3 s here; a compact DRIVE's at 16,
    every 8 ms at 2048 Hz), so a DRIVE frame is
    matched to the applied frame with its sequence number nearest its send time, within
    `window`; likewise the sample.  (After a CPU stall of its own the emulator dates the
    bytes it finds early, see emulator.board.STALL, so an applied time can precede the send time.)"""
    import bisect
    applied = [a for a in trace.applied if a.command == CMD_DRIVE]
    a_times = [a.t for a in applied]
    samples = trace.samples
    s_times = [s.t for s in samples]

    def nearest(times, items, t, key, lo_t, hi_t):
        lo = bisect.bisect_left(times, lo_t)
        hi = bisect.bisect_right(times, hi_t)
        best = None
        for k in range(lo, hi):
            if key(items[k]) and (best is None or abs(times[k] - t) < abs(times[best] - t)):
                best = k
        return best

    out = []
    for seq, command_time, sent, board_seq in drive_log:
        if command_time is None:
            continue
        # a compact DRIVE carries the low 4 bits of the host's sequence number (PROTOCOL.md)
        k = nearest(a_times, applied, sent, lambda a: a.seq in (seq, seq & 0x0F), sent - window, sent + window)
        if k is None:
            continue
        latched = None
        if board_seq is not None:
            m = nearest(s_times, samples, command_time, lambda s: s.seq == board_seq,
                        command_time - window, command_time)
            if m is not None:
                latched = s_times[m]
        out.append((command_time, a_times[k], latched))
    return out


def board_probe_collector(name: str):
    """A Collector of what the driver publishes (joint_states, board/status latched,
    diagnostics) that can publish torque_command: the probe of the board pty tests."""
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64, String

    from underact_ros.qos import reliable_qos

    from .collector import Collector
    return Collector({"joint_states": JointState, "board/status": String, "diagnostics": DiagnosticArray},
                     name=name, states_last=False, publish={"torque_command": Float64},
                     qos={"joint_states": reliable_qos(), "board/status": reliable_qos(depth=10, latched=True),
                          "diagnostics": reliable_qos(depth=10)})


def emulator_executable() -> str:
    from ament_index_python.packages import get_package_prefix
    pkg = "underact_board_driver"
    return os.path.join(get_package_prefix(pkg), "lib", pkg, "board_emulator")


class EmulatorProcess:
    """board_emulator on a pty behind `link` (endpoint "pty"), or listening on a Unix socket
    at `link` (endpoint "socket"), tracing to `trace`; output kept in .lines."""

    def __init__(self, link: str, trace: str, *args, env=None, endpoint: str = "pty"):
        if endpoint not in ("pty", "socket"):
            raise ValueError(f"endpoint must be 'pty' or 'socket', got {endpoint!r}")
        self.link = link
        self.trace = trace
        where = "--link" if endpoint == "pty" else "--socket"
        cmd = [emulator_executable(), where, link, "--trace", trace, *[str(a) for a in args]]
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                     env=env, start_new_session=True)
        self.lines = []
        first = self.proc.stdout.readline()
        self.lines.append(first.rstrip("\n"))
        if "serial device" not in first:
            rest = self.proc.communicate(timeout=5)[0]
            raise RuntimeError(f"board_emulator did not start: {first}{rest}")
        self._pump = threading.Thread(target=self._read, daemon=True)
        self._pump.start()

    def _read(self):
        for line in self.proc.stdout:
            self.lines.append(line.rstrip("\n"))

    def stop(self, timeout: float = 5.0) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._pump.join(timeout=2.0)
        return self.proc.returncode

    def summary(self) -> str:
        return next((l for l in reversed(self.lines) if "stopped:" in l), "")


class ClosedLoop:
    """Emulator + driver + both controllers + supervisor, as separate processes: the board
    graph of underact_bringup.graph (RunConfig with board_port), less its emulator, which
    this starts itself with a trace (EmulatorProcess), and less the reference node (every
    node is given desired_state).

    clock "lockstep" (the default) runs the emulator and the driver on board time
    (board_emulator --clock lockstep, driver clock_mode lockstep): results do not depend on
    how busy the machine is.  clock "realtime" runs them on the wall clock, for benchmarks.
    form "realtime" runs the same nodes, with the same parameters, inside one control process
    (underact_realtime control_loop, hardware board: what `bringup --board` runs by default),
    composed by underact_bringup.graph.compose_control_process_params.
    The controllers get the Table 5.1 arm (config/arm_prototype.yaml), the thesis gains
    unless controller_params_files say otherwise, and control_rate = the stream rate.
    `workspace` is where config/ is (its files are given to the nodes by path).
    endpoint "socket" puts the emulator on a Unix socket instead of a pty (board_emulator --socket).
    """

    def __init__(self, workspace: str, workdir: str, desired, stream_rate: float = 1000.0, baud: int = 115200,
                 emulator_args=(), driver_params=None, supervisor_params=None, output=None,
                 controller_params_files=(), clock: str = "lockstep", form: str = "graph",
                 endpoint: str = "pty"):
        from underact_bringup.graph import RunConfig, compose_control_process_params, sim_graph
        from underact_bringup.processes import NodeSpec, ProcessGroup
        if form not in ("graph", "realtime"):
            raise ValueError(f"form must be 'graph' or 'realtime', got {form!r}")
        self.form = form
        self.desired = tuple(float(v) for v in desired)
        self.link = os.path.join(workdir, "board")
        self.trace_path = os.path.join(workdir, "emulator.csv")
        self.drive_log = os.path.join(workdir, "driver.csv")
        self.clock = clock
        config = os.path.join(workspace, "config")
        run = RunConfig(scenario="board_loop", desired_state=self.desired, duration=0.0, clock_mode=clock,
                        control_rate=float(stream_rate), physics_rate=float(stream_rate),
                        plant_arm=os.path.join(config, "arm_prototype.yaml"),
                        board_port=self.link, board_baud=int(baud), emulate_board=True, form="graph")
        specs = [s for s in sim_graph(run) if s.executable not in ("board_emulator", "reference")]
        for spec in specs:
            if spec.executable == "board_driver":
                spec.params_files = [os.path.join(config, "board_driver.yaml")]
                spec.params.update({"trace_file": self.drive_log, "log_period": 5.0})
                spec.params.update(driver_params or {})
            elif spec.executable == "supervisor":
                spec.params.update(supervisor_params or {})
            else:
                spec.params_files = [*spec.params_files, *controller_params_files]
        if form == "realtime":
            specs = [NodeSpec("underact_realtime", "control_loop", params_files=[compose_control_process_params(
                specs, {"hardware": "board"}, os.path.join(workdir, "control_loop.yaml"))])]
        self.emulator = EmulatorProcess(self.link, self.trace_path, "--baud", baud, "--clock", clock, *emulator_args,
                                        endpoint=endpoint)
        self.group = ProcessGroup(output=output if output is not None else open(os.path.join(workdir, "nodes.log"), "w"))
        self.specs = specs
        for spec in specs:
            self.group.start(spec)
        self.t0 = None

    def trace(self) -> TraceData:
        return read_trace(self.trace_path)

    def wait_closed(self, timeout: float = 30.0) -> float:
        """Block until the board applies the first non-zero duty; returns that time (t0)."""
        def first():
            for a in self.trace().applied:
                if a.command == CMD_DRIVE and a.duty != 0 and a.flags & 1:
                    return a.t
            return None
        if not wait_for(lambda: first() is not None, timeout, 0.1):
            raise RuntimeError("the loop never closed: no non-zero duty reached the board\n" + self.log())
        self.t0 = first()
        return self.t0

    def run(self, seconds: float, wall_timeout: float = 900.0):
        """Let the loop run until t0 + seconds: board time (the trace's) in lockstep, the shared
        monotonic clock in real time."""
        def covered():
            if self.clock != "lockstep":
                return time.monotonic() >= self.t0 + seconds + 0.05
            t = last_sample_time(self.trace_path)
            return t is not None and t >= self.t0 + seconds
        end = time.monotonic() + wall_timeout
        while not covered():
            dead = [label for label, p in self.group.procs.items() if p.poll() is not None]
            if dead or self.emulator.proc.poll() is not None:
                raise RuntimeError(f"process ended during the run: {dead or ['board_emulator']}\n" + self.log())
            if time.monotonic() > end:
                raise RuntimeError(f"the loop did not reach t0 + {seconds:g} s within {wall_timeout:g} s of wall "
                                   f"time\n" + self.log())
            time.sleep(0.1 if self.clock != "lockstep" else 0.5)

    def final_error(self, seconds: float) -> tuple:
        """(e1, e2): q_d - q of the true arm at t0 + seconds."""
        s = self.trace().state_at(self.t0 + seconds)
        return (self.desired[0] - s.x[0], self.desired[2] - s.x[2])

    def log(self) -> str:
        lines = []
        for label, got in self.group.lines.items():
            lines += [f"[{label}] {l}" for l in got[-30:]]
        return "\n".join(lines + self.emulator.lines[-10:])

    def stop(self):
        self.group.stop()
        self.emulator.stop()
