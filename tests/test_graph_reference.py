"""One reference for the whole graph (issue 27): a desired state published on /reference by a
plain rclpy publisher at the ros2 CLI's default QoS (reliable, volatile, keep last 10) is
taken by both controllers and the supervisor from the same sample, in the separate-process
graph and in the realtime control process, and the arm goes there.  Lockstep throughout: the
sample at which each consumer applies it is a stamp, not a moment, and nothing here depends
on how fast the machine is."""
import re
import time

import pytest
import rclpy
from rclpy.duration import Duration
from rclpy.qos import QoSProfile
from sensor_msgs.msg import JointState

from underact_testing.collector import Collector
from underact_testing.waiting import wait_for
from underact_bringup.graph import RunConfig, graph_for
from underact_control.reference_input import reference_message

pytestmark = pytest.mark.graph

TARGET = (1.0, 0.0, -1.0, 0.0)
BAND = 0.05          # rad: the settling band of the figures
APPLIED = re.compile(r"desired state now \[([^\]]*)\] from sample stamp (\d+) ns \(reference (\d+)\)")
REALTIME_APPLIED = re.compile(r"desired state now \[([^\]]*)\] from (?:the first sample|the sample after stamp "
                              r"(\d+) ns) \(controller1, controller2 and supervisor\)")
CONSUMERS = ("controller1", "controller2", "supervisor")


def cli_default_qos() -> QoSProfile:
    """What `ros2 topic pub` and a plain create_publisher(..., 10) offer."""
    return QoSProfile(depth=10)


def publish_references(values, rate_hz=None, match_timeout=60.0):
    """A script's publisher on /reference at the CLI's default QoS: wait until a subscription
    matched, publish each value (at rate_hz if given), wait for the acknowledgements, destroy."""
    if not rclpy.ok():
        rclpy.init()
    node = rclpy.create_node("_reference_script")
    pub = node.create_publisher(JointState, "/reference", cli_default_qos())
    try:
        assert wait_for(lambda: pub.get_subscription_count() >= 1, match_timeout), "no /reference subscription"
        period = 1.0 / rate_hz if rate_hz else 0.0
        t0 = time.monotonic()
        for i, value in enumerate(values):
            if period:
                delay = t0 + i * period - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
            pub.publish(reference_message(value))
        assert pub.wait_for_all_acked(Duration(seconds=30.0)), "the graph did not acknowledge the references"
    finally:
        node.destroy_publisher(pub)
        node.destroy_node()


def applied_by(lines) -> list:
    """[(value, stamp, reference seq)] a graph consumer logged, in order."""
    out = []
    for line in lines:
        m = APPLIED.search(line)
        if m:
            out.append((tuple(float(v) for v in m.group(1).split(",")), int(m.group(2)), int(m.group(3))))
    return out


def settled_on(collector, target, samples=100) -> bool:
    """The last `samples` states all within BAND of the target on both joints."""
    states = collector.states()[-samples:]
    return len(states) == samples and all(abs(x[0] - target[0]) < BAND and abs(x[2] - target[2]) < BAND
                                          for _, x, _ in states)


def run_with_references(graph_processes, form, values, rate_hz=None):
    """A lockstep graph of `form` running, the references published once it is under way,
    until the arm has settled on the last; returns (collector, group), both stopped."""
    run = RunConfig(scenario="reference", initial_state=(0.0, 0.0, 0.0, 0.0), duration=0.0, clock_mode="lockstep",
                    form=form, extra_subscribers=1)
    collector = Collector({"joint_states": JointState})
    group = graph_processes(graph_for(run))
    try:
        assert wait_for(lambda: collector.count("joint_states") >= 50, 120), group.lines
        publish_references(values, rate_hz=rate_hz)
        assert wait_for(lambda: settled_on(collector, values[-1]), 300), group.lines
    finally:
        group.stop()
        collector.close()
    return collector, group


def check_graph_consumers(group, final):
    """Every consumer applied the same announcements at the same stamps, the last the final one."""
    applied = {node: applied_by(group.lines.get(node, [])) for node in CONSUMERS}
    first = applied["supervisor"]
    assert first, group.lines.get("supervisor")
    for node in CONSUMERS:
        assert applied[node] == first, f"{node} applied {applied[node][:5]}..., supervisor {first[:5]}..."
    assert first[-1][0] == final
    stamps = [s for _, s, _ in first]
    assert stamps == sorted(stamps) and len(set(stamps)) == len(stamps)
    for node in CONSUMERS:
        assert not any("applied late" in line for line in group.lines[node]), node
    return first


@pytest.mark.parametrize("form", ["graph", "realtime"])
def test_one_reference_from_a_default_qos_publisher_is_applied_by_the_whole_graph_at_one_sample(
        graph_processes, form):
    collector, group = run_with_references(graph_processes, form, [TARGET])
    if form == "graph":
        applied = check_graph_consumers(group, TARGET)
        assert len(applied) == 1 and applied[0][2] == 1
        stamp = applied[0][1]
        # the states before the stamp were answered for the origin, those after it for the target
        assert any(s < stamp for s, _, _ in collector.states()) and any(s > stamp for s, _, _ in collector.states())
    else:
        lines = [m for line in group.lines["control_loop"] if (m := REALTIME_APPLIED.search(line))]
        assert len(lines) == 1 and tuple(float(v) for v in lines[0].group(1).split(",")) == TARGET, \
            group.lines["control_loop"]


@pytest.mark.parametrize("form", ["graph", "realtime"])
def test_a_thousand_references_at_100_hz_end_on_the_last_one_everywhere(graph_processes, form):
    values = [(0.5 + 0.5 * i / 999, 0.0, -(0.5 + 0.5 * i / 999), 0.0) for i in range(1000)]
    assert values[-1] == TARGET
    collector, group = run_with_references(graph_processes, form, values, rate_hz=100.0)
    if form == "graph":
        applied = check_graph_consumers(group, TARGET)
        assert all(v in values for v, _, _ in applied)
        assert [seq for _, _, seq in applied] == list(range(1, len(applied) + 1))
    else:
        lines = [m for line in group.lines["control_loop"] if (m := REALTIME_APPLIED.search(line))]
        assert lines and tuple(float(v) for v in lines[-1].group(1).split(",")) == TARGET
