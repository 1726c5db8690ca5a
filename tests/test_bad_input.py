"""Bad input: invalid parameters stop a node at start with one line; bad messages are
rejected; a non-finite torque never reaches the plant."""
import math
import subprocess
import time

import pytest
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from underact_testing.collector import Collector
from underact_testing.waiting import wait_for
from underact_bringup.processes import NodeSpec, ProcessGroup, graph_environment
from underact_core.model import SIMULATION_ARM, integrate
from underact_ros.messages import joint_state
from underact_ros.qos import reliable_qos

pytestmark = pytest.mark.graph


def start_alone(package, executable, params, timeout=20):
    spec = NodeSpec(package, executable, params=params)
    return subprocess.run(spec.command(), capture_output=True, text=True, timeout=timeout, env=graph_environment())


@pytest.mark.parametrize("package,executable,params,named", [
    ("underact_sim", "plant_simulator", {"control_rate": 1000.0, "physics_rate": 1500.0}, "physics_rate"),
    ("underact_sim", "plant_simulator", {"arm.m1": -0.12}, "m1"),
    ("underact_sim", "plant_simulator", {"arm.I2": 0.0}, "I2"),
    ("underact_sim", "plant_simulator", {"clock_mode": "warp"}, "clock_mode"),
    ("underact_sim", "plant_simulator", {"initial_state": [1.0, 2.0]}, "initial_state"),
    ("underact_sim", "plant_simulator", {"arm.m2": "heavy"}, "m2"),
    ("underact_control", "collocated_controller", {"arm.I1": -1.0}, "I1"),
    ("underact_control", "noncollocated_controller", {"kp": -5.0}, "kp"),
    ("underact_control", "supervisor", {"min_dwell": -1.0}, "min_dwell"),
    ("underact_control", "supervisor", {"switching_rule": "calm"}, "switching_rule"),
    ("underact_control", "supervisor", {"terminal_exit_ratio": 0.5}, "terminal_exit_ratio"),
    ("underact_control", "collocated_controller", {"compensation_velocity_scale": -0.02}, "compensation_velocity_scale"),
    ("underact_control", "collocated_controller", {"rest_speed": [0.1, -0.2]}, "rest_speed"),
    ("underact_control", "noncollocated_controller", {"rest_speed": [0.1]}, "rest_speed"),
    ("underact_sim", "plant_simulator", {"motor_in_loop": "yes"}, "motor_in_loop"),
    ("underact_sim", "plant_simulator", {"motor_in_loop": True, "motor.Ra": 0.0}, "Ra"),
    ("underact_realtime", "control_loop", {"cpu_affinity": 4096}, "cpu_affinity"),
    ("underact_realtime", "control_loop", {"cpu_affinity": -3}, "cpu_affinity"),
])
def test_invalid_parameter_stops_node_with_one_line(package, executable, params, named):
    result = start_alone(package, executable, params)
    assert result.returncode == 2, result.stderr
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, result.stderr
    assert named in lines[0] and "Traceback" not in result.stderr



def test_non_finite_torque_never_reaches_the_plant():
    collector = Collector({"joint_states": JointState})
    pub = collector.node.create_publisher(Float64, "torque_command", reliable_qos())
    x0 = (0.3, 0.0, -0.2, 0.0)
    group = ProcessGroup(output=None)
    try:
        group.start(NodeSpec("underact_sim", "plant_simulator", params={
            "initial_state": list(x0), "duration": 0.04, "lockstep_subscribers": 1, "start_delay": 0.2}))
        got = lambda n: len(collector.messages["joint_states"]) >= n  # noqa: E731
        assert wait_for(lambda: got(1)), group.lines
        for k, value in enumerate([math.nan, math.inf, 0.4, -math.inf]):
            pub.publish(Float64(data=value))
            assert wait_for(lambda: got(k + 2)), group.lines
        assert wait_for(lambda: not group.running(next(iter(group.procs))))
    finally:
        group.stop()
        collector.close()
    states = collector.states()
    # NaN and inf before any valid command: zero held; after 0.4: 0.4 held against -inf
    applied = [0.0, 0.0, 0.4, 0.4]
    x = x0
    for k, tau in enumerate(applied):
        x = integrate(SIMULATION_ARM, x, tau, 1e-3, 10)
        assert states[k + 1][2] == tau
        assert max(abs(a - b) for a, b in zip(states[k + 1][1], x)) < 1e-12
    log = "\n".join(next(iter(group.lines.values())))
    assert log.count("non-finite torque command") == 3


