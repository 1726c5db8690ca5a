"""Writing and reading MCAP bags in rosbag2's conventions, without ROS.

Writer: profile 'ros2'; one schema per message type, encoding 'ros2msg', the complete
definition (msgdefs.full_definition); one channel per topic, message encoding 'cdr',
metadata 'offered_qos_profiles' (qos.profiles_to_yaml); messages stored as received
(serialized CDR), log time = receive time, publish time = header stamp or source time.
Chunks are zstd-compressed and closed when they reach `chunk_size` bytes or when their
oldest message is `chunk_interval` seconds old, whichever comes first, so that a writer
killed without warning leaves every message older than that bound in complete chunks on
disk (recover.py rebuilds the summary).  finish() writes the summary and indexes.
"""
from __future__ import annotations

import json
import os
import shutil
import struct
import time

from mcap.writer import CompressionType, IndexType, Writer

from . import __version__
from .msgdefs import first_field_is_header, full_definition

PROFILE = "ros2"
SCHEMA_ENCODING = "ros2msg"
MESSAGE_ENCODING = "cdr"
LIBRARY = f"underact_bag/{__version__}"
COMPRESSIONS = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}

# Names of our metadata records (see docs/recording.md)
RUN_RECORD_PREFIX = "underact."       # underact.<section> records from the run_metadata parameter
RECORDER_RECORD = "underact.recorder"  # the recorder's own parameters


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


