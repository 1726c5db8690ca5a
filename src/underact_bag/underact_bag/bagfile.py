"""Writing bags in rosbag2's conventions, without ROS.

A bag is either a rosbag2 **bag directory** `<name>/` holding `metadata.yaml` (rosbag2's
Jazzy format, version 9) and the MCAP files `<name>_0.mcap`, `<name>_1.mcap`, ... (split by
size or duration, as `ros2 bag record --max-bag-size/--max-bag-duration` does), or a **bare
MCAP file** when the path given ends in `.mcap`.

Each MCAP file: profile 'ros2'; one schema per message type, encoding 'ros2msg', the complete
definition (msgdefs.full_definition); one channel per topic, message encoding 'cdr',
metadata 'offered_qos_profiles' (qos.profiles_to_yaml); messages stored as received
(serialized CDR), log time = receive time, publish time = header stamp or source time;
at close, the `rosbag2` metadata record (`serialized_metadata`, `ROS_DISTRO`) that rosbag2's
MCAP storage writes.
Chunks are zstd-compressed and closed when they reach `chunk_size` bytes or when their
oldest message is `chunk_interval` seconds old, whichever comes first, so that a writer
killed without warning leaves every message older than that bound in complete chunks on
disk (recover.py rebuilds the summary).  finish() writes the summary and indexes.

Writes go to the operating system as soon as a chunk is complete (no user-space buffer), so
the writer always knows which messages are in complete chunks on disk.  When a write fails
(a full disk, an I/O error) the file is cut back to its last complete chunk and closed, and
`message_counts` says what it holds.
"""
from __future__ import annotations

import errno
import json
import os
import shutil
import struct
import time

from mcap.writer import CompressionType, IndexType, Writer

from . import __version__
from .msgdefs import first_field_is_header, full_definition
from .rosbag2_metadata import (METADATA_FILE, ROS_DISTRO, ROSBAG2_RECORD, bag_metadata,
                               dump_metadata_yaml, serialized_metadata)

PROFILE = "ros2"
SCHEMA_ENCODING = "ros2msg"
MESSAGE_ENCODING = "cdr"
LIBRARY = f"underact_bag/{__version__}"
COMPRESSIONS = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}
MCAP_SUFFIX = ".mcap"

# Names of our metadata records (see docs/reference/bag-format.md)
RUN_RECORD_PREFIX = "underact."       # underact.<section> records from the run_metadata parameter
RECORDER_RECORD = "underact.recorder"  # the recorder's own parameters



METADATA_RESERVE_FILE = ".metadata.yaml.reserve"
METADATA_RESERVE_BYTES = 64 * 1024    # metadata.yaml of a bag with a few dozen topics is ~10 KiB


def reserve_metadata_space(directory: str):
    """Set room aside in a new bag directory for its final metadata.yaml, so that a recorder
    stopped by a full disk can still write it (release_metadata_space frees it first)."""
    try:
        with open(os.path.join(directory, METADATA_RESERVE_FILE), "wb", buffering=0) as f:
            f.write(bytes(METADATA_RESERVE_BYTES))
    except OSError:
        release_metadata_space(directory)    # no room even for that: go on without it


def release_metadata_space(directory: str):
    try:
        os.unlink(os.path.join(directory, METADATA_RESERVE_FILE))
    except OSError:
        pass

class BagError(RuntimeError):
    """A bag that cannot be written or read; the text says which file and why."""


def header_stamp_ns(data: bytes):
    """The header stamp of a serialized message whose first field is a std_msgs/Header.

    CDR: 4 encapsulation bytes (byte 1 is 0x01 for little endian), then int32 sec and
    uint32 nanosec.  None if the buffer is too short.
    """
    if len(data) < 12:
        return None
    fmt = "<iI" if data[1] & 0x01 else ">iI"
    sec, nanosec = struct.unpack_from(fmt, data, 4)
    return sec * 1_000_000_000 + nanosec


def free_bytes(path: str) -> int:
    return shutil.disk_usage(path).free


def is_bare_file_path(path: str) -> bool:
    """A path ending in .mcap is written as one bare MCAP file, anything else as a bag directory."""
    return str(path).endswith(MCAP_SUFFIX)


