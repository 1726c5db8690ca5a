"""The trajectory controller (the optimal-control baseline) in both forms of the graph, in
lockstep: the realtime control process with controller=trajectory and the graph's
trajectory_controller node each take the arm from rest to x_d1 = [2, 0, 0, 0], sample for
sample as the same tracker run in this process on the same plan; the process records the
plan beside its bag and its metadata in it; the node refuses bad parameters in one line.

Every verdict is on virtual time (lockstep): the plans are made within their sample, and
nothing depends on how busy the machine is."""
import json
import subprocess

import pytest
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from underact_bringup.graph import RunConfig, realtime_graph, sim_graph
from underact_bringup.processes import NodeSpec, graph_environment
from underact_core.model import SIMULATION_ARM
from underact_testing.graph import run_specs

pytestmark = pytest.mark.graph

XD1 = (2.0, 0.0, 0.0, 0.0)
REST = (0.0, 0.0, 0.0, 0.0)
DURATION = 3.0      # s: the plan takes 0.71 s, the terminal replan 0.08 s more
SAMPLES = 300
TOPICS = {"joint_states": JointState, "torque_command": Float64, "trajectory/desired": JointState}


def in_process(plan, samples=SAMPLES):
    """The same tracker on the same plan, on the simulated hardware, in this process: the
    states of samples 0..samples and the commands."""
    from underact_control.trajectory_node import GuardedTracker
    from underact_core.hardware import SimulatedHardware
    from underact_core.tracking import TrajectoryController
    hw = SimulatedHardware(SIMULATION_ARM, 100.0, 1000.0, REST, 1.41)
    tracker = GuardedTracker(TrajectoryController(SIMULATION_ARM, 100.0, XD1, plan=plan, background=False))
    tracker.prepare(REST)
    states, commands = [], []
    for _ in range(samples):
        s = hw.read()
        states.append(s.x)
        out = tracker.step(s.stamp, s.x)
        commands.append(out.command)
        hw.write(out.command)
    states.append(hw.read().x)
    return states, commands


def assert_reached(x, tol=0.005):
    assert abs(x[0] - XD1[0]) <= tol and abs(x[2] - XD1[2]) <= tol, f"final state {x} is not x_d1"
    assert abs(x[1]) <= 0.01 and abs(x[3]) <= 0.01, f"final state {x} is not at rest"


def worst(a, b) -> float:
    return max(abs(u - v) for xa, xb in zip(a, b) for u, v in zip(xa, xb))


def test_the_realtime_process_tracks_xd1_and_records_its_plan(tmp_path):
    from underact_bag.reader import bag_info, iter_decoded, run_metadata
    from underact_core.planning import Plan
    bag = tmp_path / "xd1.mcap"
    run = RunConfig(scenario="xd1", initial_state=REST, desired_state=XD1, duration=DURATION, form="realtime",
                    controller="trajectory", record=str(bag), extra_subscribers=1)
    expected_counts = {"joint_states": SAMPLES + 1, "torque_command": SAMPLES, "trajectory/desired": SAMPLES}
    codes, collector, group = run_specs(realtime_graph(run, str(tmp_path)), TOPICS, timeout=120, collected=lambda c: all(
        len(c.messages[t]) >= n for t, n in expected_counts.items()))
    log = "\n".join(group.lines["control_loop"])
    assert codes["control_loop"] == 0, log[-3000:]
    assert "[controller1]" not in log and "[supervisor]" not in log
    assert "trajectory controller in place of the controllers and the supervisor at 100 Hz" in log
    states = [x for _, x, _ in collector.states()]
    assert len(states) == SAMPLES + 1
    assert_reached(states[-1])

    # the plan beside the bag, and its metadata in the bag
    plan_file = tmp_path / "xd1.plan.npz"
    plan = Plan.load(str(plan_file))
    assert (plan.x0, plan.x_goal) == (REST, XD1)
    info = bag_info(str(bag))
    assert info.complete
    assert {t: v["count"] for t, v in info.topics.items()} == {"/" + t: n for t, n in expected_counts.items()}
    record = info.metadata["underact.plan"]
    assert record["file"] == str(plan_file) and record["source"] == "planned at start"
    assert {k: record[k] for k in plan.metadata()} == plan.metadata()
    assert run_metadata(info)["plan"]["plan.x_goal"] == list(XD1)

    # deterministic: the samples of the same tracker on that plan, in this process
    expected_states, expected_commands = in_process(plan)
    assert worst(states, expected_states) <= 1e-9
    recorded = [m.data for _, _, _, m in iter_decoded(str(bag), ["/torque_command"])]
    assert max(abs(a - b) for a, b in zip(recorded, expected_commands)) <= 1e-9
    # trajectory/desired: the plan's state of each sample, its feedforward as the effort
    desired = collector.messages["trajectory/desired"]
    first = desired[0]
    assert (first.position[0], first.velocity[0], first.position[1], first.velocity[1]) == REST
    assert abs(first.effort[0] - plan.torque_at(0.0)) < 0.2      # the period's mean of the plan's torque
    assert (desired[-1].position[0], desired[-1].position[1]) == (XD1[0], XD1[2])


