"""An MCAP bag written by a process of its own, fed serialized messages over a pipe.

The realtime control process records its loop's samples through this.  Writing MCAP in
Python (chunk building, message indexes, compression) costs about as much CPU as the loop
itself, and in the loop's process it also holds the GIL the loop waits for: on the board
path at 2048 Hz that made the loop skip samples.  Here the loop's process only packs each
message behind a 22-byte header and hands batches to a pipe; this process does the rest
with BagWriter (the recorder's conventions).

    RecordingProcess(path, topics, metadata)   the writer's side: spawns the process
    python -m underact_bag.recording_process   the process: reads its standard input

On the pipe: first a 4-byte little-endian length and a JSON header {"path", "topics":
[[name, type, offered_qos_profiles], ...], "metadata": [[name, {key: text}], ...],
"min_free_bytes": N}; then records <H topic index, I length, q log_time ns, q publish_time
ns> + payload.  The process answers one line on its standard output once the bag is open
("ready PATH", or "error: TEXT" and exit 2); one line "stopped: TEXT" at the moment the
recording stops early (a disk below min_free_bytes, a write error: the bag is closed then,
valid, with every message taken until then, and what comes after is read and dropped); and
at the end of its input, after finishing the bag, a JSON line {"messages": N, "error": TEXT
or null}.

What ends a recording is the end of its input: the process ignores SIGINT and SIGTERM
(the Ctrl-C of a terminal reaches the whole process group), so that it takes every message
the writer handed over, and when the writer dies (even by SIGKILL) the pipe closes and the
bag is finished with all of them.  While it waits it calls BagWriter.tick: chunks close
after the chunk interval, and a disk that fills up stops the recording cleanly.
"""
from __future__ import annotations

import json
import os
import select
import signal
import struct
import subprocess
import sys
import time

RECORD = struct.Struct("<HIqq")

# the exit code of a process that ran to its end but whose recording stopped early (a full
# disk, a write error): the realtime control process's; bringup says what it means
EXIT_RECORDING_CUT_SHORT = 3

DEFAULT_MIN_FREE_BYTES = 16 * 1024 * 1024     # the recorder's min_free_mb default, 16 MiB


class RecordingError(RuntimeError):
    """The recording process could not open the bag, or stopped; the text says why."""


class RecordingProcess:
    """The writer's side: pack messages (write), hand them over (flush), finish (finish)."""

    def __init__(self, path: str, topics, metadata=(), keys=None, ready_timeout: float = 60.0,
                 min_free_bytes: int = DEFAULT_MIN_FREE_BYTES):
        """topics: (name, type, offered_qos_profiles) of each channel; keys: what write() is
        given for each of them (default: the names); min_free_bytes: the recording stops,
        the bag closed, when less is free on its disk (and does not start below it)."""
        self.path = os.path.abspath(path)
        self.topics = [tuple(t) for t in topics]
        keys = [name for name, _, _ in self.topics] if keys is None else list(keys)
        if len(keys) != len(self.topics):
            raise ValueError("one key per topic")
        self.index = {key: k for k, key in enumerate(keys)}
        self.proc = subprocess.Popen([sys.executable, "-m", "underact_bag.recording_process"],
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE, bufsize=0)
        self.fd = self.proc.stdin.fileno()
        try:    # room for about a second of messages at 2048 Hz while the process is busy
            import fcntl
            fcntl.fcntl(self.fd, getattr(fcntl, "F_SETPIPE_SZ", 1031), 1 << 20)
        except OSError:
            pass
        self.buffer = bytearray()
        self.error = None
        self.result = None
        self._answers = b""          # what the process said on its standard output since "ready"
        self._next_look = 0.0
        header = json.dumps({"path": self.path, "topics": self.topics, "min_free_bytes": int(min_free_bytes),
                             "metadata": [[name, record] for name, record in metadata]}).encode()
        try:
            self._write_all(struct.pack("<I", len(header)) + header)
        except OSError:
            pass                        # the answer below says why
        ready, _, _ = select.select([self.proc.stdout], [], [], ready_timeout)
        line = self.proc.stdout.readline().decode(errors="replace").strip() if ready else ""
        if not line.startswith("ready "):
            self._abort()
            raise RecordingError(line[len("error: "):] if line.startswith("error: ") else
                                 f"the recording process did not start ({line or 'no answer'})")

    def _write_all(self, data):
        view = memoryview(data)
        while view:
            view = view[os.write(self.fd, view):]

    def _abort(self):
        try:
            self.proc.stdin.close()
        except OSError:
            pass
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        self.proc.stdout.close()

    def write(self, topic: str, payload: bytes, log_time: int, publish_time: int):
        """Pack one message; nothing leaves this process before flush()."""
        self.buffer += RECORD.pack(self.index[topic], len(payload), log_time, publish_time)
        self.buffer += payload

    def stopped(self) -> str | None:
        """The text of an early stop the process has reported ("stopped: TEXT"), or None.
        Looks at its output at most every 50 ms, without blocking."""
        if self.error is None and time.monotonic() >= self._next_look:
            self._next_look = time.monotonic() + 0.05
            fd = self.proc.stdout.fileno()
            while select.select([fd], [], [], 0)[0]:
                chunk = os.read(fd, 65536)
                if not chunk:
                    self.error = self.error or f"the recording process ended (exit {self.proc.poll()})"
                    break
                self._answers += chunk
            for line in self._answers.decode(errors="replace").splitlines():
                if line.startswith("stopped: "):
                    self.error = line[len("stopped: "):]
                    break
        return self.error

    def flush(self):
        """Hand the packed messages to the process (blocks while the pipe is full; the GIL is
        released meanwhile).  RecordingError when the process is gone or has reported that
        the recording stopped (the packed messages are then dropped: they would not be
        written)."""
        if self.stopped():
            self.buffer = bytearray()
            raise RecordingError(self.error)
        if not self.buffer:
            return
        data, self.buffer = self.buffer, bytearray()
        try:
            self._write_all(data)
        except OSError as exc:
            self.error = f"the recording process stopped taking messages ({exc.strerror or exc})"
            raise RecordingError(self.error) from None

    def finish(self, timeout: float = 120.0) -> dict:
        """Close the pipe, wait for the bag to be finished: {"messages": N, "error": text or None}."""
        if self.result is not None:
            return self.result
        try:
            self.flush()
        except RecordingError:
            pass
        try:
            self.proc.stdin.close()
        except OSError:
            pass
        out = self._answers
        deadline = time.monotonic() + timeout
        while True:
            left = deadline - time.monotonic()
            ready, _, _ = select.select([self.proc.stdout], [], [], max(0.0, left))
            if not ready:
                self.proc.kill()           # it never finished: bag_recover restores the chunks on disk
                break
            chunk = os.read(self.proc.stdout.fileno(), 65536)
            if not chunk:
                break
            out += chunk
        self.proc.wait()
        self.proc.stdout.close()
        lines = out.decode(errors="replace").strip().splitlines()
        try:
            result = json.loads(lines[-1])
        except (IndexError, ValueError):
            result = {"messages": 0, "error": f"the recording process ended without a report (exit {self.proc.returncode})"}
        if self.error and not result.get("error"):
            result["error"] = self.error
        self.result = result
        return result


