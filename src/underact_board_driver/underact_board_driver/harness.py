"""Helpers for tests and benchmarks that run the driver against the emulator as processes.

Not used by the nodes themselves.  The emulator's --trace CSV (see emulator.Trace) is the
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
    """The driver's trace_file: (seq, command time or None, send time) per DRIVE frame."""
    rows = []
    with open(path) as f:
        for line in f:
            parts = line.strip().split(",")
            if len(parts) != 3:
                continue
            try:
                rows.append((int(parts[0]), float(parts[1]) if parts[1] else None, float(parts[2])))
            except ValueError:
                continue
    return rows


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


def wait_until(predicate, timeout: float, period: float = 0.02) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(period)
    return predicate()
