"""BoardHardware: the serial control board behind underact_core.hardware.Hardware.

Around `port.SerialPort` and `session.BoardSession`, through the session's public methods
only (connect, receive, command, poll, next_deadline, shutdown_bytes); all protocol and
safety rules stay in the session.  The board paces the loop: read() returns when the next
board frame has arrived (the newest one, if several came at once; the older ones are
counted as skipped), servicing the session's time-driven duties while it waits.

    configure()   open the port (PortLost becomes HardwareError), send the bridge-off
                  DRIVE and CONFIGURE
    activate()    wait for the handshake to end (encoders zeroed, streaming), or raise
    read()        the next sample: stamp = wall clock minus one board frame time (when the
                  board latched the counters), x from the encoders, effort of the duty
    write(u)      session.command(u): a DRIVE frame with the duty for u
    (lockstep, config.lockstep, for board_emulator --clock lockstep: the board advances one
    period per DRIVE, so the loop runs on board time; samples are stamped k / stream_rate,
    k counting board sequence numbers, gaps included, as the board driver does)
    deactivate()  shutdown_bytes(): duty 0 braking, bridge disabled, streaming off

A lost port is reopened every reconnect_interval while read() waits (no DRIVE frame goes
out meanwhile, so the board watchdog stops the motor); the session re-handshakes.

Both hosts of the board are thin around this class: the graph's `board_driver` node
(driver_node.py: an I/O thread calls wait_step(), the executor on_command -> command()) and
the realtime control process (control_loop.BoardNode: the loop calls read() / write()).
Every call into the session holds `lock`, so the executor's health() and reset() never
see the session half-way through a frame.  health() is the one status and diagnostics
function both hosts publish: board/status text, level, and the diagnostics values.
"""
from __future__ import annotations

import threading
import time
from dataclasses import dataclass

from underact_core.hardware import Hardware, HardwareError, Sample
from underact_core.interfaces import sample_time_ns

from .drive import CommandError
from .port import PortLost, SerialPort
from .protocol import sequence_gap
from .session import ERROR, OK, RUN, WARN, BoardSession, SessionConfig


@dataclass(frozen=True)
class Health:
    level: str           # session.OK, WARN or ERROR: the worst since the last health()
    status: str          # the board/status text: "running", "degraded: ...", "fault: ...", ...
    values: dict         # the diagnostics key-values (counters, rates)


