"""foxglove_bridge in a running graph (`bringup --foxglove` builds the same spec): a WebSocket
client (the `websockets` library, speaking the Foxglove protocol) connects, finds joint_states
advertised with its ros2msg schema, subscribes, and decodes live samples with that schema
alone; they are the samples the graph published. It also gets the arm's URDF."""
import asyncio
import json
import socket
import struct
import threading

import pytest
import rclpy
import websockets
from mcap.records import Schema
from mcap_ros2.decoder import DecoderFactory
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import JointState

from underact_testing.waiting import wait_for
from underact_bag.msgdefs import full_definition
from underact_bringup.graph import RunConfig, sim_graph
from underact_bringup.processes import ProcessGroup, executable_path, graph_environment
from underact_ros.qos import reliable_qos
from underact_description.urdf import arm_urdf

pytestmark = pytest.mark.graph

SUBPROTOCOL = "foxglove.sdk.v1"   # what the foxglove-sdk server accepts (the app offers it too)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


async def client_session(port, topics, samples=20, timeout=60.0):
    """Connect, wait until every topic is advertised, subscribe, collect `samples` messages of
    each; returns ({topic: channel}, {topic: [payload bytes]})."""
    async with websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=[SUBPROTOCOL], open_timeout=30) as ws:
        channels, received, by_subscription = {}, {t: [] for t in topics}, {}
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout
        subscribed = False
        while loop.time() < deadline:
            message = await asyncio.wait_for(ws.recv(), max(0.1, deadline - loop.time()))
            if isinstance(message, str):
                data = json.loads(message)
                if data.get("op") == "advertise":
                    channels.update({c["topic"]: c for c in data["channels"]})
            else:
                opcode, subscription, _log_time = struct.unpack_from("<BIQ", message)
                if opcode == 1 and subscription in by_subscription:
                    received[by_subscription[subscription]].append(message[13:])
            if not subscribed and all(t in channels for t in topics):
                by_subscription = {i + 1: t for i, t in enumerate(topics)}
                await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                    {"id": i, "channelId": channels[t]["id"]} for i, t in by_subscription.items()]}))
                subscribed = True
            if subscribed and all(len(v) >= samples for v in received.values()):
                break
        return channels, received


@pytest.fixture(scope="module")
def graph():
    if not rclpy.ok():
        rclpy.init()
    node = rclpy.create_node("_bridge_test_probe")
    published = []
    node.create_subscription(JointState, "/joint_states", published.append, reliable_qos(100000))
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    running = [True]
    thread = threading.Thread(target=lambda: [executor.spin_once(timeout_sec=0.02) for _ in iter(lambda: running[0], False)],
                              daemon=True)
    thread.start()
    port = free_port()
    run = RunConfig(initial_state=(1.0, 0.0, -1.0, 0.0), duration=600.0, clock_mode="realtime", foxglove_port=port)
    group = ProcessGroup(output=None)
    try:
        for spec in sim_graph(run):
            group.start(spec)
        assert wait_for(lambda: len(published) > 20, 60), group.lines
        yield port, published, group
    finally:
        group.stop()
        running[0] = False
        thread.join(2)
        node.destroy_node()


def test_a_client_receives_live_joint_states_with_their_ros2msg_schema(graph):
    port, published, group = graph
    channels, received = asyncio.run(client_session(port, ["/joint_states", "/robot_description"], samples=1))
    states = channels["/joint_states"]
    assert states["encoding"] == "cdr" and states["schemaName"] == "sensor_msgs/msg/JointState"
    assert states["schemaEncoding"] == "ros2msg" and states["schema"] == full_definition("sensor_msgs/msg/JointState")
    channels, received = asyncio.run(client_session(port, ["/joint_states"], samples=30))
    decode = DecoderFactory().decoder_for("cdr", Schema(id=1, name=states["schemaName"], encoding="ros2msg",
                                                         data=states["schema"].encode()))
    live = [decode(payload) for payload in received["/joint_states"]]
    assert len(live) >= 30
    # this process's own subscriber may take the graph's samples later than the bridge did
    wanted = {(m.header.stamp.sec, m.header.stamp.nanosec) for m in live}
    assert wait_for(lambda: wanted <= {(m.header.stamp.sec, m.header.stamp.nanosec) for m in list(published)}, 60), \
        "the bridge sent samples the graph's joint_states never carried"
    by_stamp = {(m.header.stamp.sec, m.header.stamp.nanosec): m for m in list(published)}
    for sample in live:
        assert list(sample.name) == ["shoulder", "elbow"]
        original = by_stamp[(sample.header.stamp.sec, sample.header.stamp.nanosec)]   # a sample the graph sent
        assert list(sample.position) == list(original.position)
        assert list(sample.velocity) == list(original.velocity) and list(sample.effort) == list(original.effort)
    stamps = [(m.header.stamp.sec, m.header.stamp.nanosec) for m in live]
    assert stamps == sorted(stamps) and len(set(stamps)) == len(stamps)     # live, in order, each once


def test_a_client_gets_the_urdf_of_the_arm(graph):
    port, _, _ = graph
    channels, received = asyncio.run(client_session(port, ["/robot_description"], samples=1))
    assert channels["/robot_description"]["schemaName"] == "std_msgs/msg/String"
    decode = DecoderFactory().decoder_for("cdr", Schema(id=1, name="std_msgs/msg/String", encoding="ros2msg",
                                                         data=channels["/robot_description"]["schema"].encode()))
    assert decode(received["/robot_description"][0]).data == arm_urdf()


def test_a_bad_port_is_one_line_and_exit_2():
    import subprocess
    out = subprocess.run([executable_path("underact_foxglove", "foxglove_bridge"), "--ros-args", "-p", "port:=70000"],
                         capture_output=True, text=True, timeout=60, env=graph_environment())
    assert out.returncode == 2 and out.stderr.strip().splitlines() == [
        "error: parameter port must be a whole number >= 0 and <= 65535, got 70000"]


def test_bringup_foxglove_starts_the_bridge():
    import subprocess
    out = subprocess.run([executable_path("underact_bringup", "bringup"), "--foxglove", "--print-commands"],
                         capture_output=True, text=True, timeout=60, env=graph_environment())
    assert out.returncode == 0, out.stderr
    assert "ros2 run underact_foxglove foxglove_bridge --ros-args -r __node:=foxglove_bridge -p port:=8765" in out.stdout
