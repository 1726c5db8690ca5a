"""A scripted, adversarial board on a pty, and the board_driver node stepped against it in
virtual time, for the driver's safety tests (its safety rules: src/underact_board_driver/README.md).

ScriptedBoard opens a pseudo-terminal behind a symlink, answers the host like the real
board (it runs firmware.BoardFirmware: watchdog, ENABLE refused until ZERO, ZEROED, the
counters' zero offsets, streaming at the configured rate), and builds each board frame
from the firmware's state and a scripted arm (`counts_at(k)`: true edge counts at frame k).
A test then plays scripts: `play(label, script)` makes every following frame pass through
script(j, fields) (j counts frames since play), which returns the bytes to send in its
place: the frame as it is, a changed but CRC-valid one (protocol.encode_board), several,
garbage, or nothing.  No physics: the counts are the script's, and the duty the firmware
applies changes nothing.

SteppedDriver runs the real BoardDriverNode in this process with its I/O thread off and
its clock a virtual one, and steps the driver, the board and a commanding probe from one
event to the next (a board frame due, a driver deadline, the board's watchdog, a torque
command, a diagnostics message).  Every byte written to the pty is read on the other side
before time moves on, so what the driver decides, and when in virtual time, does not depend
on how fast this machine runs or how busy it is: the tests assert exact timing (a duty 0 at
the command timeout plus at most one frame) with no margin for scheduling delays.  What it
publishes and logs is captured as it is published, with the virtual time.
"""
from __future__ import annotations

import os
import select
import time
import tty
from dataclasses import dataclass

from underact_board_driver import protocol as p
from underact_board_driver.firmware import BoardFirmware
from underact_ros.cdr import float64 as float64_bytes, joint_state, read_float64, read_joint_state

FORMS = ("graph", "realtime")     # the board_driver node of the graph; the realtime process's BoardNode

PTY_DELIVERY_TIMEOUT = 30.0      # wall seconds for bytes written to a pty to reach the other side


@dataclass
class HostRecord:
    t: float                 # virtual time the board read it
    label: str               # the script playing then
    frame: p.HostFrame
    applied: bool            # the firmware accepted it
    since_intact: float      # seconds since the board last sent an intact frame (inf: never)
    intact_before: int       # intact frames the board had sent when it read this one

    @property
    def is_drive(self) -> bool:
        return self.frame.command == p.CMD_DRIVE

    @property
    def duty(self) -> int:
        return self.frame.signed_args()[0]

    @property
    def drives_motor(self) -> bool:
        """ENABLE with a duty other than 0."""
        return self.is_drive and self.frame.enable and self.duty != 0


@dataclass
class SentRecord:
    t: float
    label: str
    k: int                   # frame index (the board's own, before the script)
    j: int                   # frame index since the script began
    intact_before: int       # intact frames sent before this one
    fields: dict             # what the firmware would have sent
    data: bytes              # what the script sent instead


def normal(j, fields):
    return [p.encode_board(**fields)]


