"""Workspace-wide pytest set-up: every test run gets its own ROS domain, loopback only.

A run takes the first free domain id in 1..100 by holding an exclusive lock for its whole
life (underact_testing.domain.claim_ros_domain, pure Python), so parallel runs (two
checkouts, CI beside a developer) never discover each other's nodes.  Nothing here needs ROS
or the bringup: the model's unit tests run with underact_core and underact_testing alone.
"""
import os
import warnings

import pytest


def pytest_configure(config):
    from underact_testing.domain import isolate_this_run
    isolate_this_run()


def pytest_report_header(config):
    return (f"ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID')} "
            f"ROS_AUTOMATIC_DISCOVERY_RANGE={os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE')}")


@pytest.fixture(scope="module", autouse=True)
def no_process_outlives_its_module():
    """After each test module (its own fixtures' teardown included), no process of this run's
    domain is left: one that is (a graph whose test failed before stopping it) is killed and
    named in a warning, so it cannot answer in the next module's graph.  Set up first, torn
    down last."""
    yield
    from underact_testing.domain import stop_leftover_processes
    for pid, command in stop_leftover_processes(os.path.join(os.path.dirname(os.path.abspath(__file__)), "install")):
        warnings.warn(f"killed pid {pid}, left running by this test module: {command[:200]}")
