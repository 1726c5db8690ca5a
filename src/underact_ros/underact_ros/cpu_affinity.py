"""The loop's own CPU: the control process on one core, everything else of ours off it.

ros2_control's controller_manager takes a `cpu_affinity` parameter for its update thread;
control_loop does the same.  On this 2-core machine, with the loop's thread free to move, the
board cycle (sample read to DRIVE written) had a p99 of 250-260 µs against a p50 of 72 µs; with
the control process on CPU 1 and its recording process and the emulator on CPU 0, p99 104-112 µs
(README, "The control process on a CPU of its own").  The write that wakes another process no
longer pulls it onto the loop's core, and no other process of ours competes there.  With only
the loop's thread on CPU 1 and the process's other threads on CPU 0 it was worse than no
pinning (p99 315-482 µs): those threads hold the GIL the loop waits for, and there the
emulator, above them in priority, preempts them.

`split(cpu, allowed)` is the pure rule, `checked_cpu` the check of a setting; `pin_loop(cpu, pids)` applies it to this process and
the given ones.  A thread started later inherits the mask of the thread that starts it.
"""
from __future__ import annotations

import os

from underact_core.errors import ParameterError

NO_PINNING = -1


def split(cpu: int, allowed) -> tuple:
    """({cpu}, the other allowed CPUs) for pinning the loop to `cpu`; ParameterError when `cpu`
    is not one this process may use, or is the only one (then there is nowhere else to go)."""
    allowed = set(allowed)
    if cpu not in allowed:
        raise ParameterError(f"parameter cpu_affinity: CPU {cpu} is not one this process may run on "
                             f"{sorted(allowed)}")
    rest = allowed - {cpu}
    if not rest:
        raise ParameterError(f"parameter cpu_affinity: CPU {cpu} is the only CPU this process may run on; "
                             f"pinning the loop needs another for the rest (-1: do not pin)")
    return {cpu}, rest


def checked_cpu(value, what: str) -> int:
    """`value` as a cpu_affinity setting: NO_PINNING, or a CPU this process may pin the loop to
    (split's rule); ParameterError naming `what` otherwise."""
    if isinstance(value, bool) or not isinstance(value, int) or value < NO_PINNING:
        raise ParameterError(f"{what} must be a CPU number >= 0, or -1 (do not pin), got {value!r}")
    if value != NO_PINNING:
        split(value, os.sched_getaffinity(0))
    return value


def default_loop_cpu(allowed=None) -> int:
    """The last CPU this process may use when it may use two or more, else NO_PINNING."""
    allowed = sorted(os.sched_getaffinity(0) if allowed is None else allowed)
    return allowed[-1] if len(allowed) >= 2 else NO_PINNING


def _tasks(pid) -> list:
    try:
        return [int(t) for t in os.listdir(f"/proc/{pid}/task")]
    except OSError:
        return []


def move_off(cpu: int, pids) -> set:
    """Every thread of the processes `pids` onto the CPUs other than `cpu` (threads they start
    later inherit it); returns that set.  ParameterError as split's."""
    _, rest = split(cpu, os.sched_getaffinity(0))
    for pid in pids:
        for tid in _tasks(pid):
            try:
                os.sched_setaffinity(tid, rest)
            except OSError:
                pass        # a thread that ended meanwhile
    return rest


def pin_loop(cpu: int, other_processes=()) -> str:
    """Every thread of this process on `cpu`, and `other_processes` (pids) on the rest.  The
    loop shares the GIL with the process's other threads (the executor, the side publisher):
    one of them preempted on another core while it holds the GIL would stall the loop, so they
    stay with it.  Returns what was done, for the timing report."""
    rest = move_off(cpu, other_processes)
    for tid in _tasks(os.getpid()):
        try:
            os.sched_setaffinity(tid, {cpu})
        except OSError:
            pass
    moved = f" (the {len(other_processes)} other process(es) on {','.join(str(c) for c in sorted(rest))})"
    return f"CPU {cpu}" + (moved if other_processes else "")


def keep_off(cpu: int) -> str:
    """This process off `cpu`: the emulator, which stands for the board's own processor,
    keeps off the loop's core."""
    rest = move_off(cpu, [os.getpid()])
    return f"off CPU {cpu} (on {','.join(str(c) for c in sorted(rest))})"
