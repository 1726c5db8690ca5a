"""SamplePublisher: a serialized message goes out while a reader is matched, and only then."""
import os
import time

import pytest

pytestmark = pytest.mark.unit


def _wait(condition, spin, timeout=30.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if condition():
            return True
        spin()
    return condition()


def test_a_sample_reaches_a_matched_reader_and_is_not_published_while_none_is():
    pytest.importorskip("rclpy")
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import Float64

    from underact_ros import cdr
    from underact_ros.qos import reliable_qos
    from underact_ros.sample_publisher import SamplePublisher
    from underact_ros.spin import private_context_nodes

    topic = f"sample_publisher_probe_{os.getpid()}"
    with private_context_nodes() as make:
        writer = make("sample_writer")
        out = SamplePublisher(writer.create_publisher(Float64, topic, reliable_qos()))
        assert out.readers() == 0
        assert out.publish(cdr.float64(1.0)) is False
        assert out.sent == 0

        reader = make("sample_reader")
        received = []
        sub = reader.create_subscription(Float64, topic, received.append, reliable_qos(), raw=True)
        executor = SingleThreadedExecutor(context=reader.context)
        executor.add_node(reader)
        spin = lambda: executor.spin_once(timeout_sec=0.05)  # noqa: E731
        assert _wait(lambda: out.readers() == 1, spin), "the reader never matched"

        assert out.publish(cdr.float64(2.5)) is True
        assert _wait(lambda: received, spin), "the matched reader got nothing"
        assert [cdr.read_float64(data) for data in received] == [2.5]   # 1.0 went to nobody
        assert out.sent == 1

        reader.destroy_subscription(sub)
        assert _wait(lambda: out.readers() == 0, spin), "the reader never unmatched"
        assert out.publish(cdr.float64(3.0)) is False
        assert out.sent == 1
        executor.shutdown()
