"""Publishing a serialized message every control sample, at the least cost rclpy allows.

`SamplePublisher(publisher)` wraps an rclpy publisher of a loop topic.  `publish(data)`
hands CDR bytes (underact_ros.cdr) to the publisher's handle, and only while at least one
reader is matched.  Both save CPU on every sample of every node:
- rclpy's `Publisher.publish` costs about 2 us more per call than the handle's
  `publish_raw` (its destruction guard and type checks, in Python): with no reader
  4.2-4.9 us against 2.2-2.6 us;
- a publish to a volatile topic no reader is matched to reaches nobody, yet costs those
  4-5 us.  Asking the handle for the count costs 0.6-0.8 us, so a skipped publish costs
  0.8-0.9 us (docs/diagnostics.md, "The cost of a publish").

Skipping when no reader is matched changes nothing a reader could see.  The graph's topics
are volatile (underact_ros.qos.reliable_qos), so a reader that matches later would never be
given an earlier sample, and the count is Fast DDS's own matched-reader count, read at each
publish: a reader matched by then is published to, as before.  `readers()` lets a caller
skip serializing too.

The publisher must outlive the calls (it does: nodes publish from their callbacks or from
the control process's side thread, and are destroyed after those have stopped)."""
from __future__ import annotations


class SamplePublisher:
    def __init__(self, publisher):
        self.publisher = publisher          # the rclpy Publisher (topic name, QoS, acks)
        self._handle = publisher.handle
        self.sent = 0                       # messages handed to DDS

    def readers(self) -> int:
        """Readers matched now (Fast DDS's count)."""
        return self._handle.get_subscription_count()

    def send(self, data: bytes) -> None:
        """Publish the serialized message (after the caller saw readers())."""
        self._handle.publish_raw(data)
        self.sent += 1

    def publish(self, data: bytes) -> bool:
        """Publish the serialized message if any reader is matched; True if it was."""
        handle = self._handle
        if handle.get_subscription_count():
            handle.publish_raw(data)
            self.sent += 1
            return True
        return False
