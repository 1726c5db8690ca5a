"""`underact` (package underact_cli) against a running graph: each verb's output is compared
with what the graph holds, as a probe node in the test process sees it.

The graph runs in realtime mode at 100 Hz (nothing here is timed against it), for as long as
the module's tests take; the probe's name starts with '_' so it is hidden like ros2cli's
own nodes.  Waits are generous, assertions are on content only."""
import os
import signal
import subprocess
import threading
import time

import pytest
import rclpy
import yaml
from rcl_interfaces.srv import GetParameters, ListParameters
from rclpy.executors import SingleThreadedExecutor
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from underact_testing.waiting import wait_for
from underact_bringup.graph import RunConfig, sim_graph
from underact_bringup.processes import ProcessGroup, executable_path, graph_environment
from underact_ros.qos import reliable_qos

pytestmark = pytest.mark.graph

GRAPH_NODES = ["/controller1", "/controller2", "/plant_simulator", "/reference", "/supervisor"]
GRAPH_TOPICS = {"/joint_states", "/torque_command", "/controller1/torque", "/controller2/torque",
                "/controller1/command", "/controller2/command", "/supervisor/active_controller",
                "/supervisor/energy1", "/supervisor/energy2", "/reference", "/supervisor/reference"}

# --spin-time of the verbs whose answer must hold the whole graph.  Without a daemon the CLI
# learns the graph from discovery, which Fast DDS repeats every 3 s by default: a participant
# whose first announcements were lost (or not yet read on a loaded machine) is announced
# again up to 3 s later, and an endpoint announcement lost on the way comes again with its
# writer's next heartbeat, up to 3 s after that.  8 s covers both.  At 3 s, a quiet run once
# listed every topic but /controller1/torque, and a run beside a CPU hog left out at least
# five of the ten; at 5 s, a hog once left the plant's writer out of `topic info`.
WHOLE_GRAPH_SPIN = "8"


def underact(*args, timeout=60, check=True):
    out = subprocess.run([executable_path("underact_cli", "underact"), *args], capture_output=True, text=True,
                         timeout=timeout, env=graph_environment())
    if check:
        assert out.returncode == 0, out.stdout + out.stderr
    return out


# Queries that only read the graph: the module starts them side by side once the graph is up
# (one discovery wait instead of eight in a row) and each test checks its own answers.  The
# verbs whose answer must hold the whole graph spin WHOLE_GRAPH_SPIN; a query for a topic or
# node that is not there waits its spin time plus the CLI's SETTLE_LIMIT (10 s) before it says so.
GRAPH_QUERIES = {
    "topic list -t": ("topic", "list", "-t", "--spin-time", WHOLE_GRAPH_SPIN),
    "topic list": ("topic", "list", "--spin-time", WHOLE_GRAPH_SPIN),
    "topic info -v /torque_command": ("topic", "info", "/torque_command", "-v", "--spin-time", WHOLE_GRAPH_SPIN),
    "topic info /joint_states": ("topic", "info", "/joint_states", "--spin-time", WHOLE_GRAPH_SPIN),
    "topic info /no_such_topic": ("topic", "info", "/no_such_topic", "--spin-time", "0.5"),
    "node list": ("node", "list", "--spin-time", WHOLE_GRAPH_SPIN),
    "node info /supervisor": ("node", "info", "/supervisor", "--spin-time", WHOLE_GRAPH_SPIN),
    "param get /no_such_node kp": ("param", "get", "/no_such_node", "kp", "--spin-time", "0.2"),
}


def graph_answers() -> dict:
    """Each of GRAPH_QUERIES run at once: its CompletedProcess (args, returncode, stdout, stderr)."""
    procs = {key: subprocess.Popen([executable_path("underact_cli", "underact"), *args], stdout=subprocess.PIPE,
                                   stderr=subprocess.PIPE, text=True, env=graph_environment())
             for key, args in GRAPH_QUERIES.items()}
    answers = {}
    try:
        for key, proc in procs.items():
            out, err = proc.communicate(timeout=120)
            answers[key] = subprocess.CompletedProcess(proc.args, proc.returncode, out, err)
    finally:
        for proc in procs.values():
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    return answers


def answered(graph, key, check=True):
    """The module's answer to GRAPH_QUERIES[key] (check: it succeeded)."""
    out = graph.answers[key]
    if check:
        assert out.returncode == 0, out.stdout + out.stderr
    return out


