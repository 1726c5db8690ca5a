"""S1-S5, the driver's safety rules, as pure checks over the previous and the present frame.

Each check takes what it needs (the configuration, the last accepted frame's values, the
present frame, the time) and returns a verdict: a text, a flag or a small frozen dataclass.
The state they carry from frame to frame is in frozen dataclasses here too (HostLinkTrack,
RateTrack), kept by the session (session.BoardSession), which acts on the verdicts: drops
a frame, counts it, logs it, turns the motor off, zeroes again.  S6 (wiring faults) is in
wiring.py, in the same shape.

  S1 plausibility   implausible(): a counter step beyond what the joint can turn at its speed
                    limit (speed_limits) in the time elapsed, one count of quantisation
                    allowed; implausible_zero(): a ZEROED answer that does not count from 0.
  S2 board state    board_state(): ZEROED the host did not ask for, or ENABLED lost without
                    FAULT, is a board reset; host_link_frame() / host_link_drive(): WATCHDOG
                    still set HOST_LINK_WATCHDOGS board-watchdog times (and as many frames)
                    after a DRIVE was sent means the host->board direction is dead.
  S3 no stale or    blind(): no accepted frame for one period + sample_margin;
     blind output   drive_duty(): 0 unless the sample and the command are fresh, else the
                    motor model's duty for the held command.
  S4 command bounds command_bounds(): not finite or beyond max_command is refused, beyond
                    torque_limit clamped; drive_speed(): the back-EMF term's speed, clamped.
  S5 sequence       sequence(): duplicate, backward, a restarted count, or forward by a step;
     and rate       long_gap(): silent long enough for the 8-bit sequence to have wrapped;
                    rate_window(): the stream rate from the sequence over rate_window, too
                    fast (two windows in a row; hysteresis back), too slow, or losing frames.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

from .drive import duty_for_torque
from .encoders import signed_delta
from .protocol import BoardFrame
from .session_config import SessionConfig

# S2: the board's WATCHDOG still set this many watchdog times (and as many frames) after a DRIVE
# was sent means the host->board direction is dead.  Not 1: a starved process (the board's or
# the host's) delays frames, and the board's watchdog already holds the motor at duty 0.
HOST_LINK_WATCHDOGS = 5


# ------------------------------------------------------------------------- S1 plausibility
def implausible(c: SessionConfig, last_raw: tuple, f: BoardFrame, elapsed: float) -> str | None:
    """Why the counter steps from `last_raw` (shoulder, elbow) to frame f in `elapsed` s are
    beyond the joints' speed limits (None: they are not)."""
    for last, raw, limit, geometry, joint in ((last_raw[0], f.count1, c.speed_limits[0], c.shoulder, "shoulder"),
                                              (last_raw[1], f.count2, c.speed_limits[1], c.elbow, "elbow")):
        step = signed_delta(last, raw)
        allowed = limit * elapsed / geometry.radians_per_count + 1.0   # one count of quantisation
        if abs(step) > allowed:
            return (f"{joint} counter moved {step:+d} counts in {elapsed * 1000:.1f} ms, "
                    f"{abs(step) * geometry.radians_per_count / elapsed:.0f} rad/s "
                    f"(limit {limit:g} rad/s)")
    return None


def implausible_zero(c: SessionConfig, f: BoardFrame, elapsed: float) -> str | None:
    """A counter just zeroed reads within what the joint can turn since the ZERO was sent
    `elapsed` s ago; else why not."""
    for raw, limit, geometry, joint in ((f.count1, c.speed_limits[0], c.shoulder, "shoulder"),
                                        (f.count2, c.speed_limits[1], c.elbow, "elbow")):
        counts = signed_delta(0, raw)
        if abs(counts) > limit * elapsed / geometry.radians_per_count + 1.0:
            return f"{joint} counter reads {counts:+d} counts {elapsed * 1000:.1f} ms after ZERO"
    return None


