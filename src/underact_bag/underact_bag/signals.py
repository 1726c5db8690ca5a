"""The signals of a run, extracted from its bag, and their figures (underact_core.metrics).

Messages are decoded with mcap-ros2-support from the schemas stored in the bag (no rclpy),
so a bag from any machine can be analysed anywhere.  The figures themselves are
underact_core.metrics.run_figures (definitions there and in docs/design.md); this module
only turns a bag into the signals it needs:

- time t: joint_states header stamps, in s after the first one (duplicates of a stamp,
  re-sent by a lockstep plant, are dropped);
- positions (q1, q2) and velocities from joint_states;
- applied torque: joint_states effort[0], the torque held over the period that *ended* at a
  sample, so it is placed at the previous sample's time; torque_command (the supervisor's
  unsaturated output) is plotted beside it;
- active controller: supervisor/active_controller, one message per decision, in the order of
  the states decided (Float64 has no stamp, so the i-th decision belongs to the i-th state;
  if the counts do not fit, each decision goes to the last state received before it);
- desired state: the last message on `reference`, else the run metadata (run.desired_state,
  or reference.position/velocity), else the origin (said in the report).
"""
from __future__ import annotations

import json
import math
import os
from bisect import bisect_right
from dataclasses import dataclass, field

from underact_core import interfaces as itf
from underact_core.metrics import DEFAULT_BAND, DEFAULT_STEADY_WINDOW, run_figures

from .bagfile import BagError
from .reader import Progress, bag_info, iter_raw, run_metadata

JOINT_STATE_TYPE = "sensor_msgs/msg/JointState"
FLOAT64_TYPE = "std_msgs/msg/Float64"


@dataclass
class RunSignals:
    t: list = field(default_factory=list)
    stamps_ns: list = field(default_factory=list)
    positions: list = field(default_factory=list)    # (q1, q2)
    velocities: list = field(default_factory=list)   # (dq1, dq2)
    torque_t: list = field(default_factory=list)     # applied torque, at the start of its period
    torque: list = field(default_factory=list)
    command_t: list = field(default_factory=list)    # supervisor output
    command: list = field(default_factory=list)
    active_t: list = field(default_factory=list)
    active: list = field(default_factory=list)
    desired: tuple = (0.0, 0.0, 0.0, 0.0)
    desired_source: str = "none: the origin was assumed"
    metadata: dict = field(default_factory=dict)


def _topic(info, relative: str):
    """The bag's topic for a graph name: '/name' or '<ns>/name' (the shortest match)."""
    candidates = [t for t in info.topics if t == relative or t.endswith("/" + relative)]
    return min(candidates, key=len) if candidates else None


def _desired_from_metadata(meta: dict):
    run = meta.get("run", {})
    value = run.get("desired_state")
    if isinstance(value, str):
        try:
            value = json.loads(value)
        except ValueError:
            value = None
    if isinstance(value, (list, tuple)) and len(value) == 4:
        return tuple(float(v) for v in value), "run metadata (run.desired_state)"
    ref = meta.get("reference", {})
    if "position" in ref:
        pos = ref["position"]
        vel = ref.get("velocity", [0.0, 0.0]) or [0.0, 0.0]
        return (float(pos[0]), float(vel[0]), float(pos[1]), float(vel[1])), "run metadata (reference)"
    return None


def _pair_by_order(state_stamps, state_log, values, value_log):
    """Times (ns stamps) for per-decision messages: by order when the counts fit, else by log time."""
    n, m = len(state_stamps), len(values)
    if m and n and m <= n and n - m <= 1:
        return state_stamps[:m]
    out = []
    for lt in value_log:
        i = bisect_right(state_log, lt) - 1
        out.append(state_stamps[max(i, 0)])
    return out


def _messages(bag_path: str, topics):
    """(topic, log_time_ns, value) of the run's topics in log time order: a JointState as
    (stamp_ns, names, position, velocity, effort), a Float64 as its float.  The two types
    are read straight from their CDR bytes (underact_ros.cdr, an order of magnitude cheaper
    than a generic decoder); a topic of another type is a BagError naming it."""
    from underact_ros import cdr
    readers = {JOINT_STATE_TYPE: cdr.read_joint_state, FLOAT64_TYPE: cdr.read_float64}
    for schema, channel, message in iter_raw(bag_path, topics):
        type_name = schema.name if schema else None
        read = readers.get(type_name)
        if read is None:
            raise BagError(f"{bag_path}: topic {channel.topic} is a {type_name}, not one of {sorted(readers)}")
        try:
            yield channel.topic, message.log_time, read(message.data)
        except itf.MessageError as exc:
            raise BagError(f"{bag_path}: a {channel.topic} message cannot be read: {exc}") from None