class Probe:
    def __init__(self):
        if not rclpy.ok():
            rclpy.init()
        self.node = rclpy.create_node("_cli_test_probe")
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.received = {}
        self.running = True
        # entities are made only between two spins: making them while the executor waits on
        # the node from another thread can deadlock rclpy
        self.lock = threading.Lock()
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self):
        while self.running:
            with self.lock:
                self.executor.spin_once(timeout_sec=0.02)
            time.sleep(0.001)

    def listen(self, topic, msg_type, qos=None):
        with self.lock:
            self.received[topic] = []
            self.node.create_subscription(msg_type, topic, self.received[topic].append, qos or reliable_qos(1000))

    def publisher(self, msg_type, topic, qos):
        with self.lock:
            return self.node.create_publisher(msg_type, topic, qos)

    def call(self, srv_type, name, request):
        with self.lock:
            client = self.node.create_client(srv_type, name)
        assert client.wait_for_service(timeout_sec=20), name
        future = client.call_async(request)
        assert wait_for(future.done, 20)
        return future.result()

    def topics(self):
        return {name: types for name, types in self.node.get_topic_names_and_types()
                if not any(t.startswith("_") for t in name.split("/") if t)}

    def close(self):
        self.running = False
        self.thread.join(2)
        self.node.destroy_node()


@pytest.fixture(scope="module")
def graph():
    probe = Probe()
    run = RunConfig(initial_state=(0.0, 0.0, 0.0, 0.0), duration=900.0, clock_mode="realtime")
    group = ProcessGroup(output=None)
    try:
        for spec in sim_graph(run):
            group.start(spec)
        probe.listen("/joint_states", JointState)
        assert wait_for(lambda: len(probe.received["/joint_states"]) > 20 and GRAPH_TOPICS <= set(probe.topics()),
                        timeout=60), group.lines
        probe.group = group
        probe.answers = graph_answers()
        yield probe
    finally:
        group.stop()
        probe.close()


@pytest.fixture(autouse=True)
def graph_alive(request):
    """Each test starts with the whole graph running (else: the plant's last words)."""
    if "graph" in request.fixturenames:
        group = request.getfixturevalue("graph").group
        dead = [label for label in ("plant_simulator", "controller1", "controller2", "supervisor", "reference")
                if not group.running(label)]
        assert not dead, {label: group.lines.get(label, [])[-10:] for label in dead}
    yield


def test_topic_list_shows_the_graphs_topics_and_types(graph):
    out = answered(graph, "topic list -t").stdout.splitlines()
    listed = {line.split(" [")[0]: line.split(" [")[1].rstrip("]").split(", ") for line in out}
    held = graph.topics()
    assert GRAPH_TOPICS <= set(listed)
    assert listed == held
    assert listed["/joint_states"] == ["sensor_msgs/msg/JointState"]
    plain = answered(graph, "topic list").stdout.splitlines()
    assert plain == sorted(held)


def test_topic_info_verbose_lists_each_endpoint_with_its_qos(graph):
    out = answered(graph, "topic info -v /torque_command").stdout
    publishers = graph.node.get_publishers_info_by_topic("/torque_command")
    subscriptions = graph.node.get_subscriptions_info_by_topic("/torque_command")
    assert out.startswith("Type: std_msgs/msg/Float64\n\nPublisher count: 1\n")
    assert f"Publisher count: {len(publishers)}" in out and f"Subscription count: {len(subscriptions)}" in out
    assert "Node name: supervisor\nNode namespace: /\nTopic type: std_msgs/msg/Float64\n" in out
    assert "Node name: plant_simulator" in out and "Endpoint type: SUBSCRIPTION" in out
    assert "  Reliability: RELIABLE" in out and str(publishers[0].topic_type_hash) in out
    short = answered(graph, "topic info /joint_states").stdout.splitlines()
    assert short[0] == "Type: sensor_msgs/msg/JointState" and short[1] == "Publisher count: 1"
    missing = answered(graph, "topic info /no_such_topic", check=False)
    assert missing.returncode == 1 and missing.stderr.strip() == "error: Unknown topic '/no_such_topic'"