# ----------------------------------------------------------------------------- the process
def _read_exact(fd, n) -> bytes:
    data = b""
    while len(data) < n:
        chunk = os.read(fd, n - len(data))
        if not chunk:
            raise EOFError
        data += chunk
    return data


def serve(fd_in: int, out) -> int:
    from .bagfile import BagError, BagWriter
    try:
        (size,) = struct.unpack("<I", _read_exact(fd_in, 4))
        header = json.loads(_read_exact(fd_in, size))
    except (EOFError, ValueError) as exc:
        print(f"error: no recording header on the pipe ({exc or 'end of input'})", file=out, flush=True)
        return 2
    try:
        bag = BagWriter(header["path"], min_free_bytes=int(header.get("min_free_bytes", DEFAULT_MIN_FREE_BYTES)))
        for name, record in header["metadata"]:
            bag.add_metadata(name, record)
        names = []
        for name, type_name, qos in header["topics"]:
            bag.add_topic(name, type_name, qos)
            names.append(name)
    except BagError as exc:
        print(f"error: {exc}", file=out, flush=True)
        return 2
    print(f"ready {bag.path}", file=out, flush=True)
    error = None
    pending = b""

    def stop_now(text):        # said at once: the writer's side reports it while the run goes on
        try:
            print(f"stopped: {text}", file=out, flush=True)
        except OSError:
            pass
        return text
    while True:
        ready, _, _ = select.select([fd_in], [], [], 0.1)
        if not ready:
            if error is None and bag.tick():
                error = stop_now(bag.failed)
            continue
        chunk = os.read(fd_in, 1 << 20)
        if not chunk:
            break
        pending += chunk
        at = 0
        while len(pending) - at >= RECORD.size:
            index, length, log_time, publish_time = RECORD.unpack_from(pending, at)
            end = at + RECORD.size + length
            if end > len(pending):
                break
            if error is None:
                try:
                    bag.write(names[index], pending[at + RECORD.size:end], log_time, publish_time)
                except BagError as exc:
                    error = stop_now(str(exc))
            at = end
        pending = pending[at:]
        if error is None and bag.tick():
            error = stop_now(bag.failed)
    try:
        bag.finish()
    except BagError as exc:
        error = error or str(exc)
    try:    # the writer may be gone (killed): the bag is finished all the same
        print(json.dumps({"messages": bag.message_count, "error": error}), file=out, flush=True)
    except OSError:
        pass
    return 0 if error is None else 1


def main() -> int:
    # the writer ends the recording by closing the pipe; a signal to the process group must not
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    try:    # never real time: the loop it records is
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    except (AttributeError, OSError):
        pass
    return serve(sys.stdin.fileno(), sys.stdout)


if __name__ == "__main__":
    sys.exit(main())
