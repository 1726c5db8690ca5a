"""Workspace-wide pytest set-up: every test run gets its own ROS domain, loopback only.

A run takes the first free domain id in 1..100 by holding an exclusive lock for its whole
life (underact_testing.domain.claim_ros_domain, pure Python), so parallel runs (two
checkouts, CI beside a developer) never discover each other's nodes.  Nothing here needs ROS
or the bringup: the model's unit tests run with underact_core and underact_testing alone.
"""
import os


def pytest_configure(config):
    from underact_testing.domain import isolate_this_run
    isolate_this_run()


def pytest_report_header(config):
    return (f"ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID')} "
            f"ROS_AUTOMATIC_DISCOVERY_RANGE={os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE')}")
