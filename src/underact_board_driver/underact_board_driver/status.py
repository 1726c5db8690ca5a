"""The session's health as the driver shows it: levels, the status word and text of
board/status, the diagnostic counters (LinkStatistics), and the event lines and their
throttling.

conditions() and status() read a BoardSession and change nothing in it; hardware.health()
turns their answer into board/status and diagnostics.
"""
from __future__ import annotations

from dataclasses import dataclass

from .session_config import RUN, SWITCH, ZERO

OK, WARN, ERROR = "ok", "warn", "error"
LEVEL_RANK = {OK: 0, WARN: 1, ERROR: 2}

# Passing trouble that keeps the status "degraded" (and diagnostics WARN) for log_throttle
# after its last occurrence, so that a flag toggling every frame does not flap the status.
HELD = {
    "board_watchdog": "board watchdog tripped: duty forced to 0 by the board",
    "blind": "no board samples for a while: duty 0 meanwhile",
    "implausible": "implausible board frames dropped",
    "duplicate": "duplicate board frames dropped",
    "backward": "board frames out of order dropped",
    "restart": "the board's sequence restarted",
    "losing": "losing board frames",
    "rate_slow": "the board streams slower than configured",
}


@dataclass
class LinkStatistics:
    frames: int = 0              # good board frames (CRC intact)
    bad_frames: int = 0          # candidate frames with a bad CRC (dropped)
    garbage_bytes: int = 0       # bytes outside any frame
    dropped_frames: int = 0      # board sequence numbers that never arrived
    duplicate_frames: int = 0    # S5: a sequence number repeated (dropped)
    out_of_order_frames: int = 0  # S5: a backward sequence step (dropped)
    sequence_restarts: int = 0   # S5: the board's sequence started again elsewhere
    implausible_frames: int = 0  # S1: counter step beyond the speed limit (dropped)
    reference_losses: int = 0    # S1/S2: encoders re-zeroed while running
    board_resets: int = 0        # S2: ZEROED unasked or ENABLED lost without FAULT
    host_link_failures: int = 0  # S2: board watchdog set while DRIVE frames were being sent
    rate_mismatches: int = 0     # S5: episodes of a stream rate other than the configured one
    blind_spells: int = 0        # S3: no accepted frame for one period + sample_margin
    zero_duty_drives: int = 0    # S3: DRIVE frames sent with duty 0 because sample or command was not fresh
    board_watchdog_trips: int = 0
    command_timeouts: int = 0
    commands_rejected: int = 0   # non-finite or beyond max_command
    commands_out_of_range: int = 0  # of those, finite but beyond max_command
    commands_clamped: int = 0    # beyond torque_limit, clamped
    peak_command: float = 0.0    # largest |command| accepted (N m, before the clamp)
    drive_frames_sent: int = 0
    handshake_retries: int = 0
    gaps: int = 0                # port lost or board silent while running
    resumes: int = 0             # gaps after which the count continued
    rezeroes: int = 0            # gaps after which the board had lost its state
    faults: int = 0
    wiring_faults: int = 0       # S6: frozen encoder, reversed sign, duty not applied (motor off until reset)
    frozen_encoder: int = 0
    reversed_sign: int = 0
    duty_not_applied: int = 0
    rehomes: int = 0             # resets by the user (board/reset): encoders zeroed at the home pose
    frozen_peak_counts: float = 0.0     # S6 margins: the most counts the slowest arm had to move on a standing count
    reverse_longest_s: float = 0.0      #   the longest time the residual stayed against the torque beyond its bound
    duty_unjudged_frames: int = 0       #   full frames read too late to judge their duty (a starved reader)
    duty_mismatch_longest: int = 0      #   the most full frames in a row whose duty was not one sent

    def as_dict(self) -> dict:
        return dict(self.__dict__)



@dataclass
class SessionEvent:
    level: str           # "info", "warn", "error"
    text: str


