"""rosbag2's bag metadata (ROS 2 Jazzy, version 9): `metadata.yaml` of a bag directory, and the
`rosbag2` metadata record that rosbag2's MCAP storage writes into each file at close.

The layout follows rosbag2_storage's YAML (de)serialization of BagMetadata for version 9:
topics with their QoS profiles as a YAML list of policy names, `type_description_hash`
(RIHS01), per-file entries, `custom_data`, `ros_distro`.  Times are nanoseconds; a bag with
no messages has duration 0 and starting time 0.
"""
from __future__ import annotations

import yaml

METADATA_FILE = "metadata.yaml"
METADATA_VERSION = 9          # rosbag2 in ROS 2 Jazzy
STORAGE_IDENTIFIER = "mcap"
ROS_DISTRO = "jazzy"
ROSBAG2_RECORD = "rosbag2"    # MCAP metadata record name used by rosbag2_storage_mcap
TOP_KEY = "rosbag2_bagfile_information"


def _qos_list(offered_qos_profiles) -> list:
    """The channel metadata's YAML text (or a list already) as the list metadata.yaml holds."""
    if isinstance(offered_qos_profiles, list):
        return offered_qos_profiles
    if not offered_qos_profiles or not str(offered_qos_profiles).strip():
        return []
    data = yaml.safe_load(offered_qos_profiles)
    return data if isinstance(data, list) else []


def bag_metadata(files, topics, compression_format: str = "", compression_mode: str = "") -> dict:
    """files: [{path, start_ns, end_ns, message_count}]; topics: [{name, type,
    offered_qos_profiles (YAML text or list), type_description_hash, message_count}]."""
    starts = [f["start_ns"] for f in files if f.get("message_count") and f.get("start_ns") is not None]
    ends = [f["end_ns"] for f in files if f.get("message_count") and f.get("end_ns") is not None]
    start = min(starts) if starts else 0
    duration = (max(ends) - start) if ends else 0
    info = {
        "version": METADATA_VERSION,
        "storage_identifier": STORAGE_IDENTIFIER,
        "duration": {"nanoseconds": int(duration)},
        "starting_time": {"nanoseconds_since_epoch": int(start)},
        "message_count": int(sum(int(f.get("message_count") or 0) for f in files)),
        "topics_with_message_count": [
            {"topic_metadata": {"name": t["name"], "type": t["type"], "serialization_format": "cdr",
                                "offered_qos_profiles": _qos_list(t.get("offered_qos_profiles")),
                                "type_description_hash": t.get("type_description_hash") or ""},
             "message_count": int(t.get("message_count") or 0)}
            for t in topics],
        "compression_format": compression_format,
        "compression_mode": compression_mode,
        "relative_file_paths": [f["path"] for f in files],
        "files": [
            {"path": f["path"],
             "starting_time": {"nanoseconds_since_epoch": int(f["start_ns"] or 0) if f.get("message_count") else 0},
             "duration": {"nanoseconds": int((f["end_ns"] or 0) - (f["start_ns"] or 0)) if f.get("message_count") else 0},
             "message_count": int(f.get("message_count") or 0)}
            for f in files],
        "custom_data": {},
        "ros_distro": ROS_DISTRO,
    }
    return {TOP_KEY: info}


def dump_metadata_yaml(metadata: dict) -> str:
    return yaml.safe_dump(metadata, sort_keys=False, default_flow_style=False)


def serialized_metadata(metadata: dict) -> str:
    """The `serialized_metadata` value of the rosbag2 MCAP record: the BagMetadata YAML without
    the top key, as rosbag2_storage_mcap stores it."""
    return yaml.safe_dump(metadata[TOP_KEY], sort_keys=False, default_flow_style=False)


def load_metadata_yaml(path: str) -> dict:
    """The bagfile information of a metadata.yaml (ValueError if it is not one)."""
    with open(path) as f:
        data = yaml.safe_load(f)
    if not isinstance(data, dict) or not isinstance(data.get(TOP_KEY), dict):
        raise ValueError(f"{path} is not a rosbag2 metadata file (no {TOP_KEY})")
    return data[TOP_KEY]
