"""The one wait helper of the tests: poll a predicate until it holds or time runs out."""
from __future__ import annotations

import time


def wait_for(predicate, timeout: float = 20.0, poll: float = 0.02) -> bool:
    """Poll `predicate` every `poll` s until it is true (True) or `timeout` s pass; then one
    last look, so a predicate that became true while this process was starved still counts."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(poll)
    return bool(predicate())
