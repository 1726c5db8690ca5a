"""The recorder's sweep: after one callback it takes what is queued on every recorded topic
straight from the subscriptions, each message with its own message info (the bag's log time
is the reception time, not the take time), in order, at most SWEEP_LIMIT per topic."""
import pytest
from rclpy.exceptions import InvalidHandle

from underact_bag.recorder import SWEEP_LIMIT, Recorder

pytestmark = pytest.mark.unit


class FakeHandle:
    def __init__(self, queue, destroyed=False):
        self.queue = list(queue)
        self.destroyed = destroyed

    def __enter__(self):
        if self.destroyed:
            raise InvalidHandle("destroyed")
        return self

    def __exit__(self, *exc):
        return False

    def take_message(self, msg_type, raw):
        assert raw is True, "the recorder writes the serialized bytes"
        return self.queue.pop(0) if self.queue else None


class FakeSubscription:
    msg_type = object

    def __init__(self, queue, destroyed=False):
        self.handle = FakeHandle(queue, destroyed)


class FakeRecorder:
    """What Recorder._take_queued uses of the node."""

    def __init__(self, subscriptions):
        self.subscriptions_by_topic = {t: (s, "type", None) for t, s in subscriptions.items()}
        self.error = None
        self.written = []

    def _on_message(self, topic, data, info):
        self.written.append((topic, data, info["received_timestamp"]))


def queued(topic, n, start=0):
    return [(f"{topic}{k}".encode(), {"received_timestamp": 1000 + k}) for k in range(start, start + n)]


def test_a_sweep_takes_every_queued_message_of_every_topic_with_its_own_reception_time():
    rec = FakeRecorder({"/a": FakeSubscription(queued("a", 3)), "/b": FakeSubscription(queued("b", 2)),
                        "/not_subscribed": None,         # a topic the recorder could not subscribe to
                        "/gone": FakeSubscription(queued("g", 2), destroyed=True)})
    Recorder._take_queued(rec)
    assert rec.written == [("/a", b"a0", 1000), ("/a", b"a1", 1001), ("/a", b"a2", 1002),
                           ("/b", b"b0", 1000), ("/b", b"b1", 1001)]
    Recorder._take_queued(rec)
    assert len(rec.written) == 5, "an empty queue gives nothing more"


def test_a_backlog_is_taken_at_most_sweep_limit_per_topic_per_sweep_so_the_timers_run_between():
    sub = FakeSubscription(queued("a", SWEEP_LIMIT + 5))
    rec = FakeRecorder({"/a": sub})
    Recorder._take_queued(rec)
    assert len(rec.written) == SWEEP_LIMIT and len(sub.handle.queue) == 5
    Recorder._take_queued(rec)
    assert [w[2] for w in rec.written] == list(range(1000, 1000 + SWEEP_LIMIT + 5))


def test_a_failed_write_stops_the_sweep():
    rec = FakeRecorder({"/a": FakeSubscription(queued("a", 4)), "/b": FakeSubscription(queued("b", 4))})
    write = rec._on_message

    def failing(topic, data, info):
        write(topic, data, info)
        if len(rec.written) == 2:
            rec.error = "disk full"
    rec._on_message = failing
    Recorder._take_queued(rec)
    assert [w[1] for w in rec.written] == [b"a0", b"a1"]