def test_controller_rejects_states_with_wrong_names_or_lengths():
    collector = Collector({"controller1/torque": Float64})
    pub = collector.node.create_publisher(JointState, "joint_states", reliable_qos())
    group = ProcessGroup(output=None)
    try:
        group.start(NodeSpec("underact_control", "collocated_controller", "controller1"))
        assert wait_for(lambda: pub.get_subscription_count() >= 1 and
                        collector.subs["controller1/torque"].get_publisher_count() >= 1)
        time.sleep(0.3)
        wrong_names = joint_state(1, (0.1, 0.0, 0.2, 0.0), 0.0, names=("hip", "knee"))
        short = joint_state(2, (0.1, 0.0, 0.2, 0.0), 0.0)
        short.velocity = [0.0]
        nan_state = joint_state(3, (math.nan, 0.0, 0.2, 0.0), 0.0)
        for msg in (wrong_names, short, nan_state):
            pub.publish(msg)
        time.sleep(1.0)
        assert collector.messages["controller1/torque"] == []
        pub.publish(joint_state(4, (0.1, 0.0, 0.2, 0.0), 0.0))
        assert wait_for(lambda: len(collector.messages["controller1/torque"]) == 1)
    finally:
        group.stop()
        collector.close()
    log = "\n".join(group.lines["controller1"])
    assert "joint names must be ['shoulder', 'elbow']" in log
    assert "2 entries" in log and "non-finite" in log


def test_supervisor_never_forwards_a_non_finite_controller_output():
    # the test's node stands for both controllers, so it reads the supervisor's reference
    # announcements as they do (the supervisor opens torque_command only then)
    collector = Collector({"torque_command": Float64, "supervisor/active_controller": Float64,
                           "supervisor/reference": JointState})
    out_pubs = {w: collector.node.create_publisher(JointState, f"controller{w}/command", reliable_qos())
                for w in (1, 2)}
    group = ProcessGroup(output=None)
    x = (1.0, 0.0, 0.1, 0.0)          # E1 = 1 > E2 = 0.01: controller 1 is chosen for every sample

    def output(which, stamp, u):      # a command: the state it answers, the output as its effort
        out_pubs[which].publish(joint_state(stamp, x, u))

    try:
        group.start(NodeSpec("underact_control", "supervisor", "supervisor"))
        assert wait_for(lambda: collector.subs["torque_command"].get_publisher_count() >= 1)
        time.sleep(0.3)
        commands = collector.messages["torque_command"]
        # a command without the state it answers is rejected, and decides nothing
        bare = JointState()
        bare.name, bare.effort = ["shoulder"], [0.3]
        out_pubs[1].publish(bare)
        assert wait_for(lambda: "controller1/command rejected" in "\n".join(group.lines.get("supervisor", [])))
        for k, (u1, expected) in enumerate([(math.nan, 0.0), (0.5, 0.5), (math.inf, 0.5), (-0.2, -0.2)]):
            stamp = (k + 1) * 10_000_000
            output(2, stamp, 9.0)       # controller 2's output is never the one chosen: it waits
            output(1, stamp, u1)
            assert wait_for(lambda: len(commands) == k + 1), group.lines
            assert commands[-1].data == expected
        output(1, 15_000_000, 0.7)      # a stamp older than one decided: not decided again, not sent
        output(2, 15_000_000, 0.7)
        time.sleep(0.3)
        assert len(commands) == 4
    finally:
        group.stop()
        collector.close()
    assert [m.data for m in collector.messages["supervisor/active_controller"]] == [1.0] * 4
    assert "\n".join(group.lines["supervisor"]).count("is not finite") == 2
