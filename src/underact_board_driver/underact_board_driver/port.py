"""The serial port as the driver uses it: open, wait-and-read, write, and one error type.

Any failure of the port (unplugged adapter, closed pty, I/O error) becomes PortLost, so
the driver has one thing to catch before it reconnects.

The port is a serial device (pyserial), or, when the path is a Unix socket, the socket a
board emulator listens on (board_emulator --socket): UnixSocketLine offers it with the few
calls of pyserial's Serial this module makes.
"""
from __future__ import annotations

import os
import select
import socket
import stat
import time


class UnixSocketLine:
    """A board emulator's Unix socket where a serial device would be."""

    def __init__(self, path: str, write_timeout: float | None):
        self.write_timeout = write_timeout
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        try:
            self.sock.connect(path)
        except OSError:
            self.sock.close()
            raise
        self.sock.setblocking(False)

    def fileno(self) -> int:
        return self.sock.fileno()

    def reset_input_buffer(self):
        while True:
            try:
                if not self.sock.recv(4096):
                    return
            except (BlockingIOError, InterruptedError):
                return

    def write(self, data: bytes):
        """All of `data`, or serial.SerialTimeoutException after write_timeout, as pyserial."""
        import serial
        deadline = None if self.write_timeout is None else time.monotonic() + self.write_timeout
        view = memoryview(data)
        while view:
            left = None if deadline is None else deadline - time.monotonic()
            if left is not None and left <= 0:
                raise serial.SerialTimeoutException("Write timeout")
            _, ready, _ = select.select([], [self.sock], [], left)
            if ready:
                try:
                    view = view[self.sock.send(view):]
                except (BlockingIOError, InterruptedError):
                    pass

    def flush(self):
        """Nothing to drain: what a socket took, its reader gets."""

    def close(self):
        self.sock.close()


def _is_socket(path: str) -> bool:
    try:
        return stat.S_ISSOCK(os.stat(path).st_mode)
    except OSError:
        return False


class PortLost(OSError):
    """The port cannot be opened or stopped working; the text says why."""


class SerialPort:
    def __init__(self, path: str, baud: int, write_timeout: float):
        self.path = path
        self.baud = baud
        self.write_timeout = write_timeout
        self.serial = None
        self.write_timeouts = 0

    @property
    def is_open(self) -> bool:
        return self.serial is not None

    def open(self):
        import serial
        try:
            if _is_socket(self.path):
                s = UnixSocketLine(self.path, self.write_timeout)
            else:
                s = serial.Serial(self.path, self.baud, bytesize=8, parity="N", stopbits=1, timeout=0,
                                  write_timeout=self.write_timeout, exclusive=True)
            s.reset_input_buffer()     # bytes queued while nobody listened are stale
        except (serial.SerialException, OSError, ValueError) as exc:
            raise PortLost(f"cannot open {self.path}: {exc}") from None
        self.serial = s

    def read(self, timeout: float) -> bytes:
        """Bytes available within `timeout` seconds (maybe none)."""
        import serial
        s = self.serial
        try:
            fd = s.fileno()
            ready, _, _ = select.select([fd], [], [], max(0.0, timeout))
            if not ready:
                return b""
            data = os.read(fd, 4096)     # what pyserial's read does, without its own select loop
        except BlockingIOError:
            return b""
        except (serial.SerialException, OSError, TypeError, ValueError) as exc:
            raise PortLost(f"{self.path}: {exc}") from None
        if not data:
            # select said readable but nothing came: the device went away (pyserial would raise too)
            raise PortLost(f"{self.path}: device disconnected")
        return data

    def write(self, data: bytes):
        import serial
        if not data:
            return
        try:
            # The port is non-blocking (pyserial opens it so): one os.write takes a frame whole
            # unless the output buffer is full.  pyserial's write would add a select() and its
            # timeout bookkeeping to every frame (tens of microseconds at 2048 Hz); it is kept
            # for the rest of a frame the kernel did not take at once, with the write timeout.
            try:
                n = os.write(self.serial.fileno(), data)
            except BlockingIOError:
                n = 0
            if n < len(data):
                self.serial.write(data[n:])
        except serial.SerialTimeoutException:
            self.write_timeouts += 1     # the line is congested: the frame is lost, the board watchdog covers it
        except (serial.SerialException, OSError, TypeError, ValueError) as exc:
            raise PortLost(f"{self.path}: {exc}") from None

    def flush(self):
        import serial
        try:
            self.serial.flush()
        except (serial.SerialException, OSError, TypeError, ValueError):
            pass

    def send_and_close(self, data: bytes):
        """The last bytes of a session (duty 0, bridge off, streaming off): write them, wait
        until they are out, close.  A port lost on the way is only closed."""
        try:
            self.write(data)
            self.flush()
        except PortLost:
            pass
        self.close()

    def close(self):
        s, self.serial = self.serial, None
        if s is not None:
            try:
                s.close()
            except Exception:   # closing a dead port must never stop the shutdown path
                pass
