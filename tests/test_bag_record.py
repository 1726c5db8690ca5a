"""The recorder as a process: nothing lost at 1 kHz, values as published, clean stops on
SIGINT and SIGTERM, recovery after SIGKILL, and one-line errors for bad output paths.

Publishers are underact_testing.synthetic (every graph topic, values known functions of the
sample index), in their own process, like the graph's nodes."""
import json
import os
import signal
import subprocess
import sys
import time

import pytest

from underact_testing import synthetic as syn
from underact_bag.reader import bag_info, iter_decoded
from underact_bringup.processes import executable_path, param_value

pytestmark = pytest.mark.graph


def start_recorder(tmp_path, **params):
    cmd = [executable_path("underact_bag", "recorder"), "--ros-args"]
    for key, value in params.items():
        cmd += ["-p", f"{key}:={param_value(value)}"]
    err = open(tmp_path / "recorder.err", "w")
    return subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=err, stdin=subprocess.DEVNULL)


def publish(rate, duration, *extra_args, wait=1):
    out = subprocess.run([sys.executable, "-m", "underact_testing.synthetic", "publish", "--rate", str(rate),
                          "--duration", str(duration), "--wait-subscribers", str(wait), *extra_args],
                         capture_output=True, text=True, timeout=duration + 300)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def stop(proc, sig, timeout=15):
    proc.send_signal(sig)
    return proc.wait(timeout=timeout)


# Topics every rclpy node has: recording all topics takes what of them happens to come. A
# node's start-up parameter events (use_sim_time, start_type_description_service) reach the
# recorder only if discovery matched its reader first: on a fresh clone beside a CPU hog
# the synthetic publisher's two did, once.
ROS_OWN_TOPICS = ("/rosout", "/parameter_events")

RUN_METADATA = {"run": {"scenario": "synthetic", "desired_state": [0.5, 0.0, -0.25, 0.0], "control_rate": 1000.0},
                "plant_arm": {"m1": "0.12", "m2": "0.05"}}


def test_every_message_at_1khz_is_recorded_with_the_published_values(tmp_path):
    """What the recorder gets it writes, all of it.  Whether it keeps up with 1 kHz in real time
    is measured in bench/bench_recorder_60s.py; here the publishers keep every sample until it
    is acknowledged and the recorder may take as long as it needs to drain its queues, so the
    verdict does not depend on how busy the machine is."""
    bag = tmp_path / "all.mcap"
    rec = start_recorder(tmp_path, output=str(bag), scenario="synthetic", run_metadata=json.dumps(RUN_METADATA),
                         drain_time=1.0, drain_timeout=120.0)
    try:
        published = publish(1000, 5, "--extra")
    finally:
        code = stop(rec, signal.SIGINT, timeout=150)
    assert code == 0, (tmp_path / "recorder.err").read_text()
    info = bag_info(str(bag))
    assert info.complete
    recorded = {t.lstrip("/"): v["count"] for t, v in info.topics.items() if t not in ROS_OWN_TOPICS}
    assert recorded == published                     # every topic, every message, nothing extra
    assert published["joint_states"] == 5000 and published[syn.EXTRA_TOPIC] == 500
    assert info.topics["/joint_states"]["type"] == "sensor_msgs/msg/JointState"
    assert "reliable" in info.topics["/joint_states"]["offered_qos_profiles"]
    assert "transient_local" in info.topics["/reference"]["offered_qos_profiles"]
    # run conditions and the recorder's own parameters are metadata records
    assert info.metadata["underact.run"]["desired_state"] == "[0.5, 0.0, -0.25, 0.0]"
    assert info.metadata["underact.plant_arm"] == {"m1": "0.12", "m2": "0.05"}
    assert json.loads(info.metadata["underact.recorder"]["record_all"]) is True
    own = json.loads(info.metadata["underact.recorder"]["parameters"])
    assert own["output"] == str(bag) and own["scenario"] == "synthetic" and own["chunk_interval"] == 0.5
    assert len(info.metadata["underact.software"]["git_commit"]) >= 7
    # decoded by mcap-ros2-support from the stored schemas: the values that were published
    index = {t: 0 for t in published}
    for topic, log_time, publish_time, msg in iter_decoded(str(bag)):
        name = topic.lstrip("/")
        if "/" + name in ROS_OWN_TOPICS:
            continue
        k = index[name]
        index[name] += 1
        if name in syn.FLOAT_TOPICS:
            assert msg.data == syn.float_value(name, k)
        elif name in syn.STATE_TOPICS:
            position, velocity, effort = syn.state_value(name, k)
            assert list(msg.position) == position and list(msg.velocity) == velocity
            assert msg.effort[0] == effort[0]
            assert publish_time == syn.stamp_ns(k, 1000) == msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
        elif name == syn.EXTRA_TOPIC:
            assert msg.data == syn.extra_value(10 * k)
        elif name == "reference":
            assert list(msg.position) == [0.5, -0.25]
    assert index == published


