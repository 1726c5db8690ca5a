"""A scripted, adversarial board on a pty, for the driver's safety tests (issue 8).

ScriptedBoard opens a pseudo-terminal behind a symlink, answers the host like the real
board (it runs firmware.BoardFirmware: watchdog, ENABLE refused until ZERO, ZEROED, the
counters' zero offsets, streaming at the configured rate), and builds each board frame
from the firmware's state and a scripted arm (`counts_at(k)`: true edge counts at frame k).
A test then plays scripts: `play(label, script)` makes every following frame pass through
script(j, fields) (j counts frames since play), which returns the bytes to send in its
place: the frame as it is, a changed but CRC-valid one (protocol.encode_board), several,
garbage, or nothing.

Every host frame the driver writes is recorded, intact or not, with the label of the
script playing when it arrived and the time the board last sent an intact frame, so the
tests assert on DRIVE frames (ENABLE bit, duty), not on timing.  No physics: the counts
are the script's, and the duty the firmware applies changes nothing.
"""
from __future__ import annotations

import os
import select
import threading
import time
import tty
from dataclasses import dataclass

from underact_board_driver import protocol as p
from underact_board_driver.firmware import BoardFirmware


@dataclass
class HostRecord:
    t: float                 # time.monotonic() the board read it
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
        self.lock = threading.Lock()
        self.host: list = []
        self.sent: list = []
        self.label = "start"
        self.script = normal
        self.j = 0
        self.k = 0                       # board frames produced
        self.rate_factor = 1.0           # stream this many times faster than configured
        self.t0 = None                   # when streaming started (for the frame schedule)
        self.k0 = 0
        self.last_intact = None
        self.intact_sent = 0
        self.pending_reset = None
        self.running = True
        self.thread = threading.Thread(target=self._loop, name="scripted-board", daemon=True)
        self.thread.start()

    # ------------------------------------------------------------------ the test's controls
    def play(self, label: str, script=normal, rate_factor: float | None = None):
        with self.lock:
            self.label = label
            self.script = script
            self.j = 0
            if rate_factor is not None and rate_factor != self.rate_factor:
                self.rate_factor = rate_factor
                self.t0, self.k0 = time.monotonic(), self.k      # restart the schedule at the new rate
        return self

    def counts(self, k=None) -> tuple:
        return self.counts_at(self.k if k is None else k)

    def reset_counters_and_set_zeroed(self):
        """The board zeroes its counters and sets ZEROED by itself (nobody sent ZERO), just
        before it latches its next frame."""
        with self.lock:
            self.pending_reset = self._zero_itself

    def restart_keep_streaming(self):
        """A board reset that keeps streaming, just before its next frame: bridge off, ENABLE
        refused until ZERO, counters 0."""
        with self.lock:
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
        with self.lock:
            out = list(self.host)
        return [r for r in out if (label is None or r.label == label) and (r.is_drive or not drives_only)]

    def frames_sent(self, label=None) -> list:
        with self.lock:
            return [s for s in self.sent if label is None or s.label == label]

    def close(self):
        self.running = False
        self.thread.join(timeout=2.0)
        for fd in (self.master, self.slave):
            try:
                os.close(fd)
            except OSError:
                pass
        try:
            os.unlink(self.link)
        except OSError:
            pass

    # ------------------------------------------------------------------ the board
    def _loop(self):
        while self.running:
            try:
                ready, _, _ = select.select([self.master], [], [], 0.0002)
            except (OSError, ValueError):
                return
            now = time.monotonic()
            if ready:
                try:
                    data = os.read(self.master, 4096)
                except OSError:
                    data = b""
                if data:
                    self._host_bytes(data, now)
            with self.lock:
                self.fw.check_watchdog(now)
                out = self._due_frames(now)
            if out:
                try:
                    os.write(self.master, out)
                except OSError:
                    pass

    def _host_bytes(self, data, now):
        with self.lock:
            since = now - self.last_intact if self.last_intact is not None else float("inf")
            for f in self.parser.feed(data):
                applied = self.fw.apply(f, now, self.counts())
                self.host.append(HostRecord(t=now, label=self.label, frame=f, applied=applied, since_intact=since,
                                            intact_before=self.intact_sent))

    def _due_frames(self, now) -> bytes:
        fw = self.fw
        if not fw.stream_rate:
            self.t0 = None
            return b""
        if self.t0 is None:
            self.t0, self.k0 = now, self.k
        rate = fw.stream_rate * self.rate_factor
        due = self.k0 + int((now - self.t0) * rate) + 1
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
