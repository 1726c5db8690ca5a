"""The host's side of the protocol, as plain logic: the link's state machine.

BoardSession knows nothing about ROS or serial ports.  The driver node feeds it the
bytes it reads and the torque commands it receives, with the time (monotonic seconds);
the session returns joint samples to publish and the bytes to write.  Everything the
driver does on the link is decided here, so it is tested against the board firmware
logic in-process.  Its jobs are in modules of their own:
  session_config.py  SessionConfig (the parameters, checked), the states' names
  framing.py         bytes -> frames: 10-byte and compact frames, a compact frame extended
                     to the BoardFrame it stands for, the switch-over and the relock
  safety.py          S1-S5 as pure checks over the previous and the present frame
  wiring.py          S6 (wiring faults) as pure checks
  status.py          health: levels, the status word and text, LinkStatistics, event lines
This module keeps the state and acts on the checks' verdicts.

States
  CONFIGURE  CONFIGURE sent (again every handshake_timeout) until a board frame arrives.
  ZERO       DRIVE without ENABLE until a frame shows the bridge off and ZEROED clear, then
             ZERO (again every handshake_timeout) until a frame with ZEROED: that ZEROED
             can only be the answer to this ZERO, not a flag the board set by itself.
  SWITCH     (config.compact only) referenced on 10-byte frames: CONFIGURE with COMPACT (again
             every handshake_timeout) until the first compact frame, which starts RUN.
  RUN        frames become samples; commands become DRIVE frames.
With compact frames the handshake runs on 10-byte frames at config.handshake_rate; in RUN
each 5-byte frame is turned into the BoardFrame it stands for (framing.py), so every rule
applies to it unchanged; after a gap the 16-bit counters are read again on 10-byte frames.
After a gap (the port was lost and came back, or no frame for link_timeout) the session
goes back to CONFIGURE, sending no DRIVE, so the board's watchdog stops the motor.  When
frames return: if the board still reports ENABLED it kept power and counting, and the
count continues across the gap; if not, it was reset, and the encoders are zeroed again
(the angles are re-referenced to the pose at that moment, and an event says so).

Safety rules (README "Safety rules" lists them with their parameters; safety.py and
wiring.py hold the checks, this class what follows from them)
  S1 plausibility: an implausible frame is dropped and counted, never published;
     implausible_limit of them in a row means the encoder reference is lost: motor off and
     ZERO again, and no driving until the user re-homes the arm (reset()).
  S2 board state: a board reset loses the reference as S1 does; a dead host->board
     direction is flagged; a FAULT latches the bridge off.
  S3 no stale or blind output: every DRIVE frame's duty is computed when it is sent; after
     a gap, a resume or a re-zero it is 0 until the next frame has confirmed the first one
     (which is not published) and a command has come after that; 0 in a blind spell.
  S4 command bounds: a refused command is counted and raises CommandError (the held command
     stays, and goes stale after command_timeout); a clamped one is counted.
  S5 sequence and rate: duplicates and backward frames are dropped, a restart restarts the
     velocity estimate; a board streaming too fast has the motor off (and is sent CONFIGURE
     again) until the rate agrees.
  S6 wiring: a frozen shoulder encoder, a reversed sign or a duty not applied has the motor
     off, latched until reset().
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
from dataclasses import dataclass, replace

from . import safety
from .compact import encode_compact_drive
from .drive import CommandError, CommandWatchdog, torque_for_duty
from .encoders import JointChannel
from .framing import Framing
from .protocol import BoardFrame, encode_configure, encode_drive, encode_zero
from .safety import HOST_LINK_WATCHDOGS, HostLinkTrack, RateTrack  # noqa: F401  (HOST_LINK_WATCHDOGS: re-exported)
from .session_config import (CONFIGURE, FREE_RUN_RPM, PEAK_TORQUE, RPM, RUN, SPEED_MARGIN, SWITCH,  # noqa: F401
                             ZERO, SessionConfig)
from .status import (ERROR, HELD, OK, WARN, LinkStatistics, SessionEvent, ThrottledEvents,  # noqa: F401
                     WorstLevel, conditions, status)
from .wiring import (DUTY_LATENCY_FRAMES, FrozenTrack, ReverseTrack, duty_applied, frozen_step, reverse_step,
                     shoulder_residual, torque_of)

# how fast the floor of the frames' arrival times may rise (s per s): a board crystal up to
# 1000 ppm slower than the host's clock (typical ones are within 50 ppm)
BOARD_CLOCK_DRIFT = 1e-3

__all__ = ["BoardSession", "SessionConfig", "JointSample", "LinkStatistics", "SessionEvent", "ThrottledEvents",
           "CONFIGURE", "ZERO", "SWITCH", "RUN", "OK", "WARN", "ERROR", "RPM", "FREE_RUN_RPM", "SPEED_MARGIN",
           "PEAK_TORQUE", "HOST_LINK_WATCHDOGS"]


@dataclass
class JointSample:
    time: float          # host monotonic time the frame was read
    x: tuple             # (q1, dq1, q2, dq2)
    effort: float        # link torque of the applied duty at the present speed
    frame: BoardFrame


class BoardSession:
    def __init__(self, config: SessionConfig):
        self.config = config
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
        self.zero_expected = False       # S2: ZEROED is ours until a frame shows it clear
        self.enabled_expected = False    # S2: the board showed ENABLED after we sent ENABLE
        self.host_link = HostLinkTrack()  # S2: the board's WATCHDOG flag while DRIVE frames go out
        self.implausible_run = 0         # S1: implausible frames in a row
        self.backward_seq = None         # S5: sequence number of the last backward frame
        self.confirming = False          # S1: the frame RUN started on is not yet confirmed by the next
        self.blind = False               # S3: in a blind spell
        self.rate = RateTrack()          # S5: the stream rate observed
        self.sequence_steps = 0          # S5: sum of forward sequence steps of accepted frames
        self.pending_configure = False   # S5: CONFIGURE again (a board at the wrong rate)
        self.levels = WorstLevel()       # worst health level since report_level() was last called
        self.events: list = []
        self.recent = {}                 # key -> (level, text, time) of passing trouble, held log_throttle
        self.latest_time = None          # the latest `now` given to receive, poll or command
        self.x = (0.0, 0.0, 0.0, 0.0)
        # Compact frames (config.compact): the handshake runs on 10-byte frames; then CONFIGURE
        # with COMPACT (state SWITCH) and the board streams 5-byte frames (framing.py).
        self.framing = Framing(config.counts_per_frame(), config.lockstep)
        self.switch_zeroed = False       # SWITCH: the reference came from a ZERO just now
        self.switch_retries = 0
        # S6 (wiring.py): faults latched until reset(); the re-home the user owes after a lost reference
        self.wiring = replace(config.wiring, motor=config.motor)
        self.wiring_fault = None         # text of the latched S6 fault (None: none)
        self.rehome_required = None      # why the arm must be re-homed before it is driven again
        self.rehoming = False            # reset(): the ZERO handshake at the home pose is under way
        self.sent = collections.deque(maxlen=64)   # (frame index then, duty, enable) of the recent DRIVEs
        self._reset_wiring_tracks()

    # the state the checks carry, by the names the driver and its tests read
    @property
    def frame_mode(self) -> str:
        """"full", "switching" or "compact" (framing.py)."""
        return self.framing.mode

    @property
    def parser(self):
        return self.framing.parser

    @property
    def compact_parser(self):
        return self.framing.compact_parser

    @property
    def host_link_dead(self) -> bool:
        return self.host_link.dead

    @property
    def rate_wrong(self) -> bool:
        return self.rate.wrong

    @property
    def rate_slow(self) -> bool:
        return self.rate.slow

    @property
    def observed_rate(self):
        return self.rate.observed

    @property
    def losing(self):
        return self.rate.losing

    def _reset_wiring_tracks(self):
        self.frozen = FrozenTrack()
        self.reverse = ReverseTrack()
        self.history = collections.deque()     # (frame index, (q1, q2) or None, S, Q) for the residual
        self.history_base = None
        self.duty_mismatches = 0
        self.arrival_floor = None   # (host time - index x period) of the promptest frame (board_clock)
        self.arrival_floor_at = None


    def _board_clock(self, index: int, now: float) -> float:
        """Frame `index` accepted at host time `now`: how late it was read (s) beyond the
        promptest frame since the count last restarted (a starved reader reads a backlog late).
        The floor, min(now - index x period), rises by BOARD_CLOCK_DRIFT s/s so that a board
        clock a little slower than the host's cannot leave it behind."""
        v = now - index * self.config.period
        floor = self.arrival_floor
        if floor is not None:
            floor += BOARD_CLOCK_DRIFT * max(0.0, now - self.arrival_floor_at)
        if floor is None or v < floor:
            floor = v
        self.arrival_floor, self.arrival_floor_at = floor, now
        return v - floor

    def _board_index_now(self, now: float) -> int:
        """The newest frame the board can have sent by host time `now` (what a DRIVE written
        now is tagged with): the last frame read, or later when the reader is behind."""
        if self.config.lockstep or self.arrival_floor is None:
            return self.sequence_steps
        return max(self.sequence_steps, int((now - self.arrival_floor) / self.config.period))

    # ------------------------------------------------------------------ helpers
    def _next_seq(self) -> int:
        s = self.seq
        self.seq = (s + 1) & 0xFF
        return s

    def _event(self, level: str, text: str):
        self.events.append(SessionEvent(level, text))

    def _throttled(self, key: str, level: str, text: str, now: float):
        if key in HELD:
            self.recent[key] = (level, HELD[key], now)
        e = self.throttled.report(key, level, text, now)
        if e is not None:
            self.events.append(e)

    def drain_events(self) -> list:
        out, self.events = self.events, []
        return out

    def _blind_now(self, now: float) -> bool:
        return safety.blind(self.config, self.last_frame_time, now)

    def shoulder_speed_for_drive(self) -> float:
        """S4: the speed the back-EMF term uses: the estimate, bounded by the shoulder's limit."""
        return safety.drive_speed(self.config, self.x[1])

    def _drive_duty(self, now: float) -> int:
        """S3: the duty for a DRIVE sent now, from the latest accepted sample and command."""
        return safety.drive_duty(self.config, self.torque, self.x[1], command_stale=self.watchdog.tripped,
                                 blind_now=self._blind_now(now), confirming=self.confirming,
                                 fresh_command=self.fresh_command)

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
        if self.state == RUN:
            self.host_link = safety.host_link_drive(self.host_link, now)
        tag = self._board_index_now(now)
        if self.sent and tag < self.sent[-1][0]:
            tag = self.sent[-1][0]
        self.sent.append((tag, duty if enable else 0, enable))
        seq = self._next_seq()
        if self.on_drive_sent is not None:
            self.on_drive_sent(seq, self.pending_command_time, now, self.pending_command_sample)
        self.pending_command_time = None
        self.pending_command_sample = None
        if self.state == RUN and self.framing.compact:
            return encode_compact_drive(seq, duty, 0, enable)
        return encode_drive(seq, duty, 0, enable)

    def _configure_frame(self, now: float, compact: bool = False) -> bytes:
        """CONFIGURE: 10-byte frames at the handshake rate, or (compact, with config.compact)
        compact frames at the stream rate."""
        c = self.config
        self.handshake_sent = now
        compact = compact and c.compact
        # hunting only after a retry: until then a compact frame is taken only where one
        # begins right after a 10-byte frame
        self.framing.configure(compact, hunting=self.state == SWITCH and self.switch_retries > 0)
        rate = int(c.stream_rate) if compact else c.handshake_rate
        return encode_configure(self._next_seq(), rate, c.watchdog_ms, compact)

    def _zero_frame(self, now: float) -> bytes:
        self.handshake_sent = now
        self.pending_zero = False
        return encode_zero(self._next_seq())

    # ------------------------------------------------------------------ health (status.py)
    def conditions(self) -> list:
        """(level, text) of everything wrong now, worst first."""
        return conditions(self)

    def status(self) -> tuple:
        """(level, word, detail) for board/status and diagnostics: word is connecting, running,
        degraded, fault, rezeroing or disconnected."""
        level, word, detail = status(self)
        self._note_level(level)
        return level, word, detail

    def _note_level(self, level: str):
        self.levels.note(level)

    def report_level(self) -> str:
        """The worst level since the last call (so a diagnostics period shows what passed in it)."""
        self.status()
        return self.levels.take()

    # ------------------------------------------------------------------ link events
    def connect(self, now: float) -> bytes:
        """The port was (re)opened, its input flushed. Returns the bytes to write."""
        self.framing.reset()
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
        self.framing.reset()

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
        framing = self.framing
        items = framing.parse(data)
        self.stats.bad_frames = framing.crc_errors
        self.stats.garbage_bytes = framing.garbage_bytes
        out = []
        for f, compact in items:
            if not framing.take(f, compact):
                continue                              # a 10-byte frame after the switch: not the board's
            if compact:
                f = self._extend(f)
            s = self._frame(f, now, compact)
            if s is not None:
                out.append(s)
        return out

    def _extend(self, cf) -> BoardFrame:
        """A compact frame as the BoardFrame it stands for (framing.Framing.extend), continued
        from the last count taken (from 0 while zeroing) and the last frame's SEQ."""
        last = (self.shoulder.unwrapper.last_raw, self.elbow.unwrapper.last_raw)
        if self.state in (CONFIGURE, ZERO) or last[0] is None:
            last = (0, 0)
        base = self.last_frame.seq if self.last_frame is not None else 0
        return self.framing.extend(cf, last, base, self.duty)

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
            problem = safety.implausible_zero(self.config, f, now - self.handshake_sent + self.config.period)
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
        long_gap = safety.long_gap(c, previous_time, now)
        if long_gap and self.framing.compact:
            # 12-bit counters cannot tell how far a joint went meanwhile: read the 16-bit ones
            self._gap(f"no compact frame for {now - previous_time:.3f} s: motor off (no DRIVE frames), "
                      f"reading the 16-bit counters on 10-byte frames again")
            self.pending_configure = True         # sent by the next poll()
            return None
        kind, step = safety.sequence(previous.seq, f.seq, self.backward_seq, long_gap)
        if kind == safety.DUPLICATE:
            st.duplicate_frames += 1
            self._throttled("duplicate", "warn", f"board frame {f.seq} came twice: dropped", now)
            return None
        if kind == safety.BACKWARD:
            st.out_of_order_frames += 1
            self.backward_seq = f.seq
            self._throttled("backward", "warn", f"board sequence went back from {previous.seq} to {f.seq}: "
                                                f"frame dropped", now)
            return None
        # S2: the board's state, before its counts are believed
        if f.fault and not self.fault_latched:
            self._latch_fault()
        board = safety.board_state(f, self.zero_expected, self.enabled_expected, self.enable_sent)
        self.zero_expected, self.enabled_expected = board.zero_expected, board.enabled_expected
        if board.reset:
            return self._board_reset(board.reset, now)
        # S5: dt from the board's sequence and the rate it streams at
        if kind in (safety.GAP, safety.RESTART):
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
        if kind == safety.RESTART:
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
            ia, ie = (a[0] - self.history_base), (e[0] - self.history_base)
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
        # duty not applied (full frames only: compact frames carry no duty).  A frame read
        # later than the latency window after the board sent it (a starved reader catching up)
        # is not judged: the DRIVEs sent meanwhile went out tagged with frames older than the
        # board's, so which one it shows is not known
        late = 0.0 if c.lockstep else self._board_clock(index, now)
        if not self.framing.compact and driven and late > DUTY_LATENCY_FRAMES * c.period:
            self.duty_mismatches = 0
            st.duty_unjudged_frames += 1
        elif not self.framing.compact and driven:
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
        return safety.implausible(self.config, (self.shoulder.unwrapper.last_raw, self.elbow.unwrapper.last_raw),
                                  f, elapsed)

    def _drop_implausible(self, problem: str, now: float):
        """S1: a frame beyond the speed limits is dropped and counted; implausible_limit in a
        row lose the reference."""
        self.stats.implausible_frames += 1
        self.implausible_run += 1
        self._throttled("implausible", "warn", f"implausible board frame dropped: {problem}", now)
        if self.implausible_run >= self.config.implausible_limit:
            self._lose_reference(f"{self.implausible_run} implausible frames in a row ({problem})", now)
        return None

    def _board_reset(self, why: str, now: float):
        self.stats.board_resets += 1
        self._lose_reference(f"board reset ({why})", now)
        return None

    def _check_rate(self, now: float):
        c = self.config
        was = self.rate
        self.rate, closed = safety.rate_window(c, was, now, self.sequence_steps, self.stats.dropped_frames)
        if not closed:
            return
        rate = self.rate
        if rate.wrong and not was.wrong:
            self.stats.rate_mismatches += 1
            self._throttled("rate", "error", f"board streams {rate.observed:.0f} frames/s by its sequence, "
                                             f"configured {c.stream_rate:g}: motor off, velocities from the "
                                             f"observed rate, configuring the board again", now)
            self._note_level(ERROR)
            self.pending_send = True      # the DRIVE without ENABLE
            self.pending_configure = True
        elif was.wrong and not rate.wrong:
            self._event("warn", f"board stream rate agrees again ({rate.observed:.0f} frames/s)")
            self.fresh_command = False
        if rate.slow:
            self._throttled("rate_slow", "warn", f"board streams {rate.observed:.0f} frames/s by its "
                                                 f"sequence, configured {c.stream_rate:g}: velocities from the "
                                                 f"observed rate", now)
            self._note_level(WARN)
        if rate.losing:
            self._throttled("losing", "warn", rate.losing, now)
            self._note_level(WARN)

    def _enter_run(self, f: BoardFrame, now: float, zeroed: bool):
        if self.config.compact and not self.framing.compact:
            return self._start_switch(f, now, zeroed)
        self.state = RUN
        self.silent_retries = 0
        self.host_link = HostLinkTrack(seen=f.watchdog)
        self.zero_expected = zeroed and f.zeroed
        self.enabled_expected = f.enabled and self.enable_sent
        self.implausible_run = 0
        self.backward_seq = None
        self.fresh_command = False      # S3: duty 0 until a command comes after this
        self.blind = False
        # rate.wrong stays: it ends only when a whole window agrees
        self.rate = replace(self.rate, mark=None, slow=False, losing=None)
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
        was = self.host_link
        self.host_link, verdict = safety.host_link_frame(self.config, was, f.watchdog, now)
        if verdict.tripped:
            self.stats.board_watchdog_trips += 1
            self._throttled("board_watchdog", "warn", "board watchdog tripped: it got no DRIVE frame in time, "
                                                      "duty forced to 0", now)
            self._note_level(WARN)
        if verdict.dead:
            self.stats.host_link_failures += 1
            self._throttled("host_link", "error",
                            f"board watchdog still set {now - self.host_link.drive_time:.3f} s after DRIVE "
                            f"frames were sent: the host->board direction is dead", now)
            self._note_level(ERROR)
        if verdict.cleared:
            self._event("warn", "board watchdog cleared: DRIVE frames reach the board again")
        effort = torque_for_duty(self.config.motor, f.duty, self.shoulder_speed_for_drive()) if f.enabled else 0.0
        return JointSample(now, self.x, effort, f)

    # ------------------------------------------------------------------ host -> board
    def command(self, torque, now: float) -> bytes:
        """A torque command (N m) received at `now`; returns the bytes to write (maybe none)."""
        self.latest_time = now
        bounds = safety.command_bounds(self.config, torque)
        if bounds.refused:
            self._refused_in_lockstep()
            self.stats.commands_rejected += 1
            if bounds.out_of_range:
                self.stats.commands_out_of_range += 1
            raise CommandError(bounds.refused)
        self.stats.peak_command = max(self.stats.peak_command, bounds.magnitude)
        if bounds.clamped:
            self.stats.commands_clamped += 1
        self.torque = bounds.torque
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

