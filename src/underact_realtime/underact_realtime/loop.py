"""The control loop itself, without ROS: read -> SwitchedController.step -> write, per sample.

After ros2_control's controller_manager: the hardware and the controllers are objects in
one loop, and everything else (publishing, recording, parameter services) happens beside
it, never inside a cycle.  Three ways of keeping time:

  lockstep     simulated hardware, no wall clock: cycle after cycle as fast as the CPU
               allows; the hardware's virtual time advances one control period per write.
               Deterministic: the same samples as closed_loop.simulate().
  realtime     simulated hardware on the wall clock: cycle k starts at the absolute
               deadline t0 + k T (never accumulated).  A cycle that ends after the next
               deadline is late; a wake-up after one or more whole periods is an overrun:
               the plant then holds the last torque over the missed periods, as a real arm
               would, and the loop resumes at the current period.
  hardware     the hardware paces the loop (the board streams its samples): read() blocks
               until the next sample arrives.

Changes (reference, gains, switching rule) are queued by other threads with `submit` and
applied at the start of a cycle, before the read: a cycle never mixes old and new values.
The sink's `put` is called once per cycle with what the cycle produced; it must not block
(the ROS side thread in control_loop.py takes it from there).
"""
from __future__ import annotations

import collections
import math
import threading
import time
from dataclasses import dataclass, field

from underact_core.hardware import HardwareError

MODES = ("lockstep", "realtime", "hardware")


@dataclass
class LoopStatistics:
    cycles: int = 0              # samples the loop answered
    late: int = 0                # cycles that ended after the next deadline (realtime)
    overruns: int = 0            # whole periods missed (realtime): the plant held the torque
    changes_applied: int = 0
    wake_latency_s: list = field(default_factory=list)    # start of the cycle - its deadline
    cycle_time_s: list = field(default_factory=list)      # read..write, wall time

    def summary(self) -> dict:
        def pct(values, q):
            if not values:
                return math.nan
            v = sorted(values)
            return v[min(len(v) - 1, int(q * len(v)))]
        periods = self.cycles + self.overruns
        return {"cycles": self.cycles, "late": self.late, "overruns": self.overruns,
                "late_share": (self.late + self.overruns) / periods if periods else math.nan,
                "changes_applied": self.changes_applied,
                "wake_latency_p50_s": pct(self.wake_latency_s, 0.5),
                "wake_latency_p99_s": pct(self.wake_latency_s, 0.99),
                "cycle_time_p50_s": pct(self.cycle_time_s, 0.5),
                "cycle_time_p99_s": pct(self.cycle_time_s, 0.99),
                "cycle_time_max_s": max(self.cycle_time_s, default=math.nan)}


class NullSink:
    def put(self, k, sample, output, t_read, t_done):
        pass

    def backlog(self) -> int:
        return 0


class ControlLoop:
    def __init__(self, hardware, controller, sink=None, mode: str = "lockstep", steps: int | None = None,
                 stop: threading.Event | None = None, clock=time.perf_counter, sleep=time.sleep,
                 max_backlog: int = 2000, wait_for_sink: bool | None = None):
        if mode not in MODES:
            raise ValueError(f"loop mode must be one of {list(MODES)}, got {mode!r}")
        self.hardware = hardware
        self.controller = controller
        self.sink = sink or NullSink()
        self.mode = mode
        self.steps = steps
        self.stop = stop or threading.Event()
        self.clock = clock
        self.sleep = sleep
        self.max_backlog = max_backlog
        # on virtual time (lockstep, or a board on board time) the loop waits for the sink
        # instead of letting it drop anything
        self.wait_for_sink = (mode == "lockstep") if wait_for_sink is None else wait_for_sink
        self.changes = collections.deque()
        self.stats = LoopStatistics()
        self.error = None

    # ------------------------------------------------------------ from other threads
    def submit(self, apply):
        """Queue a change: `apply(controller)` runs at the next cycle boundary."""
        self.changes.append(apply)

    # ------------------------------------------------------------ the loop
    def _apply_changes(self):
        while self.changes:
            self.changes.popleft()(self.controller)
            self.stats.changes_applied += 1

    def _cycle(self, k: int, t_start: float):
        self._apply_changes()
        sample = self.hardware.read()
        t_read = self.clock() if self.mode == "hardware" else t_start
        output = self.controller.step(sample.stamp, sample.x)
        self.hardware.write(output.command)
        t_done = self.clock()
        self.stats.cycles += 1
        self.stats.cycle_time_s.append(t_done - t_read)
        self.sink.put(k, sample, output, t_read, t_done)
        return t_done

    def run(self):
        """Configure, activate, cycle until `steps` samples are answered or `stop` is set,
        then deactivate (motor off) however the loop ended."""
        hw = self.hardware
        try:
            hw.configure()
            hw.activate()
            if self.mode == "realtime":
                self._run_realtime()
            else:
                self._run_unpaced()
            if self.steps is not None and self.stats.cycles >= self.steps and hasattr(hw, "sample"):
                # the last sample, which no command answers (as the lockstep plant publishes it)
                self.sink.put(self.stats.cycles, hw.sample(), None, self.clock(), self.clock())
        except HardwareError as exc:
            if not self.stop.is_set():      # a read interrupted by the stop request is a normal end
                self.error = str(exc)
        finally:
            hw.deactivate()

    def _done(self, k) -> bool:
        return self.stop.is_set() or (self.steps is not None and k >= self.steps)

    def _run_unpaced(self):
        k = 0
        while not self._done(k):
            if self.wait_for_sink:
                while self.sink.backlog() > self.max_backlog and not self.stop.is_set():
                    self.sleep(0.001)      # lockstep waits for the publisher: nothing is dropped
            self._cycle(k, self.clock())
            k += 1

    def _run_realtime(self):
        period = 1.0 / self.hardware.rate
        stats = self.stats
        t0 = self.clock()
        k = 0
        while not self._done(k):
            deadline = t0 + k * period
            now = self.clock()
            missed = int((now - deadline) / period) if now > deadline else 0
            if missed > 0:
                if self.steps is not None:
                    missed = min(missed, self.steps - k)
                self.hardware.hold(missed)       # the plant keeps moving with the held torque
                stats.overruns += missed
                k += missed
                if self._done(k):
                    break
                deadline = t0 + k * period
            stats.wake_latency_s.append(now - deadline)
            t_done = self._cycle(k, now)
            k += 1
            next_deadline = t0 + k * period
            if t_done > next_deadline:
                stats.late += 1
            delay = next_deadline - self.clock()
            if delay > 0:
                self.sleep(delay)
