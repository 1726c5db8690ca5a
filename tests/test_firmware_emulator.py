"""The whole board path over the C firmware core: board_emulator --firmware c.

- In lockstep the closed loop (emulator, driver, controllers, supervisor) over the C core
  gives the same arm trajectory, sample for sample and to the last digit of the trace, as
  over the Python reference, with the same seeded 1 % byte damage in both directions:
  the C core and BoardFirmware make every decision alike, bad frames included.
- firmware/tools/board_check.py, the bring-up checks of firmware/README.md, fails on a real
  pty where no board answers (src/underact_board_driver/test/test_board_check.py runs the
  checks against the C core and the Python rules on a virtual clock).
- A missing library is one line and exit code 2.
(tests/test_board_closed_loop.py runs its convergence cases over the C core too.)
"""
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = [pytest.mark.graph, pytest.mark.pty]

pytest.importorskip("rclpy")

from underact_board_driver import firmware_c                       # noqa: E402
from underact_testing.board import ClosedLoop, emulator_executable   # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
PROTOTYPE_GAINS = ROOT / "config" / "gains_prototype.yaml"


@pytest.fixture(scope="module", autouse=True)
def core_library():
    firmware_c.build_library()


def lockstep_trajectory(workdir, firmware, seconds=2.0):
    workdir.mkdir()
    loop = ClosedLoop(str(ROOT), str(workdir), (1.0, 0.0, -1.0, 0.0), stream_rate=1000.0, baud=115200,
                      emulator_args=("--flip-rate", "0.01", "--seed", "5", "--firmware", firmware),
                      controller_params_files=[str(PROTOTYPE_GAINS)])
    try:
        t0 = loop.wait_closed()
        loop.run(seconds)
        trace = loop.trace()
    finally:
        loop.stop()
    summary = loop.emulator.summary()              # its last line, printed on exit
    samples = [(round(s.t - t0, 6), s.seq, s.x, s.counts, s.duty, s.flags)
               for s in trace.samples if t0 <= s.t <= t0 + seconds]
    applied = [(round(a.t - t0, 6), a.seq, a.command, a.flags, a.arg0, a.arg1) for a in trace.applied
               if t0 <= a.t <= t0 + seconds]
    return samples, applied, summary


def test_closed_loop_over_the_c_core_matches_the_python_reference(tmp_path):
    py_samples, py_applied, _ = lockstep_trajectory(tmp_path / "python", "python")
    c_samples, c_applied, c_summary = lockstep_trajectory(tmp_path / "c", "c")
    assert len(c_samples) == len(py_samples) >= 2000
    assert c_samples == py_samples
    assert c_applied == py_applied
    assert max(abs(x[0]) for _, _, x, *_ in c_samples) > 0.3           # the arm moved
    # the damage was real: the C core's receiver threw frames away
    bad = re.search(r"(\d+) with a bad CRC", c_summary)
    assert bad and int(bad.group(1)) > 0, c_summary


def start_emulator(tmp_path, *args):
    link = str(tmp_path / "board")
    proc = subprocess.Popen([emulator_executable(), "--link", link, *args], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    first = proc.stdout.readline()
    if "serial device" not in first:
        proc.kill()
        raise AssertionError(f"emulator did not start: {first}{proc.stdout.read()}")
    return proc, link


def test_board_check_fails_a_board_that_does_not_stream(tmp_path):
    """The checks can fail: a port where no board answers gives FAIL and a non-zero exit."""
    import pty
    master, slave = pty.openpty()
    try:
        r = subprocess.run([sys.executable, str(ROOT / "firmware" / "tools" / "board_check.py"), "--port",
                            os.ttyname(slave), "listen"], capture_output=True, text=True, timeout=60)
    finally:
        os.close(master)
        os.close(slave)
    assert r.returncode == 1 and "FAIL: no board frame" in r.stdout, r.stdout + r.stderr


def test_a_missing_core_library_is_one_line(tmp_path):
    env = dict(os.environ, UNDERACT_FIRMWARE_LIB=str(tmp_path / "missing.so"))
    start = time.monotonic()
    r = subprocess.run([emulator_executable(), "--firmware", "c", "--duration", "1"], capture_output=True,
                       text=True, env=env, timeout=60)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "missing.so" in lines[0] and "Traceback" not in r.stderr, r.stderr
    assert time.monotonic() - start < 60
