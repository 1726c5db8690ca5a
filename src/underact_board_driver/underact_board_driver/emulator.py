"""board_emulator: the dsPIC board and the prototype arm behind a serial port.

It plays the board's side of the protocol (firmware.BoardFirmware, or with --firmware c the C core of firmware/core) on a pseudo-terminal
it creates (it prints the device path to give the driver) or on a given serial port, and
runs the prototype arm (PROTOTYPE_ARM driven by PROTOTYPE_MOTOR: motor voltage -> link
torque by DCMotor.link_torque, integrated with underact_core.model.integrate) in real
time at its own physics rate.

What it models
  - the wire: a pty carries bytes instantly, a UART does not.  Bytes from the host are
    delivered one byte time (10 bits / baud) apart, and a board frame leaves the port
    when its last byte would have: the latencies match the real link at --baud;
  - the board: duty -> armature voltage (duty / 2047 x 12 V) on H-bridge 1 while it is
    enabled (duty 0 brakes: the armature is shorted), coasting (no torque) while disabled;
    16-bit counters that wrap, counting encoder edges (floor of angle / count size), with
    ZERO as an offset; the watchdog of the CONFIGURE frame; streaming at its rate;
  - faults (--drop-rate, --flip-rate, --latency-ms, --disconnect-after/--reconnect-after,
    --fault-after).

Clock: by default the arm runs in real time.  --clock lockstep runs it on a virtual clock
instead: one stream period per frame the host answers with (run_lockstep), so a closed
loop through the emulator gives the same result however loaded the machine is.

Disconnect on a pty: the emulator closes the pty (the driver's reads fail as on an
unplugged USB adapter) and removes the --link symlink; after --reconnect-after seconds it
opens a new pty and points the symlink at it.  The board itself stays powered: the arm
keeps moving, the counters keep counting and its watchdog trips because no DRIVE frame
arrives.  Give the driver the symlink path.
"""
from __future__ import annotations

import argparse
import math
import os
import random
import select
import signal
import sys
import time
import tty
from collections import deque

from underact_core.model import PROTOTYPE_ARM, PROTOTYPE_MOTOR, integrate

from .encoders import EncoderGeometry
from .firmware_c import FirmwareLibraryError, firmware_factory
from .protocol import (BOARD_FRAME_BYTES, BITS_PER_BYTE_8N1, CMD_CONFIGURE, DUTY_FULL_SCALE, frame_time,
                       max_frame_rate)


class UsageError(ValueError):
    pass


STALL = 0.002     # s between two looks at the port beyond which this process was starved


# ----------------------------------------------------------------------------- the arm

class ArmPlant:
    """The prototype arm and its motor, integrated in real time."""

    def __init__(self, physics_rate: float, x0=(0.0, 0.0, 0.0, 0.0), t0: float = 0.0,
                 arm=PROTOTYPE_ARM, motor=PROTOTYPE_MOTOR):
        self.arm = arm
        self.motor = motor
        self.max_step = 1.0 / physics_rate
        self.x = tuple(float(v) for v in x0)
        self.t = t0
        self.voltage = 0.0
        self.driven = False        # bridge enabled: voltage applied; else the motor coasts

    def torque(self, x) -> float:
        return self.motor.link_torque(self.voltage, x[1]) if self.driven else 0.0

    def advance(self, t: float):
        """Integrate from self.t to t with the present voltage (back-EMF updated per step)."""
        span = t - self.t
        if span <= 0.0:
            return
        n = max(1, math.ceil(span / self.max_step - 1e-9))
        h = span / n
        x = self.x
        for _ in range(n):
            x = integrate(self.arm, x, self.torque(x), h, 1)
        self.x = x
        self.t = t

    def set_drive(self, duty: int, driven: bool):
        self.voltage = duty * self.motor.supply_voltage / DUTY_FULL_SCALE
        self.driven = driven


# ----------------------------------------------------------------------------- faults

