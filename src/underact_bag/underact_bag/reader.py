"""Reading bags without ROS: summary, metadata records, messages (raw or decoded).

Every function takes a bag directory (rosbag2's layout: metadata.yaml and <name>_<i>.mcap,
read in the order metadata.yaml lists them, or by index when a killed recorder left no
metadata.yaml) or a bare MCAP file.

Decoding uses mcap-ros2-support, which rebuilds each type from the ros2msg schema stored in
the file: no ROS installation, no rclpy, and a check that the schemas are complete.
"""
from __future__ import annotations

import heapq
import json
import os
import re
import sys
from dataclasses import dataclass, field

from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk

from .bagfile import BagError, RUN_RECORD_PREFIX
from .rosbag2_metadata import METADATA_FILE, load_metadata_yaml


@dataclass
class BagInfo:
    path: str
    complete: bool                       # every file has a summary (cleanly closed)
    message_count: int
    start_ns: int
    end_ns: int
    topics: dict = field(default_factory=dict)   # topic -> {type, count, offered_qos_profiles}
    metadata: dict = field(default_factory=dict)  # record name -> {key: value}
    files: list = field(default_factory=list)     # the MCAP files read
    rosbag2: dict | None = None                   # metadata.yaml's bagfile information, if any


def _index_of(name: str) -> int:
    match = re.search(r"_(\d+)\.mcap$", name)
    return int(match.group(1)) if match else -1


def bag_files(path: str) -> list:
    """The MCAP files of a bag directory (or [path] for a file), in recording order."""
    if os.path.isdir(path):
        meta = os.path.join(path, METADATA_FILE)
        if os.path.isfile(meta):
            try:
                names = [os.path.basename(p) for p in load_metadata_yaml(meta).get("relative_file_paths", [])]
            except (ValueError, OSError) as exc:
                raise BagError(f"cannot read {meta}: {exc}")
            except Exception as exc:  # YAML syntax
                raise BagError(f"cannot read {meta}: {str(exc).splitlines()[0]}")
            missing = [n for n in names if not os.path.isfile(os.path.join(path, n))]
            if missing:
                raise BagError(f"bag {path}: files listed in {METADATA_FILE} are missing: {', '.join(missing)}")
            if names:
                return [os.path.join(path, n) for n in names]
        names = sorted((n for n in os.listdir(path) if n.endswith(".mcap")), key=lambda n: (_index_of(n), n))
        if not names:
            raise BagError(f"bag directory {path} holds no .mcap file")
        return [os.path.join(path, n) for n in names]
    if not os.path.exists(path):
        raise BagError(f"cannot read bag {path}: No such file or directory")
    return [path]


def rosbag2_info(path: str):
    """metadata.yaml's bagfile information of a bag directory, or None."""
    meta = os.path.join(path, METADATA_FILE)
    if os.path.isdir(path) and os.path.isfile(meta):
        try:
            return load_metadata_yaml(meta)
        except Exception:
            return None
    return None


def _open(path: str):
    try:
        return open(path, "rb")
    except OSError as exc:
        raise BagError(f"cannot read bag {path}: {exc.strerror}")


def read_summary(path: str):
    """The summary of a cleanly closed MCAP file, or None if it has none (killed writer); for a
    bag directory, of its first file."""
    path = bag_files(path)[0]
    with _open(path) as f:
        try:
            return make_reader(f).get_summary()
        except (McapError, EOFError, ValueError, OSError, Exception):
            return None


def scan_records(path: str, on_error=None):
    """Every complete record of a possibly truncated MCAP file, in file order (chunks opened).
    For a bag directory: of each file in turn (ids are per file).

    A truncated or corrupt tail ends the scan of a file; on_error, if given, receives its text.
    """
    files = bag_files(path)
    if len(files) > 1 or files[0] != path:
        for one in files:
            yield from scan_records(one, on_error)
        return
    with _open(path) as f:
        reader = StreamReader(f, skip_magic=False, emit_chunks=True)
        try:
            for record in reader.records:
                if isinstance(record, Chunk):
                    try:
                        chunk_records = breakup_chunk(record, validate_crc=True)
                    except Exception as exc:  # a damaged chunk: stop, everything before is kept
                        if on_error:
                            on_error(f"damaged chunk: {exc}")
                        return
                    yield from chunk_records
                else:
                    yield record
        except Exception as exc:
            if on_error:
                on_error(f"file ends inside a record ({type(exc).__name__}): everything before it was read")


def bag_info(path: str) -> BagInfo:
    """Topics, counts, time range and metadata records of a bag directory or file; works on
    killed (unsummarised) files too."""
    files = bag_files(path)
    parts = [_file_info(f) for f in files]
    if len(parts) == 1 and files[0] == path:
        return parts[0]
    info = BagInfo(path, all(p.complete for p in parts), sum(p.message_count for p in parts),
                   min((p.start_ns for p in parts if p.message_count), default=0),
                   max((p.end_ns for p in parts if p.message_count), default=0), files=files,
                   rosbag2=rosbag2_info(path))
    for part in parts:
        for topic, entry in part.topics.items():
            merged = info.topics.setdefault(topic, dict(entry, count=0))
            merged["count"] += entry["count"]
        for name, record in part.metadata.items():
            info.metadata.setdefault(name, record)
    return info


