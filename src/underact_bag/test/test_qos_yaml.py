"""offered_qos_profiles in rosbag2's (Jazzy, v9) YAML form, and the player's choice of QoS."""
import pytest
import yaml
from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from underact_bag.qos import playback_profile, profile_to_dict, profiles_from_yaml, profiles_to_yaml

pytestmark = pytest.mark.unit


def _profile(reliable=True, latched=False, depth=7):
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


def test_profiles_are_written_with_rmw_policy_names_and_sec_nsec_durations():
    p = _profile(latched=True)
    p.deadline = Duration(seconds=1, nanoseconds=5)
    d = profile_to_dict(p)
    assert d["history"] == "keep_last" and d["depth"] == 7
    assert d["reliability"] == "reliable" and d["durability"] == "transient_local"
    assert d["deadline"] == {"sec": 1, "nsec": 5}
    assert d["liveliness"] == "system_default"
    assert set(d) == {"history", "depth", "reliability", "durability", "deadline", "lifespan", "liveliness",
                      "liveliness_lease_duration", "avoid_ros_namespace_conventions"}
    assert isinstance(yaml.safe_load(profiles_to_yaml([p, _profile()])), list)


def test_round_trip_and_the_older_integer_form():
    back = profiles_from_yaml(profiles_to_yaml([_profile(reliable=False, depth=3)]))[0]
    assert back.reliability == ReliabilityPolicy.BEST_EFFORT and back.depth == 3
    assert back.durability == DurabilityPolicy.VOLATILE
    old = "- history: 1\n  depth: 5\n  reliability: 1\n  durability: 1\n  liveliness: 1\n"
    p = profiles_from_yaml(old)[0]
    assert p.reliability == ReliabilityPolicy.RELIABLE and p.durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert profiles_from_yaml("") == []
    # rmw reports a remote publisher's history as unknown, depth 0: played as keep_last
    p = profiles_from_yaml("- history: unknown\n  depth: 0\n  reliability: reliable\n  durability: volatile\n")[0]
    assert p.history == HistoryPolicy.KEEP_LAST and p.depth > 0


def test_playback_is_reliable_or_latched_only_if_every_recorded_publisher_was():
    assert playback_profile([_profile(), _profile()]).reliability == ReliabilityPolicy.RELIABLE
    assert playback_profile([_profile(), _profile(reliable=False)]).reliability == ReliabilityPolicy.BEST_EFFORT
    assert playback_profile([_profile(latched=True)]).durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert playback_profile([_profile(latched=True), _profile()]).durability == DurabilityPolicy.VOLATILE
    assert playback_profile([]).durability == DurabilityPolicy.VOLATILE
