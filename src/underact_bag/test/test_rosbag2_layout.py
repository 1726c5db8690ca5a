"""Bags as rosbag2 writes them: a directory with metadata.yaml and <name>_<i>.mcap, split by
size or duration, the rosbag2 record inside each MCAP; read back by the third-party `rosbags`
library (directory and bare file) and by our reader; write errors leave a file that holds
exactly what the writer counts; bag_recover rebuilds a directory and its metadata.yaml."""
import errno
import os
import shutil

import pytest
import yaml
from mcap.reader import make_reader
from rclpy.serialization import serialize_message
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import Reader as Rosbag2Reader
from rosbags.typesys import Stores, get_typestore
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from underact_bag import bagfile
from underact_bag.bagfile import BagError, BagWriter
from underact_bag.reader import bag_files, bag_info, iter_decoded, iter_raw, scan_records
from underact_bag.recover import recover
from mcap.records import Message

pytestmark = pytest.mark.unit

QOS = ("- history: keep_last\n  depth: 10\n  reliability: reliable\n  durability: volatile\n"
       "  deadline: {sec: 9223372036, nsec: 854775807}\n  lifespan: {sec: 9223372036, nsec: 854775807}\n"
       "  liveliness: automatic\n  liveliness_lease_duration: {sec: 9223372036, nsec: 854775807}\n"
       "  avoid_ros_namespace_conventions: false\n")
HASH = "RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e"


class FakeClock:
    def __init__(self):
        self.now = 0.0

    def __call__(self):
        return self.now


def _state(k):
    m = JointState()
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(k * 10_000_000, 1_000_000_000)
    m.name = ["shoulder", "elbow"]
    m.position = [0.001 * k, -0.002 * k]
    m.velocity = [1.0, 2.0 + k]
    m.effort = [0.5 * k, 0.0]
    return serialize_message(m)


def _writer(path, **kw):
    kw.setdefault("free_space", lambda d: 10**12)
    return BagWriter(str(path), **kw)


def _record(w, n, clock=None, t0=10**18, step=10_000_000):
    w.add_topic("/joint_states", "sensor_msgs/msg/JointState", QOS, HASH)
    w.add_topic("/torque_command", "std_msgs/msg/Float64", QOS)
    for k in range(n):
        if clock is not None:
            clock.now = k * step * 1e-9
        w.write("/joint_states", _state(k), log_time=t0 + k * step)
        w.write("/torque_command", serialize_message(Float64(data=k + 0.25)), log_time=t0 + k * step + 1)


def _rosbags_read(path):
    """counts per topic, types, and the last JointState, as rosbags sees the bag."""
    store = get_typestore(Stores.ROS2_JAZZY)
    counts, last = {}, None
    with AnyReader([path], default_typestore=store) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        for connection, _, raw in reader.messages():
            counts[connection.topic] = counts.get(connection.topic, 0) + 1
            msg = reader.deserialize(raw, connection.msgtype)
            if connection.topic == "/joint_states":
                last = msg
    return counts, types, last


def test_a_recording_is_a_rosbag2_directory_that_rosbags_reads_like_ours(tmp_path):
    bag = tmp_path / "run"
    w = _writer(bag)
    _record(w, 120)
    w.add_metadata("underact.run", {"scenario": "t"})
    w.finish()
    assert sorted(os.listdir(bag)) == ["metadata.yaml", "run_0.mcap"]
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 9 and meta["storage_identifier"] == "mcap" and meta["ros_distro"] == "jazzy"
    assert meta["message_count"] == 240 and meta["relative_file_paths"] == ["run_0.mcap"]
    assert meta["duration"]["nanoseconds"] == 119 * 10_000_000 + 1
    assert meta["starting_time"]["nanoseconds_since_epoch"] == 10**18
    topics = {t["topic_metadata"]["name"]: t for t in meta["topics_with_message_count"]}
    assert topics["/joint_states"]["message_count"] == 120
    assert topics["/joint_states"]["topic_metadata"]["type_description_hash"] == HASH
    assert topics["/joint_states"]["topic_metadata"]["offered_qos_profiles"][0]["reliability"] == "reliable"
    assert meta["files"][0]["message_count"] == 240

    ours = bag_info(str(bag))
    our_last = [m for _, _, _, m in iter_decoded(str(bag), ["/joint_states"])][-1]
    for path in (bag, bag / "run_0.mcap"):     # the directory, and its file alone
        counts, types, last = _rosbags_read(path)
        assert counts == {t: v["count"] for t, v in ours.topics.items()} == {"/joint_states": 120, "/torque_command": 120}
        assert types == {t: v["type"] for t, v in ours.topics.items()}
        assert list(last.position) == list(our_last.position) and list(last.velocity) == list(our_last.velocity)
        assert (last.header.stamp.sec, last.header.stamp.nanosec) == (our_last.header.stamp.sec, our_last.header.stamp.nanosec)
    with Rosbag2Reader(bag) as reader:
        assert reader.ros_distro == "jazzy" and reader.message_count == 240
    # the rosbag2 record inside the MCAP, as rosbag2_storage_mcap writes it
    with open(bag / "run_0.mcap", "rb") as f:
        records = {r.name: r.metadata for r in make_reader(f).iter_metadata()}
    assert records["rosbag2"]["ROS_DISTRO"] == "jazzy"
    inner = yaml.safe_load(records["rosbag2"]["serialized_metadata"])
    assert inner["message_count"] == 240 and inner["relative_file_paths"] == ["run_0.mcap"]
    assert records["underact.run"] == {"scenario": "t"}