# ------------------------------------------------------------------------- S2 board state
@dataclass(frozen=True)
class BoardState:
    zero_expected: bool          # ZEROED is the host's until a frame shows it clear
    enabled_expected: bool       # the board showed ENABLED after the host sent ENABLE
    reset: str | None = None     # why this frame shows a board reset (None: it does not)


def board_state(f: BoardFrame, zero_expected: bool, enabled_expected: bool, enable_sent: bool) -> BoardState:
    """S2 on a frame in RUN, before its counts are believed."""
    if not f.zeroed:
        zero_expected = False
    elif not zero_expected:
        return BoardState(zero_expected, enabled_expected, "the board set ZEROED unasked")
    if f.enabled:
        if enable_sent:
            enabled_expected = True
    elif enabled_expected and not f.fault:
        return BoardState(zero_expected, enabled_expected, "the board dropped ENABLED without a FAULT")
    return BoardState(zero_expected, enabled_expected)


@dataclass(frozen=True)
class HostLinkTrack:
    seen: bool = False                 # the last frame showed WATCHDOG
    drive_time: float | None = None    # the first DRIVE sent while WATCHDOG was seen set
    frames: int = 0                    # frames with WATCHDOG since then
    dead: bool = False                 # the host->board direction is dead


@dataclass(frozen=True)
class HostLinkVerdict:
    tripped: bool = False              # WATCHDOG set on this frame, clear on the last: the board's watchdog tripped
    dead: bool = False                 # the host->board direction found dead on this frame
    cleared: bool = False              # it was dead, and WATCHDOG is clear now


def host_link_frame(c: SessionConfig, track: HostLinkTrack, watchdog: bool, now: float) -> tuple:
    """One frame's WATCHDOG flag at `now`: (new track, HostLinkVerdict)."""
    if not watchdog:
        return HostLinkTrack(), HostLinkVerdict(cleared=track.dead)
    tripped = not track.seen
    drive_time, frames, dead, found = track.drive_time, track.frames, track.dead, False
    if drive_time is not None:
        frames += 1
        wait = HOST_LINK_WATCHDOGS * c.board_watchdog
        if not dead and frames >= wait * c.stream_rate and now - drive_time >= wait:
            dead = found = True
    return HostLinkTrack(True, drive_time, frames, dead), HostLinkVerdict(tripped=tripped, dead=found)


def host_link_drive(track: HostLinkTrack, now: float) -> HostLinkTrack:
    """A DRIVE sent in RUN at `now`: the wait for WATCHDOG to clear starts at the first."""
    if track.seen and track.drive_time is None:
        return HostLinkTrack(track.seen, now, 0, track.dead)
    return track


# ------------------------------------------------------------------------- S3 no stale or blind output
def blind(c: SessionConfig, last_frame_time: float | None, now: float) -> bool:
    """No accepted frame for one period + sample_margin (never in lockstep: the board waits
    for the host, so host time says nothing)."""
    if c.lockstep:
        return False
    return last_frame_time is None or now - last_frame_time > c.blind_after


def drive_duty(c: SessionConfig, torque: float, speed: float, *, command_stale: bool, blind_now: bool,
               confirming: bool, fresh_command: bool) -> int:
    """The duty of a DRIVE sent now: 0 unless the command is not stale, the sample not blind,
    the first sample confirmed and a command came after it; else the motor model's duty for
    the held command at the estimated speed (clamped, S4)."""
    if command_stale or blind_now or confirming or not fresh_command:
        return 0
    return duty_for_torque(c.motor, torque, drive_speed(c, speed))


# ------------------------------------------------------------------------- S4 command bounds
def drive_speed(c: SessionConfig, speed: float) -> float:
    """The speed the back-EMF term uses: the estimate, bounded by the shoulder's limit."""
    limit = c.speed_limits[0]
    return max(-limit, min(limit, speed))


@dataclass(frozen=True)
class CommandBounds:
    torque: float                # the command to hold (clamped); nan when refused
    refused: str | None = None   # why it is refused (None: accepted)
    out_of_range: bool = False   # refused: finite but beyond max_command
    clamped: bool = False        # accepted, clamped to torque_limit
    magnitude: float = 0.0       # accepted: |command| before the clamp