class LinkFaults:
    """Byte-level damage, applied to each direction independently."""

    def __init__(self, drop_rate: float = 0.0, flip_rate: float = 0.0, seed: int | None = None):
        self.drop_rate = drop_rate
        self.flip_rate = flip_rate
        self.rng = random.Random(seed)
        self.dropped = 0
        self.flipped = 0

    @property
    def active(self) -> bool:
        return self.drop_rate > 0.0 or self.flip_rate > 0.0

    def apply(self, data: bytes) -> bytes:
        if not self.active:
            return data
        out = bytearray()
        rnd = self.rng.random
        for b in data:
            if self.drop_rate and rnd() < self.drop_rate:
                self.dropped += 1
                continue
            if self.flip_rate and rnd() < self.flip_rate:
                b ^= 1 << self.rng.randrange(8)
                self.flipped += 1
            out.append(b)
        return bytes(out)


# ----------------------------------------------------------------------------- endpoints

class PtyEndpoint:
    """A pseudo-terminal; the driver opens its slave side (or the --link symlink to it)."""

    def __init__(self, link: str | None):
        self.link = link
        self.master = None
        self.slave = None
        self.slave_name = None

    def open(self):
        master, slave = os.openpty()
        tty.setraw(slave)
        os.set_blocking(master, False)
        self.master, self.slave = master, slave
        self.slave_name = os.ttyname(slave)
        if self.link:
            tmp = f"{self.link}.tmp{os.getpid()}"
            if os.path.lexists(tmp):
                os.unlink(tmp)
            os.symlink(self.slave_name, tmp)
            os.replace(tmp, self.link)

    @property
    def fd(self):
        return self.master

    @property
    def path(self) -> str:
        return self.link or self.slave_name

    def describe(self) -> str:
        return f"{self.link} -> {self.slave_name}" if self.link else self.slave_name

    def close(self):
        if self.link and os.path.islink(self.link):
            try:
                os.unlink(self.link)
            except OSError:
                pass
        for fd in (self.master, self.slave):
            if fd is not None:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self.master = self.slave = None


class SerialEndpoint:
    """A real serial port (e.g. a USB adapter wired to the driver's port)."""

    def __init__(self, port: str, baud: int):
        self.port = port
        self.baud = baud
        self.serial = None

    def open(self):
        import serial
        try:
            self.serial = serial.Serial(self.port, self.baud, timeout=0, write_timeout=0)
        except (serial.SerialException, OSError, ValueError) as exc:
            raise UsageError(f"cannot open serial port {self.port}: {exc}") from None

    @property
    def fd(self):
        return self.serial.fileno()

    @property
    def path(self) -> str:
        return self.port

    def describe(self) -> str:
        return f"{self.port} at {self.baud} baud"

    def close(self):
        if self.serial is not None:
            self.serial.close()
            self.serial = None


# ----------------------------------------------------------------------------- the emulator

class Trace:
    """CSV events for tests and benchmarks (times are time.monotonic seconds):
    S,t,seq,q1,dq1,q2,dq2,count1,count2,duty,flags   a board frame latched (sample)
    C,t,seq,command,flags,arg0,arg1                 a host frame applied
    W,t                                             the board watchdog tripped
    D,t / R,t / F,t                                 disconnect / reconnect / fault injected
    """

    def __init__(self, path: str | None):
        self.file = open(path, "w", buffering=1 << 16) if path else None
        self.last_flush = 0.0

    def write(self, line: str):
        if self.file is not None:
            self.file.write(line)
            self.file.write("\n")

    def maybe_flush(self, now: float):
        if self.file is not None and now - self.last_flush > 0.02:
            self.file.flush()
            self.last_flush = now

    def close(self):
        if self.file is not None:
            self.file.close()
            self.file = None