class ScriptedBoard:
    def __init__(self, link: str, counts_at=lambda k: (0, 0)):
        self.link = link
        self.counts_at = counts_at
        self.fw = BoardFirmware()
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        if os.path.lexists(link):
            os.unlink(link)
        os.symlink(os.ttyname(self.slave), link)
        self.parser = p.host_parser()
        self.host: list = []
        self.sent: list = []
        self.label = "start"
        self.script = normal
        self.j = 0
        self.k = 0                       # board frames produced
        self.rate_factor = 1.0           # stream this many times faster than configured
        self.t0 = None                   # when streaming started (for the frame schedule)
        self.k0 = 0
        self.now = 0.0                   # the latest time the board was stepped to
        self.last_intact = None
        self.intact_sent = 0
        self.pending_reset = None

    # ------------------------------------------------------------------ the test's controls
    def play(self, label: str, script=normal, rate_factor: float | None = None):
        self.label = label
        self.script = script
        self.j = 0
        if rate_factor is not None and rate_factor != self.rate_factor:
            self.rate_factor = rate_factor
            if self.t0 is not None:
                self.t0, self.k0 = self.now, self.k      # restart the schedule at the new rate
        return self

    def counts(self, k=None) -> tuple:
        return self.counts_at(self.k if k is None else k)

    def reset_counters_and_set_zeroed(self):
        """The board zeroes its counters and sets ZEROED by itself (nobody sent ZERO), just
        before it latches its next frame."""
        self.pending_reset = self._zero_itself

    def restart_keep_streaming(self):
        """A board reset that keeps streaming, just before its next frame: bridge off, ENABLE
        refused until ZERO, counters 0."""
        self.pending_reset = self._restart

    def _zero_itself(self):
        self.fw.offsets = self.counts()
        self.fw.zeroed = True

    def _restart(self):
        fw = self.fw
        fw.offsets = self.counts()
        fw.referenced = False
        fw.enable_request = False
        fw.zeroed = False
        fw.watchdog_tripped = True
        fw.last_drive = None
        fw.duty_request = (0, 0)

    def records(self, label=None, drives_only=True) -> list:
        return [r for r in self.host if (label is None or r.label == label) and (r.is_drive or not drives_only)]

    def frames_sent(self, label=None) -> list:
        return [s for s in self.sent if label is None or s.label == label]

    def close(self):
        for fd in (self.master, self.slave):
            try:
                os.close(fd)
            except OSError:
                pass
        try:
            os.unlink(self.link)
        except OSError:
            pass

    # ------------------------------------------------------------------ the board, stepped
    def _rate(self) -> float:
        return self.fw.stream_rate * self.rate_factor

    def next_event(self) -> float:
        """When the board next does something by itself: a frame due, or its watchdog."""
        t = float("inf")
        if self.fw.stream_rate and self.t0 is not None:
            t = self.t0 + (self.k - self.k0) / self._rate()
        d = self.fw.watchdog_deadline()
        return t if d is None else min(t, float(d))

    def host_bytes(self, data: bytes, now: float):
        self.now = now
        since = now - self.last_intact if self.last_intact is not None else float("inf")
        for f in self.parser.feed(data):
            applied = self.fw.apply(f, now, self.counts())
            self.host.append(HostRecord(t=now, label=self.label, frame=f, applied=applied, since_intact=since,
                                        intact_before=self.intact_sent))
        if not self.fw.stream_rate:
            self.t0 = None
        elif self.t0 is None:
            self.t0, self.k0 = now, self.k       # the first frame goes out at once

    def step(self, now: float) -> bytes:
        """Advance to `now`: the watchdog, then the frames due by then (bytes to write)."""
        self.now = now
        fw = self.fw
        fw.check_watchdog(now)
        if not fw.stream_rate or self.t0 is None:
            return b""
        due = self.k0 + int((now - self.t0) * self._rate() + 1e-6) + 1
        out = b""
        while self.k < due:
            if self.pending_reset is not None:
                self.pending_reset()
                self.pending_reset = None
            r1, r2 = fw.registers(self.counts())
            fields = dict(seq=fw.seq, count1=r1, count2=r2, duty=fw.applied_duties()[0], flags=fw.flags())
            fw.seq = (fw.seq + 1) & 0xFF
            chunks = self.script(self.j, dict(fields))
            data = b"".join(chunks)
            self.sent.append(SentRecord(t=now, label=self.label, k=self.k, j=self.j, fields=fields, data=data,
                                        intact_before=self.intact_sent))
            self.j += 1
            intact = sum(1 for c in chunks if len(c) == p.BOARD_FRAME_BYTES and p.frame_is_intact(c))
            if intact:
                self.last_intact = now
                self.intact_sent += intact
            self.k += 1
            out += data
        return out


def _read_exactly(read, n: int, what: str) -> bytes:
    data = b""
    deadline = time.monotonic() + PTY_DELIVERY_TIMEOUT
    while len(data) < n:
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            raise AssertionError(f"{what}: {len(data)} of {n} bytes arrived in {PTY_DELIVERY_TIMEOUT:g} s")
        data += read(remaining)
    return data


class _Sink:
    def publish(self, data):
        pass


class RealtimeHost:
    """The realtime control process's board side (control_loop.BoardNode and its
    BoardHardware) with the calls the graph's BoardDriverNode offers the stepper: the bytes
    read go through BoardHardware.handle_bytes as in the loop's read(), a torque command
    through BoardHardware.command as in its write(), status and diagnostics through the
    node's own publish_status / publish_health (BoardHardware.health)."""

    def __init__(self, clock, cli_args):
        import threading
        from underact_realtime.control_loop import BoardNode
        self.clock = clock
        self.node = BoardNode(threading.Event(), clock=clock, cli_args=cli_args)
        hw = self.hardware = self.node.hardware
        self.port, self.session, self.lock, self.config = hw.port, hw.session, hw.lock, hw.config
        self.status_pub, self.diag_pub = self.node.status_pub, self.node.diag_pub
        self.state_out = _Sink()          # the loop's side publisher, for the test to capture
        log = self.node.get_logger()
        hw.on_events = lambda events: self.log_events(events)
        self._log = log

    def log_events(self, events):
        for e in events:     # one call site per severity: rclpy refuses mixing them on one line
            if e.level == "error":
                self._log.error(e.text)
            elif e.level == "warn":
                self._log.warning(e.text)
            else:
                self._log.info(e.text)

    def try_open(self):
        self.hardware.open_port()
        self.node.publish_status()

    def handle_bytes(self, data, now):
        for s in self.hardware.handle_bytes(data, now):
            self.state_out.publish(joint_state(self.hardware.stamp(s), s.x, s.effort))
        self.node.publish_status()

    def on_command(self, data):
        self.hardware.command(read_float64(data), self.clock())

    def on_reset(self):
        self.node.on_reset()

    def publish_diagnostics(self):
        self.node.publish_health()

    def close(self):
        self.hardware.deactivate()

    def destroy_node(self):
        self.node.destroy_node()


