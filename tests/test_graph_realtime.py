"""Realtime mode and run-time reference changes, through the multi-process graph."""
import statistics

import pytest
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from underact_testing.collector import Collector
from underact_testing.waiting import wait_for
from underact_bringup.graph import RunConfig

pytestmark = pytest.mark.graph


def test_realtime_mode_samples_on_the_wall_clock_and_closes_the_loop(graph_processes):
    collector = Collector({"joint_states": JointState, "torque_command": Float64})
    run = RunConfig(initial_state=(2.0, 0.0, 2.0, 0.0), duration=3.0, clock_mode="realtime", extra_subscribers=1)
    group = graph_processes(run)
    try:
        assert group.wait_required(60) == "plant_simulator", group.lines
        wait_for(lambda: len(collector.messages["joint_states"]) >= 301, 10.0)   # the last ones in flight
    finally:
        group.stop()
        collector.close()
    states = collector.states()
    assert len(states) == 301
    periods = [(b[0] - a[0]) * 1e-9 for a, b in zip(states, states[1:])]
    assert abs(statistics.median(periods) - 0.01) < 0.001     # stamped on the wall clock, 100 Hz
    # (the last stamp is late by however long the plant's thread waited for the CPU then)
    assert 3.0 - 0.02 < (states[-1][0] - states[0][0]) * 1e-9 < 3.0 + 0.5
    # the control path answered (a starved supervisor drops a stamp a newer answer overtook)
    assert len(collector.messages["torque_command"]) >= 250
    assert any(abs(s[2]) > 0.1 for s in states)                # effort: torque really applied
    q1 = [s[1][0] for s in states]
    assert q1[0] == 2.0 and min(q1) < 1.0                      # the loop drives q1 towards 0


def test_reference_set_at_run_time_reaches_every_control_node(graph_processes):
    collector = Collector({"joint_states": JointState, "supervisor/energy1": Float64,
                           "supervisor/energy2": Float64, "controller1/torque": Float64})
    run = RunConfig(initial_state=(0.0, 0.0, 0.0, 0.0), duration=120.0, clock_mode="realtime", extra_subscribers=1)
    group = graph_processes(run)
    told = "desired state now [0.5, 0.0, 0.3, 0.0]"
    control_nodes = ("controller1", "controller2", "supervisor")

    def followed():
        e1 = [m.data for m in collector.messages["supervisor/energy1"]]
        e2 = [m.data for m in collector.messages["supervisor/energy2"]]
        return (e1 and e2 and max(e1) >= 0.25 - 1e-9 and max(e2) >= 0.09 - 1e-9
                and max(s[1][0] for s in collector.states()) > 0.2
                and all(any(told in line for line in group.lines.get(node, [])) for node in control_nodes))
    try:
        assert wait_for(lambda: len(collector.messages["joint_states"]) > 20), group.lines
        # at rest on target: no error energy, no torque
        assert collector.messages["supervisor/energy1"][-1].data == 0.0
        assert collector.messages["controller1/torque"][-1].data == 0.0
        client = collector.node.create_client(SetParameters, "/reference/set_parameters")
        assert client.wait_for_service(timeout_sec=10)
        value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE_ARRAY, double_array_value=[0.5, 0.0, 0.3, 0.0])
        future = client.call_async(SetParameters.Request(parameters=[Parameter(name="desired_state", value=value)]))
        assert wait_for(future.done, 10) and future.result().results[0].successful
        bad = ParameterValue(type=ParameterType.PARAMETER_DOUBLE_ARRAY, double_array_value=[1.0])
        future = client.call_async(SetParameters.Request(parameters=[Parameter(name="desired_state", value=bad)]))
        assert wait_for(future.done, 10)
        assert not future.result().results[0].successful
        assert "4 finite numbers" in future.result().results[0].reason
        # the run lasts until what is checked below has happened (120 s at most)
        assert wait_for(followed, 60), group.lines
        assert all(group.running(node) for node in ("plant_simulator", *control_nodes))
    finally:
        group.stop()
        collector.close()
    e1 = [m.data for m in collector.messages["supervisor/energy1"]]
    e2 = [m.data for m in collector.messages["supervisor/energy2"]]
    assert max(e1) >= 0.25 - 1e-9 and max(e2) >= 0.09 - 1e-9   # the supervisor follows the new target
    q1 = [s[1][0] for s in collector.states()]
    assert max(q1) > 0.2                                        # and the arm moves towards it
    for node in control_nodes:
        assert any(told in line for line in group.lines[node]), node
