"""The graph's topics (underact_core.interfaces) with their types and durability, so the
recorder can subscribe to them before any publisher exists."""
from __future__ import annotations

from underact_core import interfaces as itf

JOINT_STATE = "sensor_msgs/msg/JointState"
FLOAT64 = "std_msgs/msg/Float64"
CLOCK = "rosgraph_msgs/msg/Clock"

# relative name -> (type, transient local)
GRAPH_TOPICS = {
    itf.STATE_TOPIC: (JOINT_STATE, False),
    itf.COMMAND_TOPIC: (FLOAT64, False),
    itf.CONTROLLER_TORQUE_TOPIC.format(1): (FLOAT64, False),
    itf.CONTROLLER_TORQUE_TOPIC.format(2): (FLOAT64, False),
    itf.CONTROLLER_COMMAND_TOPIC.format(1): (JOINT_STATE, False),
    itf.CONTROLLER_COMMAND_TOPIC.format(2): (JOINT_STATE, False),
    itf.ACTIVE_TOPIC: (FLOAT64, False),
    itf.ENERGY_TOPIC.format(1): (FLOAT64, False),
    itf.ENERGY_TOPIC.format(2): (FLOAT64, False),
    itf.REFERENCE_TOPIC: (JOINT_STATE, True),
    "supervisor/reference": (JOINT_STATE, True),   # underact_control.reference_input.ANNOUNCED_REFERENCE_TOPIC
    "/clock": (CLOCK, False),   # absolute: use_sim_time nodes read /clock in any namespace
}


def parse_topic_entry(entry: str) -> tuple:
    """'name' or 'name:pkg/msg/Type' -> (name, type or None)."""
    entry = entry.strip()
    if not entry:
        raise ValueError("empty topic name in parameter topics")
    if ":" in entry:
        name, type_name = entry.split(":", 1)
        name, type_name = name.strip(), type_name.strip()
        if not name or type_name.count("/") != 2:
            raise ValueError(f"topic entry {entry!r} must be 'name' or 'name:pkg/msg/Type'")
        return name, type_name
    return entry, None


def known_type(resolved_name: str, namespace: str):
    """(type, transient_local) of a graph topic given its resolved name, or None."""
    ns = namespace.rstrip("/")
    for rel, spec in GRAPH_TOPICS.items():
        if resolved_name in (rel, f"{ns}/{rel}", f"/{rel}"):
            return spec
    return None
