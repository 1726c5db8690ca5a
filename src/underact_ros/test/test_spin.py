"""spin_node: the life of a node process (exit code, close, the collector frozen, the stop)."""
import os
import subprocess
import sys

import pytest

pytestmark = pytest.mark.graph

_SCRIPT = """
import gc, sys, time
from rclpy.node import Node
from underact_ros.spin import spin_node

class Probe(Node):
    def __init__(self):
        super().__init__("spin_probe")
        self.done = False
        self.exit_code = 7
        self.ticks = 0
        self.create_timer(0.01, self.tick)

    def tick(self):
        self.ticks += 1
        if self.ticks == 20:
            print("frozen", gc.get_freeze_count(), flush=True)
            self.done_at = time.monotonic()
            self.done = True

    def close(self):
        print("closed after", self.ticks, "ticks", round(time.monotonic() - self.done_at, 3), "s after done", flush=True)

sys.exit(spin_node(Probe))
"""


@pytest.mark.parametrize("executor", ["events", "single"])
def test_a_node_spins_until_done_with_its_startup_objects_frozen_then_closes_with_its_exit_code(executor):
    pytest.importorskip("rclpy")
    env = dict(os.environ, UNDERACT_EXECUTOR=executor)
    result = subprocess.run([sys.executable, "-c", _SCRIPT], capture_output=True, text=True, timeout=120, env=env)
    out = result.stdout + result.stderr
    assert result.returncode == 7, out
    lines = result.stdout.splitlines()
    frozen = [line for line in lines if line.startswith("frozen")]
    assert frozen and int(frozen[0].split()[1]) > 1000, out     # rclpy and the node, thousands of objects
    closed = [line.split() for line in lines if line.startswith("closed")]
    # stopped at the tick that set done: the loop looks at done at least every 0.1 s, so no
    # more than a few 10 ms ticks (a generous bound for a loaded machine) ran after it
    assert closed and 20 <= int(closed[0][2]) <= 40, out
