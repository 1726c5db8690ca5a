"""The player as a process: original timing scaled by --rate, --start-offset, --remap,
/clock carrying the bag's time, --loop until stopped."""
import signal
import subprocess
import time

import pytest
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64

from underact_bag.bagfile import BagWriter
from underact_bringup.processes import executable_path
from underact_testing.collector import Collector
from underact_testing.waiting import wait_for

pytestmark = pytest.mark.graph

BASE = 1_700_000_000 * 10**9
PERIOD_NS = 10_000_000   # 100 Hz


def write_bag(path, n=100, **writer_options):
    from rclpy.serialization import serialize_message
    w = BagWriter(str(path), **writer_options)
    w.add_topic("/torque_command", "std_msgs/msg/Float64",
                "- history: keep_last\n  depth: 10\n  reliability: reliable\n  durability: volatile\n")
    for k in range(n):
        w.write("/torque_command", serialize_message(Float64(data=float(k))), log_time=BASE + k * PERIOD_NS)
    w.finish()


class Listener:
    """The values, arrival times and /clock stamps a Collector saw on one played topic."""

    def __init__(self, topic):
        self.topic = topic
        self.collector = Collector({topic: Float64, "/clock": Clock}, name="player_test_listener", depth=1000)

    @property
    def values(self):
        return [m.data for m in self.collector.received(self.topic)]

    @property
    def sent(self):
        """When the player sent each message (its source timestamps), in s."""
        return [t * 1e-9 for t in self.collector.sent_at(self.topic)]

    @property
    def clock(self):
        return [m.clock.sec * 10**9 + m.clock.nanosec for m in self.collector.received("/clock")]

    def close(self):
        self.collector.close()


def player(*args):
    return [executable_path("underact_bag", "player"), *args]


def test_rate_offset_remap_and_clock(tmp_path):
    bag = tmp_path / "p.mcap"
    write_bag(bag, n=300)
    listener = Listener("/replayed/torque_command")
    try:
        out = subprocess.run(player(str(bag), "--rate", "2", "--start-offset", "0.5", "--remap",
                                    "/torque_command:=/replayed/torque_command", "--wait-subscribers", "1"),
                             capture_output=True, text=True, timeout=60)
        wait_for(lambda: len(listener.values) >= 250, 10.0)
    finally:
        listener.close()
    assert out.returncode == 0, out.stderr
    assert listener.values == [float(k) for k in range(50, 300)]
    # 249 recorded periods of 10 ms (2.49 s), played twice as fast: 1.245 s, timed by the
    # player's own stamps (a starved reader takes messages late, in bursts).  A player that is
    # starved can only be late, so the upper bound is wide; it still rules out rate 1.
    span = listener.sent[-1] - listener.sent[0]
    assert 1.1 <= span <= 2.0, span
    assert listener.clock == sorted(listener.clock)
    assert BASE + 50 * PERIOD_NS - PERIOD_NS <= listener.clock[0] and listener.clock[-1] <= BASE + 300 * PERIOD_NS + PERIOD_NS


def test_loop_plays_until_stopped_and_bad_arguments_are_one_line(tmp_path):
    bag = tmp_path / "l.mcap"
    write_bag(bag, n=20)
    listener = Listener("/torque_command")
    proc = subprocess.Popen(player(str(bag), "--loop", "--rate", "4", "--wait-subscribers", "1", "--no-clock"),
                            stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 20
        while len(listener.values) < 45 and time.monotonic() < deadline:
            time.sleep(0.05)
        proc.send_signal(signal.SIGINT)
        code = proc.wait(timeout=10)
    finally:
        listener.close()
    assert code == 0
    assert listener.values[:45] == [float(k % 20) for k in range(45)]
    assert listener.clock == []
    for args, words in (([str(bag), "--topics", "/nope"], "not in the bag"), ([str(bag), "--rate", "0"], "--rate"),
                        ([str(bag), "--wait-for-all-acked", "-1"], "--wait-for-all-acked must not be negative"),
                        ([str(tmp_path / "missing.mcap")], "cannot read bag")):
        out = subprocess.run(player(*args), capture_output=True, text=True, timeout=20)
        lines = out.stderr.strip().splitlines()
        assert out.returncode == 2 and len(lines) == 1 and words in lines[0], out.stderr


def test_a_split_bag_directory_plays_every_file_in_order(tmp_path):
    bag = tmp_path / "split"
    write_bag(bag, n=60, max_bag_duration=0.2)        # 0.6 s of messages in three files
    assert sorted(p.name for p in bag.iterdir()) == ["metadata.yaml", "split_0.mcap", "split_1.mcap", "split_2.mcap"]
    listener = Listener("/torque_command")
    try:
        out = subprocess.run(player(str(bag), "--rate", "2", "--wait-subscribers", "1", "--no-clock"),
                             capture_output=True, text=True, timeout=30)
        wait_for(lambda: len(listener.values) >= 60, 10.0)
    finally:
        listener.close()
    assert out.returncode == 0, out.stderr
    assert listener.values == [float(k) for k in range(60)]