class BoardEmulator:
    def __init__(self, endpoint, baud: int, physics_rate: float, shoulder: EncoderGeometry,
                 elbow: EncoderGeometry, faults_to_board: LinkFaults, faults_to_host: LinkFaults,
                 latency: float = 0.0, disconnect_after: float | None = None,
                 reconnect_after: float | None = None, fault_after: float | None = None,
                 x0=(0.0, 0.0, 0.0, 0.0), trace: Trace | None = None, clock=time.monotonic, out=sys.stdout,
                 firmware: str = "python"):
        self.endpoint = endpoint
        self.baud = baud
        self.byte_time = BITS_PER_BYTE_8N1 / baud
        self.board_frame_time = frame_time(baud, BOARD_FRAME_BYTES)
        # "python": firmware.BoardFirmware, the reference; "c": the C core that is flashed (firmware_c)
        self.firmware = firmware_factory(firmware)(max_stream_rate=math.floor(max_frame_rate(baud, BOARD_FRAME_BYTES)))
        self.clock = clock
        self.plant = ArmPlant(physics_rate, x0)
        self.geometry = (shoulder, elbow)
        self.faults_to_board = faults_to_board
        self.faults_to_host = faults_to_host
        self.latency = latency
        self.disconnect_after = disconnect_after
        self.reconnect_after = reconnect_after
        self.fault_after = fault_after
        self.trace = trace or Trace(None)
        self.out = out
        self.stop_requested = False
        self.connected = False
        self.rx = deque()          # (time its last byte arrives, HostFrame) host -> board, on the wire
        self.tx = deque()          # (arrival time, frame bytes) board -> host, on the wire
        self.rx_free = 0.0
        self.tx_free = 0.0
        self.stream_rate = 0.0
        self.stream_start = None
        self.stream_k = 0
        self.frames_sent = 0
        self.tx_overflow = 0
        self.stalls = 0            # times host bytes were found after a CPU stall of this process

    # ---------------------------------------------------------------- helpers
    def say(self, text: str):
        print(f"board emulator: {text}", file=self.out, flush=True)

    def counts(self) -> tuple:
        x = self.plant.x
        return (self.geometry[0].counts(x[0]), self.geometry[1].counts(x[2]))

    def next_sample_time(self):
        if self.stream_rate <= 0.0:
            return None
        return self.stream_start + self.stream_k / self.stream_rate

    def apply_outputs(self):
        fw = self.firmware
        self.plant.set_drive(fw.applied_duties()[0], fw.bridge_enabled)

    # ---------------------------------------------------------------- events
    def on_host_bytes(self, data: bytes, now: float):
        """Bytes the host wrote: they cross the wire one byte time apart, after any latency;
        each frame takes effect when its last byte has arrived."""
        data = self.faults_to_board.apply(data)
        if not data:
            return
        start = max(now + self.latency, self.rx_free)
        self.rx_free = start + len(data) * self.byte_time
        for frame, end in self.firmware.parser.feed_with_ends(data):
            self.rx.append((start + (end + 1) * self.byte_time, frame))

    def deliver(self, t: float, frame):
        self.plant.advance(t)
        self.deliver_at(t, frame)

    def sample(self, t: float):
        self.plant.advance(t)
        counts = self.counts()
        fw = self.firmware
        seq = fw.seq
        frame = fw.board_frame(counts)
        x = self.plant.x
        r1, r2 = fw.registers(counts)
        self.trace.write(f"S,{t:.6f},{seq},{x[0]:.6f},{x[1]:.6f},{x[2]:.6f},{x[3]:.6f},{r1},{r2},"
                         f"{fw.applied_duties()[0]},{fw.flags()}")
        start = max(t, self.tx_free)
        done = start + frame_time(self.baud, len(frame))      # 10 bytes, or 5 in compact mode
        self.tx_free = done
        self.tx.append((done + self.latency, self.faults_to_host.apply(frame)))
        self.stream_k += 1

    def write_out(self, data: bytes):
        if not self.connected or not data:
            return
        try:
            os.write(self.endpoint.fd, data)
            self.frames_sent += 1
        except BlockingIOError:
            self.tx_overflow += 1       # nobody reads the port: the bytes are lost, as on a UART
        except OSError:
            self.tx_overflow += 1

    def disconnect(self, t: float):
        self.endpoint.close()
        self.connected = False
        self.rx.clear()
        self.trace.write(f"D,{t:.6f}")
        self.say(f"disconnected at t={t - self.t0:.3f} s (the board keeps running)")

    def reconnect(self, t: float):
        self.endpoint.open()
        self.connected = True
        self.trace.write(f"R,{t:.6f}")
        self.say(f"reconnected at t={t - self.t0:.3f} s: serial device {self.endpoint.describe()}")

    # ---------------------------------------------------------------- main loop
    def run(self, duration: float | None = None):
        self.endpoint.open()
        self.connected = True
        t0 = self.t0 = self.clock()
        self.plant.t = t0
        self.rx_free = self.tx_free = t0
        self.say(f"serial device {self.endpoint.path}" + (
            f" ({self.endpoint.describe()})" if self.endpoint.describe() != self.endpoint.path else ""))
        disconnect_at = t0 + self.disconnect_after if self.disconnect_after is not None else None
        reconnect_at = None
        fault_at = t0 + self.fault_after if self.fault_after is not None else None
        end_at = t0 + duration if duration is not None else None
        fw = self.firmware
        last_look = t0
        try:
            while not self.stop_requested:
                now = self.clock()
                if end_at is not None and now >= end_at:
                    break
                candidates = [self.next_sample_time(), fw.watchdog_deadline(), disconnect_at, reconnect_at,
                              fault_at, end_at]
                if self.rx:
                    candidates.append(self.rx[0][0])
                if self.tx:
                    candidates.append(self.tx[0][0])
                pending = [c for c in candidates if c is not None]
                wait = min(0.05, max(0.0, min(pending) - now)) if pending else 0.05
                if self.connected:
                    look_start = self.clock()
                    try:
                        ready, _, _ = select.select([self.endpoint.fd], [], [], wait)
                    except InterruptedError:
                        ready = []
                    if ready:
                        try:
                            data = os.read(self.endpoint.fd, 4096)
                        except (BlockingIOError, InterruptedError):
                            data = b""
                        except OSError:
                            data = b""   # EIO: no process has the slave open right now
                            time.sleep(min(wait, 0.001))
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
                            self.on_host_bytes(data, arrival)
                    last_look = self.clock()
                elif wait > 0:
                    time.sleep(wait)
                now = self.clock()
                # Handle every event that is due, in time order.
                while True:
                    events = []
                    ts = self.next_sample_time()
                    if ts is not None:
                        events.append((ts, 0))
                    wd = fw.watchdog_deadline()
                    if wd is not None:
                        events.append((wd, 1))
                    if self.rx:
                        events.append((self.rx[0][0], 2))
                    if self.tx:
                        events.append((self.tx[0][0], 3))
                    if disconnect_at is not None:
                        events.append((disconnect_at, 4))
                    if reconnect_at is not None:
                        events.append((reconnect_at, 5))
                    if fault_at is not None:
                        events.append((fault_at, 6))
                    if not events:
                        break
                    t, kind = min(events)
                    if t > now:
                        break
                    if kind == 0:
                        self.sample(t)
                    elif kind == 1:
                        self.plant.advance(t)
                        if fw.check_watchdog(t):
                            self.trace.write(f"W,{t:.6f}")
                            self.apply_outputs()
                    elif kind == 2:
                        _, frame = self.rx.popleft()
                        self.deliver(t, frame)
                    elif kind == 3:
                        _, data = self.tx.popleft()
                        self.write_out(data)
                    elif kind == 4:
                        disconnect_at = None
                        self.disconnect(t)
                        if self.reconnect_after is not None:
                            reconnect_at = t + self.reconnect_after
                    elif kind == 5:
                        reconnect_at = None
                        self.reconnect(t)
                    elif kind == 6:
                        fault_at = None
                        self.plant.advance(t)
                        fw.inject_fault()
                        self.trace.write(f"F,{t:.6f}")
                        self.apply_outputs()
                        self.say(f"H-bridge fault injected at t={t - t0:.3f} s")
                self.trace.maybe_flush(now)
        finally:
            self.plant.advance(self.clock())
            self.endpoint.close()
            self.trace.close()
            duties = fw.applied_duties()
            self.say(f"stopped: bridge {'enabled' if fw.bridge_enabled else 'disabled'}, duty {duties[0]}, "
                     f"{self.frames_sent} frames sent, {fw.frames_accepted} host frames accepted, "
                     f"{fw.parser.crc_errors} with a bad CRC, {fw.frames_rejected} rejected, "
                     f"{fw.watchdog_trips} watchdog trips, {self.stalls} stalls")


    # ---------------------------------------------------------------- lockstep (virtual time)
    def run_lockstep(self, duration: float | None = None, wall_timeout: float = 2.0, wall=time.monotonic):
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
        As a safety net, `wall_timeout` seconds of wall time without an answer also advance
        the board one period (counted as lockstep_timeouts; a healthy run has none).
        Times in the trace and `duration` are virtual seconds from power-up.
        """
        fw = self.firmware
        self.endpoint.open()
        self.connected = True
        self.t0 = 0.0
        self.plant.t = 0.0
        self.lockstep_timeouts = 0
        self.say(f"serial device {self.endpoint.path}" + (
            f" ({self.endpoint.describe()})" if self.endpoint.describe() != self.endpoint.path else "")
            + "; lockstep clock")
        now = 0.0                   # virtual time of the latest sample (or of power-up)
        waiting_since = None        # wall time the last sample was sent, while its answer is due
        fault_at = self.fault_after

        def advance_to(t_end):
            # the arm, the watchdog and an injected fault, in time order, up to t_end
            nonlocal fault_at
            while True:
                events = [(t, kind) for t, kind in ((fw.watchdog_deadline(), "watchdog"), (fault_at, "fault"))
                          if t is not None and t <= t_end]
                if not events:
                    break
                t, kind = min(events)
                self.plant.advance(t)
                if kind == "watchdog" and fw.check_watchdog(t):
                    self.trace.write(f"W,{t:.6f}")
                elif kind == "fault":
                    fault_at = None
                    fw.inject_fault()
                    self.trace.write(f"F,{t:.6f}")
                    self.say(f"H-bridge fault injected at t={t:.3f} s")
                self.apply_outputs()
            self.plant.advance(t_end)

        def next_sample(answer=None):
            """Answer (or None: the period passes without one), then the next sample out.
            Returns whether that sample reached the wire intact (the host will answer it)."""
            nonlocal now
            period = 1.0 / self.stream_rate
            if answer is not None:
                applied_at = now + min(self.latency, period)
                advance_to(applied_at)
                self.deliver_at(applied_at, answer)
                if self.stream_rate <= 0.0:        # streaming stopped: nothing to send or wait for
                    now = applied_at
                    return True
            t_next = self.stream_start + self.stream_k / self.stream_rate
            advance_to(t_next)
            now = t_next
            return self.send_sample(now)

        def period_without_answer():
            """The host's answer was lost: hold the duty, and go on until a sample reaches it."""
            while not next_sample(None):
                pass

        def answer_frames(frames):
            """Apply host frames; returns True when a sample is out that the host will answer."""
            nonlocal now
            out = False
            for frame in frames:
                if self.stream_rate > 0.0:
                    intact = next_sample(frame)
                else:
                    self.deliver_at(now, frame)
                    if self.stream_rate <= 0.0:
                        continue
                    intact = self.send_sample(now)     # streaming starts: sample 0, now
                while not intact and self.stream_rate > 0.0:
                    intact = next_sample(None)         # damaged on the way: the host never saw it
                out = intact
            return out and self.stream_rate > 0.0

        try:
            while not self.stop_requested:
                if duration is not None and now >= duration:
                    break
                try:
                    ready, _, _ = select.select([self.endpoint.fd], [], [], 0.05)
                except InterruptedError:
                    ready = []
                data = b""
                if ready:
                    try:
                        data = os.read(self.endpoint.fd, 4096)
                    except (BlockingIOError, InterruptedError):
                        data = b""
                    except OSError:
                        time.sleep(0.001)      # EIO: no process has the slave open right now
                if data:
                    before = (self.faults_to_board.dropped, self.faults_to_board.flipped)
                    data = self.faults_to_board.apply(data)
                    damaged = before != (self.faults_to_board.dropped, self.faults_to_board.flipped)
                    frames = [f for f, _ in self.firmware.parser.feed_with_ends(data)]
                    if frames:
                        if answer_frames(frames):
                            waiting_since = wall()
                        elif self.stream_rate <= 0.0:
                            waiting_since = None
                    elif damaged and waiting_since is not None:
                        period_without_answer()
                        waiting_since = wall()
                elif waiting_since is not None and wall() - waiting_since > wall_timeout:
                    self.lockstep_timeouts += 1
                    period_without_answer()
                    waiting_since = wall()
                self.trace.maybe_flush(wall())
        finally:
            self.endpoint.close()
            self.trace.close()
            duties = fw.applied_duties()
            self.say(f"stopped: bridge {'enabled' if fw.bridge_enabled else 'disabled'}, "
                     f"duty {duties[0]}, {self.frames_sent} frames sent, {fw.frames_accepted} host frames accepted, "
                     f"{fw.parser.crc_errors} with a bad CRC, {fw.frames_rejected} rejected, "
                     f"{fw.watchdog_trips} watchdog trips, {self.lockstep_timeouts} lockstep timeouts, "
                     f"board time {now:.3f} s")

    def deliver_at(self, t: float, frame):
        """Apply one host frame at virtual time t (the arm is already there)."""
        fw = self.firmware
        if fw.apply(frame, t, self.counts()):
            self.trace.write(f"C,{t:.6f},{frame.seq},{frame.command},{frame.flags},{frame.arg0},{frame.arg1}")
            if frame.command == CMD_CONFIGURE and fw.stream_rate != self.stream_rate:
                self.stream_rate = fw.stream_rate
                self.stream_start, self.stream_k = t, 0
            self.apply_outputs()

    def send_sample(self, t: float) -> bool:
        """Latch and send a sample at virtual time t at once; False if fault injection damaged it."""
        counts = self.counts()
        fw = self.firmware
        seq = fw.seq
        frame = fw.board_frame(counts)
        x = self.plant.x
        r1, r2 = fw.registers(counts)
        self.trace.write(f"S,{t:.6f},{seq},{x[0]:.6f},{x[1]:.6f},{x[2]:.6f},{x[3]:.6f},{r1},{r2},"
                         f"{fw.applied_duties()[0]},{fw.flags()}")
        self.stream_k += 1
        sent = self.faults_to_host.apply(frame)
        self.write_out(sent)
        return sent == frame


