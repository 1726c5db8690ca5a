"""The closed loop on the hardware path: board_emulator <-> board_driver <-> controllers <-> supervisor.

Each thesis prototype case starts from rest at 0 (incremental encoders) and runs 20 s of
board time at 1 kHz over 115200 baud; the arm's true state comes from the emulator's trace.
Requirement: each case ends within 0.05 rad of its target on both joints.

The emulator and the driver run in lockstep (board_emulator --clock lockstep, driver
clock_mode lockstep): the board advances one period per DRIVE frame, so the result is the
same on a quiet and on a loaded machine (test_lockstep_runs_are_identical checks it).
Real-time rates and latencies of this path are measured by bench/bench_hardware_rate.py.

The convergence cases run the emulated board on the C firmware core (board_emulator
--firmware c, the code that is flashed); test_lockstep_runs_are_identical runs the Python
reference, and tests/test_firmware_emulator.py checks the two give the same trajectory.

The controllers use the gains tuned for the prototype (config/gains_prototype.yaml, wn 14
and 50 rad/s).  The thesis gains (wn 7 and 15) do not meet the requirement on the Table 5.1
arm even on the ideal plant (exact state, 1 kHz: x_d1 0.035 rad, x_d2..x_d4 0.07-0.2 rad at
20 s; ros2 run underact_experiments study prototype-gains), so asserting them here would
test a known shortfall of the published tuning, not the hardware path (docs/diagnostics.md,
"The board loop over a pty", has what they did through the board).
"""
import json
import re
from pathlib import Path

import pytest

pytestmark = [pytest.mark.graph, pytest.mark.pty]

pytest.importorskip("rclpy")

from underact_core.cases import PROTOTYPE_CASES     # noqa: E402
from underact_testing.board import ClosedLoop      # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
PROTOTYPE_GAINS = ROOT / "config" / "gains_prototype.yaml"
RATE = 1000.0
DURATION = 20.0
BAND = 0.05


def driver_counts(loop):
    """(good, bad, dropped) frames from the driver's last log line (the board driver node), or
    from the control process's timing report (its board_driver)."""
    for line in reversed(loop.group.lines.get("board_driver", [])):
        m = re.search(r"stopped: .*?; (\d+) frames, (\d+) bad, (\d+) dropped", line)
        if m:
            return tuple(int(v) for v in m.groups())
    for line in reversed(loop.group.lines.get("control_loop", [])):
        if "timing: {" in line:
            board = json.loads(line.split("timing: ", 1)[1])["board"]
            return board["frames"], board["bad_frames"], board["dropped_frames"]
    raise AssertionError("the driver did not report its counts on exit\n" + loop.log())


def run_case(tmp_path, xd, emulator_args=(), gains_files=(), firmware="c", form="graph", rate=RATE,
             driver_params=None):
    loop = ClosedLoop(str(ROOT), str(tmp_path), xd, stream_rate=rate, baud=115200,
                      emulator_args=("--firmware", firmware, *emulator_args), driver_params=driver_params,
                      controller_params_files=gains_files, form=form)
    try:
        t0 = loop.wait_closed()
        loop.run(DURATION)
        error = loop.final_error(DURATION)
        trace = loop.trace()
    finally:
        loop.stop()
    return loop, error, trace, t0


def within(error, band=BAND):
    return max(abs(e) for e in error) < band


def assert_the_link_carried_the_loop(loop, trace, t0, clean=True):
    from underact_board_driver.protocol import CMD_DRIVE
    frames, bad, dropped = driver_counts(loop)
    sent = len(trace.samples)
    if clean:
        # every frame the board streamed reached the driver (a few are in flight when it stops)
        assert bad == 0 and dropped == 0 and frames >= sent - 20, (frames, bad, dropped, sent)
    drives = [a for a in trace.applied if a.command == CMD_DRIVE and t0 <= a.t < t0 + DURATION]
    assert len(drives) > 0.5 * RATE * DURATION, f"only {len(drives)} commands reached the board in {DURATION:g} s"
    moved = max(abs(s.x[0]) + abs(s.x[2]) for s in trace.samples)
    assert moved > 0.5, "the arm never moved"


# Every case through the control process that `bringup --board` runs by default.  The node
# graph on this path (driver, controllers and supervisor as processes) is checked elsewhere:
# test_lockstep_runs_are_identical here runs it, tests/test_bringup.py takes x_d4 home through
# it, and tests/test_realtime_process.py checks that on board time both forms send the board
# the same duties.  (20 s of board time take 20 s through the graph and about 7 s through the
# control process.)
FORMS = {"xd1": "realtime", "xd2": "realtime", "xd3": "realtime", "xd4": "realtime"}


@pytest.mark.parametrize("case", list(PROTOTYPE_CASES))
def test_prototype_case_converges_through_the_board(tmp_path, case):
    loop, error, trace, t0 = run_case(tmp_path, PROTOTYPE_CASES[case], gains_files=[str(PROTOTYPE_GAINS)],
                                      form=FORMS[case])
    print(f"{case} ({FORMS[case]} form): through the board, prototype gains, e = ({error[0]:+.4f}, "
          f"{error[1]:+.4f}) rad at {DURATION:g} s")
    assert_the_link_carried_the_loop(loop, trace, t0)
    assert within(error), f"{case} ends at e = {error}, outside {BAND} rad"


