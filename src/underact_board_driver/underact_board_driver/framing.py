"""The session's framing: which frames the board streams (10-byte or compact), how a byte
stream becomes frames, and a compact frame turned into the BoardFrame it stands for.

With compact frames (PROTOCOL.md, "The compact frame set") the handshake runs on 10-byte
frames; CONFIGURE with COMPACT switches the board over.  The mode is
  full       10-byte frames (the protocol's board_parser);
  switching  10-byte frames, and a compact frame taken only where one begins right after a
             10-byte frame, with the next SEQ (the board answers the CONFIGURE there);
  compact    5-byte frames (compact.CompactParser), hunting for a pair of frames whose
             steps are within the joints' speed limits after damage (relock), or, in
             lockstep, taking the latest frame alone (the board sends one and waits).
extend() continues a compact frame's 12-bit counters and 4-bit SEQ from the last ones
taken, so every safety rule (safety.py, wiring.py) applies to it unchanged.
"""
from __future__ import annotations

from .compact import COMPACT_COUNTER_MASK, CompactParser, compact_step, decode_compact_board
from .protocol import BoardFrame, board_parser

FULL = "full"
SWITCHING = "switching"
COMPACT = "compact"


class Framing:
    def __init__(self, max_counts: tuple, lockstep: bool):
        self.parser = board_parser()
        self.max_counts = max_counts       # the most counts each joint moves in one period
        self.compact_parser = CompactParser(decode_compact_board, lambda f: f.seq, self._compact_plausible,
                                            self._compact_alone if lockstep else None)
        self.compact_parser.hunting = False
        self.mode = FULL
        self.last_full_seq = None          # SEQ of the last 10-byte frame parsed

    @property
    def compact(self) -> bool:
        return self.mode == COMPACT

    @property
    def crc_errors(self) -> int:
        return self.parser.crc_errors + self.compact_parser.crc_errors

    @property
    def garbage_bytes(self) -> int:
        return self.parser.garbage_bytes + self.compact_parser.garbage_bytes

    # ------------------------------------------------------------------ relock rules
    def _steps_ok(self, previous, frame, periods: int) -> bool:
        m1, m2 = self.max_counts
        return (abs(compact_step(previous.count1, frame.count1)) <= m1 * periods + 1.0
                and abs(compact_step(previous.count2, frame.count2)) <= m2 * periods + 1.0)

    def _compact_plausible(self, previous, frame) -> bool:
        """The parser's step check: consecutive frames within the joints' speed limits."""
        return self._steps_ok(previous, frame, 1)

    def _compact_alone(self, last, frame) -> bool:
        """Lockstep relock: the board sends one frame and waits, so the hunting rule's pair
        never comes; its latest frame (the last 5 bytes read) is taken if it is 1..8 SEQs on
        and within the speed limits for that time."""
        step = (frame.seq - last.seq) & 0x0F
        return 1 <= step <= 8 and self._steps_ok(last, frame, step)

    # ------------------------------------------------------------------ bytes -> frames
    def parse(self, data) -> list:
        """Bytes read: [(frame, compact)] in the order they came (compact frames not yet extended)."""
        if self.mode == COMPACT:
            return [(f, True) for f in self.compact_parser.feed(data)]
        if self.mode == SWITCHING:
            fulls = self.parser.feed_with_ends(data)
            items = [(f, False) for f, _ in fulls]
            start = 0
            if fulls:
                start = fulls[-1][1] + 1
                self.compact_parser.anchor(fulls[-1][0].seq + 1)
            return items + [(f, True) for f in self.compact_parser.feed(data[start:])]
        return [(f, False) for f in self.parser.feed(data)]

    def take(self, frame, compact: bool) -> bool:
        """Whether a parsed frame is the board's: the first compact frame switches the mode
        to compact; a 10-byte frame after that is not the board's."""
        if compact:
            if self.mode != COMPACT:          # the board streams compact frames now
                self.mode = COMPACT
                self.compact_parser.hunting = True
                self.parser.reset()
            return True
        if self.mode == COMPACT:
            return False
        self.last_full_seq = frame.seq
        return True

    @staticmethod
    def extend(cf, last_raw: tuple, base_seq: int, duty: int) -> BoardFrame:
        """A compact frame as the BoardFrame it stands for: the 12-bit counters continued to
        16 bits from the last counts taken (`last_raw`; (0, 0) while zeroing), the 4-bit SEQ
        continued from the last frame's (`base_seq`), and the duty inferred: the last DRIVE's
        (`duty`) while ENABLED is set and WATCHDOG and FAULT are clear, else 0."""
        last1, last2 = last_raw
        raw1 = (last1 + compact_step(last1 & COMPACT_COUNTER_MASK, cf.count1)) & 0xFFFF
        raw2 = (last2 + compact_step(last2 & COMPACT_COUNTER_MASK, cf.count2)) & 0xFFFF
        seq = (base_seq + ((cf.seq - base_seq) & 0x0F)) & 0xFF
        applied = duty if cf.enabled and not cf.watchdog and not cf.fault else 0
        return BoardFrame(seq, raw1, raw2, applied, cf.flags)

    # ------------------------------------------------------------------ mode changes
    def configure(self, compact: bool, hunting: bool):
        """A CONFIGURE goes out: with COMPACT (`compact`) the board will switch, so compact
        frames are looked for (hunting at once if `hunting`, else only right after a 10-byte
        frame: here the last one, if no bytes came after it); without, 10-byte frames only."""
        if compact:
            if self.mode != COMPACT:
                self.mode = SWITCHING
                self.compact_parser.reset()
                self.compact_parser.hunting = hunting
                if self.last_full_seq is not None and not self.parser.buffer:
                    self.compact_parser.anchor(self.last_full_seq + 1)
        elif self.mode != FULL:
            self.mode = FULL
            self.parser.reset()
            self.compact_parser.reset()

    def reset(self):
        """The port was (re)opened or lost: nothing buffered, 10-byte frames."""
        self.parser.reset()
        self.compact_parser.reset()
        self.mode = FULL
