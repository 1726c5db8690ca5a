"""Introspection answers on the first call (issue 27): `underact topic list -t` right after a
graph's nodes are up lists the graph's topics every time, not just the two topics of its own
node, because a graph verb waits until every discovered node has shown its endpoints (its
/rosout publisher), not only its participant.  The check is on content; the waits are wide."""
import subprocess

import pytest

from underact_testing.waiting import wait_for
from underact_bringup.graph import RunConfig, sim_graph
from underact_bringup.processes import executable_path, graph_environment
from underact_cli.cli_node import SETTLE_LIMIT

pytestmark = pytest.mark.graph

CALLS = 20


def test_topic_list_lists_joint_states_on_each_of_20_calls_right_after_the_graph_starts(graph_processes):
    run = RunConfig(scenario="cli", initial_state=(0.0, 0.0, 0.0, 0.0), duration=0.0, clock_mode="realtime")
    group = graph_processes(sim_graph(run))
    # "started": every node process has logged its first line (each logs once it is built)
    assert wait_for(lambda: all(group.lines.get(label) for label in group.lines), 120), group.lines
    assert len(group.lines) == 5
    missing = []
    for i in range(CALLS):
        out = subprocess.run([executable_path("underact_cli", "underact"), "topic", "list", "-t"], capture_output=True,
                             text=True, timeout=60 + SETTLE_LIMIT, env=graph_environment())
        assert out.returncode == 0, out.stderr
        if "/joint_states [sensor_msgs/msg/JointState]" not in out.stdout.splitlines():
            missing.append((i, out.stdout, out.stderr))
    assert not missing, f"{len(missing)} of {CALLS} calls left /joint_states out: {missing[:2]}"


def test_a_node_discovered_without_its_rosout_publisher_is_one_whose_endpoints_are_not_known():
    from underact_cli import cli_node

    class Node:            # a graph with one node discovered, its endpoints not
        def get_name(self):
            return "_me"

        def get_namespace(self):
            return "/"

        def get_node_names_and_namespaces(self):
            return [("_me", "/"), ("plant_simulator", "/")]

        def get_publisher_names_and_types_by_node(self, name, namespace):
            return []

        def get_topic_names_and_types(self):
            return []

        def count_publishers(self, name):
            return 0

        def count_subscribers(self, name):
            return 0
    assert cli_node.nodes_without_endpoints(Node()) == ["/plant_simulator"]
