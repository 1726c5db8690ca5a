"""bag_recover writes atomically (a temporary name beside the target, renamed once complete)
and says in one line when the target's disk is full, leaving nothing behind, so that a
second call after freeing space works (issue 27).  In process: the full disk is an OSError
ENOSPC raised by the writer's file, as a full file system raises it."""
import errno
import os
import shutil

import pytest

from underact_bag import recover as recover_module
from underact_bag.bagfile import BagWriter
from underact_ros import cdr

pytestmark = pytest.mark.unit


def killed_bag(tmp_path, name="killed") -> str:
    """A bag directory whose only file lost its summary, as after a SIGKILL."""
    path = str(tmp_path / name)
    bag = BagWriter(path, chunk_size=4096, min_free_bytes=0)
    bag.add_topic("/torque_command", "std_msgs/msg/Float64")
    for k in range(2000):
        bag.write("/torque_command", cdr.float64(k * 1e-3), 1_000_000 + k * 10_000_000)
    bag.finish()
    (mcap,) = [f for f in os.listdir(path) if f.endswith(".mcap")]
    size = os.path.getsize(os.path.join(path, mcap))
    with open(os.path.join(path, mcap), "r+b") as f:
        f.truncate(size - 200)        # the summary and the footer gone
    os.remove(os.path.join(path, "metadata.yaml"))
    return path


class FullDisk:
    """open(..., 'xb') for the recovered files: a stream that fails with ENOSPC after `room` bytes."""

    def __init__(self, room):
        self.room = room
        self.real_open = open

    def __call__(self, path, mode="r", *args, **kwargs):
        f = self.real_open(path, mode, *args, **kwargs)
        if "x" not in mode:
            return f
        full = self

        class Stream:
            def __init__(self):
                self.f = f

            def write(self, data):
                if self.f.tell() + len(data) > full.room:
                    raise OSError(errno.ENOSPC, "No space left on device")
                return self.f.write(data)

            def __getattr__(self, name):
                return getattr(self.f, name)

            def __enter__(self):
                return self

            def __exit__(self, *exc):
                self.f.close()
        return Stream()


def test_a_full_disk_is_one_line_and_leaves_no_partial_bag_then_a_second_call_recovers(tmp_path, monkeypatch, capsys):
    bag = killed_bag(tmp_path)
    monkeypatch.setattr(recover_module, "open", FullDisk(room=3000), raising=False)
    assert recover_module.main([bag]) == 1
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "is full" in err and "Traceback" not in err, err
    assert sorted(os.listdir(tmp_path)) == ["killed"], "a partial or temporary bag was left behind"
    monkeypatch.undo()
    assert recover_module.main([bag]) == 0
    out = capsys.readouterr().out
    assert "recovered" in out and os.path.isfile(os.path.join(bag + ".recovered", "metadata.yaml"))
    assert sorted(os.listdir(tmp_path)) == ["killed", "killed.recovered"]


def test_the_recovered_bag_appears_only_complete(tmp_path, monkeypatch):
    bag = killed_bag(tmp_path)
    seen = []
    real = recover_module._recover_file

    def watching(source, output, tally):
        seen.append(os.path.exists(bag + ".recovered"))     # while writing: not there under its name
        return real(source, output, tally)
    monkeypatch.setattr(recover_module, "_recover_file", watching)
    result = recover_module.recover(bag)
    assert seen == [False] and result["output"] == os.path.normpath(bag + ".recovered")
    assert result["messages"] > 0
    shutil.rmtree(result["output"])
