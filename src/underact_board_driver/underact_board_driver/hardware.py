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
"""
from __future__ import annotations

import time

from underact_core.hardware import Hardware, HardwareError, Sample
from underact_core.interfaces import sample_time_ns

from .drive import CommandError
from .port import PortLost, SerialPort
from .protocol import sequence_gap
from .session import RUN, BoardSession, SessionConfig


class BoardHardware(Hardware):
    name = "board_driver"

    def __init__(self, config: SessionConfig, port: str, write_timeout: float = 0.05,
                 reconnect_interval: float = 0.5, handshake_limit: float = 10.0, trace_file: str = "",
                 log=print, stop=None, clock=time.monotonic, wall_ns=time.time_ns):
        self.config = config
        self.rate = float(config.stream_rate)
        self.port = SerialPort(port, config.baud, write_timeout)
        self.session = BoardSession(config)
        self.reconnect_interval = reconnect_interval
        self.handshake_limit = handshake_limit
        self.log = log
        self.stop = stop
        self.clock = clock
        self.wall_ns = wall_ns
        self.offset_ns = int(config.board_frame_time * 1e9)
        self.last_stamp = -1
        self.board_index = None          # lockstep: board samples since the first
        self.board_seq = None
        self.skipped = 0                 # samples that came together with a newer one
        self.pending = []                # samples that arrived during activate(): read() returns them
        self.commands_rejected = 0
        self.trace = open(trace_file, "w", buffering=1 << 16) if trace_file else None
        if self.trace:
            self.session.on_drive_sent = self._trace_drive
        self.closed = False

    def _trace_drive(self, seq, command_time, sent_time, board_seq):
        # the board driver's trace_file format: host seq, command time, send time, board seq
        self.trace.write(f"{seq},{'' if command_time is None else f'{command_time:.6f}'},{sent_time:.6f},"
                         f"{'' if board_seq is None else board_seq}\n")

    def _events(self):
        for e in self.session.drain_events():
            self.log(e.level, e.text)

    def _stopping(self) -> bool:
        return self.stop is not None and self.stop.is_set()

    # ------------------------------------------------------------ life cycle
    def configure(self):
        try:
            self.port.open()
        except PortLost as exc:
            raise HardwareError(str(exc)) from None
        self.port.write(self.session.connect(self.clock()))

    def activate(self):
        end = self.clock() + self.handshake_limit
        while self.session.state != RUN:
            if self._stopping():
                return
            if self.clock() > end:
                raise HardwareError(f"no handshake with the board on {self.port.path} within "
                                    f"{self.handshake_limit:g} s: is it powered, and set to {self.config.baud} baud?")
            self.pending = self._service(0.01)   # the frame that ends the handshake is sample 0
        self._events()

    def deactivate(self):
        if self.closed:
            return
        self.closed = True
        if self.port.is_open:
            self.port.send_and_close(self.session.shutdown_bytes())
        if self.trace:
            self.trace.close()

    # ------------------------------------------------------------ samples and commands
    def _service(self, limit: float) -> list:
        """One wait on the port (at most `limit` s, less if the session has a duty due):
        feed what came, do what is due; returns the JointSamples that arrived."""
        s = self.session
        if not self.port.is_open:
            self._reopen()
            return []
        now = self.clock()
        wait = min(max(s.next_deadline(now) - now, 0.0), limit)
        try:
            data = self.port.read(wait)
            now = self.clock()
            samples = s.receive(data, now) if data else []
            out = s.poll(now)
            if out:
                self.port.write(out)
        except PortLost as exc:
            s.disconnect(self.clock())
            self.port.close()
            self.log("error", f"serial port lost ({exc}); motor off, reconnecting every {self.reconnect_interval:g} s")
            return []
        if s.events:
            self._events()
        return samples if s.state == RUN else []

    def _reopen(self):
        try:
            self.port.open()
        except PortLost:
            time.sleep(self.reconnect_interval)
            return
        self.port.write(self.session.connect(self.clock()))
        self.log("info", f"reopened {self.port.path}; configuring the board")

    def read(self) -> Sample:
        samples, self.pending = self.pending, []
        while not samples:
            if self._stopping():
                raise HardwareError("stopped while waiting for a board frame")
            samples = self._service(0.01)
        self.skipped += len(samples) - 1
        s = samples[-1]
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
        return Sample(stamp, s.x, s.effort)

    def write(self, torque: float):
        try:
            out = self.session.command(torque, self.clock())
        except CommandError as exc:
            self.commands_rejected += 1
            self.log("error", str(exc))
            return
        if out and self.port.is_open:
            try:
                self.port.write(out)
            except PortLost:
                pass          # the next read sees the same failure

    @property
    def stats(self) -> dict:
        st = self.session.stats.as_dict()
        st["skipped_samples"] = self.skipped
        st["write_timeouts"] = self.port.write_timeouts
        return st
