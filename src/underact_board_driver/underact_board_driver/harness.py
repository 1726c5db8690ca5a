"""Helpers for tests and benchmarks that run the driver against the emulator as processes.

Not used by the nodes themselves.  The emulator's --trace CSV (see emulator/trace.py) is the
ground truth: the arm's true state at every sample, and every host frame the board applied,
with time.monotonic() stamps, which every process on the machine shares.
"""
from __future__ import annotations

import os
import signal
import subprocess
import threading
import time
from dataclasses import dataclass, field


@dataclass
class Sample:
    t: float
    seq: int
    x: tuple
    counts: tuple
    duty: int
    flags: int


@dataclass
class Applied:
    t: float
    seq: int
    command: int
    flags: int
    arg0: int
    arg1: int

    @property
    def duty(self) -> int:
        return self.arg0 - 0x10000 if self.arg0 & 0x8000 else self.arg0


@dataclass
class TraceData:
    samples: list = field(default_factory=list)
    applied: list = field(default_factory=list)
    watchdog: list = field(default_factory=list)
    disconnects: list = field(default_factory=list)
    reconnects: list = field(default_factory=list)
    faults: list = field(default_factory=list)

    def state_at(self, t: float) -> Sample:
        """The last sample latched at or before t."""
        best = None
        for s in self.samples:
            if s.t > t:
                break
            best = s
        if best is None:
            raise ValueError(f"no sample at or before t={t}")
        return best


def read_trace(path: str) -> TraceData:
    out = TraceData()
    with open(path) as f:
        for line in f:
            parts = line.rstrip("\n").split(",")
            kind = parts[0]
            try:
                if kind == "S" and len(parts) == 11:
                    t, seq = float(parts[1]), int(parts[2])
                    x = tuple(float(v) for v in parts[3:7])
                    out.samples.append(Sample(t, seq, x, (int(parts[7]), int(parts[8])), int(parts[9]),
                                              int(parts[10])))
                elif kind == "C" and len(parts) == 7:
                    out.applied.append(Applied(float(parts[1]), *(int(v) for v in parts[2:])))
                elif kind in "WDRF" and len(parts) == 2:
                    {"W": out.watchdog, "D": out.disconnects, "R": out.reconnects, "F": out.faults}[kind].append(
                        float(parts[1]))
            except ValueError:
                continue    # a line cut by a flush in progress
    return out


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

    Host and board sequence numbers wrap at 256 (every 0.1-0.3 s here), so a DRIVE frame is
    matched to the applied frame with its sequence number nearest its send time, within
    `window`; likewise the sample.  (After a CPU stall of its own the emulator dates the
    bytes it finds early, see emulator.board.STALL, so an applied time can precede the send time.)"""
    import bisect
    from .protocol import CMD_DRIVE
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
        k = nearest(a_times, applied, sent, lambda a: a.seq == seq, sent - window, sent + window)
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


def emulator_executable() -> str:
    from ament_index_python.packages import get_package_prefix
    pkg = "underact_board_driver"
    return os.path.join(get_package_prefix(pkg), "lib", pkg, "board_emulator")


class EmulatorProcess:
    """board_emulator on a pty behind `link`, tracing to `trace`; output kept in .lines."""

    def __init__(self, link: str, trace: str, *args, env=None):
        self.link = link
        self.trace = trace
        cmd = [emulator_executable(), "--link", link, "--trace", trace, *[str(a) for a in args]]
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


PROTOTYPE_ARM_FILE = "config/arm_prototype.yaml"     # Table 5.1, relative to the workspace
DRIVER_FILE = "config/board_driver.yaml"


class ClosedLoop:
    """Emulator + driver + both controllers + supervisor, as separate processes.

    clock "lockstep" (the default) runs the emulator and the driver on board time
    (board_emulator --clock lockstep, driver clock_mode lockstep): results do not depend on
    how busy the machine is.  clock "realtime" runs them on the wall clock, for benchmarks.
    The controllers get the Table 5.1 arm (arm.* from config/arm_prototype.yaml), the thesis
    gains (their defaults) unless controller_params_files say otherwise, and control_rate =
    the stream rate; every node gets desired_state.
    Uses underact_bringup.processes for the ROS nodes (imported here, lazily, so the nodes
    never depend on it).
    """

    def __init__(self, workspace: str, workdir: str, desired, stream_rate: float = 1000.0, baud: int = 115200,
                 emulator_args=(), driver_params=None, supervisor_params=None, output=None,
                 controller_params_files=(), clock: str = "lockstep"):
        from underact_bringup.graph import BOARD_COMPENSATION_VELOCITY_SCALE
        from underact_bringup.processes import NodeSpec, ProcessGroup
        self.desired = tuple(float(v) for v in desired)
        self.link = os.path.join(workdir, "board")
        self.trace_path = os.path.join(workdir, "emulator.csv")
        self.drive_log = os.path.join(workdir, "driver.csv")
        self.clock = clock
        self.emulator = EmulatorProcess(self.link, self.trace_path, "--baud", baud, "--clock", clock, *emulator_args)
        self.group = ProcessGroup(output=output if output is not None else open(os.path.join(workdir, "nodes.log"), "w"))
        arm_file = os.path.join(workspace, PROTOTYPE_ARM_FILE)
        params = {"port": self.link, "baud": int(baud), "stream_rate": float(stream_rate),
                  "trace_file": self.drive_log, "log_period": 5.0, "clock_mode": clock,
                  "lockstep_subscribers": 3}
        params.update(driver_params or {})
        specs = [NodeSpec("underact_board_driver", "board_driver", params_files=[os.path.join(workspace, DRIVER_FILE)],
                          params=params)]
        for exe in ("collocated_controller", "noncollocated_controller"):
            specs.append(NodeSpec("underact_control", exe, params_files=[arm_file, *controller_params_files],
                                  params={"desired_state": list(self.desired), "control_rate": float(stream_rate),
                                          "compensation_velocity_scale": BOARD_COMPENSATION_VELOCITY_SCALE}))
        sup = {"desired_state": list(self.desired)}
        sup.update(supervisor_params or {})
        specs.append(NodeSpec("underact_control", "supervisor", params=sup))
        self.specs = specs
        for spec in specs:
            self.group.start(spec)
        self.t0 = None

    def trace(self) -> TraceData:
        return read_trace(self.trace_path)

    def wait_closed(self, timeout: float = 30.0) -> float:
        """Block until the board applies the first non-zero duty; returns that time (t0)."""
        from .protocol import CMD_DRIVE

        def first():
            for a in self.trace().applied:
                if a.command == CMD_DRIVE and a.duty != 0 and a.flags & 1:
                    return a.t
            return None
        if not wait_until(lambda: first() is not None, timeout, 0.1):
            raise RuntimeError("the loop never closed: no non-zero duty reached the board\n" + self.log())
        self.t0 = first()
        return self.t0

    def run(self, seconds: float, wall_timeout: float = 900.0):
        """Let the loop run until t0 + seconds: board time (the trace's) in lockstep, the shared
        monotonic clock in real time."""
        def covered():
            if self.clock != "lockstep":
                return time.monotonic() >= self.t0 + seconds + 0.05
            samples = self.trace().samples
            return bool(samples) and samples[-1].t >= self.t0 + seconds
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


def wait_until(predicate, timeout: float, period: float = 0.02) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(period)
    return predicate()
