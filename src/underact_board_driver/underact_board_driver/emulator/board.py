"""BoardEmulator: the board's rules (firmware), the arm, the line and an endpoint, driven by
an event loop on the wall clock (run) or on a virtual clock (run_lockstep)."""
from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, replace

from ..encoders import EncoderGeometry
from ..firmware_c import firmware_factory
from ..compact import COMPACT_FRAME_BYTES
from ..protocol import BOARD_FRAME_BYTES, CMD_CONFIGURE, CMD_DRIVE, max_frame_rate
from .events import Event, EventQueue
from .link import LinkFaults, UartLine
from .plant import ArmPlant
from .trace import Trace

STALL = 0.002     # s between two looks at the port beyond which this process was starved
DRAIN_LIMIT = 0.1  # s: after a stop request, how long the board still takes what the host wrote


@dataclass(frozen=True)
class WiringFaults:
    """The wiring faults of a first bring-up the board can be given (the driver's S6 rules,
    wiring.py, are there to catch them).  Times are board seconds from power-up.
      freeze_encoder     from this time on the shoulder's counter stops changing (a loose
                         encoder cable) while the arm moves on;
      reverse_motor      the motor's leads are swapped: its torque has the wrong sign;
      ignore_duty        the board applies (and reports) this duty whatever DRIVE frames ask,
                         from ignore_duty_after on; ENABLE and the watchdog still act."""
    freeze_encoder: float | None = None
    reverse_motor: bool = False
    ignore_duty: int | None = None
    ignore_duty_after: float = 0.0


