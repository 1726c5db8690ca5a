"""A ROS domain of this run's own: test sessions and benchmarks side by side never discover
each other's nodes.  Pure Python (no ROS import), so the model's tests need nothing else."""
from __future__ import annotations

import os

_domain_locks = []


class NoFreeDomain(RuntimeError):
    pass


def claim_ros_domain(first: int = 1, last: int = 100) -> int:
    """Take a ROS domain id no other run on this machine holds, for this process's life.

    A run (a test session, a benchmark) holds an exclusive lock on
    /tmp/underact-ros-domain-<id>.lock, so runs side by side never discover each other.
    """
    import fcntl
    for domain in range(first, last + 1):
        f = open(f"/tmp/underact-ros-domain-{domain}.lock", "w")
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            f.close()
            continue
        _domain_locks.append(f)
        return domain
    raise NoFreeDomain(f"no free ROS domain id in {first}..{last}")


def isolate_this_run() -> int:
    """Loopback-only discovery and a domain of our own, for tests and benchmarks."""
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ["ROS_DOMAIN_ID"] = str(claim_ros_domain())
    return int(os.environ["ROS_DOMAIN_ID"])


def process_alive(pid: int) -> bool:
    """Whether the process runs: a zombie, which still answers kill(0), does not."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


def _ancestors() -> set:
    pids, pid = set(), os.getpid()
    while pid > 1:
        pids.add(pid)
        try:
            with open(f"/proc/{pid}/stat") as f:
                pid = int(f.read().rsplit(")", 1)[1].split()[1])
        except (OSError, ValueError, IndexError):
            break
    return pids


def processes_in_this_domain(install: str) -> list:
    """(pid, command line) of every program of the workspace's `install` directory (its
    command line names it: the nodes, bringup, the emulator) started into this run's ROS
    domain (its environment says so), other than this process and its ancestors: after a
    test module, none should be left.  Linux /proc; [] elsewhere.  Another workspace's
    process, a user's own node that happens to share the domain id, or a helper of the test
    process itself (multiprocessing's resource tracker) is never listed."""
    domain = os.environ.get("ROS_DOMAIN_ID")
    if not domain or not os.path.isdir("/proc"):
        return []
    mine = _ancestors()
    marker = f"ROS_DOMAIN_ID={domain}".encode()
    found = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit() or int(entry) in mine:
            continue
        try:
            with open(f"/proc/{entry}/environ", "rb") as f:
                if marker not in f.read().split(b"\0"):
                    continue
            with open(f"/proc/{entry}/cmdline", "rb") as f:
                command = f.read().replace(b"\0", b" ").decode(errors="replace").strip()
        except OSError:
            continue        # gone already, or not ours to read
        if install.rstrip("/") + "/" in command:     # a zombie has no command line: nothing left to stop
            found.append((int(entry), command))
    return found


def stop_leftover_processes(install: str) -> list:
    """SIGKILL every process processes_in_this_domain(install) finds; returns what it
    found.  A graph a failed test left running would otherwise answer in the next test's."""
    import signal
    found = processes_in_this_domain(install)
    for pid, _ in found:
        try:
            os.kill(pid, signal.SIGKILL)
        except OSError:
            pass
    return found
