"""A tiny disk for the full-disk tests: a tmpfs of a given size (needs root and mount; the
test is skipped elsewhere)."""
import contextlib
import subprocess

import pytest


@contextlib.contextmanager
def tmpfs(mount_point, size: str):
    """Mount a tmpfs of `size` (mount's syntax: '2m', '17m') on the directory `mount_point`."""
    mount_point.mkdir(exist_ok=True)
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(mount_point)],
                          capture_output=True, text=True)
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {done.stderr.strip()}")
    try:
        yield mount_point
    finally:
        subprocess.run(["umount", "-l", str(mount_point)], capture_output=True)