def test_a_bag_splits_by_size_and_by_duration_as_ros2_bag_record_does(tmp_path):
    clock = FakeClock()
    by_size = _writer(tmp_path / "s", chunk_size=4096, chunk_interval=0.05, clock=clock, max_bag_size=20000)
    _record(by_size, 600, clock)
    by_size.finish()
    files = bag_files(str(tmp_path / "s"))
    assert len(files) >= 3 and [os.path.basename(f) for f in files] == [f"s_{i}.mcap" for i in range(len(files))]
    assert all(os.path.getsize(f) < 20000 + 4096 * 4 for f in files[:-1])
    by_time = _writer(tmp_path / "d", clock=clock, max_bag_duration=2.0)
    _record(by_time, 600, clock)     # 6 s of samples, every 10 ms
    by_time.finish()
    meta = yaml.safe_load((tmp_path / "d" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["relative_file_paths"] == ["d_0.mcap", "d_1.mcap", "d_2.mcap"]
    assert [f["message_count"] for f in meta["files"]] == [400, 400, 400]
    for bag in ("s", "d"):
        counts, _, last = _rosbags_read(tmp_path / bag)
        assert counts == {"/joint_states": 600, "/torque_command": 600}
        assert list(last.velocity) == [1.0, 2.0 + 599]
        # our reader: every file, in log time order, every file with the run's metadata records
        times = [m.log_time for _, _, m in iter_raw(str(tmp_path / bag))]
        assert len(times) == 1200 and times == sorted(times)
        assert bag_info(str(tmp_path / bag)).message_count == 1200
    with pytest.raises(BagError, match="cannot be split"):
        _writer(tmp_path / "x.mcap", max_bag_size=10)


class FillingDisk:
    """A raw file that takes `room` bytes, then fails as a full disk does (a short write, then ENOSPC)."""

    def __init__(self, raw, room):
        self.raw, self.room = raw, room

    def write(self, data):
        if self.room <= 0:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        n = min(len(data), self.room)
        self.room -= n
        return self.raw.write(data[:n])

    def __getattr__(self, name):
        return getattr(self.raw, name)


def _full_disk_after(monkeypatch, room):
    real_open = open

    def fake_open(path, mode="r", *args, **kw):
        f = real_open(path, mode, *args, **kw)
        return FillingDisk(f, room) if str(path).endswith(".mcap") and "b" in mode else f
    monkeypatch.setattr(bagfile, "open", fake_open, raising=False)


def test_a_write_error_leaves_a_file_holding_exactly_the_counted_messages(tmp_path, monkeypatch):
    _full_disk_after(monkeypatch, 60000)
    clock = FakeClock()
    w = _writer(tmp_path / "full", chunk_size=8192, chunk_interval=0.05, clock=clock)
    with pytest.raises(BagError) as failure:
        _record(w, 100000, clock)
    message = str(failure.value)
    assert "\n" not in message and "No space left on device" in message and "full_0.mcap" in message
    on_disk = sum(isinstance(r, Message) for r in scan_records(str(tmp_path / "full" / "full_0.mcap")))
    assert w.abandoned and w.message_count == on_disk > 1000
    meta = yaml.safe_load((tmp_path / "full" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["message_count"] == on_disk
    # the file ends on a complete chunk (no damaged chunk); bag_recover gives it a summary
    result = recover(str(tmp_path / "full"))
    assert result["messages"] == on_disk and "damaged" not in result["note"]
    with pytest.raises(BagError, match="No space left"):
        w.write("/torque_command", serialize_message(Float64(data=1.0)), log_time=1)
    w.finish()   # a no-op after the failure


def test_a_failing_timer_chunk_close_is_returned_by_tick_not_raised(tmp_path, monkeypatch):
    _full_disk_after(monkeypatch, 3000)
    clock = FakeClock()
    w = _writer(tmp_path / "t.mcap", chunk_interval=0.5, clock=clock, compression="none")
    w.add_topic("/joint_states", "sensor_msgs/msg/JointState", QOS)
    for k in range(40):
        w.write("/joint_states", _state(k), log_time=k)
    clock.now = 1.0
    text = w.tick()
    assert text and "No space left on device" in text and w.abandoned
    assert w.message_count == 0 == sum(isinstance(r, Message) for r in scan_records(str(tmp_path / "t.mcap")))
    assert w.tick() == text


def test_bag_recover_rebuilds_a_killed_directory_with_metadata_yaml(tmp_path):
    clock = FakeClock()
    w = _writer(tmp_path / "live", chunk_interval=0.1, clock=clock, max_bag_duration=1.0)
    _record(w, 250, clock)      # 2.5 s: files _0, _1 complete, _2 open; never finished = killed
    killed = tmp_path / "killed"
    shutil.copytree(tmp_path / "live", killed)
    os.remove(killed / "metadata.yaml")   # written at the split; a kill before the first split leaves none
    on_disk = sum(isinstance(r, Message) for r in scan_records(str(killed)))
    result = recover(str(killed))
    out = tmp_path / "killed.recovered"
    assert result["output"] == str(out) and result["messages"] == on_disk
    assert sorted(os.listdir(out)) == ["killed.recovered_0.mcap", "killed.recovered_1.mcap",
                                       "killed.recovered_2.mcap", "metadata.yaml"]
    counts, _, _ = _rosbags_read(out)
    assert sum(counts.values()) == on_disk and counts["/joint_states"] >= 240
    assert bag_info(str(out)).complete
    # a directory of complete files without metadata.yaml gets one in place (ros2 bag reindex)
    w.finish()
    os.remove(tmp_path / "live" / "metadata.yaml")
    result = recover(str(tmp_path / "live"))
    assert result["complete"] and result["messages"] == 500
    with Rosbag2Reader(tmp_path / "live") as reader:
        assert reader.message_count == 500
    assert recover(str(tmp_path / "live"))["output"] is None   # complete now: nothing to do


def test_our_tools_take_the_directory_or_the_file(tmp_path):
    w = _writer(tmp_path / "both")
    _record(w, 30)
    w.finish()
    a = [(t, m.data) if t == "/torque_command" else (t, list(m.position))
         for t, _, _, m in iter_decoded(str(tmp_path / "both"))]
    b = [(t, m.data) if t == "/torque_command" else (t, list(m.position))
         for t, _, _, m in iter_decoded(str(tmp_path / "both" / "both_0.mcap"))]
    assert a == b and len(a) == 60
    os.remove(tmp_path / "both" / "metadata.yaml")   # killed before close: found by its file name
    assert bag_info(str(tmp_path / "both")).message_count == 60
    with pytest.raises(BagError, match="holds no .mcap file"):
        bag_info(str(tmp_path))


def test_a_full_disk_at_metadata_yaml_leaves_the_closed_mcap_whole(tmp_path, monkeypatch):
    w = _writer(tmp_path / "late")
    _record(w, 50)
    real_open = open

    def no_room_for_yaml(path, mode="r", *args, **kw):
        if str(path).endswith(".tmp"):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real_open(path, mode, *args, **kw)
    monkeypatch.setattr(bagfile, "open", no_room_for_yaml, raising=False)
    with pytest.raises(BagError, match="metadata.yaml failed: No space left on device; the MCAP files are complete"):
        w.finish()
    monkeypatch.undo()
    assert not w.abandoned and bag_info(str(tmp_path / "late" / "late_0.mcap")).complete
    result = recover(str(tmp_path / "late"))     # writes the missing metadata.yaml in place
    assert result["complete"] and result["messages"] == 100 and (tmp_path / "late" / "metadata.yaml").exists()