def test_sigterm_closes_the_file_and_a_topic_list_records_only_those(tmp_path):
    bag = tmp_path / "chosen.mcap"
    rec = start_recorder(tmp_path, output=str(bag), topics=["joint_states", "torque_command"])
    try:
        published = publish(1000, 1, "--topics", "joint_states", "torque_command", "controller1/torque",
                            "--wait-on", "joint_states", "torque_command")
    finally:
        code = stop(rec, signal.SIGTERM)
    assert code == 0, (tmp_path / "recorder.err").read_text()
    info = bag_info(str(bag))
    assert info.complete
    assert {t: v["count"] for t, v in info.topics.items()} == {
        "/joint_states": published["joint_states"], "/torque_command": published["torque_command"]}


def test_a_recorder_that_fell_behind_catches_up_before_closing(tmp_path):
    """Frozen for 0.8 s (SIGSTOP) near the end of the run, the recorder has a backlog in its
    queues; stopped as soon as it resumes and the publisher has sent its last message, it
    still takes every one before closing the file.  (The stop waits for the publisher's
    word: beside a load the publisher was still sending 2.3 s into its 2.5 s, and what it
    sent after the stop was rightly not recorded.  Frozen until that word instead, the
    recorder missed the last 275 messages of each topic in one run beside a load: it stops
    taking 0.3 s (drain_time) after the last message it took, and the rest of a backlog that
    long had not come by then.)"""
    from underact_testing.synthetic import PUBLISHED_LINE
    bag = tmp_path / "behind.mcap"
    # drain_time 2 s and drain_timeout 30 s, not the defaults 0.3 and 4: beside a load (two
    # test workers and a CPU hog) 275, 750 and 360 of each topic's 2500 were missing in three
    # runs, the last with drain_time 2 s: the starved recorder had not taken its backlog
    # before one of the two limits ended the drain (README, known limitations).  This test
    # asks that it catches up when given the time.  (With drain_timeout 0.3 some 300 a topic
    # are lost.)
    rec = start_recorder(tmp_path, output=str(bag), drain_time=2.0, drain_timeout=30.0)
    pub_err = open(tmp_path / "publisher.err", "w")
    pub = subprocess.Popen([sys.executable, "-m", "underact_testing.synthetic", "publish", "--rate", "1000",
                            "--duration", "2.5"], stdout=subprocess.PIPE, stderr=pub_err, text=True)
    try:
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and not (bag.exists() and os.path.getsize(bag) > 20000):
            time.sleep(0.05)
        time.sleep(1.5)                      # about the end of the publishing
        rec.send_signal(signal.SIGSTOP)
        time.sleep(0.8)
        rec.send_signal(signal.SIGCONT)
        while (line := pub.stdout.readline()) and line.strip() != PUBLISHED_LINE:
            pass                             # every message is out (at once on a quiet machine)
        rec.send_signal(signal.SIGINT)       # stop now: the backlog is still queued
        counts_line = pub.stdout.readline()  # the counts, said right after (and again at the end)
        pub.communicate(timeout=60)
    finally:
        rec.send_signal(signal.SIGCONT)
        code = rec.wait(timeout=20)
        pub_err.close()
    assert counts_line.strip(), ("the publisher said no counts; exit code "
                                 f"{pub.returncode}: " + (tmp_path / "publisher.err").read_text()[-2000:])
    published = json.loads(counts_line)
    assert code == 0, (tmp_path / "recorder.err").read_text()
    info = bag_info(str(bag))
    assert {t.lstrip("/"): v["count"] for t, v in info.topics.items() if t not in ROS_OWN_TOPICS} == published