def test_the_graphs_trajectory_controller_node_plans_from_its_first_sample_and_reaches_xd1():
    """No plan_file: the node plans from sample 0 in a thread (the lockstep plant waits,
    sending sample 0 again, which is not answered twice) and then tracks, as the same
    tracker in this process on the plan of the same state."""
    from underact_control.trajectory_node import plan_config_for
    from underact_core.planning import plan_point_to_point
    run = RunConfig(scenario="xd1", initial_state=REST, desired_state=XD1, duration=DURATION,
                    controller="trajectory", extra_subscribers=1)
    specs = sim_graph(run)
    assert [s.name for s in specs] == ["plant_simulator", "trajectory_controller", "reference"]
    codes, collector, group = run_specs(specs, TOPICS, timeout=120)
    node_log = "\n".join(group.lines["trajectory_controller"])
    assert codes["plant_simulator"] == 0, "\n".join(group.lines["plant_simulator"][-10:])
    assert "planning from the first sample" in node_log
    # while the node plans, the lockstep plant sends sample 0 again after lockstep_timeout (how
    # often depends on how long the plan takes, and a starved machine may make it re-send a
    # later one): without the re-sends every sample comes once, in order
    received = collector.states()
    states = [s for i, s in enumerate(received) if i == 0 or s[0] != received[i - 1][0]]
    assert [s[0] for s in states] == [round(k * 1e7) for k in range(SAMPLES + 1)]
    assert len(collector.messages["torque_command"]) == SAMPLES + 1                    # one command per sample
    assert_reached(states[-1][1])
    plan = plan_point_to_point(SIMULATION_ARM, REST, XD1, plan_config_for(1.41))
    expected_states, _ = in_process(plan)
    assert worst([x for _, x, _ in states], expected_states) <= 1e-9


def start_alone(package, executable, params, timeout=60):
    spec = NodeSpec(package, executable, params=params)
    return subprocess.run(spec.command(), capture_output=True, text=True, timeout=timeout, env=graph_environment())


@pytest.fixture(scope="module")
def xd1_plan_file(tmp_path_factory):
    from underact_core.planning import plan_point_to_point
    path = str(tmp_path_factory.mktemp("plan") / "xd1.plan.npz")
    plan_point_to_point(SIMULATION_ARM, REST, XD1).save(path)
    return path


@pytest.mark.parametrize("package, executable, params, line", [
    ("underact_control", "trajectory_controller", {"plan_file": "/nonexistent/p.npz"},
     "error: parameter plan_file: plan file /nonexistent/p.npz does not exist"),
    ("underact_control", "trajectory_controller", {"torque_limit": -1.0},
     "error: parameter torque_limit must be a finite number > 0, got -1.0"),
    ("underact_control", "trajectory_controller", {"conditions": "lunar"},
     "error: parameter conditions must be one of ['', 'thesis', 'realistic'], got 'lunar'"),
    ("underact_control", "trajectory_controller", {"plan_file": "XD1", "desired_state": [1.0, 0.0, 0.0, 0.0]},
     "error: parameter plan_file XD1 goes to [2.0, 0.0, 0.0, 0.0], but desired_state is [1.0, 0.0, 0.0, 0.0]: "
     "give desired_state the plan's goal"),
    ("underact_realtime", "control_loop", {"controller": "fuzzy"},
     "error: parameter controller must be one of ['switched', 'trajectory'], got 'fuzzy'"),
    ("underact_realtime", "control_loop", {"controller": "trajectory", "excitation": '{"sine": [0.1], "cosine": [0.0]}'},
     "error: parameter controller trajectory and parameter excitation exclude each other: both replace the "
     "switched controller"),
])
def test_bad_parameters_stop_the_trajectory_controller_with_one_line(package, executable, params, line, xd1_plan_file):
    params = {k: (xd1_plan_file if v == "XD1" else v) for k, v in params.items()}
    result = start_alone(package, executable, params)
    assert result.returncode == 2, result.stderr
    assert result.stderr.strip() == line.replace("XD1", xd1_plan_file)
