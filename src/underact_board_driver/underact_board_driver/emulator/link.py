"""The serial line between host and board: byte damage (LinkFaults) and byte timing (UartLine)."""
from __future__ import annotations

import random
from collections import deque

from ..protocol import BITS_PER_BYTE_8N1, frame_time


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

    @property
    def damage_count(self) -> tuple:
        return (self.dropped, self.flipped)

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


class UartLine:
    """A pty carries bytes instantly, a UART does not.  This line delivers the host's bytes one
    byte time (10 bits / baud) apart after `latency`, and lets a board frame leave when its last
    byte would have, so the latencies match the real link at `baud`.  Each direction goes
    through its LinkFaults first.

    rx: (time the frame's last byte arrives, HostFrame), host -> board, in order
    tx: (time the frame arrives at the host, frame bytes), board -> host, in order
    """

    def __init__(self, baud: int, latency: float, to_board: LinkFaults, to_host: LinkFaults):
        self.baud = baud
        self.byte_time = BITS_PER_BYTE_8N1 / baud
        self.latency = latency
        self.to_board = to_board
        self.to_host = to_host
        self.rx = deque()
        self.tx = deque()
        self.rx_free = 0.0         # when the line to the board is free for the next byte
        self.tx_free = 0.0         # when the line to the host is

    def start(self, t: float):
        self.rx_free = self.tx_free = t

    def host_bytes(self, data: bytes, now: float, parser):
        """Bytes the host wrote at `now`: queue each frame `parser` finds for when its last
        byte has arrived."""
        data = self.to_board.apply(data)
        if not data:
            return
        start = max(now + self.latency, self.rx_free)
        self.rx_free = start + len(data) * self.byte_time
        for frame, end in parser.feed_with_ends(data):
            self.rx.append((start + (end + 1) * self.byte_time, frame))

    def board_frame(self, frame: bytes, t: float):
        """A board frame latched at t: it leaves behind any frame still on the line, and takes
        its own length in byte times (10 bytes, or 5 in compact mode)."""
        start = max(t, self.tx_free)
        done = start + frame_time(self.baud, len(frame))
        self.tx_free = done
        self.tx.append((done + self.latency, self.to_host.apply(frame)))

    def clear_to_board(self):
        self.rx.clear()