class ThrottledEvents:
    """One log line per kind of event per `period`; the repeats in between are counted and
    said in the next line of that kind (or by flush())."""

    def __init__(self, period: float):
        self.period = period
        self.last = {}           # key -> time of the last line
        self.repeats = {}        # key -> (level, text, count) not yet said

    def report(self, key: str, level: str, text: str, now: float):
        last = self.last.get(key)
        if last is None or now - last >= self.period:
            _, _, n = self.repeats.pop(key, (level, text, 0))
            self.last[key] = now
            if n:
                text += f" ({n} more in the {now - last:.1f} s before this one)"
            return SessionEvent(level, text)
        _, _, n = self.repeats.get(key, (level, text, 0))
        self.repeats[key] = (level, text, n + 1)
        return None

    def flush(self, now: float) -> list:
        out = []
        for key, (level, text, n) in list(self.repeats.items()):
            if now - self.last[key] >= self.period:
                out.append(SessionEvent(level, f"{text} ({n} more in the last {now - self.last[key]:.1f} s)"))
                del self.repeats[key]
                self.last[key] = now
        return out



class WorstLevel:
    """The worst level noted since the last take() (so a diagnostics period shows what passed in it)."""

    def __init__(self):
        self.level = OK

    def note(self, level: str):
        if LEVEL_RANK[level] > LEVEL_RANK[self.level]:
            self.level = level

    def take(self) -> str:
        level, self.level = self.level, OK
        return level


def conditions(s) -> list:
    """(level, text) of everything wrong with BoardSession `s` now, worst first."""
    out = []
    if s.fault_latched:
        out.append((ERROR, "H-bridge fault, motor off until restart"))
    if s.reference_lost and s.state == ZERO:
        out.append((WARN if s.rehoming else ERROR, f"{s.reference_lost}; motor off, zeroing the encoders again"))
    if s.state == RUN:
        if s.wiring_fault:
            out.append((ERROR, f"{s.wiring_fault}; motor off until reset (board/reset)"))
        elif s.rehome_required:
            out.append((ERROR, f"encoder reference lost ({s.rehome_required}): motor off until the arm is "
                               f"re-homed (put it at its home pose, then board/reset)"))
        if s.host_link_dead:
            out.append((ERROR, "the board's watchdog stays set while DRIVE frames are sent: the host->board "
                               "direction is dead, motor stopped by the board"))
        if s.rate_wrong:
            out.append((ERROR, f"board streams {s.observed_rate:.0f} frames/s, configured "
                               f"{s.config.stream_rate:g}: motor off until it agrees"))
        if s.rate_slow:
            out.append((WARN, f"board streams {s.observed_rate:.0f} frames/s, configured "
                              f"{s.config.stream_rate:g}"))
        if s.blind:
            out.append((WARN, f"no board sample for over {s.config.blind_after * 1000:.0f} ms: duty 0"))
        if s.losing:
            out.append((WARN, s.losing))
    if s.state == RUN and s.latest_time is not None:
        for key, (level, text, t) in s.recent.items():
            if s.latest_time - t < s.config.log_throttle:
                out.append((level, text))
    out.sort(key=lambda c: -LEVEL_RANK[c[0]])
    return out


def status(s) -> tuple:
    """(level, word, detail) of BoardSession `s` for board/status and diagnostics: word is
    connecting, running, degraded, fault, rezeroing or disconnected."""
    found = conditions(s)
    if s.fault_latched:
        return ERROR, "fault", found[0][1]
    if s.state == ZERO and s.reference_lost:
        level, detail = found[0]
        return level, "rezeroing", detail
    if s.state == SWITCH:
        return WARN, "connecting", "switching the board to compact frames"
    if s.state == RUN:
        if found:
            level, detail = found[0]
            return level, ("fault" if level == ERROR else "degraded"), detail
        return OK, "running", ""
    if s.referenced:
        return WARN, "disconnected", "no frames from the board; motor off, asking it to stream again"
    return WARN, "connecting", "configuring the board"
