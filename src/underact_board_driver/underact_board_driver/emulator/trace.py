"""The emulator's CSV event trace, for tests and benchmarks."""
from __future__ import annotations


class Trace:
    """CSV events (times are time.monotonic seconds; board seconds with --clock lockstep):
    S,t,seq,q1,dq1,q2,dq2,count1,count2,duty,flags   a board frame latched (sample)
    C,t,seq,command,flags,arg0,arg1                 a host frame applied
    W,t                                             the board watchdog tripped
    D,t / R,t / F,t                                 disconnect / reconnect / fault injected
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
