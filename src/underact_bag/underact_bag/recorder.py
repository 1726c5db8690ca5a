"""recorder: record the graph's topics, as received (serialized), to a rosbag2 bag directory
(metadata.yaml + <name>_0.mcap, ...) or, when `output` ends in .mcap, to one bare MCAP file.

Parameters (all optional): the rows of PARAMETERS below, each with its description and
bounds (`underact param describe /recorder NAME` on a running recorder).
"""
from __future__ import annotations

import json
import os
import socket
import sys
import time

from rclpy.exceptions import InvalidHandle
from rclpy.node import Node

from underact_core.errors import ParameterError
from underact_core.interfaces import STATE_TOPIC
from underact_ros.messages import message_class
from underact_ros.parameters import Param, declare_parameters
from underact_ros.spin import single_threaded_executor, spin_node

from .bagfile import COMPRESSIONS, RECORDER_RECORD, RUN_RECORD_PREFIX, BagError, BagWriter, default_bag_name
from .graph_topics import known_type, parse_topic_entry
from .qos import adapted_qos, incompatible, profiles_to_yaml, subscription_qos
from .runinfo import RunMetadataError, default_bag_dir, parse_run_metadata, software_version


PARAMETERS = (
    Param("topics", [], "names to record ('name' or 'name:pkg/msg/Type'); empty = every topic of the graph",
          kind="string_list"),
    Param("output", "", "full path of the bag (a directory; ending in .mcap: one bare file); empty = "
          "output_dir/<date>_<time>_<scenario>/"),
    Param("output_dir", "", "where default-named bags go; empty = <workspace>/bags"),
    Param("scenario", "run", "part of the default bag name"),
    Param("run_metadata", "", "JSON: the run's conditions (docs/reference/bag-format.md)"),
    Param("compression", "zstd", "chunk compression", choices=tuple(COMPRESSIONS)),
    Param("chunk_interval", 0.5, "s: a chunk is closed when its oldest message is this old", low=0.0, low_open=True,
          high=1.0),
    Param("chunk_size", 1024 * 1024, "bytes: a chunk is closed at this size", low=1),
    Param("min_free_mb", 16.0, "MiB: stop cleanly when less is free on the bag's disk", low=0.0),
    Param("max_bag_size", 0, "bytes: split the bag into a new file beyond this size; 0 = never", low=0),
    Param("max_bag_duration", 0.0, "s: split the bag into a new file after this long; 0 = never", low=0.0),
    Param("queue_depth", 10000, "subscription history depth (10 s of a 1 kHz topic)", low=1),
    Param("batch_period", 0.002, "s: after taking what is queued, wait this long before the next take, so that "
          "each wake takes a batch (the bag's log time is the reception time all the same); 0 = take each "
          "message as it comes", low=0.0, high=0.05),
    Param("discovery_period", 0.2, "s between looks for new topics", low=0.0, low_open=True),
    Param("duration", 0.0, "s: stop by itself after this long; 0 = until Ctrl-C / SIGTERM", low=0.0),
    Param("drain_time", 0.3, "s: after a stop request, keep taking queued messages until none came for this long",
          low=0.0),
    Param("drain_timeout", 4.0, "s: ... or this long has passed", low=0.0),
    Param("ready_topics", [], "lockstep barrier: subscribe to joint_states only once every one of these "
          "recorded topics has a matched publisher (the plant starts a lockstep run when it sees its "
          "joint_states readers, so the run then waits for the recorder); empty = at once", kind="string_list"),
    Param("ready_timeout", 30.0, "s: subscribe to joint_states after this long even if a ready topic has no "
          "publisher yet (with a warning)", low=0.0),
)

# Messages taken per topic in one sweep after a callback (Recorder._take_queued): a 1 kHz topic
# queues a few between two callbacks; the bound keeps the executor's timers running behind a backlog.
SWEEP_LIMIT = 200


