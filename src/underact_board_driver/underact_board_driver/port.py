"""The serial port as the driver uses it: open, wait-and-read, write, and one error type.

Any failure of the port (unplugged adapter, closed pty, I/O error) becomes PortLost, so
the driver has one thing to catch before it reconnects.
"""
from __future__ import annotations

import os
import select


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