def test_topic_echo_prints_yaml_like_ros2(graph):
    out = underact("topic", "echo", "/joint_states", "--once").stdout
    assert out.endswith("\n---\n") and out.startswith("header:\n  stamp:\n    sec: ")
    (doc,) = [d for d in yaml.safe_load_all(out) if d is not None]
    assert list(doc) == ["header", "name", "position", "velocity", "effort"]
    assert doc["name"] == ["shoulder", "elbow"] and doc["header"]["frame_id"] == ""
    assert all(isinstance(v, float) for v in doc["position"] + doc["velocity"])
    field = underact("topic", "echo", "/joint_states", "--once", "--field", "name").stdout
    assert field == "- shoulder\n- elbow\n---\n"
    active = underact("topic", "echo", "/supervisor/active_controller", "--once", "--field", "data").stdout
    assert active in ("1.0\n---\n", "2.0\n---\n")
    bad = underact("topic", "echo", "/joint_states", "--once", "--field", "nope", check=False)
    assert bad.returncode == 1 and "invalid field 'nope'" in bad.stderr and "Traceback" not in bad.stderr


def test_param_verbs_call_the_nodes_parameter_services(graph):
    listed = underact("param", "list", "/controller1").stdout.splitlines()
    held = graph.call(ListParameters, "/controller1/list_parameters", ListParameters.Request()).result.names
    assert listed == [f"  {n}" for n in sorted(held)]
    kp = graph.call(GetParameters, "/controller1/get_parameters", GetParameters.Request(names=["kp"])).values[0]
    assert underact("param", "get", "/controller1", "kp").stdout == f"Double value is: {kp.double_value}\n"
    assert underact("param", "get", "controller1", "kp", "--hide-type").stdout == f"{kp.double_value}\n"
    dump = yaml.safe_load(underact("param", "dump", "/controller1").stdout)
    params = dump["/controller1"]["ros__parameters"]
    assert params["kp"] == kp.double_value and params["use_sim_time"] is False
    # set: the node takes it, and the reference it publishes shows it
    out = underact("param", "set", "/reference", "desired_state", "[0.5, 0.0, -0.25, 0.0]")
    assert out.stdout == "Set parameter successful\n"
    assert wait_for(lambda: yaml.safe_load(underact("topic", "echo", "/reference", "--once", "--field", "position", timeout=180)
                                           .stdout.split("---")[0]) == [0.5, -0.25], timeout=30)
    refused = underact("param", "set", "/reference", "desired_state", "[1.0]", check=False)
    assert refused.returncode == 1 and refused.stdout.startswith("Setting parameter failed: ")
    assert "4 finite numbers" in refused.stdout
    gone = answered(graph, "param get /no_such_node kp", check=False)
    assert gone.returncode == 1 and "Node not found" in gone.stderr


def test_param_describe_says_what_each_parameter_is_and_a_set_out_of_bounds_is_refused(graph):
    out = underact("param", "describe", "/plant_simulator", "physics_rate", "arm.m1").stdout.splitlines()
    assert out == ["Parameter name: physics_rate", "  Type: double",
                   "  Description: physics (RK4) rate, Hz; an integer multiple of control_rate",
                   "  Constraints:", "    a finite number > 0",
                   "Parameter name: arm.m1", "  Type: double", "  Description: mass of link 1 (kg)",
                   "  Constraints:", "    a finite number > 0"]
    refused = underact("param", "set", "/controller1", "kp", "-3.0", check=False)
    assert refused.returncode == 1
    assert refused.stdout == "Setting parameter failed: parameter kp must be a finite number >= 0, got -3.0\n"
    missing = underact("param", "describe", "/controller1", "no_such_parameter", check=False)
    assert missing.returncode != 0 and "no_such_parameter" in missing.stderr


def test_node_list_and_info_show_the_graph(graph):
    listed = answered(graph, "node list").stdout.splitlines()
    assert listed == GRAPH_NODES
    out = answered(graph, "node info /supervisor").stdout
    assert out.startswith("/supervisor\n  Subscribers:\n")
    sections = out.split("\n  ")
    publishers = graph.node.get_publisher_names_and_types_by_node("supervisor", "/")
    for name, types in publishers:
        assert f"    {name}: {', '.join(types)}" in out
    assert "    /torque_command: std_msgs/msg/Float64" in out
    assert "    /supervisor/set_parameters: rcl_interfaces/srv/SetParameters" in out
    assert any(s.startswith("Action Servers:") for s in sections)