class Recorder(Node):
    def __init__(self, **kwargs):
        super().__init__("recorder", **kwargs)
        self.done = False
        self.exit_code = 0
        self.error = None
        self.subscriptions_by_topic = {}   # resolved name -> (subscription, type, qos)
        self.pending = {}                  # resolved name -> type or None (waiting for discovery)
        p = declare_parameters(self, PARAMETERS)
        try:
            entries = [parse_topic_entry(e) for e in p["topics"]]
        except ValueError as exc:
            raise ParameterError(str(exc))
        for name, _ in entries:          # a bad name: one line, before any file exists
            self._check_topic_name(name, "topics")
        for name in p["ready_topics"]:
            self._check_topic_name(name, "ready_topics")
        self.record_all = not entries
        output = p["output"]
        output_dir = p["output_dir"] or default_bag_dir()
        scenario = p["scenario"]
        run_metadata_text = p["run_metadata"]
        compression = p["compression"]
        self.chunk_interval = p["chunk_interval"]
        chunk_size = p["chunk_size"]
        min_free_mb = p["min_free_mb"]
        max_bag_size = p["max_bag_size"]
        max_bag_duration = p["max_bag_duration"]
        self.depth = p["queue_depth"]
        discovery_period = p["discovery_period"]
        self.duration = p["duration"]
        self.batch_period = p["batch_period"]
        self.drain_time = p["drain_time"]
        self.drain_timeout = p["drain_timeout"]
        self.ready_topics = [self._resolve(t) for t in p["ready_topics"]]
        self.ready_timeout = p["ready_timeout"]
        self.held = None                   # (resolved joint_states, type, qos) until the ready topics match
        self.last_message = time.monotonic()
        try:
            sections = parse_run_metadata(run_metadata_text)
        except RunMetadataError as exc:
            raise ParameterError(str(exc))
        for _, type_name in entries:
            if type_name:
                message_class(type_name)   # an unknown type is an error before any file exists
        path = output or os.path.join(output_dir, default_bag_name(scenario, suffix=""))
        self.bag = BagWriter(path, compression=compression, chunk_size=chunk_size,
                             chunk_interval=self.chunk_interval,
                             min_free_bytes=int(min_free_mb * 1024 * 1024),
                             max_bag_size=max_bag_size, max_bag_duration=max_bag_duration)
        try:
            self._start(entries, sections, scenario, compression, chunk_size, discovery_period)
        except BaseException:
            self.bag.finish()
            raise

    def _check_topic_name(self, name, parameter):
        """ParameterError (one line) unless `name` is a topic name ROS can resolve."""
        from rclpy.validate_full_topic_name import validate_full_topic_name
        from rclpy.validate_topic_name import validate_topic_name
        try:
            validate_topic_name(name)
            validate_full_topic_name(self.resolve_topic_name(name))
        except Exception as exc:      # InvalidTopicNameException, or rcl's RCLError for e.g. 'a//b'
            reason = str(exc).splitlines()[0].split(":", 1)[-1].split(", at ")[0].strip().rstrip(":")
            raise ParameterError(f"parameter {parameter}: {name!r} is not a valid topic name ({reason})") from None

    def _start(self, entries, sections, scenario, compression, chunk_size, discovery_period):
        self.started = time.monotonic()
        self.bag.add_metadata(RECORDER_RECORD, {
            "node": self.get_fully_qualified_name(), "topics": json.dumps([e[0] for e in entries]),
            "record_all": json.dumps(self.record_all), "scenario": scenario,
            "compression": compression, "chunk_interval_s": repr(self.chunk_interval),
            "chunk_size_bytes": str(chunk_size), "queue_depth": str(self.depth),
            "log_time": "receive time, system clock (ns since the epoch)",
            "publish_time": "header stamp when the type starts with a std_msgs/Header, else the source time",
            "start_time_ns": str(time.time_ns()), "host": socket.gethostname(),
            "parameters": json.dumps({name: p.value for name, p in self.get_parameters_by_prefix("").items()
                                      if name != "run_metadata"}, default=str)})
        sections["software"] = {**software_version(), **sections.get("software", {})}
        for name, section in sections.items():
            self.bag.add_metadata(RUN_RECORD_PREFIX + name, section)
        self._subscribe_at_start(entries)
        if self.held is not None:
            self.ready_timer = self.create_timer(0.02, self._check_ready)
        self.create_timer(min(0.05, self.chunk_interval / 10.0), self._tick)
        if self.record_all or self.pending:
            self.create_timer(discovery_period, self._discover)
        self.get_logger().info(f"recording to {self.bag.path}")

    # --- subscriptions ------------------------------------------------------
    def _resolve(self, name: str) -> str:
        return self.resolve_topic_name(name)

    def _subscribe_at_start(self, entries):
        if self.record_all:
            from .graph_topics import GRAPH_TOPICS
            entries = [(rel, None) for rel in GRAPH_TOPICS]
        for name, type_name in entries:
            resolved = self._resolve(name)
            latched = False
            if type_name is None:
                spec = known_type(resolved, self.get_namespace())
                if spec is not None:
                    type_name, latched = spec
            if type_name is None:
                self.pending[resolved] = None
                continue
            qos = subscription_qos(self.depth, True, latched)
            if self.ready_topics and resolved == self._resolve(STATE_TOPIC):
                self.held = (resolved, type_name, qos)     # subscribed by _check_ready
                continue
            self._subscribe(resolved, type_name, qos)

    def _check_ready(self):
        """The lockstep barrier: joint_states is subscribed once every ready topic has a
        matched publisher, so the plant, which waits for its joint_states readers, starts
        the run only when this recorder takes every writer's first message."""
        waiting = [t for t in self.ready_topics
                   if t not in self.subscriptions_by_topic or self.subscriptions_by_topic[t][0] is None
                   or self.subscriptions_by_topic[t][0].get_publisher_count() < 1]
        timed_out = time.monotonic() - self.started >= self.ready_timeout
        if waiting and not timed_out:
            return
        if waiting:
            self.get_logger().warn(f"no publisher matched on {', '.join(waiting)} after {self.ready_timeout:g} s; "
                                   f"recording {self.held[0]} anyway")
        else:
            self.get_logger().info(f"{len(self.ready_topics)} topics matched; subscribing to {self.held[0]}")
        self.ready_timer.cancel()
        held, self.held = self.held, None
        self._subscribe(*held)

    def _subscribe(self, topic: str, type_name: str, qos):
        cls = message_class(type_name)
        old = self.subscriptions_by_topic.pop(topic, None)
        if old is not None:
            self.destroy_subscription(old[0])
        sub = self.create_subscription(
            cls, topic, lambda data, info, t=topic: self._on_callback(t, data, info), qos, raw=True)
        self.subscriptions_by_topic[topic] = (sub, type_name, qos)
        self.pending.pop(topic, None)

    def _discover(self):
        try:
            graph = self.get_topic_names_and_types()
        except Exception:  # the context is going down
            return
        for topic, types in graph:
            if self.held is not None and topic == self.held[0]:
                continue                   # held back until the ready topics match (_check_ready)
            if self.record_all:
                if topic in self.subscriptions_by_topic or "/_" in topic:
                    pass
                elif len(types) != 1:
                    self.get_logger().warn(f"not recording {topic}: it has several types {types}")
                    continue
                else:
                    self._subscribe_discovered(topic, types[0])
                    continue
            elif topic in self.pending:
                if len(types) == 1:
                    self._subscribe_discovered(topic, types[0])
                continue
            self._check_compatibility(topic)

    def _subscribe_discovered(self, topic, type_name):
        try:
            profiles = [i.qos_profile for i in self.get_publishers_info_by_topic(topic)]
            self._subscribe(topic, type_name, adapted_qos(profiles, self.depth))
        except ParameterError as exc:
            self.get_logger().warn(f"not recording {topic}: {exc}")
            self.pending.pop(topic, None)
            self.subscriptions_by_topic[topic] = (None, type_name, None)

    def _check_compatibility(self, topic):
        entry = self.subscriptions_by_topic.get(topic)
        if entry is None or entry[0] is None:
            return
        _, type_name, qos = entry
        profiles = [i.qos_profile for i in self.get_publishers_info_by_topic(topic)]
        if any(incompatible(qos, p) for p in profiles):
            self.get_logger().warn(f"{topic}: a publisher's QoS does not match ours; subscribing again "
                                   "with the publishers' QoS (messages published meanwhile may be missing)")
            self._subscribe(topic, type_name, adapted_qos(profiles, self.depth))

    # --- messages -----------------------------------------------------------
    def _register(self, topic):
        _, type_name, _ = self.subscriptions_by_topic[topic]
        infos = self.get_publishers_info_by_topic(topic)
        type_hash = str(infos[0].topic_type_hash) if infos else ""
        self.bag.add_topic(topic, type_name, profiles_to_yaml([i.qos_profile for i in infos]),
                           type_hash if type_hash.startswith("RIHS") else "")

    def _on_callback(self, topic, data, info):
        self._on_message(topic, data, info)
        self._take_queued()
        if self.batch_period:
            time.sleep(self.batch_period)

    def _take_queued(self):
        """What is already queued on the recorded topics, taken straight from the subscriptions,
        at most SWEEP_LIMIT messages of each, then back to the executor (its timers close chunks
        and stop the recording).  The Python executor costs far more per wake than the take and
        the write: it rebuilds its wait set each time.  With batch_period, each wake takes all
        that came meanwhile (README, "The graph's recorder").  A subscription the executor had
        found ready may then take nothing, which it handles."""
        for topic, (sub, _, _) in list(self.subscriptions_by_topic.items()):
            if sub is None or self.error:
                continue
            try:
                with sub.handle:
                    for _ in range(SWEEP_LIMIT):
                        taken = sub.handle.take_message(sub.msg_type, True)
                        if taken is None or self.error:
                            break
                        self._on_message(topic, *taken)
            except InvalidHandle:      # destroyed meanwhile (subscribed again)
                continue

    def _on_message(self, topic, data, info):
        if self.error:
            return
        try:
            if not self.bag.has_topic(topic):
                self._register(topic)
            self.last_message = time.monotonic()
            received = info.get("received_timestamp") or time.time_ns()
            self.bag.write(topic, data, received, info.get("source_timestamp") or None,
                           info.get("publication_sequence_number") or 0)
        except BagError as exc:
            self._fail(str(exc))

    def _tick(self):
        if self.error:
            return
        failure = self.bag.tick()   # a failed write comes back as text, the file closed
        if failure:
            self._fail(failure)
        if self.duration and time.monotonic() - self.started >= self.duration:
            self.done = True

    def _fail(self, text):
        self.error = text
        self.get_logger().error(text)
        self.exit_code = 1
        self.done = True

    def close(self):
        try:
            self.bag.finish()
        except BagError as exc:
            self.get_logger().error(str(exc))
            self.exit_code = 1
        counts = ", ".join(f"{t} {n}" for t, n in sorted(self.bag.message_counts.items()))
        where = self.bag.path if not self.bag.abandoned else (
            f"{self.bag.path} (all in complete chunks, the file has no summary: run bag_recover on it)")
        print(f"recorder: {self.bag.message_count} messages in {where}" + (f" ({counts})" if counts else ""),
              file=sys.stderr, flush=True)


def drain(node, executor):
    """After a stop: take what is already queued before closing the file, until the queues are
    quiet for drain_time (a recorder that fell behind catches up), at most drain_timeout."""
    stopped = time.monotonic()
    while not node.error:
        now = time.monotonic()
        if now - max(stopped, node.last_message) >= node.drain_time:
            break
        if now - stopped >= node.drain_timeout:
            # messages were still coming: what had not come yet is not in the file, so say so
            print(f"recorder: warning: stopped taking queued messages after drain_timeout "
                  f"{node.drain_timeout:g} s while they were still coming; a larger drain_timeout "
                  f"would have recorded more", file=sys.stderr, flush=True)
            break
        executor.spin_once(timeout_sec=0.02)


def main(args=None) -> int:
    return spin_node(Recorder, args, errors=(ParameterError, BagError), executor=single_threaded_executor,
                     after_stop=drain)


if __name__ == "__main__":
    sys.exit(main())
