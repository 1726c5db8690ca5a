"""The realtime control process (underact_realtime control_loop) seen from outside: in
lockstep it equals the in-process loop, its topics reach other processes, parameter
changes land between two samples, and a signal stops it with the motor off.

No assertion here depends on timing: lockstep runs have no wall clock, and the realtime
runs only check what happens, not how fast."""
import json
import math
import os
import signal

import pytest
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from underact_testing.collector import Collector
from underact_testing.graph import run_specs
from underact_testing.waiting import wait_for
from underact_bringup.graph import RunConfig, realtime_graph
from underact_core.cases import PROTOTYPE_CASES, THESIS_CASES
from underact_bringup.processes import ProcessGroup
from underact_core.closed_loop import Rates, simulate
from underact_core.control_laws import COLLOCATED, OuterLoopGains, PartlyStableController
from underact_core.model import SIMULATION_ARM

pytestmark = [pytest.mark.graph, pytest.mark.pty]

ALL_TOPICS = {"joint_states": JointState, "torque_command": Float64, "controller1/torque": Float64,
              "controller2/torque": Float64, "supervisor/active_controller": Float64,
              "supervisor/energy1": Float64, "supervisor/energy2": Float64}


def data(collector, topic):
    return [m.data for m in collector.messages[topic]]


def run_until_collected(specs, topics, expected: dict, timeout=240.0):
    """Run until the required process exits, then until the collector has taken `expected`
    messages per topic (the process runs faster than a Python reader; what it published is
    acknowledged, but a reader may still be taking it when the process ends)."""
    return run_specs(specs, topics, timeout, collected=lambda collector: all(
        len(collector.messages[t]) >= n for t, n in expected.items()))


@pytest.mark.parametrize("case", ["x1", "x2", "x3"])
def test_lockstep_realtime_process_equals_the_in_process_loop(case, tmp_path):
    bag = tmp_path / f"{case}.mcap"
    run = RunConfig(scenario=case, initial_state=THESIS_CASES[case], duration=30.0, extra_subscribers=1,
                    form="realtime", record=str(bag))
    expected_counts = {t: 3000 for t in ALL_TOPICS}
    expected_counts["joint_states"] = 3001
    codes, collector, group = run_until_collected(realtime_graph(run, str(tmp_path)), ALL_TOPICS, expected_counts)
    assert codes["control_loop"] == 0, group.lines["control_loop"][-5:]
    expected = simulate(SIMULATION_ARM, THESIS_CASES[case], (0, 0, 0, 0), 30.0, Rates(100.0, 1000.0))
    states = collector.states()
    assert len(states) == len(expected.x) == 3001
    assert [s[0] for s in states] == [round(t * 1e9) for t in expected.t]
    worst = max(abs(a - b) for (_, x, _), xe in zip(states, expected.x) for a, b in zip(x, xe))
    assert worst <= 1e-9, f"the control process departs from simulate() by {worst:g}"
    assert max(abs(s[2] - u) for s, u in zip(states[1:], expected.applied)) <= 1e-9
    # every topic, once per answered sample, with the in-process loop's values
    assert max(abs(a - b) for a, b in zip(data(collector, "torque_command"), expected.command)) <= 1e-9
    assert data(collector, "supervisor/active_controller") == [float(a) for a in expected.active]
    for i in (1, 2):
        got = data(collector, f"supervisor/energy{i}")
        assert len(got) == 3000
        assert max(abs(a - e[i - 1]) for a, e in zip(got, expected.energies)) <= 1e-9
    for i in (1, 2):
        assert len(data(collector, f"controller{i}/torque")) == 3000
    chosen = [u1 if a == 1 else u2 for u1, u2, a in zip(data(collector, "controller1/torque"),
                                                        data(collector, "controller2/torque"), expected.active)]
    assert chosen == data(collector, "torque_command")
    # and its recording process wrote every one of them, as they were published
    from underact_bag.reader import bag_info, iter_decoded
    info = bag_info(str(bag))
    assert info.complete
    assert {t: v["count"] for t, v in info.topics.items()} == {"/" + t: n for t, n in expected_counts.items()}
    for topic in ("torque_command", "supervisor/energy2"):
        assert [m.data for _, _, _, m in iter_decoded(str(bag), ["/" + topic])] == data(collector, topic)
    recorded_states = [m for _, _, _, m in iter_decoded(str(bag), ["/joint_states"])]
    assert [(m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec, tuple(m.position)) for m in recorded_states] \
        == [(s[0], (s[1][0], s[1][2])) for s in states]


