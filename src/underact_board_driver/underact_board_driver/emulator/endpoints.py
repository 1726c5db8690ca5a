"""Where the emulated board's bytes go: a pseudo-terminal it creates, a Unix socket it
listens on, or a real serial port.

Each endpoint reads what the host wrote (`read(wait)`, waiting up to `wait` s) and writes
the board's bytes (`write(data)`, BlockingIOError when the host does not take them).
"""
from __future__ import annotations

import os
import select
import socket
import stat
import time
import tty


class UsageError(ValueError):
    """A board_emulator option or set-up that cannot work; printed as one line."""


class _FileEndpoint:
    """An endpoint that is one file descriptor (`fd`), a pty's master or a serial port."""

    def read(self, wait: float) -> bytes:
        try:
            ready, _, _ = select.select([self.fd], [], [], wait)
        except InterruptedError:
            return b""
        if not ready:
            return b""
        try:
            return os.read(self.fd, 4096)
        except (BlockingIOError, InterruptedError):
            return b""
        except OSError:
            time.sleep(min(wait, 0.001))   # EIO: no process has the slave open right now
            return b""

    def write(self, data: bytes):
        os.write(self.fd, data)


class PtyEndpoint(_FileEndpoint):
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


class SocketEndpoint:
    """A Unix stream socket at `path` that the board listens on; the driver connects to it
    (its port parameter is the path).  One host at a time, as one device: a second one is
    hung up on at once.  When the host hangs up the board listens again, as the driver can
    open a pty again.  Nothing else changes: UartLine still dates every byte as the wire at
    --baud would.  What it changes is the operating system's part: a socket wakes its reader
    sooner and more steadily than a pty does (docs/diagnostics.md, "The machine's wake-up floor")."""

    def __init__(self, path: str):
        self.path = path
        self.listener = None
        self.host = None

    def open(self):
        parent = os.path.dirname(os.path.abspath(self.path))
        if not os.path.isdir(parent):
            raise UsageError(f"--socket {self.path}: directory {parent} does not exist")
        if os.path.lexists(self.path):
            if not stat.S_ISSOCK(os.lstat(self.path).st_mode):
                raise UsageError(f"--socket {self.path}: exists and is not a socket; refusing to replace it")
            os.unlink(self.path)     # a socket left by an emulator that was killed
        listener = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        try:
            listener.bind(self.path)
        except OSError as exc:
            listener.close()
            raise UsageError(f"--socket {self.path}: cannot listen there: {exc.strerror or exc}") from None
        listener.listen(1)
        listener.setblocking(False)
        self.listener = listener

    def describe(self) -> str:
        return f"a Unix socket at {self.path}"

    def _accept(self):
        try:
            host, _ = self.listener.accept()
        except (BlockingIOError, InterruptedError):
            return
        if self.host is not None:
            host.close()            # the device is taken
            return
        host.setblocking(False)
        self.host = host

    def _hang_up(self):
        if self.host is not None:
            self.host.close()
            self.host = None

    def read(self, wait: float) -> bytes:
        watched = [self.listener] + ([self.host] if self.host is not None else [])
        try:
            ready, _, _ = select.select(watched, [], [], wait)
        except InterruptedError:
            return b""
        if self.listener in ready:
            self._accept()
        if self.host is None or self.host not in ready:
            return b""
        try:
            data = self.host.recv(4096)
        except (BlockingIOError, InterruptedError):
            return b""
        except OSError:
            data = b""
        if not data:
            self._hang_up()          # the host closed its port
        return data

    def write(self, data: bytes):
        if self.host is None:
            return                   # a wire nobody listens to
        try:
            self.host.send(data)
        except (BlockingIOError, InterruptedError):
            raise BlockingIOError from None
        except OSError:
            # The host closed its end (EPIPE).  What it wrote before closing (a driver's
            # duty-0 shutdown, sent while this board's next sample was on its way) is still
            # in the socket, as bytes on a wire would still reach the board: read() takes
            # them and hangs up at the end of them.  Until then the board talks to nobody.
            pass

    def close(self):
        self._hang_up()
        if self.listener is not None:
            self.listener.close()
            self.listener = None
            try:
                if stat.S_ISSOCK(os.lstat(self.path).st_mode):
                    os.unlink(self.path)
            except OSError:
                pass


class SerialEndpoint(_FileEndpoint):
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