def _file_info(path: str) -> BagInfo:
    summary = read_summary(path)
    if summary is not None and summary.statistics is not None:
        stats = summary.statistics
        topics = {}
        for cid, ch in summary.channels.items():
            schema = summary.schemas.get(ch.schema_id)
            topics[ch.topic] = {"type": schema.name if schema else "",
                                "count": stats.channel_message_counts.get(cid, 0),
                                "offered_qos_profiles": ch.metadata.get("offered_qos_profiles", ""),
                                "type_description_hash": ch.metadata.get("topic_type_hash", "")}
        info = BagInfo(path, True, stats.message_count, stats.message_start_time,
                       stats.message_end_time, topics, files=[path])
        with _open(path) as f:
            for record in make_reader(f).iter_metadata():
                info.metadata[record.name] = dict(record.metadata)
        return info
    schemas, channels, topics = {}, {}, {}
    count, start, end = 0, None, None
    metadata = {}
    for record in scan_records(path):
        if isinstance(record, Schema):
            schemas[record.id] = record
        elif isinstance(record, Channel):
            channels[record.id] = record
            schema = schemas.get(record.schema_id)
            topics.setdefault(record.topic, {"type": schema.name if schema else "", "count": 0,
                                             "offered_qos_profiles": record.metadata.get("offered_qos_profiles", ""),
                                             "type_description_hash": record.metadata.get("topic_type_hash", "")})
        elif isinstance(record, Message):
            count += 1
            topics[channels[record.channel_id].topic]["count"] += 1
            start = record.log_time if start is None else min(start, record.log_time)
            end = record.log_time if end is None else max(end, record.log_time)
        elif isinstance(record, Metadata):
            metadata[record.name] = dict(record.metadata)
    return BagInfo(path, False, count, start or 0, end or 0, topics, metadata, files=[path])


def iter_raw(path: str, topics=None):
    """(schema, channel, message) in log time order, from a bag directory or file, complete or
    not (a file without summary is scanned).  Channel ids are per file."""
    files = bag_files(path)
    if len(files) == 1:
        yield from _iter_raw_file(files[0], topics)
        return
    streams = [((m.log_time, i, n, s, c, m) for n, (s, c, m) in enumerate(_iter_raw_file(f, topics)))
               for i, f in enumerate(files)]
    for _, _, _, schema, channel, message in heapq.merge(*streams, key=lambda item: item[:3]):
        yield schema, channel, message


def _iter_raw_file(path: str, topics=None):
    if read_summary(path) is None:
        schemas, channels, pending = {}, {}, []
        for record in scan_records(path):
            if isinstance(record, Schema):
                schemas[record.id] = record
            elif isinstance(record, Channel):
                channels[record.id] = record
            elif isinstance(record, Message):
                ch = channels[record.channel_id]
                if topics is None or ch.topic in topics:
                    pending.append((schemas.get(ch.schema_id), ch, record))
        pending.sort(key=lambda item: item[2].log_time)
        yield from pending
        return
    with _open(path) as f:
        yield from make_reader(f).iter_messages(topics=topics, log_time_order=True)


def iter_decoded(path: str, topics=None):
    """(topic, log_time_ns, publish_time_ns, decoded message) using mcap-ros2-support."""
    from mcap_ros2.decoder import DecoderFactory
    factory = DecoderFactory()
    decoders = {}
    for schema, channel, message in iter_raw(path, topics):
        key = (channel.topic, schema.name if schema else None, schema.data if schema else None)
        decoder = decoders.get(key)
        if decoder is None:
            decoder = factory.decoder_for(channel.message_encoding, schema)
            if decoder is None:
                raise BagError(f"{path}: topic {channel.topic} has no ros2msg/cdr schema to decode it")
            decoders[key] = decoder
        yield channel.topic, message.log_time, message.publish_time, decoder(message.data)


def run_metadata(info: BagInfo) -> dict:
    """The run's sections ({section: {key: value}}) from underact.<section> records; values that
    are JSON are decoded."""
    out = {}
    for name, record in info.metadata.items():
        if not name.startswith(RUN_RECORD_PREFIX):
            continue
        section = {}
        for key, value in record.items():
            try:
                section[key] = json.loads(value)
            except (TypeError, ValueError):
                section[key] = value
        out[name[len(RUN_RECORD_PREFIX):]] = section
    return out


class Progress:
    """A one-line progress count on stderr for long files (only when stderr is a terminal, or forced)."""

    def __init__(self, total: int, label: str, enabled: bool | None = None, every: int = 20000):
        self.total = max(int(total), 1)
        self.label = label
        self.enabled = sys.stderr.isatty() if enabled is None else enabled
        self.every = every
        self.done = 0

    def step(self, n: int = 1):
        self.done += n
        if self.enabled and self.done % self.every < n:
            print(f"\r{self.label}: {self.done}/{self.total} messages ({100 * self.done // self.total} %)",
                  end="", file=sys.stderr, flush=True)

    def close(self):
        if self.enabled:
            print(f"\r{self.label}: {self.done}/{self.total} messages (100 %)", file=sys.stderr, flush=True)
