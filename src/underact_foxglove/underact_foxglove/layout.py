"""The Foxglove layout of a run, built with foxglove-sdk's layout classes (foxglove.layouts).

Left: the arm in 3D (the URDF from /robot_description, its joints moved by /joint_states).
Right, one plot each, against time:
- q1 (/joint_states.position[0]) and its reference (/reference.position[0]);
- q2 and its reference;
- the torque: applied (/joint_states.effort[0]) and commanded (/torque_command.data);
- the active controller (/supervisor/active_controller.data, 1 or 2, as steps);
- the error energies E1 and E2 (/supervisor/energy1.data, /supervisor/energy2.data).

    make_layout [-o FILE]      # prints the layout JSON (or writes FILE)

`layouts/underact.json` is this output (a test keeps them equal, and checks that every
topic it names is one the graph publishes).
"""
from __future__ import annotations

import argparse
import json
import os
import sys

import foxglove.layouts as fl

from underact_core import interfaces as itf

LAYOUT_FILE = "underact.json"
URDF_TOPIC = "/robot_description"


def _topic(name: str) -> str:
    return "/" + name.lstrip("/")


def _plot(title, series, step=False, y_label=None):
    return fl.PlotPanel(title=title, config=fl.PlotConfig(
        paths=[fl.PlotSeries(value=value, label=label, enabled=True, timestamp_method="receiveTime",
                             line_interpolation="step" if step else None)
               for value, label in series],
        show_legend=True, legend_display="top", y_axis_label=y_label, time_window_mode="automatic"))


def plot_series():
    """(title, [(message path, label)], step, y label) of every plot of the layout."""
    states, ref = _topic(itf.STATE_TOPIC), _topic(itf.REFERENCE_TOPIC)
    return [
        ("q1: shoulder angle", [(f"{states}.position[0]", "q1"), (f"{ref}.position[0]", "q1 reference")], False, "rad"),
        ("q2: elbow angle", [(f"{states}.position[1]", "q2"), (f"{ref}.position[1]", "q2 reference")], False, "rad"),
        ("torque", [(f"{states}.effort[0]", "applied"), (f"{_topic(itf.COMMAND_TOPIC)}.data", "commanded")],
         False, "N m"),
        ("active controller", [(f"{_topic(itf.ACTIVE_TOPIC)}.data", "controller (1 or 2)")], True, None),
        ("error energies", [(f"{_topic(itf.ENERGY_TOPIC.format(1))}.data", "E1"),
                            (f"{_topic(itf.ENERGY_TOPIC.format(2))}.data", "E2")], False, None),
    ]


def arm_view():
    return fl.ThreeDeePanel(title="arm", config=fl.ThreeDeeConfig(
        follow_tf="base_link",
        layers={"arm-urdf": fl.BaseRendererUrdfLayerSettings(
            instance_id="arm-urdf", layer_id="foxglove.Urdf", label="underact arm", source_type="topic",
            topic=URDF_TOPIC, control_mode="jointStates", joint_states_topic=_topic(itf.STATE_TOPIC),
            display_mode="visual", order=1)},
        camera_state=fl.ThreeDeeCameraState(distance=0.6, perspective=True, phi=0.0, theta_offset=0.0,
                                            target_offset=[0.1, 0.0, 0.0])))


def layout() -> fl.Layout:
    plots = [fl.SplitItem(content=_plot(title, series, step, label)) for title, series, step, label in plot_series()]
    return fl.Layout(content=fl.SplitContainer(direction="row", items=[
        fl.SplitItem(proportion=1, content=arm_view()),
        fl.SplitItem(proportion=1, content=fl.SplitContainer(direction="column", items=plots)),
    ]))


def layout_json() -> str:
    """The layout as the file holds it: the SDK's JSON, indented for reading and diffs."""
    return json.dumps(json.loads(layout().to_json()), indent=2) + "\n"


def installed_layout_path() -> str:
    from ament_index_python.packages import get_package_share_directory
    return os.path.join(get_package_share_directory("underact_foxglove"), "layouts", LAYOUT_FILE)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="make_layout", description=__doc__.split("\n\n")[0])
    parser.add_argument("-o", "--output", help="write to this file instead of stdout")
    args = parser.parse_args(argv)
    text = layout_json()
    if args.output:
        with open(args.output, "w") as f:
            f.write(text)
    else:
        sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
