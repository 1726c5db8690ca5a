"""Workspace-wide pytest set-up: every test run gets its own ROS domain, loopback only.

A run takes the first free domain id in 1..100 by holding an exclusive lock for its whole
life (underact_testing.domain.claim_ros_domain, pure Python), so parallel runs (two
checkouts, CI beside a developer) never discover each other's nodes.  Nothing here needs ROS
or the bringup: the model's unit tests run with underact_core and underact_testing alone.

Every test file says which layer it belongs to with a module-level `pytestmark` of one or more
of LAYER_MARKS (pytest.ini describes each); a test without one stops the collection, so
`pytest -m unit` leaves nothing out by accident.
"""
import os
import warnings

import pytest


def pytest_configure(config):
    from underact_testing.domain import isolate_this_run
    isolate_this_run()


LAYER_MARKS = ("unit", "graph", "pty", "slow")


def unmarked_files(items) -> list:
    """The files (as pytest names them) of the items that carry none of LAYER_MARKS."""
    files = []
    for item in items:
        name = item.nodeid.split("::")[0]
        if name not in files and not any(item.get_closest_marker(m) for m in LAYER_MARKS):
            files.append(name)
    return files


@pytest.hookimpl(tryfirst=True)     # before -m deselects: an unmarked test must not just vanish
def pytest_collection_modifyitems(config, items):
    files = unmarked_files(items)
    if files:
        raise pytest.UsageError(
            f"{', '.join(files)}: no layer mark; add `pytestmark = pytest.mark.unit` (or graph, pty, "
            f"slow: pytest.ini says which) at the top of the file")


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
