"""bag_recover: rebuild a complete bag from one whose writer was killed, and write its
rosbag2 metadata.yaml (as `ros2 bag reindex` does).

Reads every complete record of each damaged file in order (schemas, channels, metadata and
the messages of every complete chunk) and writes them to a new, cleanly closed MCAP with a
summary, indexes and the rosbag2 record.  The recorder closes a chunk at least every
`chunk_interval` seconds, so what is lost is at most the last interval before the kill.

- a bare file BAG.mcap: writes BAG.recovered.mcap;
- a bag directory BAG/: writes BAG.recovered/ (every file rewritten, metadata.yaml); when
  every file is complete and only metadata.yaml is missing, writes metadata.yaml in place.
The source is never changed, except for that metadata.yaml.

usage: bag_recover BAG [-o OUTPUT] [--force]
"""
from __future__ import annotations

import argparse
import contextlib
import os
import sys

from mcap.records import Channel, Message, Metadata, Schema
from mcap.writer import CompressionType, IndexType, Writer

from .bagfile import LIBRARY, PROFILE, BagError, split_file_name
from .reader import _file_info, bag_files, read_summary, scan_records
from .rosbag2_metadata import (METADATA_FILE, ROS_DISTRO, ROSBAG2_RECORD, bag_metadata,
                               dump_metadata_yaml, serialized_metadata)

RECOVERED_RECORD = "underact.recovered"


def recovered_path(path: str) -> str:
    path = os.path.normpath(path)
    if os.path.isdir(path):
        return f"{path}.recovered"
    stem, ext = os.path.splitext(path)
    return f"{stem}.recovered{ext or '.mcap'}"


class _Tally:
    """What the files written so far hold, for metadata.yaml and the rosbag2 records."""

    def __init__(self):
        self.files = []     # {path, start_ns, end_ns, message_count}
        self.topics = {}    # name -> {name, type, offered_qos_profiles, type_description_hash, message_count}

    def metadata(self, extra_file=None, extra_counts=None):
        files = self.files + ([extra_file] if extra_file else [])
        topics = {k: dict(v) for k, v in self.topics.items()}
        for name, entry in (extra_counts or {}).items():
            topics.setdefault(name, dict(entry, message_count=0))["message_count"] += entry["message_count"]
        return bag_metadata(files, list(topics.values()))

    def add(self, file_entry, counts):
        self.files.append(file_entry)
        for name, entry in counts.items():
            self.topics.setdefault(name, dict(entry, message_count=0))["message_count"] += entry["message_count"]


def _recover_file(source: str, output: str, tally: _Tally) -> dict:
    notes = []
    schemas, channels = {}, {}      # old id -> new id
    channel_topic = {}              # new id -> topic entry
    counts = {}                     # topic -> entry with message_count
    start = end = None
    messages = 0
    metadata = []
    stream = open(output, "xb")      # an OSError is the caller's (recover: one line, nothing left)
    with stream:
        writer = Writer(stream, compression=CompressionType.ZSTD, index_types=IndexType.ALL)
        writer.start(profile=PROFILE, library=LIBRARY)
        schema_names = {}
        for record in scan_records(source, on_error=notes.append):
            if isinstance(record, Schema):
                if record.id not in schemas:
                    schemas[record.id] = writer.register_schema(record.name, record.encoding, record.data)
                    schema_names[record.id] = record.name
            elif isinstance(record, Channel):
                if record.id not in channels:
                    new_id = writer.register_channel(record.topic, record.message_encoding,
                                                     schemas.get(record.schema_id, 0), dict(record.metadata))
                    channels[record.id] = new_id
                    channel_topic[new_id] = record.topic
                    counts.setdefault(record.topic, {
                        "name": record.topic, "type": schema_names.get(record.schema_id, ""),
                        "offered_qos_profiles": record.metadata.get("offered_qos_profiles", ""),
                        "type_description_hash": record.metadata.get("topic_type_hash", ""),
                        "message_count": 0})
            elif isinstance(record, Message):
                new_id = channels.get(record.channel_id)
                if new_id is None:
                    continue
                writer.add_message(new_id, record.log_time, record.data, record.publish_time, record.sequence)
                counts[channel_topic[new_id]]["message_count"] += 1
                start = record.log_time if start is None else min(start, record.log_time)
                end = record.log_time if end is None else max(end, record.log_time)
                messages += 1
            elif isinstance(record, Metadata):
                if record.name != ROSBAG2_RECORD:
                    metadata.append(record)
        for record in metadata:
            writer.add_metadata(record.name, dict(record.metadata))
        note = notes[0] if notes else "file ended cleanly between records"
        writer.add_metadata(RECOVERED_RECORD, {"source": os.path.basename(source), "note": note,
                                               "messages": str(messages)})
        file_entry = {"path": os.path.basename(output), "start_ns": start, "end_ns": end, "message_count": messages}
        writer.add_metadata(ROSBAG2_RECORD, {
            "serialized_metadata": serialized_metadata(tally.metadata(file_entry, counts)), "ROS_DISTRO": ROS_DISTRO})
        writer.finish()
    tally.add(file_entry, counts)
    return {"messages": messages, "note": note}


