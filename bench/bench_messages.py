"""What one message costs a graph node in Python: rclpy's conversion against underact_ros.cdr.

    python bench/bench_messages.py [--n 20000]

Per message, in µs of wall time on this process (no DDS, no other process): taking a
JointState from its bytes, and building one of the controllers' commands (the state it
answers, with the output as the shoulder's effort) and serializing it, the way rclpy does it (Python message object) and the way the plant, the
controllers and the supervisor do it now (struct, cdr.py).  The last line is one JSON object.
"""
import argparse
import json
import time

from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from underact_ros import cdr


def per_call_us(fn, n):
    fn()
    start = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - start) / n * 1e6


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--n", type=int, default=20000, help="calls per figure")
    n = parser.parse_args().n
    state = cdr.joint_state(1_488_281_250, (0.1, 0.2, 0.3, 0.4), 0.5)
    stamp = deserialize_message(state, JointState).header.stamp

    def rclpy_command():
        msg = JointState()
        msg.header.stamp = stamp
        msg.name = ["shoulder", "elbow"]
        msg.position = [0.1, 0.3]
        msg.velocity = [0.2, 0.4]
        msg.effort = [0.25, 0.0]
        return serialize_message(msg)

    figures = {
        "take_joint_state_rclpy_us": per_call_us(lambda: deserialize_message(state, JointState), n),
        "take_joint_state_cdr_us": per_call_us(lambda: cdr.read_joint_state(state), n),
        "build_command_rclpy_us": per_call_us(rclpy_command, n),
        "build_command_cdr_us": per_call_us(lambda: cdr.joint_state(1_488_281_250, (0.1, 0.2, 0.3, 0.4), 0.25), n),
        "build_float64_rclpy_us": per_call_us(lambda: serialize_message(Float64(data=0.25)), n),
        "build_float64_cdr_us": per_call_us(lambda: cdr.float64(0.25), n),
    }
    for name, value in figures.items():
        print(f"{name:28s} {value:8.2f}")
    print(json.dumps({k: round(v, 2) for k, v in figures.items()}))


if __name__ == "__main__":
    main()
