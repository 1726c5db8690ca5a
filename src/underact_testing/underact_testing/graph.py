"""A graph of underact_bringup.graph NodeSpecs as processes, for tests: run_specs, and the
graph_processes fixture (a RunConfig's graph in a ProcessGroup, stopped when the test ends).
Processes inherit the test run's ROS_DOMAIN_ID (domain.isolate_this_run, conftest.py)."""
from __future__ import annotations

import pytest

from underact_bringup.processes import ProcessGroup

from .collector import Collector
from .waiting import wait_for


def run_specs(specs, topics=None, timeout=120.0, collected=None):
    """Run the graph until the required node exits; returns (returncodes, collector, group).
    Then wait until the collector has been quiet for 1 s, or, with `collected`, until
    collected(collector) is true (at most 60 s either way)."""
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64
    collector = Collector(topics or {"joint_states": JointState, "torque_command": Float64})
    group = ProcessGroup(output=None)
    try:
        for spec in specs:
            group.start(spec)
        ended = group.wait_required(timeout)
        assert ended is not None, "graph run did not finish in time:\n" + "\n".join(
            f"[{k}] " + "\n".join(v[-20:]) for k, v in group.lines.items())
        # The plant ends once its samples are acknowledged by the readers' DDS layer; on a
        # loaded machine the collector's callbacks can still be working through them.
        if collected is None:
            collector.wait_quiet(1.0, 60.0)
        else:
            wait_for(lambda: collected(collector), 60)
    finally:
        group.stop()
        collector.close()
    return group.returncodes(), collector, group


@pytest.fixture
def graph_processes():
    """start(run) starts the NodeSpecs of underact_bringup.graph.sim_graph(run) (or a list of
    NodeSpecs) in one ProcessGroup and returns it; every process is stopped when the test ends."""
    from underact_bringup.graph import RunConfig, sim_graph
    groups = []

    def start(run_or_specs):
        specs = sim_graph(run_or_specs) if isinstance(run_or_specs, RunConfig) else list(run_or_specs)
        group = ProcessGroup(output=None)
        groups.append(group)
        for spec in specs:
            group.start(spec)
        return group
    yield start
    for group in groups:
        group.stop()
