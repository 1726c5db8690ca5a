"""The pure rules of one reference for the whole graph (underact_control/reference_sync.py)."""
import pytest

from underact_control.reference_sync import Announcement, IncomingReferences, ReferencePlan, ReferenceTimeline

pytestmark = pytest.mark.unit

A, B, C = (1.0, 0.0, -1.0, 0.0), (0.5, 0.0, 0.5, 0.0), (0.2, 0.0, 0.0, 0.0)


def test_a_message_taken_twice_or_older_than_one_taken_is_dropped():
    incoming = IncomingReferences()
    assert incoming.take(100) and not incoming.take(100) and not incoming.take(50) and incoming.take(101)


def test_the_plan_announces_the_newest_proposal_from_the_sample_after_the_one_decided():
    plan = ReferencePlan((0.0,) * 4)
    assert not plan.propose((0.0,) * 4)                    # no change, nothing to announce
    assert plan.propose(A) and plan.propose(B)             # B replaces A before any sample
    assert plan.announce(30) == Announcement(1, 31, B)
    assert plan.announce(40) is None
    assert plan.propose(C) and plan.announce(50, lead_ns=200) == Announcement(2, 251, C)
    assert plan.propose(A) and plan.announce(None).from_ns == 0


def test_a_timeline_applies_each_announcement_at_its_first_sample_and_flags_a_late_one():
    t = ReferenceTimeline((0.0,) * 4)
    assert t.value_at(0) == ((0.0,) * 4, None)
    t.add(Announcement(1, 21, A))
    assert t.value_at(10)[0] == (0.0,) * 4
    value, applied = t.value_at(30)
    assert value == A and applied.seq == 1 and not t.late
    assert not t.add(Announcement(1, 21, A))               # a repeat (the latched history) is ignored
    t.add(Announcement(2, 35, B))                           # came after sample 40 was answered:
    t.value_at(40)
    assert t.value == B and t.late == []                    # in time for 40 (35 <= 40, 35 > 30)
    t.add(Announcement(3, 41, C))
    t.value_at(60)                                          # its first sample (50) was never seen here
    assert t.value == C and t.late == []
    t.add(Announcement(4, 45, A))                           # 45 <= 60, already answered: late
    t.value_at(70)
    assert t.value == A and [a.seq for a, _ in t.late] == [4]
