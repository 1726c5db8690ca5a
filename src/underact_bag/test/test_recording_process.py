"""The recording process (underact_bag.recording_process): what the writer hands over is in
the bag, as handed over, however the writer ends.

The verdicts wait for what they check (the bag finished, the process gone), up to generous
ceilings: nothing depends on how fast the machine is."""
import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from underact_bag.reader import bag_info, iter_raw
from underact_bag.recording_process import RecordingError, RecordingProcess

pytestmark = pytest.mark.graph

TOPICS = [("/joint_states", "sensor_msgs/msg/JointState", ""), ("/torque_command", "std_msgs/msg/Float64", "")]


def state(k):
    m = JointState()
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(k * 1_000_000, 1_000_000_000)
    m.name, m.position, m.velocity, m.effort = ["q1", "q2"], [0.001 * k, -0.002 * k], [0.0, 0.0], [0.1 * k]
    return serialize_message(m)


def hand_over(recording, n, t0=1_000_000_000):
    """Hand over n samples of both topics; returns [(topic, log_time, payload)] as handed over
    (the bytes themselves: rclpy leaves CDR padding bytes unset, so serializing the same
    message again may differ in them)."""
    handed = []
    for k in range(n):
        for topic, payload, log_time in (("/joint_states", state(k), t0 + k * 1000),
                                         ("/torque_command", serialize_message(Float64(data=0.5 * k)),
                                          t0 + k * 1000 + 1)):
            recording.write(topic, payload, log_time, k * 1_000_000)
            handed.append((topic, log_time, payload))
        if k % 100 == 99:
            recording.flush()
    recording.flush()
    return handed


def messages(path):
    return [(c.topic, m.log_time, m.publish_time, m.data) for _, c, m in iter_raw(str(path))]


def test_every_message_handed_over_is_in_the_bag_as_handed_over(tmp_path):
    bag = tmp_path / "run.mcap"
    recording = RecordingProcess(str(bag), TOPICS, [("run_info", {"scenario": "x1", "rate": 1000})])
    handed = hand_over(recording, 1000)
    assert recording.finish() == {"messages": 2000, "error": None}
    assert recording.proc.returncode == 0
    info = bag_info(str(bag))
    assert info.complete and {t: v["count"] for t, v in info.topics.items()} == {t: 1000 for t, _, _ in TOPICS}
    assert info.metadata["run_info"] == {"scenario": "x1", "rate": "1000"}
    got = messages(bag)
    assert got[:2] == [("/joint_states", 1_000_000_000, 0, handed[0][2]),
                       ("/torque_command", 1_000_000_001, 0, handed[1][2])]
    assert [(topic, log_time, data) for topic, log_time, _, data in got] == handed
    # the header stamp is the publish time of a message that has one, as the recorder does
    assert [m[2] for m in got if m[0] == "/joint_states"][:3] == [0, 1_000_000, 2_000_000]


def test_a_bag_that_cannot_be_written_is_refused_at_once_in_one_line(tmp_path):
    (tmp_path / "taken.mcap").write_bytes(b"")
    with pytest.raises(RecordingError) as refused:
        RecordingProcess(str(tmp_path / "taken.mcap"), TOPICS)
    assert "exists already" in str(refused.value) and "\n" not in str(refused.value)
    assert (tmp_path / "taken.mcap").read_bytes() == b""


def test_a_signal_to_the_process_group_does_not_end_the_recording(tmp_path):
    """Ctrl-C in a terminal reaches every process of the group: the recording ends only when
    its writer closes the pipe, so the messages handed over after the signal are kept."""
    bag = tmp_path / "run.mcap"
    recording = RecordingProcess(str(bag), TOPICS)
    hand_over(recording, 300)
    recording.proc.send_signal(signal.SIGINT)
    recording.proc.send_signal(signal.SIGTERM)
    hand_over(recording, 300, t0=2_000_000_000)
    assert recording.finish() == {"messages": 1200, "error": None}


WRITER = textwrap.dedent("""
    import sys
    sys.path[:0] = {path!r}
    from test_recording_process import TOPICS, hand_over
    from underact_bag.recording_process import RecordingProcess
    recording = RecordingProcess({bag!r}, TOPICS)
    hand_over(recording, 500)
    print(recording.proc.pid, flush=True)
    sys.stdin.read()      # until killed
""")


def test_a_writer_killed_with_sigkill_still_leaves_a_finished_bag_with_everything(tmp_path):
    bag = tmp_path / "killed.mcap"
    writer = subprocess.Popen([sys.executable, "-c", WRITER.format(path=[os.path.dirname(__file__)], bag=str(bag))],
                              stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        child = int(writer.stdout.readline())
        writer.kill()
        writer.wait(timeout=30)
    finally:
        if writer.poll() is None:
            writer.kill()
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and os.path.exists(f"/proc/{child}") and \
            open(f"/proc/{child}/stat").read().rsplit(")", 1)[1].split()[0] != "Z":
        time.sleep(0.05)
    info = bag_info(str(bag))
    assert info.complete, "the recording process did not finish the bag when its writer died"
    assert {t: v["count"] for t, v in info.topics.items()} == {t: 500 for t, _, _ in TOPICS}