def test_a_gain_change_takes_effect_at_one_cycle_boundary(tmp_path):
    """kp of controller1 set through its parameter service while the loop runs: every
    output before some sample used the old gain, every output from it on the new one."""
    run = RunConfig(scenario="x1", initial_state=THESIS_CASES["x1"], duration=0.0, extra_subscribers=1,
                    form="realtime")
    old = PartlyStableController(COLLOCATED, SIMULATION_ARM, OuterLoopGains(49.0, 14.0))
    new = PartlyStableController(COLLOCATED, SIMULATION_ARM, OuterLoopGains(100.0, 14.0))
    topics = {"joint_states": JointState, "controller1/torque": Float64}
    collector = Collector(topics)
    group = ProcessGroup(output=None)
    try:
        for spec in realtime_graph(run, str(tmp_path)):
            group.start(spec)
        assert wait_for(lambda: len(collector.messages["joint_states"]) >= 500, 60), group.lines
        from rclpy.parameter_client import AsyncParameterClient
        client = AsyncParameterClient(collector.node, "controller1")
        assert client.wait_for_services(timeout_sec=20.0)
        future = client.set_parameters([Parameter("arm.m1", value=2.0)])
        assert wait_for(future.done, 20), "set_parameters did not answer"
        assert future.result().results[0].reason == "arm.m1 cannot change while running"
        future = client.set_parameters([Parameter("kp", value=100.0)])
        assert wait_for(future.done, 20), "set_parameters did not answer"
        assert future.result().results[0].successful
        # The loop runs ahead of this reader's callbacks by what it may send before waiting for
        # acknowledgements (500) plus what the reader's DDS history holds, which a loaded
        # machine fills: in one parallel run 3000 outputs after the change were all older.
        # So wait until an output of the new gain is taken, then for 500 more.
        def latest_uses_the_new_gain():
            k = min(len(collector.messages["joint_states"]), len(collector.messages["controller1/torque"])) - 1
            if k < 0:
                return False
            m = collector.messages["joint_states"][k]
            x = (m.position[0], m.velocity[0], m.position[1], m.velocity[1])
            u = collector.messages["controller1/torque"][k].data
            return u == new.torque(x, (0, 0, 0, 0), 0.01) != old.torque(x, (0, 0, 0, 0), 0.01)
        assert wait_for(latest_uses_the_new_gain, 120), "no output of the new gain within 120 s"
        n = len(collector.messages["controller1/torque"])
        assert wait_for(lambda: len(collector.messages["controller1/torque"]) >= n + 500, 60)
    finally:
        group.stop()
        collector.close()
    states = collector.states()
    outputs = data(collector, "controller1/torque")
    used = []
    for (_, x, _), u in zip(states, outputs):    # PD: no integral state, a pure function of x
        a, b = old.torque(x, (0, 0, 0, 0), 0.01), new.torque(x, (0, 0, 0, 0), 0.01)
        assert u in (a, b), f"an output that is neither gain's: {u}"
        used.append("old" if u == a else "new")
    switch = used.index("new")
    assert switch >= 500 and used[:switch] == ["old"] * switch and used[switch:] == ["new"] * (len(used) - switch)


