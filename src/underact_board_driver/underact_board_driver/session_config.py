"""SessionConfig: the host side's parameters, checked at construction, and the link's states.

The defaults and why they are what they are (README "Safety rules"); the state machine that
moves between the states is session.BoardSession.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from underact_core.errors import ParameterError
from underact_core.model import DCMotor

from .compact import COMPACT_FRAME_BYTES, compact_link_budget
from .encoders import ELBOW_ENCODER, SHOULDER_ENCODER, EncoderGeometry
from .protocol import (BOARD_FRAME_BYTES, HOST_FRAME_BYTES, LinkBudget, LinkCapacityError, frame_time, link_budget,
                       max_frame_rate)
from .wiring import WiringConfig

# The link's states (session.py's docstring says what each does)
CONFIGURE = "configure"
ZERO = "zero"
SWITCH = "switch"
RUN = "run"

RPM = 2.0 * math.pi / 60.0
FREE_RUN_RPM = 150.0            # motor + gearbox free-run speed at the gearbox output (thesis 5.3)
SPEED_MARGIN = 4.0              # see SessionConfig.speed_limits
# S4: the most link torque a duty can ask of the motor: full reverse voltage against the
# free-run back-EMF, 2 n kt V / Ra = 2.68 N m with Table 5.2 (twice the stall torque, which is
# the most at rest: 1.34 N m by the constants, 1.41 printed).  A clamp here binds only where
# the duty's own saturation would not; the 5 A rating is the board's over-current FAULT's job.
_M = DCMotor()
PEAK_TORQUE = round(2.0 * _M.gear_ratio * _M.kt * _M.supply_voltage / _M.Ra, 2)


@dataclass(frozen=True)
class SessionConfig:
    stream_rate: float = 1000.0        # board frames per second (whole Hz)
    baud: int = 115200
    board_watchdog: float = 0.1        # s, sent to the board in CONFIGURE (whole ms)
    command_timeout: float = 0.05      # s without a torque command -> duty 0
    shoulder: EncoderGeometry = SHOULDER_ENCODER
    elbow: EncoderGeometry = ELBOW_ENCODER
    velocity_cutoff_hz: float = 50.0
    motor: DCMotor = DCMotor()
    handshake_timeout: float = 0.2     # s before CONFIGURE or ZERO is sent again
    link_timeout: float = 0.1          # s without an accepted frame while running = a gap (<= board_watchdog)
    # S1: the fastest each joint can turn (rad/s).  Shoulder: 150 rpm (15.7 rad/s) x 4 =
    # 62.8 rad/s.  The 150 rpm the thesis prints and its Table 5.2 constants disagree: those
    # give 12 V / (ke n) = 44.8 rad/s, the speed the emulated motor reaches at full duty, so
    # the margin covers that and 40 % more.  Elbow (passive, light): 200 rad/s, over 3x the
    # fastest it turns in the emulator when the shoulder is reversed at full duty (61 rad/s).
    speed_limits: tuple = (FREE_RUN_RPM * RPM * SPEED_MARGIN, 200.0)
    implausible_limit: int = 5         # implausible frames in a row -> reference lost, ZERO again
    sample_margin: float = 0.05        # s: no accepted frame for one period + this -> duty 0 (= command_timeout)
    torque_limit: float = PEAK_TORQUE  # N m: commands are clamped to +-this
    max_command: float = 5.0 * PEAK_TORQUE  # N m (13.4): a command beyond +-this is refused
    rate_window: float = 1.0           # s of board frames over which the stream rate is measured
    rate_tolerance: float = 1.5        # observed / configured rate above this: too fast; below 1/this: too slow
    log_throttle: float = 1.0          # s: repeats of one kind of event are summed into one line per this
    lockstep: bool = False             # the board runs on a virtual clock (board_emulator --clock lockstep)
    compact: bool = False              # run on the 5-byte compact frames (PROTOCOL.md); handshake on 10-byte ones
    wiring: WiringConfig = field(default_factory=WiringConfig)   # S6 (wiring.py); its motor is `motor`

    def __post_init__(self):
        for name in ("board_watchdog", "command_timeout", "handshake_timeout", "link_timeout", "sample_margin",
                     "torque_limit", "max_command", "rate_window", "log_throttle"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                unit = "N m" if name in ("torque_limit", "max_command") else "seconds"
                raise ParameterError(f"parameter {name} must be a positive number of {unit}, got {v!r}")
        if not 0.001 <= self.board_watchdog <= 65.535:
            raise ParameterError(f"parameter board_watchdog must be 0.001..65.535 s, got {self.board_watchdog!r}")
        r = self.stream_rate
        if isinstance(r, bool) or not isinstance(r, (int, float)) or not math.isfinite(r) or r <= 0 \
                or r != int(r) or r > 0xFFFF:
            raise ParameterError(f"parameter stream_rate must be a whole number of Hz in 1..65535, got {r!r}")
        if not isinstance(self.compact, bool):
            raise ParameterError(f"parameter compact must be true or false, got {self.compact!r}")
        try:
            self.link_budget()
        except LinkCapacityError as exc:
            hint = ""
            if not self.compact:
                try:
                    compact = compact_link_budget(float(r), self.baud)
                    hint = (f", or frame_set: compact (5-byte frames, up to {compact.board_max_rate:.0f} "
                            f"frames/s at {self.baud} baud)")
                except LinkCapacityError:
                    pass
            raise ParameterError(str(exc) + hint) from None
        if self.command_timeout < 2.0 * self.host_frame_time or self.command_timeout < 1.0 / r:
            raise ParameterError(f"parameter command_timeout must be at least a frame period and two host frame "
                                 f"times ({max(1.0 / r, 2.0 * self.host_frame_time):g} s), got {self.command_timeout!r}")
        if self.link_timeout <= 2.0 / r:
            raise ParameterError(f"parameter link_timeout must exceed two frame periods ({2.0 / r:g} s), "
                                 f"got {self.link_timeout!r}")
        if self.link_timeout > self.board_watchdog:
            raise ParameterError(f"parameter link_timeout ({self.link_timeout:g} s) must not exceed board_watchdog "
                                 f"({self.board_watchdog:g} s): the driver would feed the board's watchdog "
                                 f"while it cannot see the arm")
        if self.blind_after >= self.link_timeout:
            raise ParameterError(f"parameter sample_margin ({self.sample_margin:g} s) plus one period must be "
                                 f"less than link_timeout ({self.link_timeout:g} s)")
        limits = self.speed_limits
        if not isinstance(limits, (tuple, list)) or len(limits) != 2 or any(
                isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0
                for v in limits):
            raise ParameterError(f"parameter speed_limits must be two positive speeds in rad/s (shoulder, elbow), "
                                 f"got {limits!r}")
        for v, geometry, joint in zip(limits, (self.shoulder, self.elbow), ("shoulder", "elbow")):
            counts = v / r / geometry.radians_per_count
            if counts >= 16384:
                raise ParameterError(f"parameter speed_limits: {v:g} rad/s for the {joint} is {counts:.0f} counts "
                                     f"per frame, beyond what a 16-bit counter can tell apart (16384)")
            if self.compact and counts >= 1024:
                raise ParameterError(f"parameter speed_limits: {v:g} rad/s for the {joint} is {counts:.0f} counts "
                                     f"per frame, beyond what compact frames' 12-bit counters tell apart with a "
                                     f"frame lost (1024)")
        n = self.implausible_limit
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ParameterError(f"parameter implausible_limit must be a whole number >= 1, got {n!r}")
        if self.max_command < self.torque_limit:
            raise ParameterError(f"parameter max_command ({self.max_command:g} N m) must be at least torque_limit "
                                 f"({self.torque_limit:g} N m)")
        t = self.rate_tolerance
        if isinstance(t, bool) or not isinstance(t, (int, float)) or not math.isfinite(t) or t <= 1.0:
            raise ParameterError(f"parameter rate_tolerance must be a number above 1, got {t!r}")

    @property
    def period(self) -> float:
        return 1.0 / self.stream_rate

    @property
    def blind_after(self) -> float:
        """Seconds without an accepted frame after which every DRIVE carries duty 0."""
        return self.period + self.sample_margin

    @property
    def watchdog_ms(self) -> int:
        return max(1, int(round(self.board_watchdog * 1000.0)))

    @property
    def keepalive(self) -> float:
        return min(self.board_watchdog, self.command_timeout) / 4.0

    @property
    def host_frame_time(self) -> float:
        """Line time of a DRIVE while running (a compact one with compact)."""
        return frame_time(self.baud, COMPACT_FRAME_BYTES if self.compact else HOST_FRAME_BYTES)

    @property
    def board_frame_time(self) -> float:
        """Line time of a board frame while running (a compact one with compact)."""
        return frame_time(self.baud, COMPACT_FRAME_BYTES if self.compact else BOARD_FRAME_BYTES)

    @property
    def handshake_rate(self) -> int:
        """The stream rate asked for on 10-byte frames (CONFIGURE without COMPACT): the
        stream rate, or with compact frames, if 10-byte frames cannot carry it at this baud,
        90 % of what they can."""
        r = int(self.stream_rate)
        if not self.compact:
            return r
        try:
            link_budget(float(r), self.baud)
            return r
        except LinkCapacityError:
            return max(1, math.floor(0.9 * max_frame_rate(self.baud, BOARD_FRAME_BYTES)))

    def link_budget(self) -> LinkBudget:
        """The line's load while running (LinkCapacityError if it cannot carry the stream rate)."""
        if self.compact:
            return compact_link_budget(float(self.stream_rate), self.baud)
        return link_budget(float(self.stream_rate), self.baud)

    def counts_per_frame(self) -> tuple:
        """The most counts each joint can move in one period at its speed limit."""
        return tuple(v / self.stream_rate / g.radians_per_count
                     for v, g in zip(self.speed_limits, (self.shoulder, self.elbow)))

