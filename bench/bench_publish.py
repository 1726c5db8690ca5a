"""What one publish of a serialized sample costs a node, with no reader and with one.

    python bench/bench_publish.py [--n 20000]

Per call, in µs of wall time in this process: rclpy's Publisher.publish of CDR bytes, the
publisher handle's publish_raw, asking the handle for the matched-reader count, and
underact_ros.sample_publisher.SamplePublisher.publish (the count, then publish_raw only if
a reader is matched), first with no reader, then with one reader in another process (a
raw subscription spinning there, as a graph node's).  Loopback-only DDS in a domain of its
own.  The last line is one JSON object.
"""
import argparse
import json
import os
import subprocess
import sys
import time

from bench_messages import per_call_us
from graph_bench import isolate_this_run

_READER = """
import rclpy, sys
from rclpy.executors import SingleThreadedExecutor
from std_msgs.msg import Float64
from underact_ros.qos import quick_acknowledgements, reliable_qos
quick_acknowledgements()
rclpy.init()
node = rclpy.create_node("bench_publish_reader")
node.create_subscription(Float64, sys.argv[1], lambda data: None, reliable_qos(), raw=True)
print("ready", flush=True)
try:
    rclpy.spin(node)
except BaseException:
    pass
"""


def figures(pub, out, data, n, suffix):
    handle = pub.handle
    return {f"publish_rclpy_{suffix}_us": per_call_us(lambda: pub.publish(data), n),
            f"publish_raw_{suffix}_us": per_call_us(lambda: handle.publish_raw(data), n),
            f"reader_count_{suffix}_us": per_call_us(lambda: handle.get_subscription_count(), n),
            f"sample_publisher_{suffix}_us": per_call_us(lambda: out.publish(data), n)}


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--n", type=int, default=20000, help="calls per figure")
    n = parser.parse_args().n
    if n <= 0:
        sys.exit("bench_publish: --n must be positive")
    isolate_this_run()
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    import rclpy
    from std_msgs.msg import Float64

    from underact_ros import cdr
    from underact_ros.qos import quick_acknowledgements, reliable_qos
    from underact_ros.sample_publisher import SamplePublisher
    quick_acknowledgements()
    rclpy.init()
    topic = f"bench_publish_{os.getpid()}"
    node = rclpy.create_node("bench_publish_writer")
    pub = node.create_publisher(Float64, topic, reliable_qos())
    out = SamplePublisher(pub)
    data = cdr.float64(0.25)
    result = figures(pub, out, data, n, "no_reader")
    reader = subprocess.Popen([sys.executable, "-c", _READER, topic], stdout=subprocess.PIPE, text=True)
    try:
        reader.stdout.readline()
        end = time.monotonic() + 60
        while out.readers() < 1:
            if time.monotonic() > end:
                sys.exit("bench_publish: the reader process never matched")
            time.sleep(0.05)
        result.update(figures(pub, out, data, n, "one_reader"))
    finally:
        reader.terminate()
        reader.wait(30)
        node.destroy_node()
        rclpy.shutdown()
    for name, value in result.items():
        print(f"{name:34s} {value:8.2f}")
    print(json.dumps({k: round(v, 2) for k, v in result.items()}))


if __name__ == "__main__":
    main()