def test_sigint_stops_the_realtime_loop_with_the_motor_off(tmp_path):
    run = RunConfig(scenario="x3", initial_state=THESIS_CASES["x3"], duration=0.0, clock_mode="realtime",
                    control_rate=500.0, physics_rate=1000.0, form="realtime")
    collector = Collector({"joint_states": JointState, "torque_command": Float64})
    group = ProcessGroup(output=None)
    try:
        spec = realtime_graph(run, str(tmp_path))[0]
        proc = group.start(spec)
        assert wait_for(lambda: len(collector.messages["torque_command"]) >= 200, 60), group.lines
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=20)
    finally:
        group.stop()
        collector.close()
    assert proc.returncode == 0, group.lines["control_loop"][-10:]
    log = "\n".join(group.lines["control_loop"])
    assert "motor off" in log and "SCHED_" in log
    # it published the whole time it ran, from both nodes' publishers
    assert all(math.isfinite(m.data) for m in collector.messages["torque_command"])


def set_loop_parameter(spec, name, value):
    """Change one of the control_loop node's parameters in the params file the bringup wrote."""
    import yaml
    path = spec.params_files[0]
    with open(path) as f:
        doc = yaml.safe_load(f)
    doc["control_loop"]["ros__parameters"][name] = value
    with open(path, "w") as f:
        yaml.safe_dump(doc, f, sort_keys=False)


def cpus_of(pid) -> list:
    """The CPU mask of every thread of process `pid`, as sorted lists."""
    return [sorted(os.sched_getaffinity(int(t))) for t in os.listdir(f"/proc/{pid}/task")]


def children_of(pid) -> list:
    kids = []
    for stat in os.listdir("/proc"):
        try:
            with open(f"/proc/{stat}/stat") as f:
                if stat.isdigit() and f.read().rsplit(")", 1)[1].split()[1] == str(pid):
                    kids.append(int(stat))
        except (OSError, IndexError):
            pass
    return kids


@pytest.mark.skipif(len(os.sched_getaffinity(0)) < 2, reason="needs two CPUs")
@pytest.mark.parametrize("priority", [80, 0])
def test_in_real_time_the_process_runs_on_its_cpu_and_its_recording_process_off_it(tmp_path, priority):
    """With SCHED_FIFO (CI runs as root); without it (not asked, or refused) the process must
    stay free to move."""
    cpu = sorted(os.sched_getaffinity(0))[-1]
    report = tmp_path / "timing.json"
    run = RunConfig(scenario="x3", initial_state=THESIS_CASES["x3"], duration=0.0, clock_mode="realtime",
                    control_rate=500.0, physics_rate=1000.0, form="realtime", record=str(tmp_path / "run.mcap"),
                    timing_report=str(report))
    assert run.loop_cpu() == cpu                      # the default in real time: the last CPU
    collector = Collector({"joint_states": JointState})
    group = ProcessGroup(output=None)
    try:
        spec = realtime_graph(run, str(tmp_path))[0]
        set_loop_parameter(spec, "sched_priority", priority)
        proc = group.start(spec)
        assert wait_for(lambda: len(collector.messages["joint_states"]) >= 200, 60), group.lines
        mine = cpus_of(proc.pid)
        recorders = children_of(proc.pid)
        theirs = [mask for kid in recorders for mask in cpus_of(kid)]
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=20)
    finally:
        group.stop()
        collector.close()
    policy = json.loads(report.read_text())["policy"]
    if not policy.startswith("SCHED_FIFO"):         # not permitted here: then it must not pin either
        assert policy.endswith("any CPU (no SCHED_FIFO)") and all(len(mask) > 1 for mask in mine), (policy, mine)
        return
    assert mine and all(mask == [cpu] for mask in mine), mine
    assert len(recorders) == 1 and theirs and all(cpu not in mask for mask in theirs), theirs
    assert f"CPU {cpu} " in policy


