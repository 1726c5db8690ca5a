"""What can happen on the emulated board, and which of it happens next."""
from __future__ import annotations

import enum
from typing import Callable, Optional


class Event(enum.IntEnum):
    """The board's events.  Two due at the same time are handled in this order."""
    SAMPLE = 0           # the next stream sample is latched
    WATCHDOG = 1         # the board's watchdog deadline
    HOST_FRAME = 2       # a host frame's last byte has arrived
    BOARD_FRAME = 3      # a board frame has crossed the line to the host
    DISCONNECT = 4       # --disconnect-after
    RECONNECT = 5        # --reconnect-after
    FAULT = 6            # --fault-after: an H-bridge fault latches


class EventQueue:
    """The pending events: one-shot timers set with `at`, and deadlines that their owners move
    (the next sample, the watchdog, the heads of the line's queues), asked for with `watch`.
    `next()` is the earliest (time, Event); `pop_due(now)` takes it if it is due."""

    def __init__(self):
        self._timers: dict = {}
        self._watched: list = []

    def at(self, kind: Event, t: Optional[float]):
        if t is None:
            self._timers.pop(kind, None)
        else:
            self._timers[kind] = t

    def watch(self, kind: Event, deadline: Callable[[], Optional[float]]):
        self._watched.append((kind, deadline))

    def next(self):
        pending = [(t, kind) for kind, t in self._timers.items()]
        for kind, deadline in self._watched:
            t = deadline()
            if t is not None:
                pending.append((t, kind))
        return min(pending) if pending else None

    def pop_due(self, now: float):
        event = self.next()
        if event is None or event[0] > now:
            return None
        self._timers.pop(event[1], None)
        return event
