"""The machine's own floor under the 2048 Hz board loop: how late two SCHED_FIFO processes
answer each other, with no Python work between, over a pty (the emulated board's link) and
over a socketpair (no tty layer).

    python bench/bench_wakeup_floor.py [--rounds 5000] [--hog]

Each round: write 10 bytes, the other process echoes them, wait for the echo; then sleep
0.4 ms (a 2048 Hz period is 0.49 ms).  Prints p50, p99, p99.9, max and the share of round
trips over 1 ms (a round trip that long costs the board loop a period).  --hog runs
`python3 -c 'while True: pass'` beside it, as the test suite's load check does.
The last line is JSON: {"pty": {...}, "socketpair": {...}, "hog": bool, "fifo": bool}.
"""
import argparse
import json
import os
import pty
import socket
import subprocess
import sys
import time
import tty


def fifo(priority):
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        return True
    except (AttributeError, OSError):
        return False


def echo_loop(read, write):
    fifo(90)
    while True:
        data = read()
        if not data or data == b"q":
            os._exit(0)
        write(data)


def measure(kind, rounds):
    if kind == "pty":
        master, slave = pty.openpty()
        tty.setraw(slave)
        ours_read, ours_write = (lambda: os.read(slave, 100)), (lambda d: os.write(slave, d))
        theirs = ((lambda: os.read(master, 100)), (lambda d: os.write(master, d)))
    else:
        a, b = socket.socketpair()
        ours_read, ours_write = (lambda: a.recv(100)), a.send
        theirs = ((lambda: b.recv(100)), b.send)
    pid = os.fork()
    if pid == 0:
        echo_loop(*theirs)
    got_fifo = fifo(80)
    lat = []
    for _ in range(rounds):
        t = time.perf_counter()
        ours_write(b"0123456789")
        n = 0
        while n < 10:
            n += len(ours_read())
        lat.append(time.perf_counter() - t)
        time.sleep(0.0004)
    ours_write(b"q")
    os.waitpid(pid, 0)
    try:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    except (AttributeError, OSError):
        pass
    lat.sort()
    pick = lambda q: lat[min(len(lat) - 1, int(q * len(lat)))] * 1e6   # noqa: E731
    return got_fifo, {"p50_us": round(pick(0.5)), "p99_us": round(pick(0.99)), "p999_us": round(pick(0.999)),
                      "max_us": round(lat[-1] * 1e6), "over_1ms_share": round(sum(v > 1e-3 for v in lat) / len(lat), 5)}


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rounds", type=int, default=5000)
    parser.add_argument("--hog", action="store_true", help="a CPU-bound process beside the measurement")
    args = parser.parse_args()
    if args.rounds < 100:
        sys.exit("bench_wakeup_floor: --rounds must be at least 100")
    hog = subprocess.Popen([sys.executable, "-c", "while True: pass"]) if args.hog else None
    try:
        out = {}
        for kind in ("pty", "socketpair"):
            got_fifo, out[kind] = measure(kind, args.rounds)
            r = out[kind]
            print(f"{kind:10s} p50 {r['p50_us']} us, p99 {r['p99_us']} us, p99.9 {r['p999_us']} us, max {r['max_us']} us, "
                  f"over 1 ms {r['over_1ms_share']:.4f}", flush=True)
    finally:
        if hog:
            hog.kill()
    print(f"load average {os.getloadavg()[0]:.2f}; SCHED_FIFO {'granted' if got_fifo else 'refused'}")
    print(json.dumps({**out, "hog": bool(args.hog), "fifo": got_fifo}))


if __name__ == "__main__":
    main()