class BoardEmulator:
    def __init__(self, endpoint, baud: int, physics_rate: float, shoulder: EncoderGeometry,
                 elbow: EncoderGeometry, faults_to_board: LinkFaults, faults_to_host: LinkFaults,
                 latency: float = 0.0, disconnect_after: float | None = None,
                 reconnect_after: float | None = None, fault_after: float | None = None,
                 x0=(0.0, 0.0, 0.0, 0.0), trace: Trace | None = None, clock=time.monotonic, out=sys.stdout,
                 firmware: str = "python", wiring: WiringFaults = WiringFaults()):
        self.endpoint = endpoint
        self.line = UartLine(baud, latency, faults_to_board, faults_to_host)
        # "python": firmware.BoardFirmware, the reference; "c": the C core that is flashed (firmware_c)
        self.firmware = firmware_factory(firmware)(max_stream_rate=math.floor(max_frame_rate(baud, BOARD_FRAME_BYTES)))
        self.clock = clock
        self.wiring = wiring
        self.plant = ArmPlant(physics_rate, x0, reversed_leads=wiring.reverse_motor)
        self.frozen_count = None       # the shoulder's count the frozen encoder shows (None: counting)
        self.ignoring_duty = False     # the DRIVE frames' duty is being ignored
        self.geometry = (shoulder, elbow)
        self.latency = latency
        self.disconnect_after = disconnect_after
        self.reconnect_after = reconnect_after
        self.fault_after = fault_after
        self.trace = trace or Trace(None)
        self.out = out
        self.stop_requested = False
        self.connected = False
        self.t0 = 0.0
        self.stream_rate = 0.0
        self.stream_start = None
        self.stream_k = 0
        self.frames_sent = 0
        self.tx_overflow = 0
        self.stalls = 0            # times host bytes were found after a CPU stall of this process
        self.lockstep_timeouts = 0

    # ---------------------------------------------------------------- the board's state
    def say(self, text: str):
        print(f"board emulator: {text}", file=self.out, flush=True)

    def counts(self) -> tuple:
        """The encoders' edge counts at the arm's present time (a frozen shoulder encoder's
        stand at the count it showed when it froze)."""
        x = self.plant.x
        counts = (self.geometry[0].counts(x[0]), self.geometry[1].counts(x[2]))
        freeze = self.wiring.freeze_encoder
        if freeze is not None and self.plant.t - self.t0 >= freeze:
            if self.frozen_count is None:
                self.frozen_count = counts[0]
                self.wiring_fault(self.plant.t, "freeze-encoder", f"shoulder encoder frozen at count {counts[0]}")
            counts = (self.frozen_count, counts[1])
        return counts

    def wiring_fault(self, t: float, name: str, text: str):
        self.trace.write(f"X,{t:.6f},{name}")
        self.say(f"{text} at t={t - self.t0:.3f} s")

    def next_sample_time(self):
        if self.stream_rate <= 0.0:
            return None
        return self.stream_start + self.stream_k / self.stream_rate

    def apply_outputs(self):
        fw = self.firmware
        self.plant.set_drive(fw.applied_duties()[0], fw.bridge_enabled)

    def deliver_at(self, t: float, frame):
        """Apply one host frame at time t (the arm is already there)."""
        fw = self.firmware
        applied = frame
        w = self.wiring
        if w.ignore_duty is not None and frame.command == CMD_DRIVE and t - self.t0 >= w.ignore_duty_after:
            if not self.ignoring_duty:
                self.ignoring_duty = True
                self.wiring_fault(t, "ignore-duty", f"the board applies duty {w.ignore_duty} whatever it is sent")
            applied = replace(frame, arg0=w.ignore_duty & 0xFFFF)
        if fw.apply(applied, t, self.counts()):
            self.trace.write(f"C,{t:.6f},{frame.seq},{frame.command},{frame.flags},{frame.arg0},{frame.arg1}")
            if frame.command == CMD_CONFIGURE and fw.stream_rate != self.stream_rate:
                self.stream_rate = fw.stream_rate
                self.stream_start, self.stream_k = t, 0
            self.apply_outputs()

    def deliver(self, t: float, frame):
        """The arm up to t, then the host frame applied there."""
        self.plant.advance(t)
        self.deliver_at(t, frame)

    def latch(self, t: float) -> bytes:
        """The board frame of the next stream sample at t (the arm is already there), traced."""
        counts = self.counts()
        fw = self.firmware
        seq = fw.seq
        frame = fw.board_frame(counts)
        x = self.plant.x
        r1, r2 = fw.registers(counts)
        self.trace.write(f"S,{t:.6f},{seq},{x[0]:.6f},{x[1]:.6f},{x[2]:.6f},{x[3]:.6f},{r1},{r2},"
                         f"{fw.applied_duties()[0]},{fw.flags()}")
        self.stream_k += 1
        return frame

    def sample(self, t: float):
        """Real time: the arm up to t, the sample latched and put on the line to the host."""
        self.plant.advance(t)
        self.line.board_frame(self.latch(t), t)

    def send_sample(self, t: float) -> bool:
        """Lockstep: latch a sample at t and write it at once; False if fault injection damaged it."""
        frame = self.latch(t)
        sent = self.line.to_host.apply(frame)
        self.write_out(sent)
        return sent == frame

    def watchdog(self, t: float):
        self.plant.advance(t)
        if self.firmware.check_watchdog(t):
            self.trace.write(f"W,{t:.6f}")
            self.apply_outputs()

    def inject_fault(self, t: float):
        self.plant.advance(t)
        self.firmware.inject_fault()
        self.trace.write(f"F,{t:.6f}")
        self.apply_outputs()
        self.say(f"H-bridge fault injected at t={t - self.t0:.3f} s")

    # ---------------------------------------------------------------- the endpoint
    def write_out(self, data: bytes):
        if not self.connected or not data:
            return
        try:
            self.endpoint.write(data)
            self.frames_sent += 1
        except BlockingIOError:
            self.tx_overflow += 1       # nobody reads the port: the bytes are lost, as on a UART
        except OSError:
            self.tx_overflow += 1

    def open_endpoint(self, clock_note: str = ""):
        self.endpoint.open()
        self.connected = True
        self.say(f"serial device {self.endpoint.path}" + (
            f" ({self.endpoint.describe()})" if self.endpoint.describe() != self.endpoint.path else "")
            + clock_note)
        if self.wiring.reverse_motor:
            self.wiring_fault(self.t0, "reverse-motor", "the motor's leads are swapped: its torque is reversed")

    def read_host(self, wait: float) -> bytes:
        """Whatever the host wrote, waiting up to `wait` s for it."""
        return self.endpoint.read(wait)

    def disconnect(self, t: float):
        self.endpoint.close()
        self.connected = False
        self.line.clear_to_board()
        self.trace.write(f"D,{t:.6f}")
        self.say(f"disconnected at t={t - self.t0:.3f} s (the board keeps running)")

    def reconnect(self, t: float):
        self.endpoint.open()
        self.connected = True
        self.trace.write(f"R,{t:.6f}")
        self.say(f"reconnected at t={t - self.t0:.3f} s: serial device {self.endpoint.describe()}")

    def summary(self, tail: str) -> str:
        fw = self.firmware
        return (f"stopped: bridge {'enabled' if fw.bridge_enabled else 'disabled'}, duty {fw.applied_duties()[0]}, "
                f"{self.frames_sent} frames sent, {fw.frames_accepted} host frames accepted, "
                f"{fw.parser.crc_errors} with a bad CRC, {fw.frames_rejected} rejected, "
                f"{fw.watchdog_trips} watchdog trips, {tail}")

    # ---------------------------------------------------------------- real time
    def real_time_events(self, t0: float) -> EventQueue:
        line = self.line
        queue = EventQueue()
        queue.watch(Event.SAMPLE, self.next_sample_time)
        queue.watch(Event.WATCHDOG, self.firmware.watchdog_deadline)
        queue.watch(Event.HOST_FRAME, lambda: line.rx[0][0] if line.rx else None)
        queue.watch(Event.BOARD_FRAME, lambda: line.tx[0][0] if line.tx else None)
        queue.at(Event.DISCONNECT, t0 + self.disconnect_after if self.disconnect_after is not None else None)
        queue.at(Event.FAULT, t0 + self.fault_after if self.fault_after is not None else None)
        return queue

    def handle(self, t: float, kind: Event, queue: EventQueue):
        if kind is Event.SAMPLE:
            self.sample(t)
        elif kind is Event.WATCHDOG:
            self.watchdog(t)
        elif kind is Event.HOST_FRAME:
            _, frame = self.line.rx.popleft()
            self.deliver(t, frame)
        elif kind is Event.BOARD_FRAME:
            _, data = self.line.tx.popleft()
            self.write_out(data)
        elif kind is Event.DISCONNECT:
            self.disconnect(t)
            if self.reconnect_after is not None:
                queue.at(Event.RECONNECT, t + self.reconnect_after)
        elif kind is Event.RECONNECT:
            self.reconnect(t)
        elif kind is Event.FAULT:
            self.inject_fault(t)

    def run(self, duration: float | None = None):
        """The board on the wall clock: every event when it is due."""
        t0 = self.t0 = self.clock()
        self.plant.t = t0
        self.line.start(t0)
        self.open_endpoint()
        queue = self.real_time_events(t0)
        end_at = t0 + duration if duration is not None else None
        last_look = t0
        try:
            while not self.stop_requested:
                now = self.clock()
                if end_at is not None and now >= end_at:
                    break
                due = [t for t in ((queue.next() or (None,))[0], end_at) if t is not None]
                wait = min(0.05, max(0.0, min(due) - now)) if due else 0.05
                if self.connected:
                    look_start = self.clock()
                    data = self.read_host(wait)
                    now = self.clock()
                    if data:
                        # A UART takes bytes as they come.  Bytes found at once when this
                        # process came back to the port after more than STALL away from it
                        # (it was starved of CPU) may have waited there: date them STALL / 2
                        # after it stopped looking, not now.
                        arrival = now
                        if now - look_start < 1e-4 and look_start - last_look > STALL:
                            arrival = last_look + STALL / 2
                            self.stalls += 1
                        self.line.host_bytes(data, arrival, self.firmware.parser)
                    last_look = self.clock()
                elif wait > 0:
                    time.sleep(wait)
                now = self.clock()
                while (event := queue.pop_due(now)) is not None:
                    self.handle(*event, queue)
                self.trace.maybe_flush(now)
            if self.stop_requested:
                self._drain_real_time(queue)
        finally:
            self.plant.advance(self.clock())
            self.endpoint.close()
            self.trace.close()
            self.say(self.summary(f"{self.stalls} stalls"))

    def _drain_real_time(self, queue: EventQueue):
        """After a stop request: what the host has already written (its last DRIVE, the
        duty-0 shutdown of a driver that just exited) still reaches the board, on the line's
        timing, as it would on a wire.  Without this a driver that wrote its shutdown and
        exited a moment before the emulator was told to stop could leave the emulated bridge
        enabled: the bytes sat unread in the endpoint.  At most DRAIN_LIMIT s."""
        end = self.clock() + DRAIN_LIMIT
        while self.connected:
            data = self.read_host(0.0)
            now = self.clock()
            if data:
                self.line.host_bytes(data, now, self.firmware.parser)
            while (event := queue.pop_due(now)) is not None:
                self.handle(*event, queue)
            if (not data and not self.line.rx) or now >= end:
                return
            if self.line.rx and not data:
                time.sleep(min(max(self.line.rx[0][0] - now, 0.0), 0.001))

    # ---------------------------------------------------------------- lockstep (virtual time)
    def run_lockstep(self, duration: float | None = None, wall_timeout: float = 30.0, wall=time.monotonic):
        """The board on a virtual clock: one stream period per answer from the host.

        Once streaming, every host frame the board accepts answers the sample it last sent:
        the board applies it `latency` (at most one period) after that sample, advances the
        arm to the end of the period, latches the next sample and sends it at once.  The
        CONFIGURE that starts streaming sends sample 0 at t = 0.  Nothing here depends on
        how fast the host or this process runs, so a closed loop through the board gives the
        same result on a quiet and on a loaded machine.

        A frame this emulator's own fault injection damaged is lost, as on the wire: when the
        board's frame was damaged on its way to the host, or the host's answer on its way to
        the board, the board does not wait, it holds the duty for the period and goes on.
        On compact frames a damaged DRIVE leaves the compact receiver hunting for a pair, and
        the host sends the pair's second DRIVE only for the next sample: so a whole DRIVE's
        bytes taken by a hunting receiver, with no frame out, also let the period pass; when
        the pair comes, its first DRIVE (whose period is gone) is applied at once and its
        second answers the sample, as a streaming board would have it.
        As a safety net, `wall_timeout` seconds of wall time without an answer also advance
        the board one period (counted as lockstep_timeouts; a healthy run has none).
        Times in the trace and `duration` are virtual seconds from power-up.
        """
        self.t0 = 0.0
        self.plant.t = 0.0
        self.lockstep_timeouts = 0
        self.open_endpoint("; lockstep clock")
        stepper = _LockstepClock(self)
        to_board = self.line.to_board
        parser = self.firmware.parser
        waiting_since = None        # wall time the last sample was sent, while its answer is due
        unanswered_bytes = 0        # bytes taken since the last frame or damage, while no frame came
        owed = 0                    # periods passed for answers a hunting compact receiver still holds
        try:
            while not self.stop_requested:
                if duration is not None and stepper.now >= duration:
                    break
                data = self.read_host(0.05)
                if data:
                    before = to_board.damage_count
                    data = to_board.apply(data)
                    damaged = before != to_board.damage_count
                    frames = [f for f, _ in parser.feed_with_ends(data)]
                    unanswered_bytes = 0 if frames or damaged else unanswered_bytes + len(data)
                    if frames:
                        # a pair after periods that passed unanswered: all but the last frame
                        # answer periods already gone, and are applied now without advancing
                        late = min(owed, len(frames) - 1)
                        owed = 0
                        for frame in frames[:late]:
                            self.deliver_at(stepper.now, frame)
                        if stepper.answer_frames(frames[late:]):
                            waiting_since = wall()
                        elif self.stream_rate <= 0.0:
                            waiting_since = None
                    elif damaged and waiting_since is not None:
                        stepper.period_without_answer()
                        waiting_since = wall()
                    elif waiting_since is not None and unanswered_bytes >= COMPACT_FRAME_BYTES \
                            and parser.compact_hunting:
                        # after damage the compact receiver takes DRIVEs in pairs, and the host
                        # sends the second only for the next sample: this one's period passes
                        unanswered_bytes = 0
                        owed += 1
                        stepper.period_without_answer()
                        waiting_since = wall()
                elif waiting_since is not None and wall() - waiting_since > wall_timeout:
                    self.lockstep_timeouts += 1
                    stepper.period_without_answer()
                    waiting_since = wall()
                self.trace.maybe_flush(wall())
            if self.stop_requested:
                # what the host wrote before the stop (the shutdown of a driver that just
                # exited) is applied at the board's present time, as _drain_real_time does
                drain_end = wall() + DRAIN_LIMIT
                while self.connected and wall() < drain_end and (data := self.read_host(0.0)):
                    for frame, _ in parser.feed_with_ends(to_board.apply(data)):
                        self.deliver_at(stepper.now, frame)
        finally:
            self.endpoint.close()
            self.trace.close()
            self.say(self.summary(f"{self.lockstep_timeouts} lockstep timeouts, board time {stepper.now:.3f} s"))


