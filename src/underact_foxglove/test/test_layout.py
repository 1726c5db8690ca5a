"""The shipped Foxglove layout: what the generator makes, and every message path in it names
a topic the graph publishes and a field its type has."""
import json
import os
import re

import pytest

from underact_bag.graph_topics import GRAPH_TOPICS
from underact_bag.recorder import message_class
from underact_foxglove.layout import layout_json, plot_series

pytestmark = pytest.mark.unit

SHIPPED = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "layouts", "underact.json")


def test_the_shipped_layout_is_the_generated_one():
    with open(SHIPPED) as f:
        assert f.read() == layout_json()


def _panels(content):
    if content.get("type") == "panel":
        yield content
    for item in content.get("items", []):
        yield from _panels(item["content"])


def test_every_plotted_path_is_a_field_of_a_graph_topic():
    panels = list(_panels(json.loads(layout_json())["content"]))
    plots = [p for p in panels if p["panelType"] == "Plot"]
    assert [p["title"] for p in plots] == ["q1: shoulder angle", "q2: elbow angle", "torque", "active controller",
                                           "error energies"]
    paths = [s["value"] for p in plots for s in p["config"]["paths"]]
    assert paths == [value for _, series, _, _ in plot_series() for value, _ in series]
    for path in paths:
        topic, field, index = re.fullmatch(r"(/[\w/]+)\.(\w+)(?:\[(\d)\])?", path).groups()
        type_name, _ = GRAPH_TOPICS[topic.lstrip("/")]
        assert field in message_class(type_name).get_fields_and_field_types(), path
        assert index in (None, "0", "1")
    (arm,) = [p for p in panels if p["panelType"] == "ThreeDee"]
    (layer,) = arm["config"]["layers"].values()
    assert layer["layerId"] == "foxglove.Urdf" and layer["sourceType"] == "topic"
    assert layer["topic"] == "/robot_description" and layer["controlMode"] == "jointStates"
    assert layer["jointStatesTopic"] == "/joint_states"
