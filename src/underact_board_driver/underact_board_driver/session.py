"""The host's side of the protocol, as plain logic: handshake, samples, commands, safety.

BoardSession knows nothing about ROS or serial ports.  The driver node feeds it the
bytes it reads and the torque commands it receives, with the time (monotonic seconds);
the session returns joint samples to publish and the bytes to write.  Everything the
driver does on the link is decided here, so it is tested against the board firmware
logic in-process.

States
  CONFIGURE  CONFIGURE sent (again every handshake_timeout) until a board frame arrives.
  ZERO       ZERO sent (again every handshake_timeout) until a frame with ZEROED.
  RUN        frames become samples; commands become DRIVE frames.
After a gap (the port was lost and came back, or no frame for link_timeout) the session
goes back to CONFIGURE, sending no DRIVE, so the board's watchdog stops the motor.  When
frames return: if the board still reports ENABLED it kept power and counting, and the
count continues across the gap; if not, it was reset, and the encoders are zeroed again
(the angles are re-referenced to the pose at that moment, and an event says so).

Safety rules kept here
  - a non-finite command raises CommandError and never changes the duty;
  - no command for command_timeout: duty 0 reaches the board by then (it is sent one host
    frame time and half a period earlier), and is kept alive as 0;
  - a DRIVE frame (the held duty, recomputed for the held torque at the present speed)
    is sent at least every keepalive period while running, so the board watchdog only
    trips when the host or the link dies;
  - DRIVE frames are never closer than one host frame time (the link's capacity);
  - a FAULT reported by the board latches: the bridge is disabled and stays so;
  - shutdown_bytes(): duty 0 (brake), then bridge disabled, then streaming off.

Lockstep (config.lockstep, for board_emulator --clock lockstep): the board advances one
period per host frame, so while running the session sends exactly one DRIVE per torque
command and nothing on its own: no keep-alive, no command timeout, no link timeout (a
silent board is waiting for the host, not lost), no DRIVE on entering RUN or on a fault
(the next command's DRIVE carries ENABLE off).  The handshake is the same as in real time.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from underact_core.model import DCMotor, ParameterError

from .drive import CommandError, CommandWatchdog, duty_for_torque, torque_for_duty
from .encoders import ELBOW_ENCODER, SHOULDER_ENCODER, EncoderGeometry, JointChannel
from .protocol import (BOARD_FRAME_BYTES, HOST_FRAME_BYTES, BoardFrame, LinkCapacityError, board_parser,
                       encode_configure, encode_drive, encode_zero, frame_time, link_budget, sequence_gap)

CONFIGURE = "configure"
ZERO = "zero"
RUN = "run"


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
    link_timeout: float = 0.25         # s without a good frame while running = a gap
    lockstep: bool = False             # the board runs on a virtual clock (board_emulator --clock lockstep)

    def __post_init__(self):
        for name in ("board_watchdog", "command_timeout", "handshake_timeout", "link_timeout"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise ParameterError(f"parameter {name} must be a positive number of seconds, got {v!r}")
        if not 0.001 <= self.board_watchdog <= 65.535:
            raise ParameterError(f"parameter board_watchdog must be 0.001..65.535 s, got {self.board_watchdog!r}")
        r = self.stream_rate
        if isinstance(r, bool) or not isinstance(r, (int, float)) or not math.isfinite(r) or r <= 0 \
                or r != int(r) or r > 0xFFFF:
            raise ParameterError(f"parameter stream_rate must be a whole number of Hz in 1..65535, got {r!r}")
        try:
            link_budget(float(r), self.baud)
        except LinkCapacityError as exc:
            raise ParameterError(str(exc)) from None
        if self.command_timeout < 2.0 * self.host_frame_time or self.command_timeout < 1.0 / r:
            raise ParameterError(f"parameter command_timeout must be at least a frame period and two host frame "
                                 f"times ({max(1.0 / r, 2.0 * self.host_frame_time):g} s), got {self.command_timeout!r}")
        if self.link_timeout <= 2.0 / r:
            raise ParameterError(f"parameter link_timeout must exceed two frame periods ({2.0 / r:g} s), "
                                 f"got {self.link_timeout!r}")

    @property
    def period(self) -> float:
        return 1.0 / self.stream_rate

    @property
    def watchdog_ms(self) -> int:
        return max(1, int(round(self.board_watchdog * 1000.0)))

    @property
    def keepalive(self) -> float:
        return min(self.board_watchdog, self.command_timeout) / 4.0

    @property
    def host_frame_time(self) -> float:
        return frame_time(self.baud, HOST_FRAME_BYTES)

    @property
    def board_frame_time(self) -> float:
        return frame_time(self.baud, BOARD_FRAME_BYTES)


@dataclass
class LinkStatistics:
    frames: int = 0              # good board frames
    bad_frames: int = 0          # candidate frames with a bad CRC (dropped)
    garbage_bytes: int = 0       # bytes outside any frame
    dropped_frames: int = 0      # board sequence numbers that never arrived
    board_watchdog_trips: int = 0
    command_timeouts: int = 0
    commands_rejected: int = 0   # non-finite torque commands
    drive_frames_sent: int = 0
    handshake_retries: int = 0
    gaps: int = 0                # port lost or board silent while running
    resumes: int = 0             # gaps after which the count continued
    rezeroes: int = 0            # gaps after which the board had lost its state
    faults: int = 0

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
        self.state = None                # None until connect()
        self.referenced = False          # encoders zeroed by this session
        self.fault_latched = False
        self.seq = 0
        self.torque = 0.0                # the held command (N m)
        self.duty = 0                    # the duty last sent
        self.last_drive_sent = None
        self.pending_send = False
        self.handshake_sent = None
        self.pending_zero = False
        self.silent_retries = 0          # handshake retries since the board last answered
        self.pending_command_time = None
        self.on_drive_sent = None        # optional callback(seq, command time or None, send time,
        #                                  board seq of the latest sample when the command came)
        self.pending_command_sample = None
        self.last_frame = None           # BoardFrame
        self.last_frame_time = None
        self.board_watchdog_seen = False
        self.events: list = []
        self.x = (0.0, 0.0, 0.0, 0.0)

    # ------------------------------------------------------------------ helpers
    def _next_seq(self) -> int:
        s = self.seq
        self.seq = (s + 1) & 0xFF
        return s

    def _event(self, level: str, text: str):
        self.events.append(SessionEvent(level, text))

    def drain_events(self) -> list:
        out, self.events = self.events, []
        return out

    def _drive_frame(self, now: float, enable: bool = True) -> bytes:
        if self.fault_latched:
            enable = False
        duty = self.duty if enable else 0
        self.last_drive_sent = now
        self.pending_send = False
        self.stats.drive_frames_sent += 1
        seq = self._next_seq()
        if self.on_drive_sent is not None:
            self.on_drive_sent(seq, self.pending_command_time, now, self.pending_command_sample)
        self.pending_command_time = None
        self.pending_command_sample = None
        return encode_drive(seq, duty, 0, enable)

    def _configure_frame(self, now: float) -> bytes:
        self.handshake_sent = now
        return encode_configure(self._next_seq(), int(self.config.stream_rate), self.config.watchdog_ms)

    def _zero_frame(self, now: float) -> bytes:
        self.handshake_sent = now
        return encode_zero(self._next_seq())

    def _held_duty(self) -> int:
        if self.watchdog.tripped:
            return 0
        return duty_for_torque(self.config.motor, self.torque, self.x[1])

    # ------------------------------------------------------------------ link events
    def connect(self, now: float) -> bytes:
        """The port was (re)opened, its input flushed. Returns the bytes to write."""
        self.parser.reset()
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
        self.parser.reset()

    # ------------------------------------------------------------------ board -> host
    def receive(self, data, now: float) -> list:
        """Bytes read from the port at `now`; returns the JointSamples to publish."""
        frames = self.parser.feed(data)
        self.stats.bad_frames = self.parser.crc_errors
        self.stats.garbage_bytes = self.parser.garbage_bytes
        out = []
        for f in frames:
            s = self._frame(f, now)
            if s is not None:
                out.append(s)
        return out

    def _frame(self, f: BoardFrame, now: float):
        st = self.stats
        st.frames += 1
        self.silent_retries = 0
        previous, previous_time = self.last_frame, self.last_frame_time
        self.last_frame, self.last_frame_time = f, now
        if self.state == CONFIGURE:
            if self.referenced and (f.enabled or self.fault_latched):
                st.resumes += 1
                if f.watchdog:
                    st.board_watchdog_trips += 1      # it stopped the motor during the gap, as it should
                self._event("warn", "board frames are back and the board kept its state: "
                                    "encoder counts continue across the gap")
                self.shoulder.resume(f.count1)
                self.elbow.resume(f.count2)
                return self._enter_run(f, now)
            if self.referenced:
                st.rezeroes += 1
                self._event("error", "board frames are back but the board lost its state (reset?): "
                                     "zeroing the encoders again, angles now count from the present pose")
            self.state = ZERO
            self.pending_zero = True
            return None
        if self.state == ZERO:
            if not f.zeroed:
                return None
            self.referenced = True
            self.shoulder.start(f.count1)
            self.elbow.start(f.count2)
            self._event("info", f"encoders zeroed; streaming {self.config.stream_rate:g} Hz at "
                                f"{self.config.baud} baud")
            return self._enter_run(f, now)
        if self.state != RUN:
            return None
        gap = sequence_gap(previous.seq, f.seq) if previous is not None else 0
        if not self.config.lockstep and previous_time is not None and now - previous_time > 100.0 * self.config.period:
            self.shoulder.resume(f.count1)      # the sequence number may have wrapped
            self.elbow.resume(f.count2)
            q1, dq1, q2, dq2 = self.shoulder.angle, 0.0, self.elbow.angle, 0.0
        else:
            st.dropped_frames += gap
            dt = (gap + 1) * self.config.period
            q1, dq1 = self.shoulder.update(f.count1, dt)
            q2, dq2 = self.elbow.update(f.count2, dt)
        self.x = (q1, dq1, q2, dq2)
        return self._sample(f, now)

    def _enter_run(self, f: BoardFrame, now: float):
        self.state = RUN
        self.silent_retries = 0
        self.board_watchdog_seen = f.watchdog
        self.x = (self.shoulder.angle, 0.0, self.elbow.angle, 0.0)
        self.pending_send = not self.config.lockstep   # tell the board the present command at once
        return self._sample(f, now)

    def _sample(self, f: BoardFrame, now: float) -> JointSample:
        if f.watchdog and not self.board_watchdog_seen:
            self.stats.board_watchdog_trips += 1
            self._event("warn", "board watchdog tripped: it got no DRIVE frame in time, duty forced to 0")
        self.board_watchdog_seen = f.watchdog
        if f.fault and not self.fault_latched:
            self.fault_latched = True
            self.stats.faults += 1
            self.pending_send = not self.config.lockstep   # the DRIVE without ENABLE that acknowledges it
            self._event("error", "board reports an H-bridge fault: bridge disabled until the driver restarts")
        effort = torque_for_duty(self.config.motor, f.duty, self.x[1]) if f.enabled else 0.0
        return JointSample(now, self.x, effort, f)

    # ------------------------------------------------------------------ host -> board
    def command(self, torque, now: float) -> bytes:
        """A torque command (N m) received at `now`; returns the bytes to write (maybe none)."""
        try:
            t = float(torque)
        except (TypeError, ValueError):
            t = math.nan
        if not math.isfinite(t):
            self.stats.commands_rejected += 1
            raise CommandError(f"torque command {torque!r} is not a finite number; ignored")
        self.torque = t
        self.watchdog.feed(now)
        if self.state != RUN:
            return b""
        self.duty = self._held_duty()
        self.pending_send = True
        self.pending_command_time = now
        self.pending_command_sample = self.last_frame.seq if self.last_frame is not None else None
        return self._send_if_due(now)

    def _send_if_due(self, now: float) -> bytes:
        if self.last_drive_sent is None or now - self.last_drive_sent >= self.config.host_frame_time - 1e-9:
            return self._drive_frame(now)
        return b""

    def poll(self, now: float) -> bytes:
        """Time-driven duties: handshake retries, watchdog, deferred sends, keepalive, gaps."""
        c = self.config
        if self.state is None:
            return b""
        if self.state in (CONFIGURE, ZERO):
            if self.pending_zero:
                self.pending_zero = False
                return self._zero_frame(now)
            if now - self.handshake_sent >= c.handshake_timeout:
                self.stats.handshake_retries += 1
                self.silent_retries += 1
                if self.silent_retries in (5, 50) or self.silent_retries % 300 == 0:
                    self._event("error", f"no answer from the board after {self.silent_retries} tries "
                                         f"({self.silent_retries * c.handshake_timeout:.1f} s): is it powered, "
                                         f"and set to {c.baud} baud?")
                return self._configure_frame(now) if self.state == CONFIGURE else self._zero_frame(now)
            return b""
        # RUN
        if c.lockstep:              # one DRIVE per command, nothing time-driven (see the module notes)
            return self._send_if_due(now) if self.pending_send else b""
        if self.last_frame_time is not None and now - self.last_frame_time > c.link_timeout:
            self.stats.gaps += 1
            self._event("error", f"no board frame for {now - self.last_frame_time:.3f} s: motor off "
                                 f"(no DRIVE frames), asking the board to stream again")
            self.state = CONFIGURE
            return self._configure_frame(now)
        if self.watchdog.check(now):
            self.stats.command_timeouts += 1
            self._event("warn", f"no torque command for {c.command_timeout:g} s: duty 0")
            self.duty = 0
            self.pending_send = True
        if self.pending_send:
            return self._send_if_due(now)
        if self.last_drive_sent is None or now - self.last_drive_sent >= c.keepalive:
            self.duty = self._held_duty()
            return self._drive_frame(now)
        return b""

    def next_deadline(self, now: float) -> float:
        """When poll() next has something to do (at the latest 10 ms from now)."""
        c = self.config
        t = now + 0.01
        if self.state in (CONFIGURE, ZERO):
            if self.pending_zero:
                return now
            return min(t, self.handshake_sent + c.handshake_timeout)
        if self.state != RUN:
            return t
        if c.lockstep:
            return max(now, min(t, (self.last_drive_sent or now) + c.host_frame_time)) if self.pending_send else t
        d = self.watchdog.deadline()
        if d is not None:
            t = min(t, d)
        if self.pending_send:
            t = min(t, (self.last_drive_sent or now) + c.host_frame_time)
        if self.last_drive_sent is not None:
            t = min(t, self.last_drive_sent + c.keepalive)
        if self.last_frame_time is not None:
            t = min(t, self.last_frame_time + c.link_timeout + 1e-4)
        return max(t, now)

    def shutdown_bytes(self) -> bytes:
        """Duty 0 with the bridge braking, then the bridge off (twice), then streaming off."""
        self.duty = 0
        self.torque = 0.0
        now = self.last_drive_sent or 0.0
        out = encode_drive(self._next_seq(), 0, 0, True) if not self.fault_latched else b""
        out += encode_drive(self._next_seq(), 0, 0, False)
        out += encode_drive(self._next_seq(), 0, 0, False)
        out += encode_configure(self._next_seq(), 0, self.config.watchdog_ms)
        self.last_drive_sent = now
        return out
