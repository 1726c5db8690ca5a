"""Where the emulated board's bytes go: a pseudo-terminal it creates, or a real serial port."""
from __future__ import annotations

import os
import tty


class UsageError(ValueError):
    """A board_emulator option or set-up that cannot work; printed as one line."""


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
