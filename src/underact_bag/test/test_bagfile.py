"""The MCAP writer: rosbag2's conventions, time-bounded chunks, recovery, and write errors."""
import os
import struct

import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from underact_bag.bagfile import BagError, BagWriter, header_stamp_ns
from underact_bag.reader import bag_info, iter_decoded, read_summary, scan_records
from underact_bag.recover import recover
from mcap.records import Message

pytestmark = pytest.mark.unit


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
    m.velocity = [1.0, 2.0]
    m.effort = [0.5 * k, 0.0]
    return serialize_message(m)


def _float(v):
    return serialize_message(Float64(data=v))


def _writer(path, **kw):
    kw.setdefault("free_space", lambda d: 10**12)
    return BagWriter(str(path), **kw)


def test_header_stamp_is_read_from_the_cdr_without_decoding():
    assert header_stamp_ns(_state(123)) == 123 * 10_000_000
    big_endian = b"\x00\x00\x00\x00" + struct.pack(">iI", 7, 9) + b"\x00" * 8
    assert header_stamp_ns(big_endian) == 7_000_000_009
    assert header_stamp_ns(b"\x00\x01") is None


def test_a_bag_follows_rosbag2_conventions_and_decodes_to_what_was_written(tmp_path):
    path = tmp_path / "run.mcap"
    w = _writer(path)
    w.add_topic("/joint_states", "sensor_msgs/msg/JointState", "- history: keep_last\n", "RIHS01_ab")
    w.add_topic("/torque_command", "std_msgs/msg/Float64", "")
    for k in range(50):
        w.write("/joint_states", _state(k), log_time=10**18 + k * 1000, source_time=5 + k)
        w.write("/torque_command", _float(k + 0.5), log_time=10**18 + k * 1000 + 1, source_time=7 + k, sequence=k)
    w.add_metadata("underact.run", {"scenario": "t", "rate": 100})
    w.finish()
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert summary.statistics.message_count == 100
        assert {c.compression for c in summary.chunk_indexes} == {"zstd"}
        schemas = {s.name: s for s in summary.schemas.values()}
        assert set(schemas) == {"sensor_msgs/msg/JointState", "std_msgs/msg/Float64"}
        assert all(s.encoding == "ros2msg" for s in schemas.values())
        channels = {c.topic: c for c in summary.channels.values()}
        assert channels["/joint_states"].message_encoding == "cdr"
        assert channels["/joint_states"].metadata == {"offered_qos_profiles": "- history: keep_last\n",
                                                     "topic_type_hash": "RIHS01_ab"}
        assert channels["/torque_command"].metadata == {"offered_qos_profiles": ""}
        seen = {"/joint_states": [], "/torque_command": []}
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            seen[channel.topic].append((message.log_time, message.publish_time, message.sequence, decoded))
    for k, (log_time, publish_time, _, m) in enumerate(seen["/joint_states"]):
        assert log_time == 10**18 + k * 1000
        assert publish_time == k * 10_000_000            # the header stamp
        assert list(m.position) == [0.001 * k, -0.002 * k] and m.effort[0] == 0.5 * k
    for k, (log_time, publish_time, seq, m) in enumerate(seen["/torque_command"]):
        assert publish_time == 7 + k and seq == k        # no header: the source time
        assert m.data == k + 0.5
    assert bag_info(str(path)).metadata["underact.run"] == {"scenario": "t", "rate": "100"}


def test_a_chunk_reaches_the_disk_once_its_oldest_message_is_chunk_interval_old(tmp_path):
    clock = FakeClock()
    path = tmp_path / "open.mcap"
    w = _writer(path, chunk_interval=0.5, clock=clock)
    w.add_topic("/torque_command", "std_msgs/msg/Float64")

    def on_disk():
        return sum(isinstance(r, Message) for r in scan_records(str(path)))

    for k in range(10):
        clock.now = 0.04 * k
        w.write("/torque_command", _float(k), log_time=k)
        w.tick()
    assert on_disk() == 0                 # 0.36 s old: still in the open chunk
    clock.now = 0.46
    w.tick()                              # the timer's check: closes at 0.9 of the bound
    assert on_disk() == 10
    clock.now = 0.5
    w.write("/torque_command", _float(10), log_time=10)
    clock.now = 1.01                      # no tick: the next write closes the overdue chunk
    w.write("/torque_command", _float(11), log_time=11)
    assert on_disk() == 12
    assert read_summary(str(path)) is None  # never finished: no summary


