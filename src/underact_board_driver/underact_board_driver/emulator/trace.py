"""The emulator's CSV event trace, for tests and benchmarks: Trace writes it, read_trace reads it."""
from __future__ import annotations

import os
from dataclasses import dataclass, field

from ..protocol import signed16


class Trace:
    """CSV events (times are time.monotonic seconds; board seconds with --clock lockstep):
    S,t,seq,q1,dq1,q2,dq2,count1,count2,duty,flags   a board frame latched (sample)
    C,t,seq,command,flags,arg0,arg1                 a host frame applied
    W,t                                             the board watchdog tripped
    D,t / R,t / F,t                                 disconnect / reconnect / fault injected
    X,t,name                                        a wiring fault takes effect (freeze-encoder,
                                                    reverse-motor, ignore-duty)
    Under --ignore-duty a C line holds the duty the host sent, the S lines the one applied.
    """

    def __init__(self, path: str | None):
        self.file = open(path, "w", buffering=1 << 16) if path else None
        self.last_flush = 0.0

    def write(self, line: str):
        if self.file is not None:
            self.file.write(line)
            self.file.write("\n")

    def maybe_flush(self, now: float):
        if self.file is not None and now - self.last_flush > 0.02:
            self.file.flush()
            self.last_flush = now

    def close(self):
        if self.file is not None:
            self.file.close()
            self.file = None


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
        return signed16(self.arg0)


@dataclass
class TraceData:
    samples: list = field(default_factory=list)
    applied: list = field(default_factory=list)
    watchdog: list = field(default_factory=list)
    disconnects: list = field(default_factory=list)
    reconnects: list = field(default_factory=list)
    faults: list = field(default_factory=list)
    wiring: list = field(default_factory=list)      # (t, name) of the wiring faults as they take effect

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
                elif kind == "X" and len(parts) == 3:
                    out.wiring.append((float(parts[1]), parts[2]))
                elif kind in "WDRF" and len(parts) == 2:
                    {"W": out.watchdog, "D": out.disconnects, "R": out.reconnects, "F": out.faults}[kind].append(
                        float(parts[1]))
            except ValueError:
                continue    # a line cut by a flush in progress
    return out


def last_sample_time(path: str, tail: int = 4096):
    """The time of the newest sample in an emulator trace, from its last few KiB only (a
    whole read of a 20 s trace costs the machine more than the loop being waited for)."""
    try:
        with open(path, "rb") as f:
            f.seek(0, os.SEEK_END)
            size = f.tell()
            f.seek(max(0, size - tail))
            lines = f.read().decode(errors="replace").splitlines()
    except OSError:
        return None
    for line in reversed(lines[1:] if size > tail else lines):   # the first may be cut
        parts = line.split(",")
        if parts[0] == "S" and len(parts) == 11:
            try:
                return float(parts[1])
            except ValueError:
                continue
    return None