class _LockstepClock:
    """Virtual time of a lockstep board: `now` is the time of the latest sample (or of power-up);
    the arm, the watchdog and an injected fault advance with it, in time order."""

    def __init__(self, board: BoardEmulator):
        self.board = board
        self.now = 0.0
        self.events = EventQueue()
        self.events.watch(Event.WATCHDOG, board.firmware.watchdog_deadline)
        self.events.at(Event.FAULT, board.fault_after)

    def advance_to(self, t_end: float):
        board = self.board
        while (event := self.events.pop_due(t_end)) is not None:
            t, kind = event
            if kind is Event.WATCHDOG:
                board.watchdog(t)
            else:
                board.inject_fault(t)
            board.apply_outputs()
        board.plant.advance(t_end)

    def next_sample(self, answer=None) -> bool:
        """Answer (or None: the period passes without one), then the next sample out.
        Returns whether that sample reached the wire intact (the host will answer it)."""
        board = self.board
        period = 1.0 / board.stream_rate
        if answer is not None:
            applied_at = self.now + min(board.latency, period)
            self.advance_to(applied_at)
            board.deliver_at(applied_at, answer)
            if board.stream_rate <= 0.0:        # streaming stopped: nothing to send or wait for
                self.now = applied_at
                return True
        t_next = board.next_sample_time()
        self.advance_to(t_next)
        self.now = t_next
        return board.send_sample(self.now)

    def period_without_answer(self):
        """The host's answer was lost: hold the duty, and go on until a sample reaches it."""
        while not self.next_sample(None):
            pass

    def answer_frames(self, frames) -> bool:
        """Apply host frames; returns True when a sample is out that the host will answer."""
        board = self.board
        out = False
        for frame in frames:
            if board.stream_rate > 0.0:
                intact = self.next_sample(frame)
            else:
                board.deliver_at(self.now, frame)
                if board.stream_rate <= 0.0:
                    continue
                intact = board.send_sample(self.now)     # streaming starts: sample 0, now
            while not intact and board.stream_rate > 0.0:
                intact = self.next_sample(None)         # damaged on the way: the host never saw it
            out = intact
        return out and board.stream_rate > 0.0