def test_recovery_keeps_every_message_of_every_complete_chunk_in_order(tmp_path):
    clock = FakeClock()
    path = tmp_path / "killed.mcap"
    w = _writer(path, chunk_interval=0.1, clock=clock)
    w.add_metadata("underact.run", {"scenario": "kill"})
    w.add_topic("/joint_states", "sensor_msgs/msg/JointState")
    ends = []
    for k in range(300):
        clock.now = k * 0.01
        w.write("/joint_states", _state(k), log_time=k)
        if w.oldest_pending_age is None:
            ends.append((os.path.getsize(path), k + 1))  # file size after a chunk, messages in it
    data = open(path, "rb").read()
    assert len(ends) >= 20
    for cut in (ends[3][0], ends[10][0] + 17, ends[-2][0] + 30, len(data)):  # boundaries, inside chunks
        damaged = tmp_path / f"cut{cut}.mcap"
        damaged.write_bytes(data[:cut])
        expected = max(n for size, n in ends if size <= cut)
        result = recover(str(damaged))
        assert result["messages"] == expected
        decoded = list(iter_decoded(result["output"]))
        assert [m.header.stamp.nanosec for _, _, _, m in decoded] == [(k * 10_000_000) % 10**9 for k in range(expected)]
        info = bag_info(result["output"])
        assert info.complete and info.metadata["underact.run"] == {"scenario": "kill"}
        assert "underact.recovered" in info.metadata


def test_recover_leaves_a_complete_bag_alone_and_refuses_to_overwrite(tmp_path):
    path = tmp_path / "ok.mcap"
    w = _writer(path)
    w.add_topic("/torque_command", "std_msgs/msg/Float64")
    w.write("/torque_command", _float(1.0), log_time=1)
    w.finish()
    assert recover(str(path))["complete"] is True
    (tmp_path / "ok.recovered.mcap").write_bytes(b"")
    with pytest.raises(BagError, match="exists already"):
        recover(str(path), force=True)


def test_unwritable_paths_and_existing_files_are_clear_errors(tmp_path):
    with pytest.raises(BagError, match="cannot create bag directory"):
        BagWriter("/proc/no_such_dir/x.mcap")
    (tmp_path / "taken.mcap").write_bytes(b"x")
    with pytest.raises(BagError, match="exists already"):
        _writer(tmp_path / "taken.mcap")
    (tmp_path / "plain_file").write_bytes(b"x")
    with pytest.raises(BagError, match="cannot create bag directory"):
        _writer(tmp_path / "plain_file" / "x.mcap")
    with pytest.raises(BagError, match="cannot write bag"):
        _writer("/proc/self/x.mcap")   # a directory nobody can create files in, root included


def test_a_nearly_full_disk_is_refused_at_start_and_stops_a_recording_cleanly(tmp_path):
    with pytest.raises(BagError, match="KiB free"):
        BagWriter(str(tmp_path / "a.mcap"), min_free_bytes=2**20, free_space=lambda d: 1000)
    free = [10**12]
    w = BagWriter(str(tmp_path / "b.mcap"), min_free_bytes=2**20, free_space=lambda d: free[0])
    w.add_topic("/torque_command", "std_msgs/msg/Float64")
    for k in range(20):
        w.write("/torque_command", _float(k), log_time=k)
    assert w.tick() is None
    free[0] = 1000
    assert "recording stopped" in w.tick()
    with pytest.raises(BagError, match="recording stopped"):
        w.write("/torque_command", _float(99), log_time=99)
    info = bag_info(str(tmp_path / "b.mcap"))
    assert info.complete and info.message_count == 20