def extract_signals(bag_path: str, progress: bool | None = None) -> RunSignals:
    """The signals of a run from its bag (see the module docstring for the conventions)."""
    info = bag_info(bag_path)
    names = {key: _topic(info, rel) for key, rel in (
        ("state", itf.STATE_TOPIC), ("command", itf.COMMAND_TOPIC), ("active", itf.ACTIVE_TOPIC),
        ("reference", itf.REFERENCE_TOPIC))}
    if names["state"] is None:
        raise BagError(f"{bag_path} has no joint_states topic; topics are {sorted(info.topics)}")
    wanted = [t for t in names.values() if t]
    total = sum(info.topics[t]["count"] for t in wanted)
    bar = Progress(total, f"reading {os.path.basename(bag_path)}", enabled=progress)
    sig = RunSignals(metadata=run_metadata(info))
    state_log, seen = [], set()
    efforts = []
    command, command_log, active, active_log = [], [], [], []
    reference = None
    for topic, log_time, msg in _messages(bag_path, wanted):
        bar.step()
        if topic == names["state"]:
            stamp, joint_names, position, velocity, effort = msg
            if stamp in seen:
                continue
            try:
                x = itf.state_from_arrays(joint_names, position, velocity)
            except itf.MessageError as exc:
                raise BagError(f"{bag_path}: a joint_states message is not the arm's: {exc}")
            seen.add(stamp)
            sig.stamps_ns.append(stamp)
            state_log.append(log_time)
            sig.positions.append((x[0], x[2]))
            sig.velocities.append((x[1], x[3]))
            efforts.append(float(effort[0]) if len(effort) else math.nan)
        elif topic == names["command"]:
            command.append(float(msg))
            command_log.append(log_time)
        elif topic == names["active"]:
            active.append(int(round(msg)))
            active_log.append(log_time)
        elif topic == names["reference"]:
            _stamp, joint_names, position, velocity, _effort = msg
            try:
                reference = itf.reference_from_arrays(joint_names, position, velocity)
            except itf.MessageError:
                pass
    bar.close()
    if not sig.stamps_ns:
        raise BagError(f"{bag_path} has no joint_states messages")
    # states arrive in stamp order in a lockstep run; sort anyway (realtime, replays)
    order = sorted(range(len(sig.stamps_ns)), key=lambda i: sig.stamps_ns[i])
    if order != list(range(len(order))):
        sig.stamps_ns = [sig.stamps_ns[i] for i in order]
        state_log = [state_log[i] for i in order]
        sig.positions = [sig.positions[i] for i in order]
        sig.velocities = [sig.velocities[i] for i in order]
        efforts = [efforts[i] for i in order]
    _place_in_time(sig, efforts, state_log, command, command_log, active, active_log)
    if reference is not None:
        sig.desired, sig.desired_source = reference, f"topic {names['reference']} (last message)"
    else:
        found = _desired_from_metadata(sig.metadata)
        if found:
            sig.desired, sig.desired_source = found
    return sig


def _place_in_time(sig, efforts, state_log, command, command_log, active, active_log):
    """The conventions of the module docstring: t from the first stamp, each effort at the
    previous sample's time, each decision paired with its state."""
    t0 = sig.stamps_ns[0]
    sig.t = [(s - t0) * 1e-9 for s in sig.stamps_ns]
    # effort of sample k was applied over [t_{k-1}, t_k]
    sig.torque_t = sig.t[:-1]
    sig.torque = list(efforts[1:])
    if not any(math.isfinite(u) for u in sig.torque) and command:
        sig.torque_t, sig.torque = [], []
    cmd_stamps = _pair_by_order(sig.stamps_ns, state_log, command, command_log)
    sig.command_t = [(s - t0) * 1e-9 for s in cmd_stamps]
    sig.command = list(command)
    act_stamps = _pair_by_order(sig.stamps_ns, state_log, active, active_log)
    sig.active_t = [(s - t0) * 1e-9 for s in act_stamps]
    sig.active = list(active)


class SampleSignals:
    """The same signals, taken sample by sample by the process that runs the loop (the
    realtime control process knows every sample; no bag needed).  add() per sample, in
    order: its stamp, state [q1, dq1, q2, dq2], joint_states effort, and the active
    controller of the decision taken on it (None for a last sample no command answers).
    About 40 bytes per sample."""

    def __init__(self):
        from array import array
        self.stamps = array("q")
        self.values = array("d")      # q1, dq1, q2, dq2, effort per sample
        self.active = array("b")
        self.command = array("d")

    def __len__(self):
        return len(self.stamps)

    def add(self, stamp: int, x, effort: float, active=None, command=None):
        self.stamps.append(int(stamp))
        self.values.extend((x[0], x[1], x[2], x[3], effort))
        if active is not None:
            self.active.append(int(active))
            self.command.append(command if command is not None else math.nan)

    def signals(self, desired, desired_source: str = "the run's reference at its end") -> RunSignals:
        if not len(self.stamps):
            raise ValueError("no samples were taken")
        v = self.values
        sig = RunSignals(stamps_ns=list(self.stamps), positions=list(zip(v[0::5], v[2::5])),
                         velocities=list(zip(v[1::5], v[3::5])),
                         desired=tuple(float(d) for d in desired), desired_source=desired_source)
        _place_in_time(sig, list(v[4::5]), list(self.stamps), list(self.command), list(self.stamps[:len(self.command)]),
                       list(self.active), list(self.stamps[:len(self.active)]))
        return sig


def figures_of(sig: RunSignals, band: float = DEFAULT_BAND, steady_window: float = DEFAULT_STEADY_WINDOW) -> dict:
    torque = sig.torque if sig.torque else sig.command
    torque_t = sig.torque_t if sig.torque else sig.command_t
    fig = run_figures(sig.t, sig.positions, (sig.desired[0], sig.desired[2]), torque_t, torque,
                      sig.active_t, sig.active, band=band, steady_window=steady_window)
    fig["max_abs_command"] = max((abs(u) for u in sig.command if math.isfinite(u)), default=0.0)
    fig["torque_source"] = "joint_states effort (applied)" if sig.torque else "torque_command"
    return fig
