"""bag_recover: rebuild a complete bag from one whose writer was killed.

Reads every complete record of the damaged file in order (schemas, channels, metadata and
the messages of every complete chunk) and writes them to a new, cleanly closed MCAP with a
summary and indexes.  The recorder closes a chunk at least every `chunk_interval` seconds,
so what is lost is at most the last interval before the kill.

usage: bag_recover BAG [-o OUTPUT] [--force]
"""
from __future__ import annotations

import argparse
import os
import sys

from mcap.records import Channel, Message, Metadata, Schema
from mcap.writer import CompressionType, IndexType, Writer

from .bagfile import LIBRARY, PROFILE, BagError
from .reader import read_summary, scan_records

RECOVERED_RECORD = "underact.recovered"


def recovered_path(path: str) -> str:
    stem, ext = os.path.splitext(path)
    return f"{stem}.recovered{ext or '.mcap'}"


def recover(path: str, output: str | None = None, force: bool = False) -> dict:
    """Write the readable part of `path` to `output`; returns counts and the scan's end note."""
    if not os.path.isfile(path):
        raise BagError(f"no bag file {path}")
    if read_summary(path) is not None and not force:
        return {"output": None, "complete": True, "messages": None, "note": "bag is complete; nothing to recover"}
    output = output or recovered_path(path)
    if os.path.abspath(output) == os.path.abspath(path):
        raise BagError("the recovered bag must be written to another file than the damaged one")
    if os.path.exists(output):
        raise BagError(f"{output} exists already; remove it or choose another with -o")
    notes = []
    schemas, channels = {}, {}      # old id -> new id
    messages = 0
    metadata = []
    try:
        stream = open(output, "wb")
    except OSError as exc:
        raise BagError(f"cannot write {output}: {exc.strerror}")
    with stream:
        writer = Writer(stream, compression=CompressionType.ZSTD, index_types=IndexType.ALL)
        writer.start(profile=PROFILE, library=LIBRARY)
        for record in scan_records(path, on_error=notes.append):
            if isinstance(record, Schema):
                if record.id not in schemas:
                    schemas[record.id] = writer.register_schema(record.name, record.encoding, record.data)
            elif isinstance(record, Channel):
                if record.id not in channels:
                    channels[record.id] = writer.register_channel(
                        record.topic, record.message_encoding, schemas.get(record.schema_id, 0),
                        dict(record.metadata))
            elif isinstance(record, Message):
                new_id = channels.get(record.channel_id)
                if new_id is None:
                    continue
                writer.add_message(new_id, record.log_time, record.data, record.publish_time, record.sequence)
                messages += 1
            elif isinstance(record, Metadata):
                metadata.append(record)
        for record in metadata:
            writer.add_metadata(record.name, dict(record.metadata))
        note = notes[0] if notes else "file ended cleanly between records"
        writer.add_metadata(RECOVERED_RECORD, {"source": os.path.basename(path), "note": note,
                                               "messages": str(messages)})
        writer.finish()
    return {"output": output, "complete": False, "messages": messages, "note": note}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="bag_recover", description=__doc__.split("\n\n")[0])
    parser.add_argument("bag", help="the MCAP file left by a killed recorder")
    parser.add_argument("-o", "--output", help="where to write the recovered bag (default BAG.recovered.mcap)")
    parser.add_argument("--force", action="store_true", help="rewrite even a complete bag")
    args = parser.parse_args(argv)
    try:
        result = recover(args.bag, args.output, args.force)
    except BagError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    if result["complete"]:
        print(f"{args.bag}: {result['note']}")
        return 0
    print(f"recovered {result['messages']} messages to {result['output']} ({result['note']})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