def command_bounds(c: SessionConfig, torque) -> CommandBounds:
    try:
        t = float(torque)
    except (TypeError, ValueError, OverflowError):
        t = math.nan
    if not math.isfinite(t):
        return CommandBounds(math.nan, f"torque command {torque!r} is not a finite number; ignored")
    if abs(t) > c.max_command:
        return CommandBounds(math.nan, f"torque command {t:g} N m is beyond max_command ({c.max_command:g} N m); "
                                       f"ignored", out_of_range=True)
    if abs(t) > c.torque_limit:
        return CommandBounds(math.copysign(c.torque_limit, t), clamped=True, magnitude=abs(t))
    return CommandBounds(t, magnitude=abs(t))


# ------------------------------------------------------------------------- S5 sequence and rate
FORWARD, DUPLICATE, BACKWARD, RESTART, GAP = "forward", "duplicate", "backward", "restart", "gap"


def long_gap(c: SessionConfig, previous_time: float, now: float) -> bool:
    """Silent so long (100 periods) that the 8-bit sequence may have wrapped (never in lockstep)."""
    return not c.lockstep and now - previous_time > 100.0 * c.period


def sequence(previous_seq: int, seq: int, backward_seq: int | None, gap: bool) -> tuple:
    """(kind, step) of a frame's sequence number after the last accepted one's: FORWARD by
    step (1: none lost), DUPLICATE, BACKWARD (dropped), RESTART (the frame after a backward
    one: the board's count started again), or GAP (after a long gap: the step says nothing)."""
    step = (seq - previous_seq) & 0xFF
    if gap:
        return GAP, step
    if step == 0:
        return DUPLICATE, step
    if step >= 128:
        if backward_seq is not None and seq == (backward_seq + 1) & 0xFF:
            return RESTART, step
        return BACKWARD, step
    return FORWARD, step


@dataclass(frozen=True)
class RateTrack:
    mark: tuple | None = None          # (time, sequence steps) at the start of the window
    drops_mark: int = 0                # dropped frames counted then
    fast_windows: int = 0              # windows in a row that were too fast
    wrong: bool = False                # faster than configured by rate_tolerance: motor off
    slow: bool = False                 # slower: flagged only
    observed: float | None = None      # frames/s over the last window (None: not yet)
    losing: str | None = None          # why the last window lost many frames (None: it did not)


def rate_window(c: SessionConfig, track: RateTrack, now: float, sequence_steps: int, dropped: int) -> tuple:
    """An accepted frame at `now`, the forward sequence steps and dropped frames counted so
    far: (new track, whether a window closed)."""
    if track.mark is None:
        return replace(track, mark=(now, sequence_steps), drops_mark=dropped), False
    t0, n0 = track.mark
    if now - t0 < c.rate_window:
        return track, False
    steps = sequence_steps - n0
    observed = steps / (now - t0)
    lost = dropped - track.drops_mark
    ratio = observed / c.stream_rate
    # hysteresis: once too fast, it must come within a quarter of the tolerance to agree
    # again (a starved host reads fewer frames per second than come, and must not take
    # that for a board that was fixed)
    fast = ratio > (1.0 + 0.25 * (c.rate_tolerance - 1.0) if track.wrong else c.rate_tolerance)
    # two windows in a row: a board (or host) starved for a while sends (reads) the frames
    # it owes in a burst, which can crowd one window, never two
    fast_windows = track.fast_windows + 1 if fast else 0
    if not track.wrong:
        fast = fast_windows >= 2
    losing = (f"{lost} of {steps} board frames lost in the last {now - t0:.1f} s"
              if steps and lost > 0.05 * steps else None)
    return RateTrack((now, sequence_steps), dropped, fast_windows, fast, ratio < 1.0 / c.rate_tolerance,
                     observed, losing), True