def split_file_name(bag_dir: str, index: int) -> str:
    """rosbag2's name of the index-th file of bag directory `bag_dir`: <name>_<index>.mcap."""
    return f"{os.path.basename(os.path.normpath(bag_dir))}_{index}{MCAP_SUFFIX}"


class _Sink:
    """The stream under the MCAP writer: each write reaches the operating system whole at
    once, or raises OSError; `position` counts the bytes written."""

    def __init__(self, raw):
        self.raw = raw
        self.position = 0

    def write(self, data) -> int:
        view = memoryview(data).cast("B")
        size = len(view)
        while view:
            n = self.raw.write(view)
            if not n:
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
            view = view[n:]
        self.position += size
        return size

    def tell(self) -> int:
        return self.position

    def flush(self):
        pass

    def close(self):
        self.raw.close()


def _chunk_count(writer) -> int:
    """How many chunks an mcap Writer has written (its statistics record, kept privately)."""
    return writer._Writer__statistics.chunk_count


class _FileState:
    """What one MCAP file of the bag holds, counting only what is in complete chunks on disk."""

    def __init__(self, path):
        self.path = path
        self.counts = {}          # topic -> messages committed (on disk, in complete chunks)
        self.start_ns = None
        self.end_ns = None

    @property
    def message_count(self):
        return sum(self.counts.values())


DEFAULT_CHUNK_INTERVAL = 0.5     # s: the oldest message of an open chunk is at most this old


