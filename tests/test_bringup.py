"""The bringup starts the graph as separate processes and stops all of them."""
import os
import re
import signal
import subprocess
import time

import pytest

from underact_bringup.processes import executable_path, graph_environment
from underact_testing.domain import process_alive

pytestmark = [pytest.mark.graph, pytest.mark.pty]


@pytest.mark.parametrize("sig,times", [(signal.SIGINT, 1), (signal.SIGTERM, 1), (signal.SIGINT, 3)])
def test_signal_to_bringup_stops_every_node(sig, times):
    """Ctrl-C pressed three times (0.05 s apart, during the stop) stops the graph as one does."""
    proc = subprocess.Popen([executable_path("underact_bringup", "bringup"), "--duration", "0"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=graph_environment())
    lines, pids = [], {}
    matched = seen_controller = False
    deadline = time.monotonic() + 30
    try:
        while time.monotonic() < deadline:
            line = proc.stdout.readline()
            lines.append(line)
            m = re.match(r"\[bringup\] started (\S+) \(pid (\d+)\)", line)
            if m:
                pids[m.group(1)] = int(m.group(2))
            seen_controller = seen_controller or line.startswith("[controller1] ")
            if "graph matched" in line:
                matched = True
            if matched and seen_controller:
                break
        # the recorder of the run's figures (joint_states, torque_command, the active controller)
        assert set(pids) == {"recorder", "plant_simulator", "controller1", "controller2", "supervisor",
                             "reference"}, lines
        time.sleep(1.0)  # the run is going
        for _ in range(times):
            proc.send_signal(sig)
            time.sleep(0.05)
        out, _ = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
            for pid in pids.values():       # its nodes outlive a SIGKILL to bringup
                if process_alive(pid):
                    os.kill(pid, signal.SIGKILL)
    lines += out.splitlines()
    assert "Traceback" not in out, out[-2000:]
    assert proc.returncode == 130
    assert not [label for label, pid in pids.items() if process_alive(pid)]
    # a run stopped by hand ends with the figures of what it ran
    assert "figures of the run (from joint_states, torque_command and the active controller" in out, out[-2000:]
    # logs arrive prefixed with the node's name
    assert any(line.startswith("[controller1] ") for line in lines)
    assert any(line.startswith("[plant_simulator] ") for line in lines)


def test_bringup_sets_loopback_discovery_unless_chosen():
    env = dict(os.environ)
    env.pop("ROS_AUTOMATIC_DISCOVERY_RANGE", None)
    assert graph_environment(env)["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SUBNET"
    assert graph_environment(env)["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET"


def test_print_commands_gives_ros2_run_lines():
    result = subprocess.run([executable_path("underact_bringup", "bringup"), "--print-commands", "--case", "x1"],
                            capture_output=True, text=True, timeout=30, env=graph_environment())
    assert result.returncode == 0
    lines = result.stdout.splitlines()
    assert lines[0].startswith("ros2 run underact_sim plant_simulator --ros-args -r __node:=plant_simulator")
    assert "initial_state:=[2.0, 0.0, 0.0, 0.0]" in lines[0]
    assert [line.split()[2:4] for line in lines] == [["underact_sim", "plant_simulator"],
                                                     ["underact_control", "collocated_controller"],
                                                     ["underact_control", "noncollocated_controller"],
                                                     ["underact_control", "supervisor"],
                                                     ["underact_control", "reference"]]


def test_frame_set_compact_reaches_the_board_driver():
    result = subprocess.run([executable_path("underact_bringup", "bringup"), "--board", "/tmp/no-board", "--form",
                             "graph", "--baud", "115200", "--control-rate", "2048", "--frame-set", "compact",
                             "--print-commands"], capture_output=True, text=True, timeout=30, env=graph_environment())
    assert result.returncode == 0, result.stderr
    driver = [line for line in result.stdout.splitlines() if " board_driver " in line]
    assert len(driver) == 1 and "'frame_set:=\"compact\"'" in driver[0] and "baud:=115200" in driver[0]
    assert "stream_rate:=2048.0" in driver[0]


def emulated_board_commands(*args) -> list:
    """The command lines `bringup --board /tmp/no-board --emulate --print-commands ARGS` prints."""
    result = subprocess.run([executable_path("underact_bringup", "bringup"), "--board", "/tmp/no-board",
                             "--emulate", "--print-commands", *args], capture_output=True, text=True, timeout=30,
                            env=graph_environment())
    assert result.returncode == 0, result.stderr
    return result.stdout.splitlines()


def test_the_emulated_board_runs_above_the_loop_in_real_time_only():
    def emulator_line(*args):
        (line,) = [l for l in emulated_board_commands(*args) if "board_emulator" in l]
        return line
    assert "--clock realtime --sched-priority 90" in emulator_line("--clock-mode", "realtime")
    assert "--sched-priority" not in emulator_line()          # lockstep: board time, nothing to hold
    assert "--link /tmp/no-board " in emulator_line() and "--socket" not in emulator_line()
    assert "--socket /tmp/no-board " in emulator_line("--emulator-link", "socket")


def test_the_realtime_form_in_real_time_pins_the_loop_and_keeps_the_emulator_off_its_cpu():
    import os
    import yaml

    def commands(*args):
        lines = emulated_board_commands(*args)
        (emulator,) = [l for l in lines if "board_emulator" in l]
        (loop,) = [l for l in lines if "control_loop" in l]
        with open(loop.split("--params-file ", 1)[1].split()[0]) as f:
            cpu = yaml.safe_load(f)["control_loop"]["ros__parameters"]["cpu_affinity"]
        return emulator, cpu
    last = sorted(os.sched_getaffinity(0))[-1] if len(os.sched_getaffinity(0)) >= 2 else -1
    emulator, cpu = commands("--clock-mode", "realtime")
    assert cpu == last and (f"--avoid-cpu {last}" in emulator if last >= 0 else "--avoid-cpu" not in emulator)
    emulator, cpu = commands("--clock-mode", "realtime", "--cpu-affinity", "0")
    assert cpu == 0 and emulator.endswith("--avoid-cpu 0")
    emulator, cpu = commands("--clock-mode", "realtime", "--cpu-affinity", "-1")
    assert cpu == -1 and "--avoid-cpu" not in emulator
    emulator, cpu = commands()                        # lockstep on board time: no deadline, no pinning
    assert cpu == -1 and "--avoid-cpu" not in emulator
    result = subprocess.run([executable_path("underact_bringup", "bringup"), "--cpu-affinity", "-2", "--print-commands"],
                            capture_output=True, text=True, timeout=30, env=graph_environment())
    assert result.returncode == 2
    assert result.stderr.strip() == "bringup: cpu affinity must be a CPU number >= 0, or -1 (do not pin), got -2"
    result = subprocess.run([executable_path("underact_bringup", "bringup"), "--cpu-affinity", "4096", "--print-commands"],
                            capture_output=True, text=True, timeout=30, env=graph_environment())
    assert result.returncode == 2
    assert result.stderr.strip().startswith("bringup: parameter cpu_affinity: CPU 4096 is not one this process may run on")


def test_bad_arguments_are_one_line_errors():
    result = subprocess.run([executable_path("underact_bringup", "bringup"), "--physics-rate", "150",
                             "--control-rate", "100", "--print-commands"],
                            capture_output=True, text=True, timeout=30, env=graph_environment())
    assert result.returncode == 2
    assert result.stderr.strip() == "bringup: physics_rate 150 Hz is not an integer multiple of control_rate 100 Hz"
    result = subprocess.run([executable_path("underact_bringup", "bringup"), "--plant-arm", "nope.yaml"],
                            capture_output=True, text=True, timeout=30, env=graph_environment())
    assert result.returncode == 2
    assert result.stderr.strip().startswith("bringup: parameter file 'nope.yaml' not found")
    assert len(result.stderr.strip().splitlines()) == 1
    result = subprocess.run([executable_path("underact_bringup", "bringup"), "--wait-for-readers", "-1"],
                            capture_output=True, text=True, timeout=30, env=graph_environment())
    assert result.returncode == 2
    assert result.stderr.strip() == "bringup: --wait-for-readers must be 0 or more, got -1"
    for option, value in (("--terminal-radius", "-0.01"), ("--hysteresis-ratio", "-1"), ("--hysteresis-band", "nan"),
                          ("--min-dwell", "inf")):
        result = subprocess.run([executable_path("underact_bringup", "bringup"), option, value, "--print-commands"],
                                capture_output=True, text=True, timeout=30, env=graph_environment())
        assert result.returncode == 2
        assert result.stderr.strip() == f"bringup: {option} must be a finite number >= 0, got {float(value)!r}"


@pytest.mark.parametrize("form, link", [("", "pty"), ("graph", "pty"), ("", "socket")])
def test_bringup_drives_the_emulated_board_and_stops_clean(tmp_path, form, link):
    """The hardware path from the same command: emulator, then the realtime control process
    (the default with --board) or, with --form graph, driver, controllers, supervisor; the
    run ends after --duration (board time: --emulate runs the emulator and the driver in
    lockstep by default) with every process stopped and the board at duty 0.  With
    --emulator-link socket the emulator listens on a Unix socket at the board path, and the
    driver opens that as its port."""
    from sensor_msgs.msg import JointState
    from underact_testing.collector import Collector
    collector = Collector({"joint_states": JointState})
    board = tmp_path / "board"
    try:
        result = subprocess.run([executable_path("underact_bringup", "bringup"), "--board", str(board), "--emulate",
                                 "--prototype-case", "xd4", "--duration", "7", "--wait-for-readers", "1",
                                 "--record", str(tmp_path / "run.mcap"), "--record-topics", "joint_states"]
                                + (["--form", form] if form else []) + ["--emulator-link", link],
                                capture_output=True, text=True, timeout=600, env=graph_environment())
    finally:
        collector.close()
    out = result.stdout + result.stderr
    assert result.returncode == 0, out[-3000:]
    assert "Traceback" not in out and "FATAL" not in out
    started = set(re.findall(r"\[bringup\] started (\S+) \(pid", out))
    if form == "graph":
        assert started == {"board_emulator", "board_driver", "controller1", "controller2", "supervisor", "reference",
                           "recorder"}
        assert re.search(r"\[board_driver\] .*run of 7 s complete", out), out[-2000:]
    else:
        assert started == {"board_emulator", "control_loop", "reference"}       # it records in-process
        assert re.search(r"\[control_loop\] .*stopped after 7000 samples: motor off \(duty 0 sent and the bridge "
                         r"disabled\)", out), out[-2000:]
    assert re.search(r"\[board_emulator\] .*stopped: bridge disabled, duty 0", out), out[-2000:]
    listening = re.search(r"\[board_emulator\] .*serial device (.*)", out).group(1)
    assert ("a Unix socket at" in listening) == (link == "socket"), listening
    # the driver streamed every sample at 1 kHz of board time, and the run's recording has
    # each of them, from the first one on, without a gap
    from underact_bag.reader import iter_decoded
    recorded = [m for _, _, _, m in iter_decoded(str(tmp_path / "run.mcap"), ["/joint_states"])]
    stamps = [m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec for m in recorded]
    assert stamps[0] == 0 and len(stamps) >= 7000, (stamps[:1], len(stamps))
    assert all(b - a == 1_000_000 for a, b in zip(stamps, stamps[1:])), "a gap in the board's stamps"
    # and outside readers saw them live: the run waited for this one (--wait-for-readers 1), so
    # it took them from the first one on.  At the end either reader may miss the last few (the
    # writer waits 2 s for its readers, then exits; the recorder is stopped after the nodes):
    # on a fresh clone with a CPU hog the collector had one more than the recording
    states = collector.states()
    assert states and states[0][0] == 0 and len(states) > 1000, len(states)
    both = min(len(states), len(stamps))
    assert [s[0] for s in states[:both]] == stamps[:both]
    q1, q2 = recorded[-1].position
    # from rest at 0 towards x_d4 = [1, 0, 1, 0] with the prototype gains, in 7 s of board time
    # (through the board it settles inside 0.05 rad at 5.3 s, README)
    assert abs(q1 - 1.0) < 0.05 and abs(q2 - 1.0) < 0.05, (q1, q2)


def test_emulate_without_a_board_path_is_a_one_line_error():
    result = subprocess.run([executable_path("underact_bringup", "bringup"), "--emulate"],
                            capture_output=True, text=True, timeout=30, env=graph_environment())
    assert result.returncode == 2
    assert result.stderr.strip() == "bringup: --emulate needs --board PATH (where the emulator's pty link goes)"
    result = subprocess.run([executable_path("underact_bringup", "bringup"), "--board", "/tmp/no-board",
                             "--emulator-link", "socket"], capture_output=True, text=True, timeout=30,
                            env=graph_environment())
    assert result.returncode == 2
    assert result.stderr.strip() == ("bringup: --emulator-link socket needs --emulate (it says where the "
                                     "emulator listens)")


@pytest.mark.parametrize("form", ["graph", "realtime"])
def test_a_terminal_radius_given_to_the_improved_rule_reaches_the_supervisor(form):
    """bringup --switching-rule improved --terminal-radius R: the running supervisor (a node, or
    the control process's) holds the improved preset with R in place of its 0.004 rad."""
    result = subprocess.run([executable_path("underact_bringup", "bringup"), "--form", form, "--duration", "0.1",
                             "--switching-rule", "improved", "--terminal-radius", "0.0065"],
                            capture_output=True, text=True, timeout=120, env=graph_environment())
    out = result.stdout + result.stderr
    assert result.returncode == 0, out[-2000:]
    from underact_control.supervisor_node import describe_switching
    from underact_core.switching import IMPROVED_SWITCHING
    from dataclasses import replace
    expected = describe_switching(replace(IMPROVED_SWITCHING, terminal_radius=0.0065))
    assert "terminal radius 0.0065 rad (shoulder 0.1), velocity weights 0.0204082 0.00444444" in expected
    assert expected in out, out[-2000:]