# ----------------------------------------------------------------------------- command line

class OneLineParser(argparse.ArgumentParser):
    def error(self, message):
        print(f"{self.prog}: error: {message}", file=sys.stderr)
        raise SystemExit(2)


def _probability(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number")
    if not 0.0 <= v < 1.0:
        raise argparse.ArgumentTypeError(f"{text!r} must be a probability in [0, 1)")
    return v


def _nonnegative(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number")
    if not math.isfinite(v) or v < 0.0:
        raise argparse.ArgumentTypeError(f"{text!r} must be a number >= 0")
    return v


def _positive(text: str) -> float:
    v = _nonnegative(text)
    if v <= 0.0:
        raise argparse.ArgumentTypeError(f"{text!r} must be a number > 0")
    return v


def _baud(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number")
    if v <= 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be positive")
    return v


def _state(text: str) -> tuple:
    try:
        v = tuple(float(p) for p in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not four comma-separated numbers q1,dq1,q2,dq2")
    if len(v) != 4 or not all(math.isfinite(p) for p in v):
        raise argparse.ArgumentTypeError(f"{text!r} is not four comma-separated numbers q1,dq1,q2,dq2")
    return v


def build_parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog="board_emulator", description=(
        "Emulate the dsPIC board and the prototype arm on a pseudo-terminal (default) or a serial port."))
    where = p.add_mutually_exclusive_group()
    where.add_argument("--link", help="symlink to create pointing at the pty (give this path to the driver; "
                                      "needed for --disconnect-after)")
    where.add_argument("--port", help="use this serial port instead of a pty")
    p.add_argument("--baud", type=_baud, default=115200, help="line rate the wire timing models (default 115200)")
    p.add_argument("--physics-rate", type=_positive, default=8192.0, help="arm integration rate, Hz (default 8192)")
    p.add_argument("--ppr1", type=_positive, default=1072.0, help="shoulder encoder ppr at the gearbox output")
    p.add_argument("--ppr2", type=_positive, default=1024.0, help="elbow encoder ppr")
    p.add_argument("--quadrature", type=int, choices=(1, 2, 4), default=4, help="counts per encoder pulse")
    p.add_argument("--initial-state", type=_state, default=(0.0, 0.0, 0.0, 0.0),
                   help="true arm state q1,dq1,q2,dq2 at start (the counters start at 0 anyway)")
    p.add_argument("--drop-rate", type=_probability, default=0.0, help="probability a byte is lost")
    p.add_argument("--flip-rate", type=_probability, default=0.0, help="probability a byte gets one bit flipped")
    p.add_argument("--faults-direction", choices=("both", "to-host", "to-board"), default="both",
                   help="which direction --drop-rate and --flip-rate damage (default both)")
    p.add_argument("--latency-ms", type=_nonnegative, default=0.0, help="extra one-way latency, ms")
    p.add_argument("--disconnect-after", type=_positive, help="close the port after this many seconds")
    p.add_argument("--reconnect-after", type=_positive, help="reopen it this many seconds after closing")
    p.add_argument("--fault-after", type=_positive, help="latch an H-bridge fault after this many seconds")
    p.add_argument("--clock", choices=("realtime", "lockstep"), default="realtime",
                   help="realtime: the arm runs on the wall clock; lockstep: virtual time, one stream period "
                        "per answer from the host, so closed-loop results do not depend on machine load "
                        "(see BoardEmulator.run_lockstep)")
    p.add_argument("--lockstep-timeout", type=_positive, default=2.0,
                   help="lockstep: wall seconds without an answer after which the board goes on (default 2)")
    p.add_argument("--duration", type=_positive,
                   help="stop after this many seconds (virtual seconds with --clock lockstep; default: until signalled)")
    p.add_argument("--firmware", choices=("python", "c"), default="python",
                   help="the board's rules: python (firmware.BoardFirmware, the reference) or c (the firmware "
                        "core in firmware/core, as flashed, via ctypes; built by make -C firmware)")
    p.add_argument("--seed", type=int, default=None, help="seed of the fault generator")
    p.add_argument("--trace", help="write a CSV event trace here (see Trace in emulator.py)")
    return p


def emulator_from_args(args) -> BoardEmulator:
    if args.clock == "lockstep" and args.disconnect_after is not None:
        raise UsageError("--disconnect-after needs --clock realtime (in lockstep nothing moves while unplugged)")
    if args.reconnect_after is not None and args.disconnect_after is None:
        raise UsageError("--reconnect-after needs --disconnect-after")
    if args.disconnect_after is not None and not args.link:
        raise UsageError("--disconnect-after needs --link (the driver must be pointed at a path that survives "
                         "the pty being replaced)")
    if args.link:
        parent = os.path.dirname(os.path.abspath(args.link))
        if not os.path.isdir(parent):
            raise UsageError(f"--link {args.link}: directory {parent} does not exist")
        if os.path.exists(args.link) and not os.path.islink(args.link):
            raise UsageError(f"--link {args.link}: exists and is not a symlink; refusing to replace it")
    endpoint = SerialEndpoint(args.port, args.baud) if args.port else PtyEndpoint(args.link)
    to_board = args.faults_direction in ("both", "to-board")
    to_host = args.faults_direction in ("both", "to-host")
    rng = random.Random(args.seed)
    f_board = LinkFaults(args.drop_rate if to_board else 0.0, args.flip_rate if to_board else 0.0,
                         rng.randrange(1 << 30))
    f_host = LinkFaults(args.drop_rate if to_host else 0.0, args.flip_rate if to_host else 0.0,
                        rng.randrange(1 << 30))
    return BoardEmulator(endpoint, args.baud, args.physics_rate,
                         EncoderGeometry(args.ppr1, args.quadrature), EncoderGeometry(args.ppr2, args.quadrature),
                         f_board, f_host, latency=args.latency_ms / 1000.0,
                         disconnect_after=args.disconnect_after, reconnect_after=args.reconnect_after,
                         fault_after=args.fault_after, x0=args.initial_state, trace=Trace(args.trace),
                         firmware=args.firmware)


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        emulator = emulator_from_args(args)
    except (UsageError, OSError, FirmwareLibraryError) as exc:
        print(f"board_emulator: error: {exc}", file=sys.stderr)
        return 2

    def stop(signum, frame):
        emulator.stop_requested = True

    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
    try:
        if args.clock == "lockstep":
            emulator.run_lockstep(args.duration, args.lockstep_timeout)
        else:
            emulator.run(args.duration)
    except UsageError as exc:
        print(f"board_emulator: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
