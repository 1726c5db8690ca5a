"""The supervisor's pairing of decisions and controller outputs, without ROS traffic."""
import pytest

from underact_control.supervisor_node import CommandPairing

pytestmark = pytest.mark.unit


def test_output_after_decision_is_sent_once():
    p = CommandPairing()
    assert p.add_decision(10, 1) is None
    assert p.add_output(2, 10, -3.0) is None      # not the chosen controller
    assert p.add_output(1, 10, 0.25) == 0.25
    assert p.add_output(1, 10, 0.25) is None      # a repeat for an answered stamp
    assert p.add_decision(10, 1) is None          # a re-sent state


def test_output_before_decision_waits_for_it():
    p = CommandPairing()
    assert p.add_output(1, 20, 0.1) is None
    assert p.add_output(2, 20, 0.2) is None
    assert p.add_decision(20, 2) == 0.2


def test_outputs_are_never_paired_across_stamps():
    p = CommandPairing()
    p.add_output(1, 30, 1.0)
    assert p.add_decision(40, 1) is None          # output of stamp 30 must not serve stamp 40
    assert p.add_output(1, 40, 4.0) == 4.0
    assert p.add_decision(30, 1) is None          # older than an answered stamp: dropped