class SteppedDriver:
    """BoardDriverNode (form "graph") or the realtime process's BoardNode (form "realtime")
    and a ScriptedBoard on one virtual clock (see the module's text).

    `torque` (None: silent) is published to the driver every `command_period` virtual
    seconds, as the probe node of a real graph would; `states`, `status`, `diagnostics` and
    `events` are what the driver published and logged, each with its virtual time."""

    START = 1000.0        # virtual time starts here (any value; not 0, so no time is falsy)

    def __init__(self, link: str, driver_config: str, counts_at=lambda k: (0, 0), params=None,
                 command_period: float = 0.005, diagnostics_period: float = 0.25, form: str = "graph"):
        from underact_board_driver.driver_node import BoardDriverNode

        self.now = self.START
        self.form = form
        self.board = ScriptedBoard(link, counts_at)
        args = ["--ros-args", "--params-file", str(driver_config), "-p", f"port:={link}"]
        for key, value in (params or {}).items():
            args += ["-p", f"{key}:={value}"]
        if form == "graph":
            self.node = BoardDriverNode(clock=lambda: self.now, io_thread=False, cli_args=args)
        else:
            self.node = RealtimeHost(lambda: self.now, args)
        self.torque = None
        self.command_period = command_period
        self.next_command = self.now
        self.diagnostics_period = diagnostics_period
        self.next_diagnostics = self.now + diagnostics_period
        self.states, self.status, self.diagnostics, self.events = [], [], [], []
        self.commands = []                        # (virtual time, torque) handed to the driver
        self._to_board = 0                        # bytes the driver wrote that the board has not read
        node = self.node
        self._capture(node.state_out, lambda data: self.states.append(       # the driver publishes bytes
            (self.now, *read_joint_state(data)[2:])))
        self._capture(node.status_pub, lambda m: self.status.append(m.data))
        self._capture(node.diag_pub, lambda m: self.diagnostics.append(
            (m.status[0].level, {kv.key: kv.value for kv in m.status[0].values})))
        log_events = node.log_events

        def logged(events):
            self.events.extend((self.now, e.level, e.text) for e in events)
            log_events(events)
        node.log_events = logged
        write = node.port.write

        def counted(data):
            write(data)
            self._to_board += len(data)
        node.port.write = counted
        node.try_open()
        self._deliver_to_board()

    @staticmethod
    def _capture(publisher, keep):
        publish = publisher.publish

        def captured(msg):
            keep(msg)
            publish(msg)
        publisher.publish = captured

    # ------------------------------------------------------------------ moving time
    def _deliver_to_board(self):
        if self._to_board:
            n, self._to_board = self._to_board, 0
            data = _read_exactly(lambda timeout: _read_fd(self.board.master, timeout), n, "driver -> board")
            self.board.host_bytes(data, self.now)

    def _step(self):
        out = self.board.step(self.now)
        if out:
            os.write(self.board.master, out)
        data = _read_exactly(self.node.port.read, len(out), "board -> driver") if out else b""
        self.node.handle_bytes(data, self.now)
        self._deliver_to_board()
        if self.now >= self.next_command:
            if self.torque is not None:
                self.commands.append((self.now, float(self.torque)))
                self.node.on_command(float64_bytes(float(self.torque)))
                self._deliver_to_board()
            self.next_command += self.command_period * (int((self.now - self.next_command) / self.command_period) + 1)
        if self.now >= self.next_diagnostics:
            self.node.publish_diagnostics()
            self.next_diagnostics += self.diagnostics_period
        with self.node.lock:
            driver = self.node.session.next_deadline(self.now)
        t = min(self.board.next_event(), driver, self.next_command, self.next_diagnostics)
        self.now = max(t, self.now + 1e-7)

    def run_for(self, seconds: float):
        end = self.now + seconds
        while self.now < end:
            self._step()

    def run_until(self, done, within: float) -> bool:
        """Step until done() or `within` virtual seconds have passed; returns done()."""
        end = self.now + within
        while not done():
            if self.now >= end:
                return False
            self._step()
        return True

    # ------------------------------------------------------------------ what it published
    def last_diag(self) -> dict:
        return self.diagnostics[-1][1] if self.diagnostics else {}

    def levels_since(self, n) -> list:
        return [level for level, _ in self.diagnostics[n:]]

    def states_since(self, t) -> list:
        return [s for s in self.states if s[0] >= t]

    def log_lines(self) -> list:
        return [text for _, _, text in self.events]

    def log(self) -> str:
        return "\n".join(f"{t - self.START:9.4f} {level}: {text}" for t, level, text in self.events)

    def close(self):
        try:
            self.node.close()
        finally:
            self.node.destroy_node()
            self.board.close()


def _read_fd(fd: int, timeout: float) -> bytes:
    ready, _, _ = select.select([fd], [], [], max(0.0, timeout))
    return os.read(fd, 65536) if ready else b""