class BagWriter:
    """An MCAP file being written.  Not thread safe: call from one thread."""

    def __init__(self, path: str, compression: str = "zstd", chunk_size: int = 1024 * 1024,
                 chunk_interval: float = 0.5, min_free_bytes: int = 16 * 1024 * 1024,
                 clock=time.monotonic, free_space=free_bytes):
        if compression not in COMPRESSIONS:
            raise BagError(f"compression must be one of {sorted(COMPRESSIONS)}, got {compression!r}")
        if not chunk_interval > 0:
            raise BagError(f"chunk interval must be a positive number of seconds, got {chunk_interval!r}")
        self.path = os.path.abspath(path)
        self.chunk_interval = float(chunk_interval)
        self.min_free_bytes = int(min_free_bytes)
        self._clock = clock
        self._free_space = free_space
        directory = os.path.dirname(self.path)
        try:
            os.makedirs(directory, exist_ok=True)
        except OSError as exc:
            raise BagError(f"cannot create bag directory {directory}: {exc.strerror}")
        if os.path.exists(self.path):
            raise BagError(f"bag {self.path} exists already; choose another output")
        try:
            self._stream = open(self.path, "wb")
        except OSError as exc:
            raise BagError(f"cannot write bag {self.path}: {exc.strerror}")
        try:
            free = self._free_space(directory)
        except OSError as exc:
            free = None
            problem = f"cannot check free space in {directory}: {exc.strerror}"
        else:
            problem = None if free >= self.min_free_bytes else (
                f"only {free // 1024} KiB free in {directory}, need at least "
                f"{self.min_free_bytes // 1024} KiB (parameter min_free_mb)")
        if problem:
            self._stream.close()
            os.remove(self.path)
            raise BagError(problem)
        self._writer = Writer(self._stream, chunk_size=chunk_size, compression=COMPRESSIONS[compression],
                              index_types=IndexType.ALL, enable_crcs=True)
        self._schemas = {}      # type name -> schema id
        self._has_header = {}   # type name -> bool
        self._channels = {}     # topic -> (channel id, type name)
        self.message_counts = {}  # topic -> count
        self.first_log_time = None
        self.last_log_time = None
        self._open_since = None   # clock time of the oldest message not yet in a closed chunk
        self.finished = False
        self.failed = None        # text of the error that stopped writing, if any
        self._guard(lambda: self._writer.start(profile=PROFILE, library=LIBRARY))

    # --- writing ---------------------------------------------------------------
    def _guard(self, action):
        if self.failed:
            raise BagError(self.failed)
        try:
            return action()
        except OSError as exc:
            self.failed = f"writing {self.path} failed: {exc.strerror or exc}"
            raise BagError(self.failed)

    def add_topic(self, topic: str, type_name: str, offered_qos_profiles: str = "",
                  type_hash: str = "", definition: str | None = None) -> int:
        """Register a channel (and its type's schema on first use); returns the channel id."""
        if topic in self._channels:
            return self._channels[topic][0]
        if type_name not in self._schemas:
            text = definition if definition is not None else full_definition(type_name)
            self._schemas[type_name] = self._guard(
                lambda: self._writer.register_schema(type_name, SCHEMA_ENCODING, text.encode()))
            try:
                self._has_header[type_name] = first_field_is_header(type_name)
            except LookupError:
                self._has_header[type_name] = False
        metadata = {"offered_qos_profiles": offered_qos_profiles}
        if type_hash:
            metadata["topic_type_hash"] = type_hash
        channel_id = self._guard(lambda: self._writer.register_channel(
            topic=topic, message_encoding=MESSAGE_ENCODING, schema_id=self._schemas[type_name],
            metadata=metadata))
        self._channels[topic] = (channel_id, type_name)
        self.message_counts[topic] = 0
        return channel_id

    def has_topic(self, topic: str) -> bool:
        return topic in self._channels

    def write(self, topic: str, data: bytes, log_time: int, source_time: int | None = None,
              sequence: int = 0):
        """Store one serialized message of a registered topic."""
        channel_id, type_name = self._channels[topic]
        publish_time = None
        if self._has_header.get(type_name):
            publish_time = header_stamp_ns(data)
        if publish_time is None or publish_time < 0:
            publish_time = source_time if source_time is not None else log_time
        self._guard(lambda: self._writer.add_message(channel_id=channel_id, log_time=int(log_time),
                                                     data=bytes(data), publish_time=int(publish_time),
                                                     sequence=int(sequence) & 0xFFFFFFFF))
        self.message_counts[topic] += 1
        if self.first_log_time is None:
            self.first_log_time = log_time
        self.last_log_time = log_time
        now = self._clock()
        if self._open_since is None:
            self._open_since = now
        elif now - self._open_since >= self.chunk_interval:
            self.flush()

    def add_metadata(self, name: str, data: dict):
        """A metadata record; values are turned into strings (JSON for non-strings)."""
        record = {str(k): (v if isinstance(v, str) else json.dumps(v)) for k, v in data.items()}
        self._guard(lambda: self._writer.add_metadata(name, record))
        self._guard(self._stream.flush)

    def flush(self):
        """Close the open chunk and hand everything to the operating system."""
        self._guard(self._writer.flush)
        self._open_since = None

    def tick(self):
        """Call periodically: closes a chunk whose oldest message is about chunk_interval old,
        and stops cleanly (returns an error text) when the disk is nearly full."""
        if self.finished or self.failed:
            return self.failed
        if self._open_since is not None and self._clock() - self._open_since >= 0.9 * self.chunk_interval:
            self.flush()
        try:
            free = self._free_space(os.path.dirname(self.path))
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
        return sum(self.message_counts.values())

    def finish(self):
        """Write the summary and indexes and close the file."""
        if self.finished:
            return
        self.finished = True
        try:
            self._writer.finish()
            self._stream.close()
        except OSError as exc:
            self.failed = f"closing {self.path} failed: {exc.strerror or exc}"
            raise BagError(self.failed + " (run bag_recover on it)")

    def _finish_after_failure(self):
        message = self.failed
        self.failed = None
        try:
            self.finish()
        except BagError:
            pass
        self.failed = message


def default_bag_name(scenario: str, when: float | None = None) -> str:
    """'2024-05-01_12-30-05_<scenario>.mcap', with the scenario made filesystem safe."""
    stamp = time.strftime("%Y-%m-%d_%H-%M-%S", time.localtime(when if when is not None else time.time()))
    safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in scenario.strip()) or "run"
    return f"{stamp}_{safe}.mcap"
