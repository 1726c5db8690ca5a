"""Compact frame: error detection and resynchronisation of the compact frame set
(underact_board_driver PROTOCOL.md, "The compact frame set"), measured.

    study compact-frame [--frames 200000] [--seed 1] [--max-step 256] [--exhaustive-frames 200]
                        [--byte-trials 2000]

1. Exhaustive: every 1-, 2- and 3-bit error in a 5-byte frame (board and host kinds,
   --exhaustive-frames random frames each, default 200) must fail the check; the share of
   4-bit errors that pass is printed.
2. Random corruption on the stream: each byte gets one random bit flipped with probability
   1 % (as board_emulator --flip-rate 0.01): damaged frames, and damaged frames the parser
   returned anyway (undetected), for the compact set and the 10-byte frame.
3. A frame replaced by random bytes, in a stream: how often the parser returns a frame that
   was never sent.
4. One lost (or one inserted) byte at each position of a frame: the frames lost and the
   frames returned late, worst case over positions and --byte-trials random contents (2000), with CRC and SEQ
   only and with the step check of --max-step counts per frame period.

Last line, JSON: board_undetected_1to3_bit, board_undetected_4_bit_share, host_undetected_1to3_bit,
host_undetected_4_bit_share, compact_flip1pct and full_flip1pct ({frames, damaged, returned,
undetected, lost}), compact_random_replacement ({replaced, returned_never_sent}),
compact_lost_byte, compact_inserted_byte, compact_lost_byte_step_check,
compact_inserted_byte_step_check ({cases, worst_frames_lost, worst_frames_late,
mean_frames_lost, returned_never_sent}), seconds (wall time of the study).
"""
from __future__ import annotations

import random
import time
from itertools import combinations

from underact_board_driver import compact as c, protocol as p

from ..runner import StudyError

SORT_SUMMARY_KEYS = False     # the last line's keys in the order the study builds them


STEP = 256          # --max-step of the plausibility check: counts per frame period


def random_board(rng, k, walk=None):
    """A board frame; with walk=[c1, c2] the counters move by up to 40 counts a frame (an arm)."""
    if walk is None:
        return c.encode_compact_board(k, rng.randrange(4096), rng.randrange(4096), rng.randrange(16))
    walk[0] += rng.randrange(-40, 41)
    walk[1] += rng.randrange(-40, 41)
    return c.encode_compact_board(k, walk[0], walk[1], rng.randrange(16))


def random_drive(rng, k):
    return c.encode_compact_drive(k, rng.randrange(-2047, 2048), rng.randrange(-2047, 2048), rng.random() < 0.5)


def exhaustive(rng, kind, n_frames=200):
    make, decode = (random_board, c.decode_compact_board) if kind == "board" else (random_drive, c.decode_compact_drive)
    undetected = {1: 0, 2: 0, 3: 0, 4: 0}
    total = {1: 0, 2: 0, 3: 0, 4: 0}
    for i in range(n_frames):
        frame = make(rng, i)
        v = int.from_bytes(frame, "big")
        for w in (1, 2, 3):
            for bits in combinations(range(40), w):
                e = 0
                for b in bits:
                    e |= 1 << b
                total[w] += 1
                undetected[w] += decode((v ^ e).to_bytes(5, "big")) is not None
        for _ in range(2000):
            e = 0
            for b in rng.sample(range(40), 4):
                e |= 1 << b
            total[4] += 1
            undetected[4] += decode((v ^ e).to_bytes(5, "big")) is not None
    return undetected, total


def flip_stream(rng, frames, rate):
    out = bytearray()
    damaged = set()
    for i, f in enumerate(frames):
        for b in f:
            if rng.random() < rate:
                b ^= 1 << rng.randrange(8)
                damaged.add(i)
            out.append(b)
    return bytes(out), damaged


def stream_damage(rng, n, rate, compact=True):
    if compact:
        frames = [random_board(rng, k) for k in range(n)]
        parser = c.compact_board_parser()
        key = lambda f: c.encode_compact_board(f.seq, f.count1, f.count2, f.flags)   # noqa: E731
    else:
        frames = [p.encode_board(k & 0xFF, rng.randrange(65536), rng.randrange(65536), rng.randrange(-2047, 2048),
                                 rng.randrange(16)) for k in range(n)]
        parser = p.board_parser()
        key = lambda f: p.encode_board(f.seq, f.count1, f.count2, f.duty, f.flags)   # noqa: E731
    data, damaged = flip_stream(rng, frames, rate)
    got = [key(f) for f in parser.feed(data)]
    sent = set(frames)
    wrong = sum(1 for g in got if g not in sent)
    return dict(frames=n, damaged=len(damaged), returned=len(got), undetected=wrong,
                lost=n - (len(got) - wrong))


