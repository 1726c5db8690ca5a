"""Workspace-wide pytest set-up: every test run gets its own ROS domain, loopback only.

A run takes the first free domain id in 1..100 by holding an exclusive lock on
/tmp/underact-ros-domain-<id>.lock for its whole life, so parallel runs (two checkouts,
CI beside a developer) never discover each other's nodes.
"""
import fcntl
import os

_lock_file = None


def _claim_domain() -> int:
    global _lock_file
    for domain in range(1, 101):
        f = open(f"/tmp/underact-ros-domain-{domain}.lock", "w")
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            f.close()
            continue
        _lock_file = f
        return domain
    raise RuntimeError("no free ROS domain id in 1..100 for this test run")


def pytest_configure(config):
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ["ROS_DOMAIN_ID"] = str(_claim_domain())


def pytest_report_header(config):
    return f"ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID')} ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST"
