"""The host's side of the protocol, as plain logic: handshake, samples, commands, safety.

BoardSession knows nothing about ROS or serial ports.  The driver node feeds it the
bytes it reads and the torque commands it receives, with the time (monotonic seconds);
the session returns joint samples to publish and the bytes to write.  Everything the
driver does on the link is decided here, so it is tested against the board firmware
logic in-process.

States
  CONFIGURE  CONFIGURE sent (again every handshake_timeout) until a board frame arrives.
  ZERO       DRIVE without ENABLE until a frame shows the bridge off and ZEROED clear, then
             ZERO (again every handshake_timeout) until a frame with ZEROED: that ZEROED
             can only be the answer to this ZERO, not a flag the board set by itself.
  SWITCH     (config.compact only) referenced on 10-byte frames: CONFIGURE with COMPACT (again
             every handshake_timeout) until the first compact frame, which starts RUN.
  RUN        frames become samples; commands become DRIVE frames.
With compact frames (PROTOCOL.md, "The compact frame set") the handshake runs on 10-byte
frames at config.handshake_rate; in RUN each 5-byte frame is turned into the BoardFrame it
stands for (_extend: the 12-bit counters continued to the 16-bit count, the 4-bit SEQ to
the 8-bit one, the duty inferred), so every rule below applies to it unchanged; after a gap
the 16-bit counters are read again on 10-byte frames.
After a gap (the port was lost and came back, or no frame for link_timeout) the session
goes back to CONFIGURE, sending no DRIVE, so the board's watchdog stops the motor.  When
frames return: if the board still reports ENABLED it kept power and counting, and the
count continues across the gap; if not, it was reset, and the encoders are zeroed again
(the angles are re-referenced to the pose at that moment, and an event says so).

Safety rules (README "Safety rules" lists them with their parameters)
  S1 plausibility: a frame whose counter step implies a joint speed above the joint's
     limit (speed_limits) is rejected and counted, never published; implausible_limit of
     them in a row means the encoder reference is lost: motor off and ZERO again.
  S2 board state, on every frame in RUN: ZEROED that the host did not ask for, or ENABLED
     lost without FAULT, is a board reset (reference lost: motor off, ZERO again);
     WATCHDOG that stays set while DRIVE frames go out means the host->board direction is
     dead; a FAULT latches the bridge off.
  S3 no stale or blind output: every DRIVE frame's duty is computed when it is sent, from
     the latest accepted sample and the latest command; after a gap, a resume or a re-zero
     it is 0 until the next frame has confirmed the first one (which is not published) and
     a command has come after that; it is 0 while no accepted frame has come for
     one period + sample_margin (a blind spell); link_timeout <= board_watchdog.
  S4 command bounds: non-finite or |command| > max_command is refused and counted (the
     held command stays, and goes stale after command_timeout); else it is clamped to
     torque_limit; the back-EMF term uses the speed clamped to the shoulder's limit.
  S5 sequence and rate: a repeated sequence number is dropped; a backward step is dropped
     (a second frame that follows it restarts the count: a board reset of its counter),
     not counted as 255 lost frames; dt = steps / stream_rate only while the rate observed
     over rate_window agrees with it within rate_tolerance: otherwise dt comes from the
     observed rate and the board is flagged; one streaming faster than configured (in two
     windows in a row) also has
     the motor off (and is sent CONFIGURE again) until the rate agrees.
  And: no command for command_timeout -> duty 0 (sent one host frame time and half a
  period early), kept alive as 0; a DRIVE frame at least every keepalive period; DRIVE
  frames never closer than one host frame time; shutdown_bytes(): duty 0 (brake), then
  bridge disabled, then streaming off.

Lockstep (config.lockstep, for board_emulator --clock lockstep): the board advances one
period per host frame, so while running the session sends exactly one DRIVE per torque
command and nothing on its own: no keep-alive, no command timeout, no link timeout (a
silent board is waiting for the host, not lost), no DRIVE on entering RUN or on a fault
(the next command's DRIVE carries ENABLE off).  The handshake is the same as in real time.
Of the rules above, the ones on host time are off in lockstep (blind spells, the observed
stream rate, the long-gap test of the sequence), and the frame RUN starts on is published
at once (the board waits for the command that sample brings); the rest hold.
"""
from __future__ import annotations

import collections
import math
from dataclasses import dataclass, field, replace

from underact_core.model import DCMotor
from underact_core.errors import ParameterError

from .drive import CommandError, CommandWatchdog, duty_for_torque, torque_for_duty
from .encoders import ELBOW_ENCODER, SHOULDER_ENCODER, EncoderGeometry, JointChannel, signed_delta
from .compact import (COMPACT_COUNTER_MASK, COMPACT_FRAME_BYTES, CompactParser, compact_link_budget,
                      compact_step, decode_compact_board, encode_compact_drive)
from .wiring import (FrozenTrack, ReverseTrack, WiringConfig, duty_applied, frozen_step, reverse_step,
                     shoulder_residual, torque_of)
from .protocol import (BOARD_FRAME_BYTES, HOST_FRAME_BYTES, BoardFrame, LinkBudget, LinkCapacityError, board_parser,
                       encode_configure, encode_drive, encode_zero, frame_time, link_budget, max_frame_rate)

CONFIGURE = "configure"
ZERO = "zero"
SWITCH = "switch"
RUN = "run"

OK, WARN, ERROR = "ok", "warn", "error"
_LEVEL_RANK = {OK: 0, WARN: 1, ERROR: 2}

RPM = 2.0 * math.pi / 60.0
FREE_RUN_RPM = 150.0            # motor + gearbox free-run speed at the gearbox output (thesis 5.3)
SPEED_MARGIN = 4.0              # see SessionConfig.speed_limits
# S2: the board's WATCHDOG still set this many watchdog times (and as many frames) after a DRIVE
# was sent means the host->board direction is dead.  Not 1: a starved process (the board's or
# the host's) delays frames, and the board's watchdog already holds the motor at duty 0.
HOST_LINK_WATCHDOGS = 5
# S4: the most link torque a duty can ask of the motor: full reverse voltage against the
# free-run back-EMF, 2 n kt V / Ra = 2.68 N m with Table 5.2 (twice the stall torque, which is
# the most at rest: 1.34 N m by the constants, 1.41 printed).  A clamp here binds only where
# the duty's own saturation would not; the 5 A rating is the board's over-current FAULT's job.
_M = DCMotor()
PEAK_TORQUE = round(2.0 * _M.gear_ratio * _M.kt * _M.supply_voltage / _M.Ra, 2)


