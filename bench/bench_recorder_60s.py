#!/usr/bin/env python3
"""Recorder throughput: every graph topic at 1 kHz (9 topics, ~9000 messages/s, and the reference once) for 60 s
from a separate publisher process; prints published vs recorded per topic, messages lost,
the recorder's CPU use, the bag's size and how long closing took.

    python bench/bench_recorder_60s.py [--duration 60] [--rate 1000]

Needs the workspace built and sourced (source tools/env.sh); runs in a ROS domain of its own.
Target: no message lost and a complete bag (the exit status is 1 otherwise).

Last line, JSON: published, recorded (messages, all topics), lost, lost_by_topic ({topic: n},
only topics that lost any), recorder_cpu_share (the recorder's CPU time over the run's wall
time: 1.0 is one core), max_rss_mib (largest resident set of the child processes), bag_mib,
bytes_per_message, complete (the bag has its summary), close_s (stop signal -> recorder exited).
"""

import benchlib  # first: it puts the run in the built workspace

benchlib.enter_workspace()

import json
import os
import resource
import signal
import subprocess
import sys
import tempfile
import time

from underact_bag.reader import bag_info
from underact_bringup.processes import executable_path, graph_environment


def main():
    parser = benchlib.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=60.0, help="seconds of publishing (default 60)")
    parser.add_argument("--rate", type=float, default=1000.0, help="messages per second per topic (default 1000)")
    args = parser.parse_args()
    if not (args.duration > 0 and args.rate > 0):
        parser.error("--duration and --rate must be positive")
    benchlib.isolate_this_run()
    env = graph_environment()
    with tempfile.TemporaryDirectory() as tmp:
        bag = os.path.join(tmp, "bench.mcap")
        rec = subprocess.Popen([executable_path("underact_bag", "recorder"), "--ros-args", "-p", f"output:={bag}"],
                               env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        t0 = time.monotonic()
        pub = subprocess.run([sys.executable, "-m", "underact_testing.synthetic", "publish", "--rate", str(args.rate),
                              "--duration", str(args.duration)], env=env, capture_output=True, text=True)
        if pub.returncode != 0:
            rec.kill()
            sys.exit(f"publisher failed: {pub.stderr}")
        published = json.loads(pub.stdout.strip().splitlines()[-1])
        stop_at = time.monotonic()
        before = resource.getrusage(resource.RUSAGE_CHILDREN)   # the publisher's, already waited for
        rec.send_signal(signal.SIGINT)
        rec.wait(timeout=60)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        closed = time.monotonic() - stop_at
        wall = time.monotonic() - t0
        info = bag_info(bag)
        recorded = {t.lstrip("/"): v["count"] for t, v in info.topics.items() if t != "/rosout"}
        lost = {t: published[t] - recorded.get(t, 0) for t in published if published[t] != recorded.get(t, 0)}
        total = sum(published.values())
        cpu = (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
        size = os.path.getsize(bag)
        print(f"recorder bench: {args.rate:g} Hz x {args.duration:g} s, {len(published)} topics")
        print(f"  published {total} messages, recorded {sum(recorded.get(t, 0) for t in published)}, "
              f"lost {sum(lost.values())} {lost if lost else ''}")
        print("  per topic: " + ", ".join(f"{t} {published[t]}/{recorded.get(t, 0)}" for t in sorted(published)))
        print(f"  recorder CPU {cpu:.1f} s over {wall:.1f} s wall ({100 * cpu / wall:.0f} % of one core), "
              f"max RSS of the children {after.ru_maxrss / 1024:.0f} MiB")
        print(f"  bag {size / 2**20:.2f} MiB ({size / max(total, 1):.1f} B/message, zstd), complete={info.complete}, "
              f"closed {closed:.2f} s after the stop signal")
        recorded_total = sum(recorded.get(t, 0) for t in published)
        benchlib.print_result({"published": total, "recorded": recorded_total, "lost": sum(lost.values()),
                               "lost_by_topic": lost, "recorder_cpu_share": round(cpu / wall, 3),
                               "max_rss_mib": round(after.ru_maxrss / 1024), "bag_mib": round(size / 2**20, 2),
                               "bytes_per_message": round(size / max(total, 1), 1), "complete": info.complete,
                               "close_s": round(closed, 2)})
        return 0 if not lost and info.complete else 1


if __name__ == "__main__":
    sys.exit(main())
