"""One reference for the whole graph, taken by every consumer from the same sample (pure: no ROS).

docs/design.md, "One reference for the whole graph".  The supervisor is the one consumer of
the user's `/reference` topic.  It takes a new desired state at a sample it decides (stamp k)
and announces it on `supervisor/reference` with the first stamp it applies to (k + 1 ns in
lockstep: the next sample; k + lead in real time).  In lockstep it sends the command of
sample k only once every reader has acknowledged the announcement, so no controller can see
sample k + 1 before it holds the announcement.  Every consumer (both controllers, the
supervisor itself) keeps a `ReferenceTimeline` and, for each sample, uses the newest
announcement whose first stamp the sample has reached.

- `IncomingReferences`: the user's messages, which may come twice (a latched publisher
  matches both of the input's subscriptions) or out of order (the latched history of two
  publishers at start): only a message newer (by its writer's source timestamp) than the last
  one taken is taken.
- `ReferencePlan`: the supervisor's side: the desired state waiting to be announced, and the
  announcement at a decided sample.
- `ReferenceTimeline`: a consumer's side: the desired state in force at each sample.
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Announcement:
    """A desired state and the first sample stamp (ns) it applies to; seq counts them from 1."""
    seq: int
    from_ns: int
    value: tuple


class IncomingReferences:
    """The newest-wins filter of the messages of /reference (all its subscriptions together)."""

    def __init__(self):
        self.last_source_ns = None

    def take(self, source_ns) -> bool:
        """Whether a message sent at `source_ns` (its writer's clock, ns; None if unknown) is
        new: not a second delivery of one taken and not older than one taken."""
        if source_ns is None or source_ns <= 0:
            return True
        if self.last_source_ns is not None and source_ns <= self.last_source_ns:
            return False
        self.last_source_ns = source_ns
        return True


class ReferencePlan:
    """The supervisor's announcements.  `propose` a desired state at any time; `announce` at
    a decided sample turns the newest proposal into an Announcement (or returns None)."""

    def __init__(self, value):
        self.current = tuple(value)      # the value of the last announcement (or the start's)
        self.pending = None
        self.seq = 0

    def propose(self, value) -> bool:
        """A desired state to announce; False when it changes nothing."""
        value = tuple(float(v) for v in value)
        if value == (self.pending if self.pending is not None else self.current):
            return False
        self.pending = None if value == self.current else value
        return self.pending is not None

    def announce(self, after_ns: int | None, lead_ns: int = 0) -> Announcement | None:
        """The announcement of the pending proposal, applying from the first sample stamped
        after `after_ns` + `lead_ns` (after_ns None: no sample decided yet, from the start)."""
        if self.pending is None:
            return None
        self.seq += 1
        from_ns = 0 if after_ns is None else after_ns + max(0, int(lead_ns)) + 1
        ann = Announcement(self.seq, from_ns, self.pending)
        self.current, self.pending = self.pending, None
        return ann


class ReferenceTimeline:
    """The desired state in force at each sample, from the announcements a consumer holds.

    `value_at(stamp)` returns (value, applied): `applied` is the Announcement that took effect
    at this sample (None if none did), and `late` is set when an announcement came after the
    consumer had already answered a sample it should have applied to (never in lockstep)."""

    def __init__(self, value):
        self.value = tuple(value)
        self.seq = 0
        self.waiting = []        # announcements not yet in force, by seq
        self.last_stamp = None   # the newest sample answered
        self.late = []           # (announcement, stamp it was applied at) of late ones

    def add(self, ann: Announcement) -> bool:
        """Hold an announcement (a repeat or an older one is ignored); True if new."""
        if ann.seq <= self.seq or any(a.seq == ann.seq for a in self.waiting):
            return False
        self.waiting.append(ann)
        self.waiting.sort(key=lambda a: a.seq)
        return True

    def override(self, value):
        """This node's own desired_state parameter: in force from the next sample, this node only."""
        self.value = tuple(value)

    def value_at(self, stamp: int) -> tuple:
        applied = None
        while self.waiting and self.waiting[0].from_ns <= stamp:
            ann = self.waiting.pop(0)
            if self.last_stamp is not None and ann.from_ns <= self.last_stamp:
                self.late.append((ann, stamp))
            self.value, self.seq, applied = ann.value, ann.seq, ann
        if self.last_stamp is None or stamp > self.last_stamp:
            self.last_stamp = stamp
        return self.value, applied


def applied_line(ann: Announcement, stamp: int) -> str:
    """The log line every consumer writes when an announcement takes effect (tests read it)."""
    return f"desired state now {list(ann.value)} from sample stamp {stamp} ns (reference {ann.seq})"
