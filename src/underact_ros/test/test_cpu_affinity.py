"""The loop's CPU (cpu_affinity.py): the rule, and what pinning does to a process's threads and
to the processes it moves off that CPU (in a child process, so the test worker is not pinned)."""
import json
import os
import subprocess
import sys

import pytest

from underact_core.errors import ParameterError
from underact_ros.cpu_affinity import NO_PINNING, checked_cpu, default_loop_cpu, split

pytestmark = pytest.mark.graph


def test_the_loop_cpu_is_split_from_the_rest():
    assert split(1, {0, 1}) == ({1}, {0})
    assert split(2, {0, 1, 2, 3}) == ({2}, {0, 1, 3})
    with pytest.raises(ParameterError, match=r"^parameter cpu_affinity: CPU 5 is not one this process may run on \[0, 1\]$"):
        split(5, {0, 1})
    with pytest.raises(ParameterError, match="only CPU"):
        split(0, {0})


def test_the_default_is_the_last_cpu_when_there_are_two_or_more():
    assert default_loop_cpu({0, 1}) == 1
    assert default_loop_cpu({0, 2, 5}) == 5
    assert default_loop_cpu({3}) == NO_PINNING


PINNING = r"""
import json, os, subprocess, sys, threading, time
from underact_ros.cpu_affinity import pin_loop
stop = threading.Event()
worker = threading.Thread(target=stop.wait)
worker.start()
other = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
said = pin_loop(int(sys.argv[1]), [other.pid])
late = threading.Thread(target=stop.wait)       # started after the pinning: inherits it
late.start()
tasks = lambda pid: sorted(int(t) for t in os.listdir(f"/proc/{pid}/task"))
print(json.dumps({"said": said, "mine": [sorted(os.sched_getaffinity(t)) for t in tasks(os.getpid())],
                  "other": [sorted(os.sched_getaffinity(t)) for t in tasks(other.pid)]}))
stop.set(); other.kill(); other.wait()
"""


@pytest.mark.skipif(len(os.sched_getaffinity(0)) < 2, reason="needs two CPUs")
def test_pinning_puts_every_thread_of_the_process_on_the_cpu_and_the_others_off_it():
    allowed = sorted(os.sched_getaffinity(0))
    cpu = allowed[-1]
    out = subprocess.run([sys.executable, "-c", PINNING, str(cpu)], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    got = json.loads(out.stdout)
    assert len(got["mine"]) >= 3 and all(mask == [cpu] for mask in got["mine"]), got
    assert got["other"] and all(mask == allowed[:-1] for mask in got["other"]), got
    assert got["said"].startswith(f"CPU {cpu} ")


def test_a_cpu_affinity_setting_is_minus_one_or_a_cpu_to_pin_to_else_one_line_naming_it():
    assert checked_cpu(-1, "parameter cpu_affinity") == -1
    allowed = sorted(os.sched_getaffinity(0))
    if len(allowed) >= 2:
        assert checked_cpu(allowed[-1], "parameter cpu_affinity") == allowed[-1]
    for bad in (-2, True, 1.0, "1"):
        with pytest.raises(ParameterError, match=r"^cpu affinity must be a CPU number >= 0, or -1 \(do not pin\)"):
            checked_cpu(bad, "cpu affinity")
    with pytest.raises(ParameterError, match="CPU 4096 is not one this process may run on"):
        checked_cpu(4096, "parameter cpu_affinity")