def test_a_drain_cut_short_by_drain_timeout_says_so(tmp_path):
    """Stopped while a publisher still sends, with drain_time longer than any pause that
    publisher makes, the recorder's drain ends on drain_timeout: it says so on stderr, since
    what had not come is not in the file, and still closes the file cleanly."""
    bag = tmp_path / "cut.mcap"
    rec = start_recorder(tmp_path, output=str(bag), drain_time=5.0, drain_timeout=0.5)
    pub = subprocess.Popen([sys.executable, "-m", "underact_testing.synthetic", "publish", "--rate", "1000",
                            "--duration", "30", "--topics", "joint_states"],
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and not (bag.exists() and os.path.getsize(bag) > 20000):
            time.sleep(0.05)
        code = stop(rec, signal.SIGINT)
    finally:
        pub.kill()
        pub.wait()
    err = (tmp_path / "recorder.err").read_text()
    assert code == 0, err
    assert "stopped taking queued messages after drain_timeout 0.5 s while they were still coming" in err, err
    assert bag_info(str(bag)).complete


def log_times_in_complete_chunks(path) -> list:
    """Log times of the messages in an MCAP file's whole records, read with the mcap
    library until the file is cut short (a killed recorder's last, unfinished chunk)."""
    from mcap.exceptions import McapError
    from mcap.records import Message
    from mcap.stream_reader import StreamReader
    times = []
    with open(path, "rb") as f:
        try:
            for record in StreamReader(f).records:
                if isinstance(record, Message):
                    times.append(record.log_time)
        except (McapError, EOFError, ValueError):
            pass
    return times


def test_after_sigkill_bag_recover_restores_every_message_the_recorder_put_on_disk(tmp_path):
    bag = tmp_path / "killed.mcap"
    bound = 0.5
    rec = start_recorder(tmp_path, output=str(bag), chunk_interval=bound)
    pub = subprocess.Popen([sys.executable, "-m", "underact_testing.synthetic", "publish", "--rate", "1000",
                            "--duration", "6", "--topics", "joint_states", "torque_command"],
                           stdout=subprocess.PIPE, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 20   # until messages flow (the first chunks are on disk)
        while time.monotonic() < deadline and not (bag.exists() and os.path.getsize(bag) > 20000):
            time.sleep(0.05)
        time.sleep(2.5)
        rec.send_signal(signal.SIGKILL)
        rec.wait(timeout=5)
    finally:
        pub.kill()
        pub.wait()
    out = subprocess.run([executable_path("underact_bag", "bag_recover"), str(bag)], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    recovered = tmp_path / "killed.recovered.mcap"
    info = bag_info(str(recovered))
    # the kill came 2.5 s after the first chunks were on disk: at least one chunk bound of
    # messages (500 at 1 kHz) is older than the bound (a publisher slowed by a load beside it
    # had sent 845 by then, in a parallel run of the suite)
    assert info.complete and info.topics["/joint_states"]["count"] > 500
    # nothing of what reached the disk is lost: every message of the killed file's complete
    # chunks, read by the mcap library itself up to the cut, is in the recovered file.  (That
    # the recorder closes each chunk `bound` after its oldest message is tested on a virtual
    # clock in test_bagfile.py.  Measured here against the kill's wall time, it failed beside a
    # hog and a second test worker: the recovered file ended 1.5 and 3.4 s before the kill,
    # the recorder having had no CPU to take and flush messages.)
    on_disk = log_times_in_complete_chunks(bag)
    recovered_times = sorted(t for _, t, _, _ in iter_decoded(str(recovered)))
    assert len(on_disk) > 1000 and recovered_times == sorted(on_disk)
    assert info.end_ns == max(on_disk)
    # ... and what is there is the published sequence without a gap
    stamps = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
              for _, _, _, m in iter_decoded(str(recovered), ["/joint_states"])]
    assert stamps == [syn.stamp_ns(k, 1000) for k in range(len(stamps))]
    values = [m.data for _, _, _, m in iter_decoded(str(recovered), ["/torque_command"])]
    assert values == [syn.float_value("torque_command", k) for k in range(len(values))]


@pytest.mark.parametrize("params, words", [
    ({"output": "/proc/self/forbidden.mcap"}, "cannot write bag"),
    ({"output_dir": "/proc/no_such/dir"}, "cannot create bag directory"),
    ({"chunk_interval": 2.0}, "chunk_interval must be a finite number > 0 and <= 1, got 2.0"),
    ({"run_metadata": "{broken"}, "run_metadata is not valid JSON"),
    ({"min_free_mb": 1e12}, "KiB free"),
])
def test_an_unusable_output_or_parameter_is_one_line_and_a_nonzero_exit(tmp_path, params, words):
    params.setdefault("output_dir", str(tmp_path))
    rec = start_recorder(tmp_path, **params)
    code = rec.wait(timeout=20)
    err = (tmp_path / "recorder.err").read_text().strip().splitlines()
    assert code != 0
    assert len(err) == 1 and err[0].startswith("error: ") and words in err[0], err


# --- rosbag2 bag directories, read by the third-party rosbags library ------------------------

def _rosbags_counts_types_last(path):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore
    counts, last = {}, None
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        for connection, _, raw in reader.messages():
            counts[connection.topic] = counts.get(connection.topic, 0) + 1
            if connection.topic == "/joint_states":
                last = reader.deserialize(raw, connection.msgtype)
    return counts, types, last


def test_a_default_recording_is_a_bag_directory_that_rosbags_reads_as_we_do(tmp_path):
    rec = start_recorder(tmp_path, output_dir=str(tmp_path), scenario="dir",
                         topics=["joint_states", "torque_command", "supervisor/active_controller"])
    try:
        # wait for the recorder's reader on each of the three topics it records (on a busy
        # machine its third subscription can match after the first message went out)
        published = publish(200, 2, "--wait-on", "joint_states", "torque_command", "supervisor/active_controller")
    finally:
        code = stop(rec, signal.SIGINT)
    assert code == 0, (tmp_path / "recorder.err").read_text()
    (bag,) = [p for p in tmp_path.iterdir() if p.is_dir()]
    assert bag.name.endswith("_dir") and sorted(os.listdir(bag)) == sorted(["metadata.yaml", f"{bag.name}_0.mcap"])
    ours = bag_info(str(bag))
    assert ours.complete and ours.rosbag2["ros_distro"] == "jazzy"
    expected_counts = {f"/{t}": published[t] for t in ("joint_states", "torque_command", "supervisor/active_controller")}
    last_k = published["joint_states"] - 1
    for path in (bag, bag / f"{bag.name}_0.mcap"):
        counts, types, last = _rosbags_counts_types_last(path)
        assert counts == {t: v["count"] for t, v in ours.topics.items()} == expected_counts
        assert types == {t: v["type"] for t, v in ours.topics.items()}
        position, velocity, _ = syn.state_value("joint_states", last_k)
        assert list(last.position) == position and list(last.velocity) == velocity
    the_last = [m for _, _, _, m in iter_decoded(str(bag), ["/joint_states"])][-1]
    assert list(the_last.position) == list(last.position)


def test_after_sigkill_bag_recover_makes_a_directory_rosbags_opens(tmp_path):
    bag = tmp_path / "killed"
    rec = start_recorder(tmp_path, output=str(bag), chunk_interval=0.5)
    pub = subprocess.Popen([sys.executable, "-m", "underact_testing.synthetic", "publish", "--rate", "500",
                            "--duration", "6", "--topics", "joint_states", "torque_command"],
                           stdout=subprocess.PIPE, stderr=subprocess.DEVNULL)
    mcap_file = bag / "killed_0.mcap"
    try:
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and not (mcap_file.exists() and os.path.getsize(mcap_file) > 10000):
            time.sleep(0.05)
        time.sleep(1.0)
        rec.send_signal(signal.SIGKILL)
        rec.wait(timeout=5)
    finally:
        pub.kill()
        pub.wait()
    assert not (bag / "metadata.yaml").exists()       # as rosbag2 after a kill
    out = subprocess.run([executable_path("underact_bag", "bag_recover"), str(bag)], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    recovered = tmp_path / "killed.recovered"
    assert (recovered / "metadata.yaml").exists()
    counts, types, last = _rosbags_counts_types_last(recovered)
    info = bag_info(str(recovered))
    assert counts == {t: v["count"] for t, v in info.topics.items()} and counts["/joint_states"] > 300
    assert types["/joint_states"] == "sensor_msgs/msg/JointState"
    k = counts["/joint_states"] - 1
    assert list(last.position) == syn.state_value("joint_states", k)[0]
    assert f"recovered {info.message_count} messages" in out.stdout


@pytest.fixture
def tiny_disk(tmp_path):
    """A 2 MiB tmpfs (needs root and mount; skipped elsewhere)."""
    from tiny_disk import tmpfs
    with tmpfs(tmp_path / "tiny", "2m") as mount_point:
        yield mount_point


def test_a_full_disk_is_one_line_exit_1_and_an_honest_count(tmp_path, tiny_disk):
    bag = tiny_disk / "full"
    # uncompressed: the synthetic signals compress well, and 2 MiB of zstd chunks would take 90 s to fill
    rec = start_recorder(tmp_path, output=str(bag), min_free_mb=0.0, compression="none")
    # publishers, one after another, until the recorder has stopped (a loaded machine fills the
    # 2 MiB slower than one 40 s publisher does)
    pubs = []
    deadline = time.monotonic() + 600
    try:
        while rec.poll() is None and time.monotonic() < deadline:
            if not pubs or pubs[-1].poll() is not None:
                pubs.append(subprocess.Popen([sys.executable, "-m", "underact_testing.synthetic", "publish", "--rate",
                                              "1000", "--duration", "40"],
                                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
            time.sleep(0.2)
        code = rec.poll()                  # it stops by itself when the disk is full
    finally:
        for pub in pubs:
            pub.kill()
            pub.wait()
        if rec.poll() is None:
            rec.kill()
    err = (tmp_path / "recorder.err").read_text()
    assert code == 1, err
    assert "Traceback" not in err
    errors = [line for line in err.splitlines() if "[ERROR]" in line]
    assert len(errors) == 1 and "No space left on device" in errors[0], err
    summary = [line for line in err.splitlines() if line.startswith("recorder: ")]
    claimed = int(summary[-1].split()[1])
    from mcap.records import Message
    from underact_bag.reader import scan_records
    on_disk = sum(isinstance(r, Message) for r in scan_records(str(bag)))
    assert claimed == on_disk > 10000      # the count is what the file holds
    import yaml
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["message_count"] == on_disk


def test_in_lockstep_the_recorder_takes_joint_states_only_once_its_ready_topics_have_a_writer(tmp_path):
    """The lockstep barrier (bringup's recorder_spec sets ready_topics): the plant starts a run
    when it sees its joint_states readers, so a recorder that subscribes to joint_states only
    after it matched a writer on every other topic it records loses no first messages."""
    import rclpy
    from std_msgs.msg import Float64
    from underact_testing.collector import Collector
    from underact_testing.waiting import wait_for
    from underact_ros.qos import reliable_qos
    bag = tmp_path / "ready"
    rec = start_recorder(tmp_path, output=str(bag), topics=["joint_states", "ready_probe:std_msgs/msg/Float64"],
                         ready_topics=["ready_probe"], ready_timeout=600.0)
    probe = Collector({}, name="ready_test_probe")
    writer = None
    try:
        assert wait_for(lambda: probe.reads("recorder", "/ready_probe"), 60), (tmp_path / "recorder.err").read_text()
        time.sleep(2.0)                                # no writer on ready_probe: joint_states stays unsubscribed
        assert not probe.reads("recorder", "/joint_states")
        # the writer on a node of its own, which nobody spins (making entities on the probe's
        # node while its thread spins it can deadlock rclpy)
        writer = rclpy.create_node("ready_test_writer")
        pub = writer.create_publisher(Float64, "/ready_probe", reliable_qos(10))
        assert wait_for(lambda: probe.reads("recorder", "/joint_states"), 60), \
            (tmp_path / "recorder.err").read_text()
        assert pub.get_subscription_count() >= 1
    finally:
        rec.send_signal(signal.SIGINT)
        rec.wait(timeout=30)
        if writer is not None:
            writer.destroy_node()
        probe.close()
    err = (tmp_path / "recorder.err").read_text()
    assert "1 topics matched; subscribing to /joint_states" in err, err
