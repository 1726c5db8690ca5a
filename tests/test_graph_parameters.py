"""Parameters set on the graph's running controller and supervisor nodes take effect from one
sample on, as in the realtime control process (test_realtime_process.py); what a node would
not apply while running (its model, the plant's limit, the rule's name) is refused with the reason.  Lockstep: nothing here depends on timing."""
import pytest
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from underact_testing.collector import Collector
from underact_testing.waiting import wait_for
from underact_bringup.graph import RunConfig
from underact_core.cases import THESIS_CASES
from underact_core.control_laws import COLLOCATED, OuterLoopGains, PartlyStableController
from underact_core.interfaces import stamp_to_ns
from underact_core.model import SIMULATION_ARM
from underact_core.switching import error_energies

pytestmark = pytest.mark.graph

TARGET = (0.0, 0.0, 0.0, 0.0)


def set_on(collector, node, *params):
    client = AsyncParameterClient(collector.node, node)
    assert client.wait_for_services(timeout_sec=20.0), f"{node}'s parameter services"
    future = client.set_parameters(list(params))
    assert wait_for(future.done, 20), f"{node}: set_parameters did not answer"
    return future.result().results


def one_change(used: list, what: str) -> int:
    """The index of the first 'new': all before are 'old', all from it on 'new'."""
    assert "new" in used, f"{what}: the change never took effect"
    k = used.index("new")
    assert used[:k] == ["old"] * k and used[k:] == ["new"] * (len(used) - k), f"{what}: not one clean change"
    return k


def test_gains_and_switching_fields_set_on_running_graph_nodes_take_effect_between_two_samples(graph_processes):
    collector = Collector({"joint_states": JointState, "controller1/command": JointState,
                           "supervisor/energy1": Float64})
    run = RunConfig(scenario="x1", initial_state=THESIS_CASES["x1"], duration=0.0, extra_subscribers=1)
    group = graph_processes(run)
    old = PartlyStableController(COLLOCATED, SIMULATION_ARM, OuterLoopGains(49.0, 14.0))
    new = PartlyStableController(COLLOCATED, SIMULATION_ARM, OuterLoopGains(100.0, 14.0))
    try:
        assert wait_for(lambda: collector.count("joint_states") >= 300, 60), group.lines
        refused = set_on(collector, "controller1", Parameter("arm.m1", value=2.0))[0]
        assert not refused.successful and refused.reason == "arm.m1 cannot change while running"
        refused = set_on(collector, "supervisor", Parameter("switching_rule", value="improved"))[0]
        assert not refused.successful and refused.reason == "switching_rule cannot change while running"
        refused = set_on(collector, "plant_simulator", Parameter("torque_limit", value=3.0))[0]
        assert not refused.successful and refused.reason == "torque_limit cannot change while running"
        assert all(r.successful for r in set_on(collector, "controller1", Parameter("kp", value=100.0)))
        assert all(r.successful for r in set_on(collector, "supervisor", Parameter("velocity_weight1", value=0.25)))
        n = collector.count("joint_states")
        assert wait_for(lambda: collector.count("joint_states") >= n + 500, 60), group.lines
    finally:
        group.stop()
        collector.close()
    states = {}
    for stamp, x, _ in collector.states():       # a re-sent sample comes twice: keep one
        states.setdefault(stamp, x)
    # controller1's outputs, paired with their states by stamp (PD: a pure function of x).  The
    # readers are reliable and deep, so no state is lost in the middle; but the collector's two
    # readers match their writers at different moments and are closed with samples in flight, so
    # a command at either end may come without its state.  Those are left out, and only those.
    first, last = min(states), max(states)
    used = []
    for m in collector.received("controller1/command"):
        stamp = stamp_to_ns(m.header.stamp)
        if stamp not in states:
            assert not first <= stamp <= last, f"the state of a command at {stamp} ns was not received"
            continue
        x = states[stamp]
        u, a, b = m.effort[0], old.torque(x, TARGET, 0.01), new.torque(x, TARGET, 0.01)
        assert u in (a, b) and a != b, f"an output that is neither gain's: {u}"
        used.append("old" if u == a else "new")
    assert one_change(used, "kp") >= 300
    # the supervisor's E1, one per sample in sample order: weight 1 (eq. 3.36), then 0.25.  The
    # last ones may be in flight at the stop, and on a loaded machine the supervisor's writer may
    # have matched this reader a few samples late (it publishes only to matched readers): the
    # energies are aligned with the states at the one offset where every value fits a weight.
    energies = [m.data for m in collector.received("supervisor/energy1")]
    xs = list(states.values())

    def weights(e, x):
        a, b = error_energies(x, TARGET, (1.0, 1.0))[0], error_energies(x, TARGET, (0.25, 1.0))[0]
        return "either" if a == b else "old" if e == a else "new" if e == b else None
    offsets = [d for d in range(0, 20)
               if all(weights(e, x) is not None for e, x in zip(energies, xs[d:]))]
    assert offsets and len(energies) >= len(xs) - 22, f"{len(energies)} energies fit no alignment with {len(xs)} states"
    used = [weights(e, x) for e, x in zip(energies, xs[offsets[0]:])]
    used = [u for u in used if u != "either"]
    assert one_change(used, "velocity_weight1") >= 280