def test_sigint_on_the_board_form_disables_the_bridge_last(tmp_path):
    """The control process against board_emulator (on board time, so a starved emulator
    cannot fall behind the host): after SIGINT the last frames the board applied are duty 0
    with the bridge off, and the process says so."""
    from underact_board_driver.emulator.trace import read_trace
    from underact_board_driver.protocol import CMD_DRIVE
    run = RunConfig(scenario="board", desired_state=(1.0, 0.0, 0.0, 0.0), duration=0.0, control_rate=1000.0,
                    physics_rate=1000.0, board_port=str(tmp_path / "board"), emulate_board=True, clock_mode="lockstep",
                    controller_arm="arm_prototype.yaml", controller_gains="gains_prototype.yaml", form="realtime")
    specs = realtime_graph(run, str(tmp_path))
    trace = str(tmp_path / "emulator.csv")
    specs[0].args += ["--trace", trace]
    from diagnostic_msgs.msg import DiagnosticArray
    from std_msgs.msg import String
    from underact_ros.qos import reliable_qos
    collector = Collector({"diagnostics": DiagnosticArray})
    statuses = []
    collector.node.create_subscription(String, "board/status", lambda m: statuses.append(m.data),
                                       reliable_qos(10, latched=True))    # latched, as the driver's
    group = ProcessGroup(output=None)

    def drives():
        try:
            return [a for a in read_trace(trace).applied if a.command == CMD_DRIVE]
        except OSError:
            return []
    try:
        for spec in specs:
            group.start(spec)
        proc = group.procs["control_loop"]
        assert wait_for(lambda: len([a for a in drives() if a.flags & 1 and a.duty]) >= 300, 60), group.lines
        assert wait_for(lambda: "running" in statuses and any(
            s.message == "running" for m in collector.messages["diagnostics"] for s in m.status), 30), statuses
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=20)
        # the emulator applies what reached it; wait until it has taken the last frames
        wait_for(lambda: drives() and drives()[-1].duty == 0 and not drives()[-1].flags & 1, 20)
    finally:
        group.stop()
        collector.close()
    # the driver's status and diagnostics topics are there too, from the board_driver node
    assert any(s.hardware_id == run.board_port and any(v.key == "drive_frames_sent" for v in s.values)
               for m in collector.messages["diagnostics"] for s in m.status)
    assert proc.returncode == 0, group.lines["control_loop"][-10:]
    last = drives()
    assert last[-1].duty == 0 and not last[-1].flags & 1, last[-3:]
    assert any("stopped: bridge disabled" in line for line in group.lines["board_emulator"]), group.lines["board_emulator"][-3:]
    assert "duty 0 sent and the bridge disabled" in "\n".join(group.lines["control_loop"])


def test_on_board_time_the_realtime_form_drives_the_board_exactly_as_the_graph_does(tmp_path):
    """board_emulator --clock lockstep: the board advances one period per DRIVE frame, so the
    true arm (the emulator's trace) depends only on the commands.  The control process
    (hardware:=board) and the graph (board_driver + controller nodes + supervisor) give the
    same arm, sample for sample, over 2 s of board time at 1 kHz."""
    from underact_board_driver.emulator.trace import read_trace
    from underact_bringup.graph import sim_graph
    arms = {}
    for form in ("realtime", "graph"):
        run = RunConfig(scenario="board", desired_state=PROTOTYPE_CASES["xd1"], duration=2.0, control_rate=1000.0,
                        physics_rate=1000.0, board_port=str(tmp_path / f"board_{form}"), emulate_board=True,
                        clock_mode="lockstep", controller_arm="arm_prototype.yaml",
                        controller_gains="gains_prototype.yaml", form=form)
        specs = realtime_graph(run, str(tmp_path)) if form == "realtime" else sim_graph(run)
        trace = str(tmp_path / f"trace_{form}.csv")
        assert specs[0].executable == "board_emulator"
        specs[0].args += ["--trace", trace]
        group = ProcessGroup(output=None)
        try:
            for spec in specs:
                group.start(spec)
            ended = group.wait_required(240)
            assert ended is not None, f"{form}: the run did not end"
        finally:
            group.stop(only=[label for label in group.procs if label != "board_emulator"])
            group.stop()
        assert group.returncodes()[ended] == 0, group.lines[ended][-5:]
        arms[form] = [(s.seq, s.x, s.duty) for s in read_trace(trace).samples]
    rt, graph = arms["realtime"], arms["graph"]
    assert len(rt) >= 2001 and len(graph) >= 2001
    assert rt[:2001] == graph[:2001]
    assert abs(rt[2000][1][0]) > 1.0        # the arm moved towards x_d1 (q1 = 2 rad): it was driven
