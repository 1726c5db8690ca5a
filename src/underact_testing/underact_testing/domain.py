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