class BoardHardware(Hardware):
    name = "board_driver"

    def __init__(self, config: SessionConfig, port: str, write_timeout: float = 0.05,
                 reconnect_interval: float = 0.5, handshake_limit: float = 10.0, trace_file: str = "",
                 log=print, stop=None, clock=time.monotonic, wall_ns=time.time_ns, on_events=None,
                 sleep=time.sleep):
        self.config = config
        self.rate = float(config.stream_rate)
        self.port = SerialPort(port, config.baud, write_timeout)
        self.session = BoardSession(config)
        self.lock = threading.Lock()
        self.reconnect_interval = reconnect_interval
        self.handshake_limit = handshake_limit
        self.log = log
        self.on_events = on_events       # callback(list of SessionEvent); default: log each
        self.stop = stop
        self.clock = clock
        self.sleep = sleep
        self.wall_ns = wall_ns
        self.offset_ns = int(config.board_frame_time * 1e9)
        self.last_stamp = -1
        self.board_index = None          # lockstep: board samples since the first
        self.board_seq = None
        self.skipped = 0                 # samples that came together with a newer one
        self.pending = []                # samples that arrived during activate(): read() returns them
        self.commands_rejected = 0
        self.last_open_error = None
        self.last_error_log = {}         # text -> time: refused commands logged once a second
        self.rate_mark = None            # (time, frames) at the last health()
        self.frame_rate = None
        self.trace_flushed = 0.0
        self.trace = open(trace_file, "w", buffering=1 << 16) if trace_file else None
        if self.trace:
            self.session.on_drive_sent = self._trace_drive
        self.closed = False

    def _trace_drive(self, seq, command_time, sent_time, board_seq):
        # the board driver's trace_file format: host seq, command time, send time, board seq
        self.trace.write(f"{seq},{'' if command_time is None else f'{command_time:.6f}'},{sent_time:.6f},"
                         f"{'' if board_seq is None else board_seq}\n")
        if sent_time - self.trace_flushed > 0.02:
            self.trace.flush()
            self.trace_flushed = sent_time

    def _events(self, events):
        if not events:
            return
        if self.on_events is not None:
            self.on_events(events)
            return
        for e in events:
            self.log(e.level, e.text)

    def _stopping(self) -> bool:
        return self.stop is not None and self.stop.is_set()

    # ------------------------------------------------------------ the port
    def open_port(self) -> bool:
        """Open the port and start the handshake; False (logged once per reason) if it cannot."""
        try:
            self.port.open()
        except PortLost as exc:
            if str(exc) != self.last_open_error:
                self.log("error", f"{exc}; retrying every {self.reconnect_interval:g} s (motor off)")
                self.last_open_error = str(exc)
            return False
        self.last_open_error = None
        with self.lock:
            out = self.session.connect(self.clock())
            self.port.write(out)
        self.log("info", f"opened {self.port.path}; configuring the board")
        return True

    def lost(self, exc):
        """The port failed: the session stops sending (the board's watchdog stops the motor)."""
        with self.lock:
            self.session.disconnect(self.clock())
            self.port.close()
        self.log("error", f"serial port lost ({exc}); motor off, reconnecting every {self.reconnect_interval:g} s")

    def handle_bytes(self, data: bytes, now: float) -> list:
        """What was read from the port at `now` (maybe nothing): into the session, the
        session's due frames out; returns the JointSamples to publish (in RUN)."""
        with self.lock:
            s = self.session
            samples = s.receive(data, now) if data else []
            out = s.poll(now)
            if out:
                self.port.write(out)
            events = s.drain_events() if s.events else ()
            running = s.state == RUN
        self._events(events)
        return samples if running else []

    def wait_step(self, limit: float = 0.01) -> list:
        """One wait on the port (at most `limit` s, less if the session has a duty due), then
        handle_bytes; reopens a lost port.  Returns the samples that arrived."""
        if not self.port.is_open:
            if not self.open_port():
                if self.stop is not None:
                    self.stop.wait(self.reconnect_interval)
                else:
                    self.sleep(self.reconnect_interval)
            return []
        now = self.clock()
        with self.lock:
            wait = self.session.next_deadline(now) - now
        try:
            data = self.port.read(min(max(wait, 0.0), limit))
            return self.handle_bytes(data, self.clock())
        except PortLost as exc:
            self.lost(exc)
            return []

    # ------------------------------------------------------------ commands
    def command(self, torque, now: float | None = None):
        """A torque command (N m): a DRIVE frame, or a one-line error (once a second) if refused."""
        now = self.clock() if now is None else now
        with self.lock:
            try:
                out = self.session.command(torque, now)
            except CommandError as exc:
                self.commands_rejected += 1
                text = str(exc)
                out = None
            if out and self.port.is_open:
                try:
                    self.port.write(out)
                except PortLost:
                    pass          # the next read sees the same failure
        if out is None:
            key = text.split(" is ")[-1][:20]
            if now - self.last_error_log.get(key, -1e9) >= 1.0:
                self.last_error_log[key] = now
                self.log("error", text)

    def reset(self, now: float | None = None):
        """The user's re-home (board/reset): session.reset, its frames out at once."""
        now = self.clock() if now is None else now
        with self.lock:
            self.session.reset(now)
            out = self.session.poll(now)
            if out and self.port.is_open:
                try:
                    self.port.write(out)
                except PortLost:
                    pass
            events = self.session.drain_events()
        self._events(events)

    # ------------------------------------------------------------ health
    def status(self) -> tuple:
        """(level, board/status text) now."""
        with self.lock:
            level, word, detail = self.session.status()
        if word == "disconnected" or (not self.port.is_open and word == "connecting"):
            word = "disconnected"
            detail = (f"no frames from the board on {self.port.path}; motor off, asking it to stream again"
                      if self.port.is_open else self.last_open_error if self.last_open_error
                      else f"{self.port.path} is not open; motor off, reopening it every {self.reconnect_interval:g} s")
        elif word == "connecting" and detail == "configuring the board":
            detail = f"configuring the board on {self.port.path}"
        return level, f"{word}: {detail}" if detail else word

    def health(self, now: float | None = None) -> Health:
        """Status, diagnostics level (the worst since the last call) and values: what both
        hosts publish on board/status and diagnostics."""
        now = self.clock() if now is None else now
        _, text = self.status()
        with self.lock:
            s = self.session
            values = s.stats.as_dict()
            level = s.report_level()
            state = s.state
            observed = s.observed_rate
        if self.rate_mark is not None and now > self.rate_mark[0]:
            self.frame_rate = (values["frames"] - self.rate_mark[1]) / (now - self.rate_mark[0])
        self.rate_mark = (now, values["frames"])
        rate = self.frame_rate
        values["frame_rate_hz"] = "" if rate is None else round(rate, 1)
        values["observed_stream_rate_hz"] = "" if observed is None else round(observed, 1)
        values["write_timeouts"] = self.port.write_timeouts
        values["skipped_samples"] = self.skipped
        if level == ERROR or not self.port.is_open:
            level = ERROR
        elif level == WARN or state != RUN or (not self.config.lockstep and rate is not None
                                               and rate < 0.9 * self.config.stream_rate):
            level = WARN
        else:
            level = OK
        return Health(level, text, values)

    # ------------------------------------------------------------ life cycle
    def configure(self):
        try:
            self.port.open()
        except PortLost as exc:
            raise HardwareError(str(exc)) from None
        with self.lock:
            self.port.write(self.session.connect(self.clock()))

    def activate(self):
        end = self.clock() + self.handshake_limit
        while True:
            with self.lock:
                running = self.session.state == RUN
            if running:
                return
            if self._stopping():
                return
            if self.clock() > end:
                raise HardwareError(f"no handshake with the board on {self.port.path} within "
                                    f"{self.handshake_limit:g} s: is it powered, and set to {self.config.baud} baud?")
            self.pending = self.wait_step(0.01)   # the frame that ends the handshake is sample 0

    def deactivate(self):
        if self.closed:
            return
        self.closed = True
        with self.lock:
            if self.port.is_open:
                self.port.send_and_close(self.session.shutdown_bytes())
        if self.trace:
            self.trace.close()

    # ------------------------------------------------------------ samples and commands
    def stamp(self, s) -> int:
        """The sample's stamp (ns): board time in lockstep, else the wall clock when the board
        latched the counts; strictly increasing."""
        if self.config.lockstep:
            seq = s.frame.seq
            self.board_index = 0 if self.board_index is None else \
                self.board_index + sequence_gap(self.board_seq, seq) + 1
            self.board_seq = seq
            stamp = sample_time_ns(self.board_index, self.rate)
        else:
            stamp = self.wall_ns() - self.offset_ns
        if stamp <= self.last_stamp:
            stamp = self.last_stamp + 1      # stamps are keys downstream: strictly increasing
        self.last_stamp = stamp
        return stamp

    def read(self) -> Sample:
        samples, self.pending = self.pending, []
        while not samples:
            if self._stopping():
                raise HardwareError("stopped while waiting for a board frame")
            samples = self.wait_step(0.01)
        self.skipped += len(samples) - 1
        s = samples[-1]
        return Sample(self.stamp(s), s.x, s.effort)

    def write(self, torque: float):
        self.command(torque)

    @property
    def stats(self) -> dict:
        with self.lock:
            st = self.session.stats.as_dict()
        st["skipped_samples"] = self.skipped
        st["write_timeouts"] = self.port.write_timeouts
        return st