# Passing trouble that keeps the status "degraded" (and diagnostics WARN) for log_throttle
# after its last occurrence, so that a flag toggling every frame does not flap the status.
_HELD = {
    "board_watchdog": "board watchdog tripped: duty forced to 0 by the board",
    "blind": "no board samples for a while: duty 0 meanwhile",
    "implausible": "implausible board frames dropped",
    "duplicate": "duplicate board frames dropped",
    "backward": "board frames out of order dropped",
    "restart": "the board's sequence restarted",
    "losing": "losing board frames",
    "rate_slow": "the board streams slower than configured",
}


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
    duty_mismatch_longest: int = 0      #   the most full frames in a row whose duty was not one sent

    def as_dict(self) -> dict:
        return dict(self.__dict__)


@dataclass
class JointSample:
    time: float          # host monotonic time the frame was read
    x: tuple             # (q1, dq1, q2, dq2)
    effort: float        # link torque of the applied duty at the present speed
    frame: BoardFrame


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


class BoardSession:
    def __init__(self, config: SessionConfig):
        self.config = config
        self.parser = board_parser()
        self.stats = LinkStatistics()
        # The timeout holds at the actuator, not at the port: duty 0 leaves one host frame time
        # (its time on the line) plus half a period (scheduling slack) early, so that the board
        # has it between command_timeout - one period and command_timeout after the last command.
        self.watchdog = CommandWatchdog(config.command_timeout - config.host_frame_time - 0.5 * config.period)
        self.shoulder = JointChannel(config.shoulder, config.velocity_cutoff_hz)
        self.elbow = JointChannel(config.elbow, config.velocity_cutoff_hz)
        self.throttled = ThrottledEvents(config.log_throttle)
        self.state = None                # None until connect()
        self.referenced = False          # encoders zeroed by this session
        self.fault_latched = False
        self.seq = 0
        self.torque = 0.0                # the held command (N m, clamped to torque_limit)
        self.fresh_command = False       # a command came since the last resume / re-zero / blind spell
        self.duty = 0                    # the duty last sent
        self.enable_sent = False         # ENABLE bit of the last DRIVE sent
        self.last_drive_sent = None
        self.pending_send = False
        self.handshake_sent = None
        self.pending_zero = False
        self.awaiting_clear = False      # ZERO state: waiting for the bridge off and ZEROED clear
        self.reference_lost = None       # why the encoders are being zeroed again (None: they are not)
        self.silent_retries = 0          # handshake retries since the board last answered
        self.pending_command_time = None
        self.on_drive_sent = None        # optional callback(seq, command time or None, send time,
        #                                  board seq of the latest sample when the command came)
        self.pending_command_sample = None
        self.last_frame = None           # BoardFrame: the last accepted one (a sample)
        self.last_frame_time = None      # when it was read (None after connect)
        self.reference_time = None       # when it was read (kept across gaps)
        self.board_watchdog_seen = False
        self.zero_expected = False       # S2: ZEROED is ours until a frame shows it clear
        self.enabled_expected = False    # S2: the board showed ENABLED after we sent ENABLE
        self.implausible_run = 0         # S1: implausible frames in a row
        self.backward_seq = None         # S5: sequence number of the last backward frame
        self.watchdog_drive_time = None  # S2: first DRIVE sent while the board's WATCHDOG was seen set
        self.watchdog_frames = 0         #     frames with WATCHDOG received since then
        self.host_link_dead = False
        self.confirming = False          # S1: the frame RUN started on is not yet confirmed by the next
        self.blind = False               # S3: in a blind spell
        self.rate_mark = None            # S5: (time, sequence steps) at the start of the rate window
        self.sequence_steps = 0          # S5: sum of forward sequence steps of accepted frames
        self.observed_rate = None        # S5: measured over the last window (None: not yet)
        self.rate_wrong = False          # faster than configured by rate_tolerance: motor off
        self.rate_slow = False           # slower: flagged only
        self.fast_windows = 0            # windows in a row that were too fast
        self.drops_mark = 0
        self.pending_configure = False   # S5: CONFIGURE again (a board at the wrong rate)
        self.losing = None               # WARN text while the last rate window lost many frames
        self.worst_level = OK            # worst health level since report_level() was last called
        self.events: list = []
        self.recent = {}                 # key -> (level, text, time) of passing trouble, held log_throttle
        self.latest_time = None          # the latest `now` given to receive, poll or command
        self.x = (0.0, 0.0, 0.0, 0.0)
        # Compact frames (config.compact): the handshake runs on 10-byte frames; then CONFIGURE
        # with COMPACT (state SWITCH) and the board streams 5-byte frames, which this parser finds.
        # frame_mode: "full" (10-byte frames), "switching" (10-byte frames, and a compact frame
        # taken only where one begins right after a 10-byte frame, with its SEQ) or "compact".
        self.frame_mode = "full"
        self._max_counts = config.counts_per_frame()
        self.compact_parser = CompactParser(decode_compact_board, lambda f: f.seq, self._compact_plausible,
                                            self._compact_alone if config.lockstep else None)
        self.compact_parser.hunting = False
        self.switch_zeroed = False       # SWITCH: the reference came from a ZERO just now
        self.last_full_seq = None        # SEQ of the last 10-byte frame parsed
        self.switch_retries = 0
        # S6 (wiring.py): faults latched until reset(); the re-home the user owes after a lost reference
        self.wiring = replace(config.wiring, motor=config.motor)
        self.wiring_fault = None         # text of the latched S6 fault (None: none)
        self.rehome_required = None      # why the arm must be re-homed before it is driven again
        self.rehoming = False            # reset(): the ZERO handshake at the home pose is under way
        self.sent = collections.deque(maxlen=64)   # (frame index then, duty, enable) of the recent DRIVEs
        self._reset_wiring_tracks()

    def _reset_wiring_tracks(self):
        self.frozen = FrozenTrack()
        self.reverse = ReverseTrack()
        self.history = collections.deque()     # (frame index, (q1, q2) or None, S, Q) for the residual
        self.history_base = None
        self.duty_mismatches = 0

    # ------------------------------------------------------------------ compact frames
    def _compact_steps_ok(self, previous, frame, periods: int) -> bool:
        m1, m2 = self._max_counts
        return (abs(compact_step(previous.count1, frame.count1)) <= m1 * periods + 1.0
                and abs(compact_step(previous.count2, frame.count2)) <= m2 * periods + 1.0)

    def _compact_plausible(self, previous, frame) -> bool:
        """The parser's step check: consecutive frames within the joints' speed limits."""
        return self._compact_steps_ok(previous, frame, 1)

    def _compact_alone(self, last, frame) -> bool:
        """Lockstep relock: the board sends one frame and waits, so the hunting rule's pair
        never comes; its latest frame (the last 5 bytes read) is taken if it is 1..8 SEQs on
        and within the speed limits for that time."""
        step = (frame.seq - last.seq) & 0x0F
        return 1 <= step <= 8 and self._compact_steps_ok(last, frame, step)

    def _extend(self, cf) -> BoardFrame:
        """A compact frame as the BoardFrame it stands for: the 12-bit counters continued to
        16 bits from the last count taken (from 0 while zeroing), the 4-bit SEQ continued from
        the last frame's, and the duty inferred: the last DRIVE's while ENABLED is set and
        WATCHDOG and FAULT are clear, else 0."""
        last1, last2 = self.shoulder.unwrapper.last_raw, self.elbow.unwrapper.last_raw
        if self.state in (CONFIGURE, ZERO) or last1 is None:
            last1 = last2 = 0
        raw1 = (last1 + compact_step(last1 & COMPACT_COUNTER_MASK, cf.count1)) & 0xFFFF
        raw2 = (last2 + compact_step(last2 & COMPACT_COUNTER_MASK, cf.count2)) & 0xFFFF
        base = self.last_frame.seq if self.last_frame is not None else 0
        seq = (base + ((cf.seq - base) & 0x0F)) & 0xFF
        duty = self.duty if cf.enabled and not cf.watchdog and not cf.fault else 0
        return BoardFrame(seq, raw1, raw2, duty, cf.flags)

    def _switching_frames(self, data) -> list:
        """10-byte frames, then, from where one ends, a compact frame with the next SEQ."""
        fulls = self.parser.feed_with_ends(data)
        items = [(f, False) for f, _ in fulls]
        start = 0
        if fulls:
            start = fulls[-1][1] + 1
            self.compact_parser.anchor(fulls[-1][0].seq + 1)
        return items + [(f, True) for f in self.compact_parser.feed(data[start:])]

    # ------------------------------------------------------------------ helpers
    def _next_seq(self) -> int:
        s = self.seq
        self.seq = (s + 1) & 0xFF
        return s

    def _event(self, level: str, text: str):
        self.events.append(SessionEvent(level, text))

    def _throttled(self, key: str, level: str, text: str, now: float):
        if key in _HELD:
            self.recent[key] = (level, _HELD[key], now)
        e = self.throttled.report(key, level, text, now)
        if e is not None:
            self.events.append(e)

    def drain_events(self) -> list:
        out, self.events = self.events, []
        return out

    def _blind_now(self, now: float) -> bool:
        if self.config.lockstep:
            return False               # the board waits for the host: host time says nothing
        return self.last_frame_time is None or now - self.last_frame_time > self.config.blind_after

    def shoulder_speed_for_drive(self) -> float:
        """S4: the speed the back-EMF term uses: the estimate, bounded by the shoulder's limit."""
        limit = self.config.speed_limits[0]
        return max(-limit, min(limit, self.x[1]))

    def _drive_duty(self, now: float) -> int:
        """S3: the duty for a DRIVE sent now, from the latest accepted sample and command."""
        if self.watchdog.tripped:
            return 0
        if self._blind_now(now):
            return 0
        if self.confirming or not self.fresh_command:
            return 0
        return duty_for_torque(self.config.motor, self.torque, self.shoulder_speed_for_drive())

    def _drive_allowed(self) -> bool:
        return not (self.fault_latched or self.rate_wrong or self.wiring_fault or self.rehome_required)

    def _drive_frame(self, now: float, enable: bool = True) -> bytes:
        if not self._drive_allowed():
            enable = False
        duty = self._drive_duty(now) if enable else 0
        if enable and duty == 0 and not self.watchdog.tripped:
            self.stats.zero_duty_drives += 1
        self.duty = duty
        self.enable_sent = enable
        if not enable:
            self.enabled_expected = False
        self.last_drive_sent = now
        self.pending_send = False
        self.stats.drive_frames_sent += 1
        if self.board_watchdog_seen and self.watchdog_drive_time is None and self.state == RUN:
            self.watchdog_drive_time = now
            self.watchdog_frames = 0
        self.sent.append((self.sequence_steps, duty if enable else 0, enable))
        seq = self._next_seq()
        if self.on_drive_sent is not None:
            self.on_drive_sent(seq, self.pending_command_time, now, self.pending_command_sample)
        self.pending_command_time = None
        self.pending_command_sample = None
        if self.state == RUN and self.frame_mode == "compact":
            return encode_compact_drive(seq, duty, 0, enable)
        return encode_drive(seq, duty, 0, enable)

    def _configure_frame(self, now: float, compact: bool = False) -> bytes:
        """CONFIGURE: 10-byte frames at the handshake rate, or (compact, with config.compact)
        compact frames at the stream rate."""
        c = self.config
        self.handshake_sent = now
        compact = compact and c.compact
        if compact:
            if self.frame_mode != "compact":
                self.frame_mode = "switching"
                self.compact_parser.reset()
                # hunting only after a retry: until then a compact frame is taken only where
                # one begins right after a 10-byte frame (here: the last one, if no bytes came after it)
                self.compact_parser.hunting = self.state == SWITCH and self.switch_retries > 0
                if self.last_full_seq is not None and not self.parser.buffer:
                    self.compact_parser.anchor(self.last_full_seq + 1)
        elif self.frame_mode != "full":
            self.frame_mode = "full"
            self.parser.reset()
            self.compact_parser.reset()
        rate = int(c.stream_rate) if compact else c.handshake_rate
        return encode_configure(self._next_seq(), rate, c.watchdog_ms, compact)

    def _zero_frame(self, now: float) -> bytes:
        self.handshake_sent = now
        self.pending_zero = False
        return encode_zero(self._next_seq())

    # ------------------------------------------------------------------ health
    def conditions(self) -> list:
        """(level, text) of everything wrong now, worst first."""
        out = []
        if self.fault_latched:
            out.append((ERROR, "H-bridge fault, motor off until restart"))
        if self.reference_lost and self.state == ZERO:
            out.append((WARN if self.rehoming else ERROR, f"{self.reference_lost}; motor off, zeroing the encoders again"))
        if self.state == RUN:
            if self.wiring_fault:
                out.append((ERROR, f"{self.wiring_fault}; motor off until reset (board/reset)"))
            elif self.rehome_required:
                out.append((ERROR, f"encoder reference lost ({self.rehome_required}): motor off until the arm is "
                                   f"re-homed (put it at its home pose, then board/reset)"))
            if self.host_link_dead:
                out.append((ERROR, "the board's watchdog stays set while DRIVE frames are sent: the host->board "
                                   "direction is dead, motor stopped by the board"))
            if self.rate_wrong:
                out.append((ERROR, f"board streams {self.observed_rate:.0f} frames/s, configured "
                                   f"{self.config.stream_rate:g}: motor off until it agrees"))
            if self.rate_slow:
                out.append((WARN, f"board streams {self.observed_rate:.0f} frames/s, configured "
                                  f"{self.config.stream_rate:g}"))
            if self.blind:
                out.append((WARN, f"no board sample for over {self.config.blind_after * 1000:.0f} ms: duty 0"))
            if self.losing:
                out.append((WARN, self.losing))
        if self.state == RUN and self.latest_time is not None:
            for key, (level, text, t) in self.recent.items():
                if self.latest_time - t < self.config.log_throttle:
                    out.append((level, text))
        out.sort(key=lambda c: -_LEVEL_RANK[c[0]])
        return out

    def status(self) -> tuple:
        """(level, word, detail) for board/status and diagnostics: word is connecting, running,
        degraded, fault, rezeroing or disconnected."""
        conditions = self.conditions()
        if self.fault_latched:
            level, word, detail = ERROR, "fault", conditions[0][1]
        elif self.state == ZERO and self.reference_lost:
            level, detail = conditions[0]
            word = "rezeroing"
        elif self.state == SWITCH:
            level, word, detail = WARN, "connecting", "switching the board to compact frames"
        elif self.state == RUN:
            if conditions:
                level, detail = conditions[0]
                word = "fault" if level == ERROR else "degraded"
            else:
                level, word, detail = OK, "running", ""
        elif self.referenced:
            level, word, detail = WARN, "disconnected", "no frames from the board; motor off, asking it to stream again"
        else:
            level, word, detail = WARN, "connecting", "configuring the board"
        self._note_level(level)
        return level, word, detail

    def _note_level(self, level: str):
        if _LEVEL_RANK[level] > _LEVEL_RANK[self.worst_level]:
            self.worst_level = level

    def report_level(self) -> str:
        """The worst level since the last call (so a diagnostics period shows what passed in it)."""
        self.status()
        level, self.worst_level = self.worst_level, OK
        return level

    # ------------------------------------------------------------------ link events
    def connect(self, now: float) -> bytes:
        """The port was (re)opened, its input flushed. Returns the bytes to write."""
        self.parser.reset()
        self.compact_parser.reset()
        self.frame_mode = "full"
        self.state = CONFIGURE
        self.last_frame_time = None
        out = b""
        if not self.referenced:
            out += self._drive_frame(now, enable=False)   # bridge off before anything else
        return out + self._configure_frame(now)

    def disconnect(self, now: float):
        """The port was lost; nothing can be written until connect()."""
        if self.state == RUN:
            self.stats.gaps += 1
        self.state = None
        self.fresh_command = False
        self.parser.reset()
        self.compact_parser.reset()
        self.frame_mode = "full"

    def _gap(self, why: str):
        """The board went silent while running: CONFIGURE again, sending no DRIVE meanwhile."""
        self.stats.gaps += 1
        self._event("error", why)
        self.state = CONFIGURE
        self.fresh_command = False

    def _latch_fault(self):
        """The board reports an H-bridge fault: the bridge stays off until the driver restarts."""
        self.fault_latched = True
        self.stats.faults += 1
        self.pending_send = not self.config.lockstep   # the DRIVE without ENABLE that acknowledges it
        self._event("error", "board reports an H-bridge fault: bridge disabled until the driver restarts")

    def _start_zeroing(self, now: float, reason: str | None):
        """Go to ZERO: bridge off first, then ZERO once the board shows it off and ZEROED clear."""
        self.state = ZERO
        self.awaiting_clear = True
        self.pending_zero = False
        self.pending_configure = False
        self.pending_send = True          # the DRIVE without ENABLE, sent by poll()
        self.fresh_command = False
        self.reference_lost = reason
        self.handshake_sent = now

    def _lose_reference(self, reason: str, now: float):
        self.stats.reference_losses += 1
        self._throttled("reference", "error", f"encoder reference lost: {reason}; motor off, zeroing the "
                                              f"encoders again (angles will count from the pose then); no "
                                              f"driving until the arm is re-homed (board/reset)", now)
        self._note_level(ERROR)
        self.rehome_required = reason
        self.rehoming = False
        self._start_zeroing(now, reason)

    def reset(self, now: float):
        """The user's re-home (board/reset): the arm stands at its home pose.  Clears the S6
        faults and the re-home a lost reference asked for; the encoders are zeroed at this
        pose (the ZERO handshake, motor off meanwhile), then commands drive again.  An H-bridge
        FAULT stays latched (restart).  The bytes go out with the next poll()."""
        self.stats.rehomes += 1
        was = self.wiring_fault or self.rehome_required
        self.wiring_fault = None
        self.rehome_required = None
        self._reset_wiring_tracks()
        self._event("warn", "reset by the user: zeroing the encoders at the present pose (the home pose), "
                            "then driving again" + (f"; cleared: {was}" if was else ""))
        if self.state in (RUN, SWITCH):
            self.rehoming = True
            self._start_zeroing(now, "re-homing at the user's reset")
        elif self.state == ZERO:
            self.rehoming = True
        else:
            self.referenced = False          # the next handshake zeroes the encoders

    def _wiring_trip(self, kind: str, text: str, now: float):
        """S6: motor off (DRIVE without ENABLE at once), one ERROR line, latched until reset()."""
        self.wiring_fault = text
        self.stats.wiring_faults += 1
        setattr(self.stats, kind, getattr(self.stats, kind) + 1)
        self._event("error", f"{text}: motor off (duty 0, bridge disabled) until reset (board/reset) or restart")
        self._note_level(ERROR)
        self.fresh_command = False
        self.pending_send = True

    # ------------------------------------------------------------------ board -> host
    def receive(self, data, now: float) -> list:
        """Bytes read from the port at `now`; returns the JointSamples to publish."""
        self.latest_time = now
        if self.frame_mode == "compact":
            items = [(f, True) for f in self.compact_parser.feed(data)]
        elif self.frame_mode == "switching":
            items = self._switching_frames(data)
        else:
            items = [(f, False) for f in self.parser.feed(data)]
        self.stats.bad_frames = self.parser.crc_errors + self.compact_parser.crc_errors
        self.stats.garbage_bytes = self.parser.garbage_bytes + self.compact_parser.garbage_bytes
        out = []
        for f, compact in items:
            if compact:
                if self.frame_mode != "compact":      # the board streams compact frames now
                    self.frame_mode = "compact"
                    self.compact_parser.hunting = True
                    self.parser.reset()
                f = self._extend(f)
            elif self.frame_mode == "compact":
                continue                              # a 10-byte frame after the switch: not the board's
            else:
                self.last_full_seq = f.seq
            s = self._frame(f, now, compact)
            if s is not None:
                out.append(s)
        return out

    def _frame(self, f: BoardFrame, now: float, compact: bool = False):
        st = self.stats
        st.frames += 1
        self.silent_retries = 0
        if self.state == SWITCH:
            return self._switch_frame(f, now, compact)
        if self.state == CONFIGURE:
            problem = None
            if self.referenced and (f.enabled or self.fault_latched) and self.last_frame is not None:
                problem = self._implausible(f, now - self.reference_time + self.config.period)
                if problem:
                    self._event("error", f"board frames are back but the count cannot have continued ({problem})")
            if self.referenced and (f.enabled or self.fault_latched) and not problem:
                st.resumes += 1
                if f.watchdog:
                    st.board_watchdog_trips += 1      # it stopped the motor during the gap, as it should
                self._event("warn", "board frames are back and the board kept its state: "
                                    "encoder counts continue across the gap")
                self.shoulder.resume(f.count1)
                self.elbow.resume(f.count2)
                return self._enter_run(f, now, zeroed=False)
            if self.referenced:
                st.rezeroes += 1
                self._event("error", "board frames are back but the board lost its state (reset?): "
                                     "zeroing the encoders again, angles now count from the present pose; "
                                     "no driving until the arm is re-homed (board/reset)")
                if not self.rehoming:
                    self.rehome_required = "the board lost its state during a gap"
                self._note_level(ERROR)
            self._start_zeroing(now, None)
            self.pending_send = self.referenced or f.zeroed or f.enabled
            self._zero_step(f)
            return None
        if self.state == ZERO:
            if self.awaiting_clear:
                self._zero_step(f)
                return None
            if not f.zeroed:
                return None
            problem = self._implausible_zero(f, now - self.handshake_sent + self.config.period)
            if problem:                       # S1: ZEROED, but not counting from 0: not our ZERO's answer
                st.implausible_frames += 1
                self._throttled("implausible", "warn", f"implausible ZEROED frame dropped: {problem}", now)
                return None                   # ZERO goes again after handshake_timeout
            self.referenced = True
            self.shoulder.start(f.count1)
            self.elbow.start(f.count2)
            if self.rehoming:
                self._event("warn", "encoders zeroed at the home pose: commands drive again")
                self.rehoming = False
                self.rehome_required = None
                self.reference_lost = None
            elif self.reference_lost:
                self._event("warn", f"encoders zeroed again after: {self.reference_lost}; no driving until "
                                    f"the arm is re-homed (board/reset)")
                self.reference_lost = None
            else:
                self._event("info", f"encoders zeroed; streaming {self.config.stream_rate:g} Hz at "
                                    f"{self.config.baud} baud")
            return self._enter_run(f, now, zeroed=True)
        if self.state != RUN:
            return None
        return self._run_frame(f, now)

    def _switch_frame(self, f: BoardFrame, now: float, compact: bool):
        """SWITCH: 10-byte frames keep the count going until the first compact frame, which
        continues it (checked against the speed limits) and starts RUN."""
        c = self.config
        if f.fault and not self.fault_latched:
            self._latch_fault()
        problem = self._implausible(f, now - self.reference_time + 1.0 / c.handshake_rate)
        if problem:
            return self._drop_implausible(problem, now)
        self.implausible_run = 0
        self.shoulder.resume(f.count1)
        self.elbow.resume(f.count2)
        self.last_frame, self.last_frame_time, self.reference_time = f, now, now
        if not compact:
            if c.lockstep:
                self.pending_configure = True     # lockstep: every frame is answered, here by CONFIGURE again
            return None
        self._event("info", f"board streams compact frames: {c.stream_rate:g} Hz at {c.baud} baud")
        return self._enter_run(f, now, zeroed=self.switch_zeroed)

    def _start_switch(self, f: BoardFrame, now: float, zeroed: bool):
        """Referenced on 10-byte frames: ask for compact frames (CONFIGURE with COMPACT)."""
        self.state = SWITCH
        self.switch_zeroed = zeroed and f.zeroed
        self.switch_retries = 0
        self.implausible_run = 0
        self.fresh_command = False
        self.last_frame, self.last_frame_time, self.reference_time = f, now, now
        self.pending_configure = True
        return None

    def _zero_step(self, f: BoardFrame):
        """ZERO state, before the ZERO: once a frame shows the bridge off and ZEROED clear, ZERO."""
        if not f.zeroed and not f.enabled:
            self.awaiting_clear = False
            self.pending_zero = True        # after the DRIVE without ENABLE, if one is pending

    def _run_frame(self, f: BoardFrame, now: float):
        st, c = self.stats, self.config
        previous, previous_time = self.last_frame, self.last_frame_time
        step = (f.seq - previous.seq) & 0xFF
        long_gap = not c.lockstep and now - previous_time > 100.0 * c.period   # the 8-bit sequence may have wrapped
        if long_gap and self.frame_mode == "compact":
            # 12-bit counters cannot tell how far a joint went meanwhile: read the 16-bit ones
            self._gap(f"no compact frame for {now - previous_time:.3f} s: motor off (no DRIVE frames), "
                      f"reading the 16-bit counters on 10-byte frames again")
            self.pending_configure = True         # sent by the next poll()
            return None
        restart = False
        if not long_gap:
            if step == 0:
                st.duplicate_frames += 1
                self._throttled("duplicate", "warn", f"board frame {f.seq} came twice: dropped", now)
                return None
            if step >= 128:
                if self.backward_seq is not None and f.seq == (self.backward_seq + 1) & 0xFF:
                    restart = True
                else:
                    st.out_of_order_frames += 1
                    self.backward_seq = f.seq
                    self._throttled("backward", "warn", f"board sequence went back from {previous.seq} to {f.seq}: "
                                                        f"frame dropped", now)
                    return None
        # S2: the board's state, before its counts are believed
        if f.fault and not self.fault_latched:
            self._latch_fault()
        if not f.zeroed:
            self.zero_expected = False
        elif not self.zero_expected:
            return self._board_reset("the board set ZEROED unasked", now)
        if f.enabled:
            if self.enable_sent:
                self.enabled_expected = True
        elif self.enabled_expected and not f.fault:
            return self._board_reset("the board dropped ENABLED without a FAULT", now)
        # S5: dt from the board's sequence and the rate it streams at
        if long_gap or restart:
            elapsed = max(now - previous_time, 2.0 * c.period)
            steps = None
        else:
            steps = step
            elapsed = step * self._period_in_use()
        # S1: plausibility of the counter steps
        problem = self._implausible(f, elapsed)
        if problem:
            return self._drop_implausible(problem, now)
        self.implausible_run = 0
        self.backward_seq = None
        if restart:
            st.sequence_restarts += 1
            self._throttled("restart", "warn", f"board sequence restarted at {f.seq}: velocity estimate restarted",
                            now)
        self.last_frame, self.last_frame_time = f, now
        self.reference_time = now
        if steps is None:
            self.shoulder.resume(f.count1)
            self.elbow.resume(f.count2)
            q1, dq1, q2, dq2 = self.shoulder.angle, 0.0, self.elbow.angle, 0.0
        else:
            st.dropped_frames += steps - 1
            self.sequence_steps += steps
            q1, dq1 = self.shoulder.update(f.count1, elapsed)
            q2, dq2 = self.elbow.update(f.count2, elapsed)
        self.x = (q1, dq1, q2, dq2)
        if steps is None:
            self._reset_wiring_tracks()
        elif self.wiring.enabled and self.wiring_fault is None:
            self._check_wiring(f, steps, elapsed, now)
        if not c.lockstep:
            self._check_rate(now)
        self.blind = False
        if self.confirming:
            self.confirming = False
            self.fresh_command = False  # S3: the command must come after the first sample published
        return self._sample(f, now)

    def _check_wiring(self, f: BoardFrame, steps: int, elapsed: float, now: float):
        """S6 on an accepted frame in RUN (wiring.py): frozen encoder, reversed sign, duty not applied."""
        w, st, c = self.wiring, self.stats, self.config
        driven = f.enabled and not f.watchdog and not f.fault
        # frozen encoder: the shoulder's count stands while the slowest arm must have moved
        self.frozen, travel = frozen_step(w, self.frozen, f.count1, f.duty, driven, elapsed,
                                          c.shoulder.radians_per_count)
        if travel > st.frozen_peak_counts:
            st.frozen_peak_counts = round(travel, 2)
        if travel >= w.frozen_counts:
            return self._wiring_trip(
                "frozen_encoder", f"shoulder encoder frozen: its count stood at {f.count1} while the applied duty "
                                  f"{f.duty} must have turned the arm {travel:.0f} counts (the model's slowest arm, "
                                  f"{w.friction_torque:g} N m of friction): loose encoder cable, or the arm blocked?",
                now)
        # reversed sign: the residual of the shoulder's equation of motion against the torque
        period = self._period_in_use()
        index = self.sequence_steps
        tau = torque_of(w, f.duty, driven, self.x[1])
        h = self.history
        if h and (index - h[-1][0] > 8 or index - self.history_base > 1 << 20):
            h.clear()
        if not h:
            self.history_base = index - 1
            h.append((index - 1, None, 0.0, 0.0))
        _, _, total, moment = h[-1]
        for i in range(h[-1][0] + 1, index + 1):        # a lost frame's torque: the next frame's
            total += tau
            moment += (i - self.history_base) * tau
            h.append((i, (self.x[0], self.x[2]) if i == index else None, total, moment))
        half = max(2, round(w.reverse_window / period))
        while len(h) > 2 * half + 1:
            h.popleft()
        if len(h) == 2 * half + 1 and h[0][1] is not None and h[half][1] is not None:
            a, b, e = h[0], h[half], h[-1]
            ia, ib, ie = (a[0] - self.history_base), (b[0] - self.history_base), (e[0] - self.history_base)
            first = (b[3] - a[3]) - (ia + 0.5) * (b[2] - a[2])
            second = (ie + 0.5) * (e[2] - b[2]) - (e[3] - b[3])
            mean = (first + second) / (half * half)
            residual, bound = shoulder_residual(w, a[1], b[1], e[1], half * period, mean,
                                                (c.shoulder.radians_per_count, c.elbow.radians_per_count))
            t = index * period
            self.reverse, tripped = reverse_step(w, self.reverse, residual, bound, mean, t)
            if self.reverse.since is not None:
                longest = t - self.reverse.since
                if longest > st.reverse_longest_s:
                    st.reverse_longest_s = round(longest, 4)
            if tripped:
                return self._wiring_trip(
                    "reversed_sign", f"shoulder does not follow the applied torque: {mean:+.2f} N m applied, its motion "
                                     f"needs {residual + mean:+.2f} N m, {-residual * math.copysign(1, mean):.2f} N m "
                                     f"short, beyond the {bound:.2f} N m friction and the model allow, for "
                                     f"{w.reverse_time:g} s: motor leads or encoder channels swapped "
                                     f"(encoder.direction), or the arm held?",
                    now)
        # duty not applied (full frames only: compact frames carry no duty)
        if self.frame_mode != "compact" and driven:
            if duty_applied(f.duty, self.sent, index):
                self.duty_mismatches = 0
            else:
                self.duty_mismatches += 1
                st.duty_mismatch_longest = max(st.duty_mismatch_longest, self.duty_mismatches)
                if self.duty_mismatches >= w.duty_frames:
                    return self._wiring_trip(
                        "duty_not_applied", f"board reports duty {f.duty} for {self.duty_mismatches} frames while "
                                            f"the driver sent {self.sent[-1][1] if self.sent else 0}: the board is not "
                                            f"applying the DRIVE frames (its firmware, or another host on the line?)",
                        now)
        return None

    def _period_in_use(self) -> float:
        if (self.rate_wrong or self.rate_slow) and self.observed_rate:
            return 1.0 / self.observed_rate
        return self.config.period

    def _implausible(self, f: BoardFrame, elapsed: float):
        c = self.config
        for channel, raw, limit, joint in ((self.shoulder, f.count1, c.speed_limits[0], "shoulder"),
                                           (self.elbow, f.count2, c.speed_limits[1], "elbow")):
            step = signed_delta(channel.unwrapper.last_raw, raw)
            allowed = limit * elapsed / channel.geometry.radians_per_count + 1.0   # one count of quantisation
            if abs(step) > allowed:
                return (f"{joint} counter moved {step:+d} counts in {elapsed * 1000:.1f} ms, "
                        f"{abs(step) * channel.geometry.radians_per_count / elapsed:.0f} rad/s "
                        f"(limit {limit:g} rad/s)")
        return None

    def _drop_implausible(self, problem: str, now: float):
        """S1: a frame beyond the speed limits is dropped and counted; implausible_limit in a
        row lose the reference."""
        self.stats.implausible_frames += 1
        self.implausible_run += 1
        self._throttled("implausible", "warn", f"implausible board frame dropped: {problem}", now)
        if self.implausible_run >= self.config.implausible_limit:
            self._lose_reference(f"{self.implausible_run} implausible frames in a row ({problem})", now)
        return None

    def _implausible_zero(self, f: BoardFrame, elapsed: float):
        """A counter just zeroed reads within what the joint can turn since the ZERO was sent."""
        c = self.config
        for raw, limit, geometry, joint in ((f.count1, c.speed_limits[0], c.shoulder, "shoulder"),
                                            (f.count2, c.speed_limits[1], c.elbow, "elbow")):
            counts = signed_delta(0, raw)
            if abs(counts) > limit * elapsed / geometry.radians_per_count + 1.0:
                return f"{joint} counter reads {counts:+d} counts {elapsed * 1000:.1f} ms after ZERO"
        return None

    def _board_reset(self, why: str, now: float):
        self.stats.board_resets += 1
        self._lose_reference(f"board reset ({why})", now)
        return None

    def _check_rate(self, now: float):
        c = self.config
        if self.rate_mark is None:
            self.rate_mark = (now, self.sequence_steps)
            self.drops_mark = self.stats.dropped_frames
            return
        t0, n0 = self.rate_mark
        if now - t0 < c.rate_window:
            return
        steps = self.sequence_steps - n0
        self.observed_rate = steps / (now - t0)
        dropped = self.stats.dropped_frames - self.drops_mark
        self.rate_mark = (now, self.sequence_steps)
        self.drops_mark = self.stats.dropped_frames
        ratio = self.observed_rate / c.stream_rate
        # hysteresis: once too fast, it must come within a quarter of the tolerance to agree
        # again (a starved host reads fewer frames per second than come, and must not take
        # that for a board that was fixed)
        fast = ratio > (1.0 + 0.25 * (c.rate_tolerance - 1.0) if self.rate_wrong else c.rate_tolerance)
        # two windows in a row: a board (or host) starved for a while sends (reads) the frames
        # it owes in a burst, which can crowd one window, never two
        self.fast_windows = self.fast_windows + 1 if fast else 0
        if not self.rate_wrong:
            fast = self.fast_windows >= 2
        self.rate_slow = ratio < 1.0 / c.rate_tolerance
        if fast and not self.rate_wrong:
            self.stats.rate_mismatches += 1
            self._throttled("rate", "error", f"board streams {self.observed_rate:.0f} frames/s by its sequence, "
                                             f"configured {c.stream_rate:g}: motor off, velocities from the "
                                             f"observed rate, configuring the board again", now)
            self._note_level(ERROR)
            self.pending_send = True      # the DRIVE without ENABLE
            self.pending_configure = True
        elif not fast and self.rate_wrong:
            self._event("warn", f"board stream rate agrees again ({self.observed_rate:.0f} frames/s)")
            self.fresh_command = False
        if self.rate_slow:
            self._throttled("rate_slow", "warn", f"board streams {self.observed_rate:.0f} frames/s by its "
                                                 f"sequence, configured {c.stream_rate:g}: velocities from the "
                                                 f"observed rate", now)
            self._note_level(WARN)
        self.rate_wrong = fast
        if steps and dropped > 0.05 * steps:
            self.losing = f"{dropped} of {steps} board frames lost in the last {now - t0:.1f} s"
            self._throttled("losing", "warn", self.losing, now)
            self._note_level(WARN)
        else:
            self.losing = None

    def _enter_run(self, f: BoardFrame, now: float, zeroed: bool):
        if self.config.compact and self.frame_mode != "compact":
            return self._start_switch(f, now, zeroed)
        self.state = RUN
        self.silent_retries = 0
        self.board_watchdog_seen = f.watchdog
        self.watchdog_drive_time = None
        self.watchdog_frames = 0
        self.host_link_dead = False
        self.zero_expected = zeroed and f.zeroed
        self.enabled_expected = f.enabled and self.enable_sent
        self.implausible_run = 0
        self.backward_seq = None
        self.fresh_command = False      # S3: duty 0 until a command comes after this
        self.blind = False
        self.rate_mark = None           # rate_wrong stays: it ends only when a whole window agrees
        self.rate_slow = False
        self.losing = None
        self.last_frame, self.last_frame_time = f, now
        self.reference_time = now
        self.x = (self.shoulder.angle, 0.0, self.elbow.angle, 0.0)
        self.pending_send = not self.config.lockstep   # tell the board at once (duty 0 until a fresh command)
        if self.config.lockstep:
            return self._sample(f, now)
        self.confirming = True          # S1: published from the next frame, once it agrees with this one
        self._sample(f, now)
        return None

    def _sample(self, f: BoardFrame, now: float) -> JointSample:
        if f.watchdog:
            if not self.board_watchdog_seen:
                self.stats.board_watchdog_trips += 1
                self._throttled("board_watchdog", "warn", "board watchdog tripped: it got no DRIVE frame in time, "
                                                          "duty forced to 0", now)
                self._note_level(WARN)
            if self.watchdog_drive_time is not None:
                self.watchdog_frames += 1
                c = self.config
                wait = HOST_LINK_WATCHDOGS * c.board_watchdog
                if not self.host_link_dead and self.watchdog_frames >= wait * c.stream_rate \
                        and now - self.watchdog_drive_time >= wait:
                    self.host_link_dead = True
                    self.stats.host_link_failures += 1
                    self._throttled("host_link", "error",
                                    f"board watchdog still set {now - self.watchdog_drive_time:.3f} s after DRIVE "
                                    f"frames were sent: the host->board direction is dead", now)
                    self._note_level(ERROR)
        else:
            if self.host_link_dead:
                self._event("warn", "board watchdog cleared: DRIVE frames reach the board again")
            self.host_link_dead = False
            self.watchdog_drive_time = None
            self.watchdog_frames = 0
        self.board_watchdog_seen = f.watchdog
        effort = torque_for_duty(self.config.motor, f.duty, self.shoulder_speed_for_drive()) if f.enabled else 0.0
        return JointSample(now, self.x, effort, f)

    # ------------------------------------------------------------------ host -> board
    def command(self, torque, now: float) -> bytes:
        """A torque command (N m) received at `now`; returns the bytes to write (maybe none)."""
        c = self.config
        self.latest_time = now
        try:
            t = float(torque)
        except (TypeError, ValueError, OverflowError):
            t = math.nan
        if not math.isfinite(t):
            self._refused_in_lockstep()
            self.stats.commands_rejected += 1
            raise CommandError(f"torque command {torque!r} is not a finite number; ignored")
        if abs(t) > c.max_command:
            self._refused_in_lockstep()
            self.stats.commands_rejected += 1
            self.stats.commands_out_of_range += 1
            raise CommandError(f"torque command {t:g} N m is beyond max_command ({c.max_command:g} N m); ignored")
        self.stats.peak_command = max(self.stats.peak_command, abs(t))
        if abs(t) > c.torque_limit:
            self.stats.commands_clamped += 1
            t = math.copysign(c.torque_limit, t)
        self.torque = t
        self.watchdog.feed(now)
        if self.state != RUN:
            self.fresh_command = False
            return b""
        self.fresh_command = not self.confirming
        self.pending_send = True
        self.pending_command_time = now
        self.pending_command_sample = self.last_frame.seq if self.last_frame is not None else None
        return self._send_if_due(now)

    def _refused_in_lockstep(self):
        """Lockstep: the board waits for a host frame per period, so a refused command still
        gets its DRIVE (the held command's duty), sent by the next poll()."""
        if self.config.lockstep and self.state == RUN:
            self.pending_send = True

    def _send_if_due(self, now: float) -> bytes:
        # On the wall clock, at most one DRIVE per host frame time (the wire holds no more).
        # In lockstep the board's clock is virtual and it models the wire itself: the frame
        # goes at once, or the loop would run no faster than one frame time per period.
        if (self.config.lockstep or self.last_drive_sent is None
                or now - self.last_drive_sent >= self.config.host_frame_time - 1e-9):
            return self._drive_frame(now)
        return b""

    def _retry_reported(self, tries: int) -> bool:
        """A handshake retry, counted; True for the ones to report (the 5th, the 50th, every 300th)."""
        self.stats.handshake_retries += 1
        return tries in (5, 50) or tries % 300 == 0

    def poll(self, now: float) -> bytes:
        """Time-driven duties: handshake retries, watchdog, deferred sends, keepalive, gaps."""
        c = self.config
        if self.state is None:
            return b""
        self.latest_time = now
        self.events += self.throttled.flush(now)
        if self.state == SWITCH:
            if self.pending_configure:
                self.pending_configure = False
                return self._configure_frame(now, compact=True)
            if now - self.handshake_sent >= c.handshake_timeout:
                self.switch_retries += 1
                if self._retry_reported(self.switch_retries):
                    self._event("error", f"no compact frame from the board after {self.switch_retries} CONFIGUREs "
                                         f"with COMPACT: does its firmware have the compact frame set? "
                                         f"(frame_set: full runs on 10-byte frames)")
                return self._configure_frame(now, compact=True)
            return b""
        if self.state == CONFIGURE and self.pending_configure:
            self.pending_configure = False
            return self._configure_frame(now)
        if self.state in (CONFIGURE, ZERO):
            out = b""
            if self.state == ZERO and self.pending_send:
                out += self._drive_frame(now, enable=False)
                self.handshake_sent = now
            if self.pending_zero:
                return out + self._zero_frame(now)
            if out:
                return out
            if now - self.handshake_sent >= c.handshake_timeout:
                self.silent_retries += 1
                if self._retry_reported(self.silent_retries):
                    self._event("error", f"no answer from the board after {self.silent_retries} tries "
                                         f"({self.silent_retries * c.handshake_timeout:.1f} s): is it powered, "
                                         f"and set to {c.baud} baud?")
                if self.state == CONFIGURE:
                    return self._configure_frame(now)
                if self.awaiting_clear:
                    self.handshake_sent = now
                    return self._drive_frame(now, enable=False)
                return self._zero_frame(now)
            return b""
        # RUN
        if c.lockstep:              # one DRIVE per command, nothing time-driven (see the module notes)
            return self._send_if_due(now) if self.pending_send else b""
        if self.last_frame_time is not None and now - self.last_frame_time > c.link_timeout:
            self._gap(f"no board frame for {now - self.last_frame_time:.3f} s: motor off (no DRIVE frames), "
                      f"asking the board to stream again")
            self.pending_configure = False
            return self._configure_frame(now)
        out = b""
        if self.pending_configure:
            self.pending_configure = False
            out += self._configure_frame(now, compact=True)
        if self.watchdog.check(now):
            self.stats.command_timeouts += 1
            self._event("warn", f"no torque command for {c.command_timeout:g} s: duty 0")
            self.pending_send = True
        if not self.blind and self._blind_now(now):
            self.blind = True             # S3: duty 0 reaches the board now, not at the next keep-alive
            self.stats.blind_spells += 1
            self._throttled("blind", "warn", f"no board sample for {(now - self.last_frame_time) * 1000:.0f} ms: "
                                             f"duty 0 until samples and commands come again", now)
            self._note_level(WARN)
            self.pending_send = True
        if self.pending_send:
            return out + self._send_if_due(now)
        if self.last_drive_sent is None or now - self.last_drive_sent >= c.keepalive:
            return out + self._drive_frame(now)
        return out

    def next_deadline(self, now: float) -> float:
        """When poll() next has something to do (at the latest 10 ms from now)."""
        c = self.config
        t = now + 0.01
        if self.state in (CONFIGURE, ZERO, SWITCH):
            if self.pending_zero or (self.state == ZERO and self.pending_send) \
                    or (self.state != ZERO and self.pending_configure):
                return now
            return min(t, self.handshake_sent + c.handshake_timeout)
        if self.state != RUN:
            return t
        if c.lockstep:
            return now if self.pending_send else t
        if self.pending_configure:
            return now
        d = self.watchdog.deadline()
        if d is not None:
            t = min(t, d)
        if self.pending_send:
            t = min(t, (self.last_drive_sent or now) + c.host_frame_time)
        if self.last_drive_sent is not None:
            t = min(t, self.last_drive_sent + c.keepalive)
        if self.last_frame_time is not None:
            if not self.blind:
                t = min(t, self.last_frame_time + c.blind_after + 1e-4)
            t = min(t, self.last_frame_time + c.link_timeout + 1e-4)
        return max(t, now)

    def shutdown_bytes(self) -> bytes:
        """Duty 0 with the bridge braking, then the bridge off (twice), then streaming off."""
        self.duty = 0
        self.torque = 0.0
        self.fresh_command = False
        now = self.last_drive_sent or 0.0
        out = encode_drive(self._next_seq(), 0, 0, True) if not self.fault_latched else b""
        out += encode_drive(self._next_seq(), 0, 0, False)
        out += encode_drive(self._next_seq(), 0, 0, False)
        out += encode_configure(self._next_seq(), 0, self.config.watchdog_ms)
        self.last_drive_sent = now
        return out