def random_replacement(rng, n):
    """Every 10th frame replaced by 5 random bytes; frames returned that were never sent."""
    frames = [random_board(rng, k) for k in range(n)]
    data = bytearray()
    replaced = 0
    for k, f in enumerate(frames):
        if k % 10 == 5:
            data += bytes(rng.randrange(256) for _ in range(5))
            replaced += 1
        else:
            data += f
    parser = c.compact_board_parser()
    sent = set(frames)
    got = [c.encode_compact_board(f.seq, f.count1, f.count2, f.flags) for f in parser.feed(bytes(data))]
    return dict(replaced=replaced, returned_never_sent=sum(1 for g in got if g not in sent))


def lost_byte(rng, trials, insert=False, max_step=None):
    """Worst case over positions: frames lost and max delay (in frames) of a returned frame."""
    worst_lost, worst_late, total_lost, cases, wrong = 0, 0, 0, 0, 0
    for t in range(trials):
        walk = [rng.randrange(4096), rng.randrange(4096)]
        frames = [random_board(rng, k, walk) for k in range(12)]
        for pos in range(5):
            data = bytearray(b"".join(frames))
            at = 5 * 4 + pos                      # in frame 4
            if insert:
                data.insert(at, rng.randrange(256))
            else:
                del data[at]
            parser = c.compact_board_parser(max_step)
            got = parser.feed_with_ends(bytes(data))
            returned = {}
            sent = set(frames)
            wrong += sum(1 for f, _ in got if c.encode_compact_board(f.seq, f.count1, f.count2, f.flags) not in sent)
            for f, end in got:
                returned.setdefault(c.encode_compact_board(f.seq, f.count1, f.count2, f.flags), end)
            lost = 0
            for k, f in enumerate(frames):
                if f not in returned:
                    lost += 1
                    continue
                own_end = 5 * k + 4 + (0 if k < 4 else (1 if insert else -1))
                worst_late = max(worst_late, round((returned[f] - own_end) / 5))
            worst_lost = max(worst_lost, lost)
            total_lost += lost
            cases += 1
    return dict(cases=cases, worst_frames_lost=worst_lost, worst_frames_late=worst_late,
                mean_frames_lost=total_lost / cases, returned_never_sent=wrong)


def add_arguments(ap):
    ap.add_argument("--frames", type=int, default=200000, help="frames per stream (default 200000)")
    ap.add_argument("--seed", type=int, default=1, help="random seed (default 1)")
    ap.add_argument("--exhaustive-frames", type=int, default=200, help="random frames of each kind in part 1")
    ap.add_argument("--byte-trials", type=int, default=2000, help="random streams per case in part 4")
    ap.add_argument("--max-step", type=int, default=STEP,
                    help="counts per frame period of the step check (the driver's at 2048 Hz: 21 shoulder, 64 elbow)")


def run(args) -> dict:
    if not 1 <= args.max_step <= 2047:
        raise StudyError(f"--max-step must be 1..2047 counts, got {args.max_step}")
    for name in ("frames", "exhaustive_frames", "byte_trials"):
        if getattr(args, name) < 1:
            raise StudyError(f"--{name.replace('_', '-')} must be at least 1, got {getattr(args, name)}")
    rng = random.Random(args.seed)
    start = time.monotonic()
    result = {}
    for kind in ("board", "host"):
        und, tot = exhaustive(rng, kind, args.exhaustive_frames)
        print(f"{kind} frames: undetected 1-bit {und[1]}/{tot[1]}, 2-bit {und[2]}/{tot[2]}, 3-bit {und[3]}/{tot[3]}, "
              f"4-bit {und[4]}/{tot[4]} ({und[4] / tot[4]:.2%})")
        result[f"{kind}_undetected_1to3_bit"] = und[1] + und[2] + und[3]
        result[f"{kind}_undetected_4_bit_share"] = round(und[4] / tot[4], 5)
    for compact in (True, False):
        r = stream_damage(rng, args.frames, 0.01, compact)
        name = "compact" if compact else "10-byte"
        print(f"{name}, 1 % of bytes with a flipped bit: {r['damaged']} of {r['frames']} frames damaged, "
              f"{r['undetected']} returned undetected, {r['lost']} lost")
        result[f"{'compact' if compact else 'full'}_flip1pct"] = r
    r = random_replacement(rng, args.frames)
    print(f"compact, every 10th frame replaced by random bytes: {r['replaced']} replaced, "
          f"{r['returned_never_sent']} frames returned that were never sent")
    result["compact_random_replacement"] = r
    for insert, max_step in ((False, None), (True, None), (False, args.max_step), (True, args.max_step)):
        r = lost_byte(rng, args.byte_trials, insert, max_step)
        what = ("one inserted byte" if insert else "one lost byte") + (
            f", step check {max_step} counts" if max_step else ", CRC and SEQ only")
        print(f"compact, {what} at each position of a frame ({r['cases']} cases): worst {r['worst_frames_lost']} "
              f"frames lost, worst {r['worst_frames_late']} frame(s) late, mean {r['mean_frames_lost']:.3f} lost, "
              f"{r['returned_never_sent']} wrong frames returned", flush=True)
        result[("compact_inserted_byte" if insert else "compact_lost_byte") + ("_step_check" if max_step else "")] = r
    result["seconds"] = round(time.monotonic() - start, 1)
    return result
