"""QoS profiles as rosbag2 stores them in the `offered_qos_profiles` channel metadata.

The value is a YAML list, one entry per publisher seen on the topic, in the form of rosbag2
metadata version 9 (ROS 2 Jazzy): policies as their rmw names ('keep_last', 'reliable',
'transient_local', 'automatic', ...), durations as {sec, nsec}.  Reading accepts the
integer form of older bags too.
"""
from __future__ import annotations

import yaml

_HISTORY = {0: "system_default", 1: "keep_last", 2: "keep_all"}
_RELIABILITY = {0: "system_default", 1: "reliable", 2: "best_effort", 4: "best_available"}
_DURABILITY = {0: "system_default", 1: "transient_local", 2: "volatile", 4: "best_available"}
_LIVELINESS = {0: "system_default", 1: "automatic", 3: "manual_by_topic", 5: "best_available"}

# rmw's "infinite" duration, as rosbag2 writes it
INFINITE_NS = 2**63 - 1


def _name(table, value) -> str:
    return table.get(int(value), "unknown")


def _number(table, value, default: int) -> int:
    """The policy number of a name or number; 'unknown' and 'system_default' (what rmw
    reports for a remote publisher's history) give `default`."""
    if isinstance(value, bool):
        raise ValueError(f"QoS policy value {value!r} is not a policy")
    if isinstance(value, int):
        number = value
    else:
        number = next((n for n, name in table.items() if name == str(value)), None)
        if number is None and str(value) != "unknown":
            raise ValueError(f"unknown QoS policy value {value!r}")
    return default if number in (None, 0) or number not in table else number


def _duration(ns: int) -> dict:
    ns = int(ns)
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def _duration_ns(d) -> int:
    return int(d["sec"]) * 1_000_000_000 + int(d["nsec"])


def profile_to_dict(qos) -> dict:
    """One rclpy QoSProfile as a rosbag2 (v9) mapping."""
    return {
        "history": _name(_HISTORY, qos.history),
        "depth": int(qos.depth),
        "reliability": _name(_RELIABILITY, qos.reliability),
        "durability": _name(_DURABILITY, qos.durability),
        "deadline": _duration(qos.deadline.nanoseconds),
        "lifespan": _duration(qos.lifespan.nanoseconds),
        "liveliness": _name(_LIVELINESS, qos.liveliness),
        "liveliness_lease_duration": _duration(qos.liveliness_lease_duration.nanoseconds),
        "avoid_ros_namespace_conventions": bool(qos.avoid_ros_namespace_conventions),
    }


def profiles_to_yaml(profiles) -> str:
    """The offered_qos_profiles string for a list of rclpy QoSProfiles."""
    return yaml.safe_dump([profile_to_dict(p) for p in profiles], sort_keys=False)


def profile_from_dict(d: dict):
    """An rclpy QoSProfile from one entry of offered_qos_profiles (v9 strings or older integers)."""
    from rclpy.duration import Duration
    from rclpy.qos import (DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile,
                           ReliabilityPolicy)
    history = HistoryPolicy(_number(_HISTORY, d.get("history", 1), 1))
    depth = int(d.get("depth", 10)) or 10
    profile = QoSProfile(history=history, depth=depth)
    profile.reliability = ReliabilityPolicy(_number(_RELIABILITY, d.get("reliability", 1), 1))
    profile.durability = DurabilityPolicy(_number(_DURABILITY, d.get("durability", 2), 2))
    profile.liveliness = LivelinessPolicy(_number(_LIVELINESS, d.get("liveliness", 1), 1))
    for key in ("deadline", "lifespan", "liveliness_lease_duration"):
        if key in d:
            ns = _duration_ns(d[key])
            if 0 < ns < INFINITE_NS:
                setattr(profile, key, Duration(nanoseconds=ns))
    profile.avoid_ros_namespace_conventions = bool(d.get("avoid_ros_namespace_conventions", False))
    return profile


def profiles_from_yaml(text: str) -> list:
    if not text or not text.strip():
        return []
    data = yaml.safe_load(text)
    if not isinstance(data, list):
        raise ValueError("offered_qos_profiles is not a YAML list")
    return [profile_from_dict(d) for d in data]


def playback_profile(profiles, default_depth: int = 1000):
    """The profile a player offers: reliable and transient local only if every recorded
    publisher offered them (as rosbag2 does), with a deep history so nothing is dropped."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    reliable = all(p.reliability == ReliabilityPolicy.RELIABLE for p in profiles) if profiles else True
    latched = bool(profiles) and all(p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in profiles)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=default_depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


# ---------------------------------------------------------------------------- subscribing

def subscription_qos(depth: int, reliable: bool = True, transient_local: bool = False):
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if transient_local else DurabilityPolicy.VOLATILE)


def adapted_qos(publisher_profiles, depth: int):
    """What to request so every publisher matches (rosbag2's rule): reliable / transient local
    only if all publishers offer it."""
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
    reliable = all(p.reliability == ReliabilityPolicy.RELIABLE for p in publisher_profiles)
    latched = bool(publisher_profiles) and all(
        p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in publisher_profiles)
    return subscription_qos(depth, reliable, latched)


def incompatible(requested, offered) -> bool:
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
    if requested.reliability == ReliabilityPolicy.RELIABLE and offered.reliability == ReliabilityPolicy.BEST_EFFORT:
        return True
    return (requested.durability == DurabilityPolicy.TRANSIENT_LOCAL
            and offered.durability == DurabilityPolicy.VOLATILE)