class BagWriter:
    """A bag being written (a bag directory, or a bare .mcap file).  Not thread safe: call
    from one thread.

    path: the bag directory, or a file ending in .mcap.  max_bag_size (bytes) and
    max_bag_duration (s) split a bag directory into more files (0: no split).
    """

    def __init__(self, path: str, compression: str = "zstd", chunk_size: int = 1024 * 1024,
                 chunk_interval: float = DEFAULT_CHUNK_INTERVAL, min_free_bytes: int = 16 * 1024 * 1024,
                 clock=time.monotonic, free_space=free_bytes, max_bag_size: int = 0,
                 max_bag_duration: float = 0.0):
        if compression not in COMPRESSIONS:
            raise BagError(f"compression must be one of {sorted(COMPRESSIONS)}, got {compression!r}")
        if not chunk_interval > 0:
            raise BagError(f"chunk interval must be a positive number of seconds, got {chunk_interval!r}")
        if max_bag_size < 0 or max_bag_duration < 0:
            raise BagError("max bag size and max bag duration must not be negative (0: no split)")
        self.path = os.path.abspath(path)
        self.bare_file = is_bare_file_path(self.path)
        if self.bare_file and (max_bag_size or max_bag_duration):
            raise BagError(f"a bare .mcap file cannot be split; give a bag directory instead of {self.path}")
        self.compression = compression
        self.chunk_size = int(chunk_size)
        self.chunk_interval = float(chunk_interval)
        self.min_free_bytes = int(min_free_bytes)
        self.max_bag_size = int(max_bag_size)
        self.max_bag_duration_ns = int(max_bag_duration * 1e9)
        self._clock = clock
        self._free_space = free_space
        self.directory = os.path.dirname(self.path) if self.bare_file else self.path
        parent = os.path.dirname(self.path)
        try:
            os.makedirs(parent, exist_ok=True)
        except OSError as exc:
            raise BagError(f"cannot create bag directory {parent}: {exc.strerror}")
        if os.path.exists(self.path):
            raise BagError(f"bag {self.path} exists already; choose another output")
        if not self.bare_file:
            try:
                os.mkdir(self.path)
            except OSError as exc:
                raise BagError(f"cannot write bag {self.path}: {exc.strerror}")
        self._schemas_text = {}   # type name -> definition text
        self._has_header = {}     # type name -> bool
        self._topics = {}         # topic -> (type name, offered_qos_profiles, type hash), in order
        self._metadata_records = []  # (name, record) written into every file
        self.files = []           # _FileState of every file, the last one open
        self.message_counts = {}  # topic -> messages in complete chunks on disk (all files)
        self.first_log_time = None
        self.last_log_time = None
        self._open_since = None   # clock time of the oldest message not yet in a closed chunk
        self.finished = False
        self.failed = None        # text of the error that stopped writing, if any
        self.abandoned = False    # a write error cut the file back to its complete chunks, no summary
        self._open_file(first=True)
        try:
            free = self._free_space(parent)
        except OSError as exc:
            problem = f"cannot check free space in {parent}: {exc.strerror}"
        else:
            problem = None if free >= self.min_free_bytes else (
                f"only {free // 1024} KiB free in {parent}, need at least "
                f"{self.min_free_bytes // 1024} KiB (parameter min_free_mb)")
        if problem:   # refused before anything is recorded: leave nothing behind
            self._sink.close()
            os.remove(self.file_path)
            if not self.bare_file:
                os.rmdir(self.path)
            raise BagError(problem)
        if not self.bare_file:
            reserve_metadata_space(self.path)

    # --- files -----------------------------------------------------------------
    @property
    def file_path(self) -> str:
        """The MCAP file being written."""
        return self.files[-1].path

    def _open_file(self, first=False):
        index = len(self.files)
        path = self.path if self.bare_file else os.path.join(self.path, split_file_name(self.path, index))
        try:
            raw = open(path, "xb", buffering=0)
        except OSError as exc:
            if first and not self.bare_file:
                os.rmdir(self.path)
            raise BagError(f"cannot write bag {path}: {exc.strerror}")
        self._sink = _Sink(raw)
        self.files.append(_FileState(path))
        self._pending = {}            # topic -> messages not yet in a complete chunk on disk
        self._pending_times = None    # (min, max) log time of those
        self._committed_position = 0  # file offset after the last complete record
        self._chunks_seen = 0         # chunks the MCAP writer has written to this file
        self._schemas = {}            # type name -> schema id in this file
        self._channels = {}           # topic -> (channel id, type name) in this file
        self._writer = Writer(self._sink, chunk_size=self.chunk_size, compression=COMPRESSIONS[self.compression],
                              index_types=IndexType.ALL, enable_crcs=True)
        self._guard(lambda: self._writer.start(profile=PROFILE, library=LIBRARY))
        for topic, (type_name, qos, type_hash) in self._topics.items():
            self._register(topic, type_name, qos, type_hash)
        for name, record in self._metadata_records:
            self._guard(lambda: self._writer.add_metadata(name, record))

    def _settle(self):
        """After an MCAP writer call that returned: the file ends with a complete record, and
        if a chunk was written, every pending message is in it."""
        self._committed_position = self._sink.position
        chunks = _chunk_count(self._writer)
        if chunks != self._chunks_seen:
            self._chunks_seen = chunks
            self._commit()
            self._open_since = None

    def _commit(self):
        """The pending messages are on disk in a complete chunk."""
        state = self.files[-1]
        for topic, n in self._pending.items():
            state.counts[topic] = state.counts.get(topic, 0) + n
            self.message_counts[topic] = self.message_counts.get(topic, 0) + n
        if self._pending_times is not None:
            lo, hi = self._pending_times
            state.start_ns = lo if state.start_ns is None else min(state.start_ns, lo)
            state.end_ns = hi if state.end_ns is None else max(state.end_ns, hi)
        self._pending = {}
        self._pending_times = None

    def _close_file(self):
        """The rosbag2 record, summary and indexes of the open file; then close it."""
        self._writer.flush()
        self._settle()
        self._writer.add_metadata(ROSBAG2_RECORD, {
            "serialized_metadata": serialized_metadata(self.metadata()), "ROS_DISTRO": ROS_DISTRO})
        self._writer.finish()
        self._sink.close()

    # --- writing ---------------------------------------------------------------
    def _guard(self, action):
        if self.failed:
            raise BagError(self.failed)
        try:
            result = action()
        except OSError as exc:
            self.failed = f"writing {self.file_path} failed: {exc.strerror or exc}"
            self._abandon()
            raise BagError(self.failed)
        self._settle()
        return result

    def _abandon(self):
        """After a write error: cut the file back to its last complete chunk and close it, so that
        it holds exactly the messages counted in message_counts; write what metadata fits."""
        self.finished = True
        self.abandoned = True
        self._pending = {}
        self._pending_times = None
        if not self._sink.raw.closed:   # a file already closed whole is left as it is
            try:
                os.ftruncate(self._sink.raw.fileno(), self._committed_position)
            except OSError:
                pass
            try:
                self._sink.close()
            except OSError:
                pass
        if not self.bare_file:
            try:
                self._write_metadata_yaml(final=True)
            except OSError as exc:
                self.failed += f"; {METADATA_FILE} not written ({exc.strerror}): run bag_recover on the bag"

    def _register(self, topic, type_name, qos, type_hash):
        if type_name not in self._schemas:
            text = self._schemas_text[type_name]
            self._schemas[type_name] = self._guard(
                lambda: self._writer.register_schema(type_name, SCHEMA_ENCODING, text.encode()))
        metadata = {"offered_qos_profiles": qos}
        if type_hash:
            metadata["topic_type_hash"] = type_hash
        channel_id = self._guard(lambda: self._writer.register_channel(
            topic=topic, message_encoding=MESSAGE_ENCODING, schema_id=self._schemas[type_name],
            metadata=metadata))
        self._channels[topic] = (channel_id, type_name)
        return channel_id

    def add_topic(self, topic: str, type_name: str, offered_qos_profiles: str = "",
                  type_hash: str = "", definition: str | None = None) -> int:
        """Register a channel (and its type's schema on first use); returns the channel id."""
        if topic in self._channels:
            return self._channels[topic][0]
        if type_name not in self._schemas_text:
            self._schemas_text[type_name] = definition if definition is not None else full_definition(type_name)
            try:
                self._has_header[type_name] = first_field_is_header(type_name)
            except LookupError:
                self._has_header[type_name] = False
        self._topics[topic] = (type_name, offered_qos_profiles, type_hash)
        self.message_counts.setdefault(topic, 0)
        return self._register(topic, type_name, offered_qos_profiles, type_hash)

    def has_topic(self, topic: str) -> bool:
        return topic in self._channels

    def _split_due(self, log_time: int) -> bool:
        if self.bare_file:
            return False
        state = self.files[-1]
        if self.max_bag_size and self._committed_position >= self.max_bag_size and state.message_count:
            return True
        start = state.start_ns if state.start_ns is not None else (
            self._pending_times[0] if self._pending_times else None)
        return bool(self.max_bag_duration_ns and start is not None
                    and log_time - start >= self.max_bag_duration_ns)

    def split(self):
        """Close the open file and go on in the next one (<name>_<i+1>.mcap)."""
        if self.bare_file:
            raise BagError(f"a bare .mcap file cannot be split: {self.path}")
        self._guard(self._close_file)
        self._guard(self._write_metadata_yaml)
        self._open_file()
        self._open_since = None

    def write(self, topic: str, data: bytes, log_time: int, source_time: int | None = None,
              sequence: int = 0):
        """Store one serialized message of a registered topic."""
        if self.failed:
            raise BagError(self.failed)
        if self._split_due(int(log_time)):
            self.split()
        channel_id, type_name = self._channels[topic]
        publish_time = None
        if self._has_header.get(type_name):
            publish_time = header_stamp_ns(data)
        if publish_time is None or publish_time < 0:
            publish_time = source_time if source_time is not None else log_time
        self._pending[topic] = self._pending.get(topic, 0) + 1   # before: a chunk it closes holds it
        lt = int(log_time)
        self._pending_times = (lt, lt) if self._pending_times is None else (
            min(self._pending_times[0], lt), max(self._pending_times[1], lt))
        self._guard(lambda: self._writer.add_message(channel_id=channel_id, log_time=lt,
                                                     data=bytes(data), publish_time=int(publish_time),
                                                     sequence=int(sequence) & 0xFFFFFFFF))
        if self.first_log_time is None:
            self.first_log_time = log_time
        self.last_log_time = log_time
        now = self._clock()
        if self._open_since is None:
            self._open_since = now
        elif now - self._open_since >= self.chunk_interval:
            self.flush()

    def add_metadata(self, name: str, data: dict):
        """A metadata record; values are turned into strings (JSON for non-strings).  It is
        written into every file of a split bag."""
        record = {str(k): (v if isinstance(v, str) else json.dumps(v)) for k, v in data.items()}
        self._metadata_records.append((name, record))
        self._guard(lambda: self._writer.add_metadata(name, record))

    def flush(self):
        """Close the open chunk and hand everything to the operating system."""
        self._guard(self._writer.flush)
        self._open_since = None

    def tick(self):
        """Call periodically: closes a chunk whose oldest message is about chunk_interval old,
        and stops cleanly when the disk is nearly full.  Returns the text of the error that
        stopped writing (a write error too: the file is then closed with what is on disk), or None."""
        if self.finished or self.failed:
            return self.failed
        try:
            if self._open_since is not None and self._clock() - self._open_since >= 0.9 * self.chunk_interval:
                self.flush()
        except BagError:
            return self.failed
        try:
            free = self._free_space(self.directory)
        except OSError:
            free = None
        if free is not None and free < self.min_free_bytes:
            self.failed = (f"only {free // 1024} KiB left on the disk of {self.path}: recording stopped "
                           f"and the bag closed")
            self._finish_after_failure()
        return self.failed

    @property
    def oldest_pending_age(self):
        return None if self._open_since is None else self._clock() - self._open_since

    @property
    def message_count(self) -> int:
        """Messages in complete chunks on disk (after finish(): every message written)."""
        return sum(self.message_counts.values())

    @property
    def pending_count(self) -> int:
        """Messages accepted but not yet in a complete chunk on disk."""
        return sum(self._pending.values())

    # --- metadata.yaml -----------------------------------------------------------
    def metadata(self) -> dict:
        """rosbag2's bag metadata (version 9) of what is on disk."""
        files = [{"path": os.path.basename(f.path), "start_ns": f.start_ns, "end_ns": f.end_ns,
                  "message_count": f.message_count} for f in self.files]
        topics = [{"name": t, "type": type_name, "offered_qos_profiles": qos, "type_description_hash": h,
                   "message_count": self.message_counts.get(t, 0)}
                  for t, (type_name, qos, h) in self._topics.items()]
        return bag_metadata(files, topics)

    def _write_metadata_yaml(self, final: bool = False):
        if self.bare_file:
            return
        if final:     # the room set aside at the start: metadata.yaml fits even on a full disk
            release_metadata_space(self.path)
        target = os.path.join(self.path, METADATA_FILE)
        text = dump_metadata_yaml(self.metadata())
        temporary = target + ".tmp"
        with open(temporary, "w") as f:
            f.write(text)
        os.replace(temporary, target)

    def finish(self):
        """Write the summary and indexes, close the file, and write metadata.yaml."""
        if self.finished:
            return
        self.finished = True
        try:
            self._close_file()
        except OSError as exc:
            self.failed = f"closing {self.file_path} failed: {exc.strerror or exc}"
            self._abandon()
            raise BagError(self.failed + " (run bag_recover on it)")
        try:
            self._write_metadata_yaml(final=True)
        except OSError as exc:
            self.failed = (f"writing {os.path.join(self.path, METADATA_FILE)} failed: {exc.strerror or exc}; "
                           "the MCAP files are complete (bag_recover writes it)")
            raise BagError(self.failed)

    def _finish_after_failure(self):
        message = self.failed
        self.failed = None
        try:
            self.finish()
        except BagError:
            pass
        self.failed = message


def default_bag_name(scenario: str, when: float | None = None, suffix: str = MCAP_SUFFIX) -> str:
    """'2024-05-01_12-30-05_<scenario>.mcap' (suffix '' : the bag directory's name), with the
    scenario made filesystem safe."""
    stamp = time.strftime("%Y-%m-%d_%H-%M-%S", time.localtime(when if when is not None else time.time()))
    safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in scenario.strip()) or "run"
    return f"{stamp}_{safe}{suffix}"
