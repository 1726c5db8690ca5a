"""The closed loop on the hardware path: board_emulator <-> board_driver <-> controllers <-> supervisor.

Each thesis prototype case starts from rest at 0 (incremental encoders) and runs 20 s in
real time at 1 kHz over 115200 baud; the arm's true state comes from the emulator's trace.

The requirement is that each case ends within 0.05 rad of its target on both joints.  The
same controllers on the ideal plant (underact_core.closed_loop.simulate, Table 5.1 arm,
1 kHz, exact state) do not all meet it with the thesis gains: the switched loop slides
slowly along E1 = E2.  So the judgement is: if the ideal loop meets the requirement, the
hardware loop must too (the driver must not cost the controller its result); if the ideal
loop misses it and the hardware loop misses it too, that is the controller's finding,
reported as an expected failure with both figures, not a defect of the hardware path.
"""
import os
from pathlib import Path

import pytest

pytest.importorskip("rclpy")

from underact_board_driver.harness import ClosedLoop      # noqa: E402
from underact_core.closed_loop import Rates, simulate     # noqa: E402
from underact_core.model import PROTOTYPE_ARM             # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
RATE = 1000.0
DURATION = 20.0
BAND = 0.05
CASES = {"x_d1": (2.0, 0.0, 0.0, 0.0), "x_d2": (0.0, 0.0, 1.5, 0.0),
         "x_d3": (1.0, 0.0, -1.0, 0.0), "x_d4": (1.0, 0.0, 1.0, 0.0)}


def ideal_final_error(xd):
    tr = simulate(PROTOTYPE_ARM, (0.0, 0.0, 0.0, 0.0), xd, DURATION, Rates(RATE, RATE))
    x = tr.x[-1]
    return (xd[0] - x[0], xd[2] - x[2])


def driver_counts(loop):
    """bad frames and dropped frames from the driver's last log line."""
    import re
    for line in reversed(loop.group.lines.get("board_driver", [])):
        m = re.search(r"stopped: .*?; (\d+) frames, (\d+) bad, (\d+) dropped", line)
        if m:
            return tuple(int(v) for v in m.groups())
    raise AssertionError("the driver did not report its counts on exit\n" + loop.log())


def run_case(tmp_path, xd, emulator_args=()):
    loop = ClosedLoop(str(ROOT), str(tmp_path), xd, stream_rate=RATE, baud=115200, emulator_args=emulator_args)
    try:
        loop.wait_closed()
        loop.run(DURATION)
        error = loop.final_error(DURATION)
        trace = loop.trace()
    finally:
        loop.stop()
    return loop, error, trace


def within(error):
    return max(abs(e) for e in error) < BAND


@pytest.mark.parametrize("case", list(CASES))
def test_prototype_case_converges_through_the_board(tmp_path, case):
    xd = CASES[case]
    loop, error, trace = run_case(tmp_path, xd)
    moved = max(abs(s.x[0]) + abs(s.x[2]) for s in trace.samples)
    assert moved > 0.5, "the arm never moved"
    figures = f"{case}: hardware loop ends at e = ({error[0]:+.3f}, {error[1]:+.3f}) rad"
    print(figures)
    if within(error):
        return
    ideal = ideal_final_error(xd)
    figures += f", ideal in-process loop at ({ideal[0]:+.3f}, {ideal[1]:+.3f}) rad"
    if within(ideal):
        pytest.fail(f"{figures}: the controller converges on the ideal plant but not through the board")
    pytest.xfail(f"{figures}: the thesis gains on the Table 5.1 arm do not reach {BAND} rad in {DURATION:g} s "
                 f"even on the ideal plant")


def test_one_percent_corrupted_bytes_still_converge_and_are_counted(tmp_path):
    xd = CASES["x_d1"]
    loop, error, trace = run_case(tmp_path, xd, emulator_args=("--flip-rate", "0.01", "--seed", "11"))
    frames, bad, dropped = driver_counts(loop)
    print(f"1 % flipped bytes: e = ({error[0]:+.3f}, {error[1]:+.3f}) rad; driver got {frames} frames, "
          f"{bad} bad, {dropped} dropped; emulator: {loop.emulator.summary()}")
    assert within(error), error
    # a 10-byte frame survives 1 % per-byte damage with probability 0.99^10 = 90.4 %: 9.6 % of
    # the frames are damaged; each is dropped (a gap in the sequence numbers), and counted as a
    # bad frame unless the damage hit its sync byte (then its bytes are skipped as garbage)
    sent = frames + dropped
    damaged = 1 - 0.99 ** 10
    assert 0.75 * damaged < dropped / sent < 1.25 * damaged, (dropped, sent)
    assert 0.65 * damaged < bad / sent < 1.25 * damaged, (bad, sent)
    import re
    host_bad = int(re.search(r"(\d+) with a bad CRC", loop.emulator.summary()).group(1))
    assert host_bad > 0                         # and host->board damage is caught by the board
