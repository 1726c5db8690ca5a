"""quick_acknowledgements: the Fast DDS writer profile every underact process loads before rclpy.init."""
import os
import subprocess
import sys

import pytest

from underact_ros.qos import ANNOUNCEMENT_PERIOD_NS, HEARTBEAT_PERIOD_NS, NACK_SUPPRESSION_NS, quick_acknowledgements

pytestmark = pytest.mark.graph


def test_the_profile_sets_only_the_writer_heartbeat_and_nack_suppression_and_is_named_in_the_environment():
    env = {}
    path = quick_acknowledgements(env)
    assert env == {"FASTRTPS_DEFAULT_PROFILES_FILE": path}
    text = open(path).read()
    assert f"<heartbeatPeriod><sec>0</sec><nanosec>{HEARTBEAT_PERIOD_NS}</nanosec></heartbeatPeriod>" in text
    assert (f"<nackSupressionDuration><sec>0</sec><nanosec>{NACK_SUPPRESSION_NS}</nanosec>"
            "</nackSupressionDuration>") in text
    assert 'is_default_profile="true"' in text and "<data_writer" in text
    assert "<data_reader" not in text
    # the participant: only its announcement period (the CLI's first call sees the whole graph)
    assert f"<leaseAnnouncement><sec>0</sec><nanosec>{ANNOUNCEMENT_PERIOD_NS}</nanosec></leaseAnnouncement>" in text


@pytest.mark.parametrize("variable", ["FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE"])
def test_a_profiles_file_the_user_chose_is_left_alone(variable):
    env = {variable: "/home/me/profiles.xml"}
    assert quick_acknowledgements(env) is None
    assert env == {variable: "/home/me/profiles.xml"}


def test_another_rmw_is_left_alone():
    env = {"RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp"}
    assert quick_acknowledgements(env) is None
    assert "FASTRTPS_DEFAULT_PROFILES_FILE" not in env


def test_fast_dds_loads_the_profile_and_a_reliable_writer_is_acknowledged():
    pytest.importorskip("rclpy")
    script = (
        "import rclpy, sys\n"
        "from rclpy.duration import Duration\n"
        "from std_msgs.msg import Float64\n"
        "from underact_ros.qos import quick_acknowledgements, reliable_qos\n"
        "print(quick_acknowledgements())\n"
        "rclpy.init()\n"
        "n = rclpy.create_node('quick_ack_probe')\n"
        "got = []\n"
        "n.create_subscription(Float64, 'quick_ack', got.append, reliable_qos())\n"
        "p = n.create_publisher(Float64, 'quick_ack', reliable_qos())\n"
        "p.publish(Float64(data=1.0))\n"
        "ok = p.wait_for_all_acked(Duration(seconds=30))\n"
        "print('acked' if ok else 'not acked')\n")
    env = {k: v for k, v in os.environ.items() if "PROFILES_FILE" not in k}
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120, env=env)
    out = result.stdout + result.stderr
    assert result.returncode == 0, out
    assert "acked" in result.stdout.splitlines()[-1], out
    assert "XMLPARSER" not in out and "Error" not in out, out