def _tally_complete_files(files) -> _Tally:
    tally = _Tally()
    for path in files:
        info = _file_info(path)
        counts = {t: {"name": t, "type": e["type"], "offered_qos_profiles": e["offered_qos_profiles"],
                      "type_description_hash": e.get("type_description_hash", ""), "message_count": e["count"]}
                  for t, e in info.topics.items()}
        tally.add({"path": os.path.basename(path), "start_ns": info.start_ns, "end_ns": info.end_ns,
                   "message_count": info.message_count}, counts)
    return tally


def write_metadata_yaml(directory: str, metadata: dict) -> str:
    from .bagfile import release_metadata_space
    release_metadata_space(directory)     # the room a killed recorder set aside for it
    target = os.path.join(directory, METADATA_FILE)
    with open(target + ".tmp", "w") as f:
        f.write(dump_metadata_yaml(metadata))
    os.replace(target + ".tmp", target)
    return target


def _temporary(output: str) -> str:
    """Where the recovered bag is written until it is complete: beside `output`, so that the
    rename that completes it stays on one file system."""
    head, tail = os.path.split(os.path.abspath(output))
    return os.path.join(head, f".{tail}.partial-{os.getpid()}")


def _write_error(output: str, exc: OSError) -> BagError:
    """One line for a write that failed; a full disk says so, with what is free there."""
    import errno
    import shutil
    where = os.path.dirname(os.path.abspath(output))
    if exc.errno in (errno.ENOSPC, errno.EDQUOT):
        try:
            free = f"{shutil.disk_usage(where).free / 2**20:.1f} MiB free"
        except OSError:
            free = "no room"
        return BagError(f"cannot write {output}: the disk of {where} is full ({free}); nothing was written, "
                        f"free some space or choose another disk with -o")
    return BagError(f"cannot write {output}: {exc.strerror or exc}; nothing was written")


@contextlib.contextmanager
def _written_atomically(output: str):
    """The temporary path to write `output` under: renamed to `output` when the block ends,
    removed if it fails (a failed write becomes one BagError), so a failure leaves nothing."""
    partial = _temporary(output)
    try:
        yield partial
        os.rename(partial, output)
    except OSError as exc:
        _remove(partial)
        raise _write_error(output, exc) from None
    except BaseException:
        _remove(partial)
        raise


def _remove(path: str):
    import shutil
    if os.path.isdir(path):
        shutil.rmtree(path, ignore_errors=True)
    else:
        try:
            os.remove(path)
        except OSError:
            pass


def recover(path: str, output: str | None = None, force: bool = False) -> dict:
    """Write the readable part of `path` (a file or a bag directory) to `output`; returns
    {output, complete, messages, note} (output None when nothing had to be written)."""
    if not os.path.exists(path):
        raise BagError(f"no bag {path}")
    path = os.path.normpath(path)
    files = bag_files(path)
    complete = all(read_summary(f) is not None for f in files)
    if os.path.isdir(path):
        has_yaml = os.path.isfile(os.path.join(path, METADATA_FILE))
        if complete and not force:
            if has_yaml:
                return {"output": None, "complete": True, "messages": None, "note": "bag is complete; nothing to recover"}
            tally = _tally_complete_files(files)
            try:
                target = write_metadata_yaml(path, tally.metadata())
            except OSError as exc:
                raise BagError(f"cannot write {os.path.join(path, METADATA_FILE)}: {exc.strerror}")
            return {"output": target, "complete": True, "messages": sum(f["message_count"] for f in tally.files),
                    "note": f"every file complete; wrote {METADATA_FILE}"}
        output = os.path.normpath(output or recovered_path(path))
        if output == path:
            raise BagError("the recovered bag must be written to another directory than the damaged one")
        if os.path.exists(output):
            raise BagError(f"{output} exists already; remove it or choose another with -o")
        with _written_atomically(output) as partial:
            os.makedirs(partial)
            tally = _Tally()
            notes = []
            for index, source in enumerate(files):
                result = _recover_file(source, os.path.join(partial, split_file_name(output, index)), tally)
                notes.append(f"{os.path.basename(source)}: {result['note']}")
            write_metadata_yaml(partial, tally.metadata())
        return {"output": output, "complete": False, "messages": sum(f["message_count"] for f in tally.files),
                "note": "; ".join(notes)}
    if complete and not force:
        return {"output": None, "complete": True, "messages": None, "note": "bag is complete; nothing to recover"}
    output = output or recovered_path(path)
    if os.path.abspath(output) == os.path.abspath(path):
        raise BagError("the recovered bag must be written to another file than the damaged one")
    if os.path.exists(output):
        raise BagError(f"{output} exists already; remove it or choose another with -o")
    with _written_atomically(output) as partial:
        result = _recover_file(path, partial, _Tally())
    return {"output": output, "complete": False, **result}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="bag_recover", description=__doc__.split("\n\n")[0])
    parser.add_argument("bag", help="the bag directory or MCAP file left by a killed recorder")
    parser.add_argument("-o", "--output",
                        help="where to write the recovered bag (default BAG.recovered/ or BAG.recovered.mcap)")
    parser.add_argument("--force", action="store_true", help="rewrite even a complete bag")
    args = parser.parse_args(argv)
    try:
        result = recover(args.bag, args.output, args.force)
    except BagError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    if result["complete"] and result["output"] is None:
        print(f"{args.bag}: {result['note']}")
        return 0
    if result["complete"]:
        print(f"{args.bag}: {result['note']} ({result['messages']} messages)")
        return 0
    print(f"recovered {result['messages']} messages to {result['output']} ({result['note']})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
