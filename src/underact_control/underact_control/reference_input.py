"""The desired state every control node shares: one reference for the whole graph.

docs/design.md, "One reference for the whole graph"; the pure rules are reference_sync.py.

- `ReferenceInput`: the user's `/reference` (sensor_msgs/JointState), taken by one consumer,
  the supervisor (of the graph or of the realtime control process).  It accepts whatever a
  user publishes with: `ros2 topic pub` with its defaults (reliable, volatile, keep last 10),
  a latched (transient local) publisher that starts late, a best-effort one, a bag played.
  Three subscriptions match them all: reliable volatile (every reliable writer), reliable
  transient local (a latched writer's history, which a volatile reader never gets) and best
  effort (a best-effort writer); a message that comes on several is taken once.
- `ReferenceFollower`: a controller's desired state: the node's own desired_state parameter,
  then the supervisor's announcements on `supervisor/reference` (latched: a controller that
  starts late gets the one in force), each from the sample it names.
"""
from __future__ import annotations

from sensor_msgs.msg import JointState

from underact_core.interfaces import JOINT_NAMES, REFERENCE_TOPIC, MessageError, reference_from_arrays, stamp_to_ns
from underact_ros.parameters import declare_parameter, desired_state_param
from underact_ros.qos import reliable_qos

from .reference_sync import Announcement, IncomingReferences, ReferenceTimeline, applied_line

# the supervisor's announcements: the desired state in force and the first sample stamp it
# applies to (header.stamp), its sequence number (header.frame_id)
ANNOUNCED_REFERENCE_TOPIC = "supervisor/reference"
ANNOUNCEMENT_DEPTH = 10


def reference_message(x_desired) -> JointState:
    msg = JointState()
    msg.name = list(JOINT_NAMES)
    msg.position = [float(x_desired[0]), float(x_desired[2])]
    msg.velocity = [float(x_desired[1]), float(x_desired[3])]
    return msg


def announcement_message(ann: Announcement) -> JointState:
    msg = reference_message(ann.value)
    msg.header.stamp.sec = ann.from_ns // 1_000_000_000
    msg.header.stamp.nanosec = ann.from_ns % 1_000_000_000
    msg.header.frame_id = str(ann.seq)
    return msg


def announcement_of(msg) -> Announcement:
    """The Announcement a supervisor/reference message carries, or MessageError."""
    try:
        seq = int(msg.header.frame_id)
    except ValueError:
        raise MessageError(f"frame_id {msg.header.frame_id!r} is not a reference sequence number") from None
    return Announcement(seq, stamp_to_ns(msg.header.stamp), reference_from_arrays(msg.name, msg.position, msg.velocity))


def announcement_qos():
    return reliable_qos(ANNOUNCEMENT_DEPTH, latched=True)


def _quiet_incompatible():
    """Event callbacks that leave out rclpy's 'incompatible QoS' warning: of the input's three
    subscriptions some never match a given writer (a volatile one: not the transient local
    reader), and another of them takes its messages."""
    from rclpy.event_handler import SubscriptionEventCallbacks
    return SubscriptionEventCallbacks(incompatible_qos=lambda event: None)


def user_reference_qos():
    """The input's three profiles: (reliable volatile, reliable transient local, best effort)."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    best_effort = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.BEST_EFFORT,
                             durability=DurabilityPolicy.VOLATILE)
    return reliable_qos(10), reliable_qos(1, latched=True), best_effort


class ReferenceInput:
    """`/reference` as a user publishes it; `on_value(x_desired)` for each new valid message."""

    def __init__(self, node, on_value, topic: str = REFERENCE_TOPIC):
        self.node = node
        self.on_value = on_value
        self.incoming = IncomingReferences()
        live, latched, best_effort = user_reference_qos()
        self.subs = [
            node.create_subscription(JointState, topic, self._take, live, event_callbacks=_quiet_incompatible()),
            node.create_subscription(JointState, topic, self._take, latched, event_callbacks=_quiet_incompatible()),
            node.create_subscription(JointState, topic, self._take, best_effort)]

    def _take(self, msg, info=None):
        source = info.get("source_timestamp") if isinstance(info, dict) else None
        if not self.incoming.take(source):
            return
        try:
            value = reference_from_arrays(msg.name, msg.position, msg.velocity)
        except MessageError as exc:
            self.node.get_logger().warning(f"reference rejected: {exc}")
            return
        self.on_value(value)


class ReferenceFollower:
    """A controller's desired state: its desired_state parameter, then the supervisor's
    announcements, each from the first sample stamped at or after the one it names."""

    def __init__(self, node):
        self.node = node
        self.timeline = ReferenceTimeline(declare_parameter(node, desired_state_param()))
        self.sub = node.create_subscription(JointState, ANNOUNCED_REFERENCE_TOPIC, self.on_announcement,
                                            announcement_qos())

    @property
    def value(self):
        return self.timeline.value

    def on_announcement(self, msg):
        try:
            ann = announcement_of(msg)
        except MessageError as exc:
            self.node.get_logger().warning(f"{ANNOUNCED_REFERENCE_TOPIC} rejected: {exc}")
            return
        self.timeline.add(ann)

    def _take_queued(self):
        """Announcements already received but not yet dispatched by the executor, taken straight
        from the subscription: the supervisor's wait for acknowledgements guarantees that the
        announcement is here before the sample it applies to, not that the executor ran its
        callback first."""
        try:
            with self.sub.handle:
                while True:
                    taken = self.sub.handle.take_message(self.sub.msg_type, False)
                    if taken is None:
                        return
                    self.on_announcement(taken[0])
        except Exception:     # a destroyed handle at shutdown: the executor's callbacks remain
            return

    def value_for(self, stamp: int):
        """The desired state of the sample stamped `stamp` (a new sample: once per stamp)."""
        self._take_queued()
        value, applied = self.timeline.value_at(stamp)
        if applied is not None:
            log = self.node.get_logger()
            log.info(applied_line(applied, stamp))
            if self.timeline.late and self.timeline.late[-1][0] is applied:
                log.warning(f"reference {applied.seq} came after its first sample (stamp {applied.from_ns} ns) "
                            f"had been answered: applied late, from stamp {stamp} ns")
        return value

    def set(self, value):
        """This node's own desired_state parameter, set at run time: this node only."""
        if tuple(value) != self.timeline.value:
            self.node.get_logger().info(f"desired state now {list(value)} (this node's desired_state)")
        self.timeline.override(value)


# ----------------------------------------------------------------------------- the realtime process
def reference_change(value, notices):
    """The realtime control process's change for a new /reference: `apply(controller)` runs at
    a cycle boundary (underact_realtime.loop.ControlLoop.submit), so the one controller (the
    SwitchedController, or the TrajectoryController in its place) takes it for every part of
    the law from the same sample; it notes (value, stamp of the last sample before it) in
    `notices`, which `log_reference_notices` logs off the loop."""
    value = tuple(value)

    def apply(controller):
        if tuple(controller.reference) == value:
            return
        controller.set_reference(value)
        last = getattr(controller, "last", None)
        notices.append((value, getattr(last, "stamp", None)))
    return apply


def log_reference_notices(node, notices, who: str = "controller1, controller2 and supervisor"):
    while notices:
        value, after = notices.popleft()
        where = "from the first sample" if after is None else f"from the sample after stamp {after} ns"
        node.get_logger().info(f"desired state now {list(value)} {where} ({who})")