def test_one_percent_corrupted_bytes_still_converge_and_are_counted(tmp_path):
    """With the gains tuned for the prototype (config/gains_prototype.yaml, wn 14 and 50 rad/s:
    through the board they end every case within 0.01 rad), x_d2, the elbow-only move, must
    still end within 0.05 rad when 1 % of the bytes are damaged in both directions."""
    # through the control process (bringup --board's default); the graph form's driver node meets
    # the same damage in test_lockstep_runs_are_identical, and both use one BoardSession
    loop, error, trace, t0 = run_case(tmp_path, PROTOTYPE_CASES["xd2"],
                                      emulator_args=("--flip-rate", "0.01", "--seed", "11"),
                                      gains_files=[str(PROTOTYPE_GAINS)], form="realtime")
    frames, bad, dropped = driver_counts(loop)
    print(f"1 % flipped bytes, x_d2, prototype gains: e = ({error[0]:+.4f}, {error[1]:+.4f}) rad; driver got "
          f"{frames} frames, {bad} bad, {dropped} dropped; {loop.emulator.summary()}")
    assert within(error), error
    # a 10-byte frame survives 1 % per-byte damage with probability 0.99^10 = 90.4 %: 9.6 % of
    # the frames are damaged; each is dropped (a gap in the sequence numbers), and counted as a
    # bad frame unless the damage hit its sync byte (then its bytes are skipped as garbage)
    sent = frames + dropped
    damaged = 1 - 0.99 ** 10
    assert 0.75 * damaged < dropped / sent < 1.25 * damaged, (dropped, sent)
    assert 0.65 * damaged < bad / sent < 1.25 * damaged, (bad, sent)
    host_bad = int(re.search(r"(\d+) with a bad CRC", loop.emulator.summary()).group(1))
    assert host_bad > 0                         # and host->board damage is caught by the board
    assert_the_link_carried_the_loop(loop, trace, t0, clean=False)


def test_lockstep_runs_are_identical(tmp_path):
    """Two runs of the same case through the board, with the same seeded 1 % byte damage,
    give the same arm trajectory to the last digit of the trace: nothing in the loop
    depends on how fast the processes run, nor on the emulator's endpoint (the first run
    is on a pty, the second on a Unix socket, board_emulator --socket)."""
    runs = []
    for k, endpoint in enumerate(("pty", "socket")):
        workdir = tmp_path / f"run{k}"
        workdir.mkdir()
        loop = ClosedLoop(str(ROOT), str(workdir), PROTOTYPE_CASES["xd3"], stream_rate=RATE, baud=115200,
                          emulator_args=("--flip-rate", "0.01", "--seed", "5"),
                          controller_params_files=[str(PROTOTYPE_GAINS)], endpoint=endpoint)
        try:
            t0 = loop.wait_closed()
            loop.run(2.0)
            trace = loop.trace()
        finally:
            loop.stop()
        runs.append([(round(s.t - t0, 6), s.x, s.duty) for s in trace.samples if t0 <= s.t <= t0 + 2.0])
    first, second = runs
    assert len(first) == len(second) >= int(2.0 * RATE)
    assert first == second
    assert max(abs(x[0]) for _, x, _ in first) > 0.3          # the arm moved: the comparison means something


def test_the_thesis_sample_time_on_the_thesis_line_with_compact_frames(tmp_path):
    """1/2048 s over 115200 baud, which only the compact frames carry (5 bytes each way,
    PROTOCOL.md): x_d2 through the control process and the C core must end within 0.05 rad,
    with 1 % of the bytes given a flipped bit in both directions, and the lockstep clock must
    never stall (after a damaged compact DRIVE the board relocks on a pair, and the emulator
    lets the period pass meanwhile)."""
    from underact_board_driver.protocol import CMD_DRIVE
    rate = 2048.0
    loop, error, trace, t0 = run_case(tmp_path, PROTOTYPE_CASES["xd2"],
                                      emulator_args=("--flip-rate", "0.01", "--seed", "3"),
                                      gains_files=[str(PROTOTYPE_GAINS)], form="realtime", rate=rate,
                                      driver_params={"frame_set": "compact"})
    frames, bad, dropped = driver_counts(loop)
    print(f"x_d2 at 2048 Hz over 115200 baud, compact frames, 1 % flipped bytes: e = ({error[0]:+.4f}, "
          f"{error[1]:+.4f}) rad; driver got {frames} frames, {bad} bad, {dropped} dropped; {loop.emulator.summary()}")
    assert within(error), error
    assert any("board streams compact frames: 2048 Hz at 115200 baud" in line
               for line in loop.group.lines.get("control_loop", []))
    samples = [s for s in trace.samples if t0 < s.t <= t0 + DURATION]     # t0: the switch to compact frames
    assert len(samples) >= DURATION * rate - 1
    assert all(abs(b.t - a.t - 1.0 / rate) < 2e-6 for a, b in zip(samples, samples[1:]))
    # a 5-byte frame survives 1 % per-byte damage with probability 0.99^5 = 95.1 %
    damaged = 1 - 0.99 ** 5
    sent = frames + dropped
    assert 0.75 * damaged < dropped / sent < 1.25 * damaged, (dropped, sent)
    drives = [a for a in trace.applied if a.command == CMD_DRIVE and t0 <= a.t < t0 + DURATION]
    # ... and of the DRIVEs about as many: lost to damage, or taken late in a pair after it
    assert 0.85 * rate * DURATION < len(drives) < 0.98 * rate * DURATION, len(drives)
    assert "0 lockstep timeouts" in loop.emulator.summary()