def test_topic_pub_reaches_a_subscriber(graph):
    graph.listen("/cli_test/value", Float64)
    out = underact("topic", "pub", "--once", "/cli_test/value", "std_msgs/msg/Float64", "{data: 2.5}").stdout
    assert "publisher: beginning loop" in out and "publishing #1: std_msgs.msg.Float64(data=2.5)" in out
    assert wait_for(lambda: graph.received["/cli_test/value"], 10)
    assert [m.data for m in graph.received["/cli_test/value"]] == [2.5]
    underact("topic", "pub", "-t", "3", "-r", "20", "/cli_test/value", "std_msgs/msg/Float64", "{data: 1}")
    assert wait_for(lambda: len(graph.received["/cli_test/value"]) == 4, 10)
    bad = underact("topic", "pub", "--once", "/cli_test/value", "std_msgs/msg/Float64", "{datum: 1}", check=False)
    assert bad.returncode == 1 and "has no field 'datum'" in bad.stderr


def test_topic_hz_measures_the_rate_in_the_nodes_time(graph):
    """A publisher whose /clock advances 10 ms per message, one message per 20 ms of wall
    time: with use_sim_time the rate is 100 Hz of ROS time, not the wall clock's 50 Hz."""
    clock_pub = graph.publisher(Clock, "/clock", reliable_qos(10))
    pub = graph.publisher(Float64, "/cli_test/sampled", reliable_qos(10))
    proc = subprocess.Popen([executable_path("underact_cli", "underact"), "topic", "hz", "/cli_test/sampled",
                             "--reports", "3", "--ros-args", "-p", "use_sim_time:=true"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=graph_environment())
    k = 0
    try:
        while proc.poll() is None and k < 20000:
            k += 1
            msg = Clock()
            msg.clock.sec, msg.clock.nanosec = divmod(k * 10_000_000, 1_000_000_000)
            clock_pub.publish(msg)
            time.sleep(0.01)
            pub.publish(Float64(data=float(k)))
            time.sleep(0.01)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    rates = [float(line.split(": ")[1]) for line in out.splitlines() if line.startswith("average rate: ")]
    # (a starved reader may take a message before the /clock message published ahead of it,
    # which moves a report by ~10 %: the wall clock's rate is half the ROS time's)
    assert len(rates) == 3 and all(75.0 < r < 133.0 for r in rates), out
    assert "\tmin: " in out and " window: " in out


def test_bag_record_info_and_play(graph, tmp_path):
    bag = tmp_path / "cli_bag"
    rec = subprocess.Popen([executable_path("underact_cli", "underact"), "bag", "record", "-o", str(bag),
                            "joint_states", "torque_command"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                           text=True, env=graph_environment())
    assert wait_for(lambda: (bag / "cli_bag_0.mcap").exists() and (bag / "cli_bag_0.mcap").stat().st_size > 20000, 60)
    rec.send_signal(signal.SIGINT)
    _, err = rec.communicate(timeout=30)
    assert rec.returncode == 0, err
    from underact_bag.reader import bag_info
    held = bag_info(str(bag))
    out = underact("bag", "info", str(bag)).stdout
    lines = out.splitlines()
    assert lines[0] == "" and lines[1] == "Files:             cli_bag_0.mcap"
    assert "Storage id:        mcap" in lines and "ROS Distro:        jazzy" in lines
    assert f"Messages:          {held.message_count}" in lines
    for name in ("/joint_states", "/torque_command"):
        assert (f"Topic: {name} | Type: {held.topics[name]['type']} | Count: {held.topics[name]['count']} | "
                "Serialization Format: cdr") in out
    graph.listen("/replayed/torque_command", Float64)
    play = underact("bag", "play", str(bag), "-r", "4", "--topics", "/torque_command", "--remap",
                    "/torque_command:=/replayed/torque_command", "--wait-subscribers", "1",
                    "--wait-for-all-acked", "60000", timeout=120)
    # the player starts once its writer has matched the probe, and ends once the probe has
    # acknowledged every message: all of them are then in the probe's queue (a 3 s delay
    # instead of the first wait lost some beside a CPU hog)
    assert play.returncode == 0 and "warning" not in play.stderr, play.stderr
    assert wait_for(lambda: len(graph.received["/replayed/torque_command"]) == held.topics["/torque_command"]["count"], 20)
    missing = underact("bag", "info", str(tmp_path / "nothing"), check=False)
    assert missing.returncode == 1 and missing.stderr.startswith("error: cannot read bag")


def test_the_console_script_is_on_the_path_after_env_sh():
    ws = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    out = subprocess.run(["bash", "-c", f"source {ws}/tools/env.sh && command -v underact && underact --help"],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.splitlines()[0] == os.path.join(ws, "install", "underact_cli", "lib", "underact_cli", "underact")
    assert "topic" in out.stdout and "param" in out.stdout and "bag" in out.stdout
