"""The normal closed loop stays clear of the board driver's safety limits.

Three prototype cases (the prototype gains of config/gains_prototype.yaml, 1 kHz over
115200 baud) run through board_emulator + board_driver + controllers + supervisor, in
lockstep (board time: the verdict does not depend on how busy the machine is), for the first
DURATION s of board time: the move, where the speeds and the torque peak.  xd1 moves the
shoulder only, xd2 the elbow only (the largest speeds and torque), xd3 both; xd4, with the elbow
the other way, peaks as xd3 does and is left out to keep the module short (each
case costs about 10 s of wall time, most of it starting the processes).  Asserted per case:
- every safety counter of the driver is 0: implausible frames, re-zeroes while running,
  commands beyond max_command (refused), blind spells, rate mismatches, host->board failures;
- the arm's peak true joint speeds (the emulator's trace) stay under the plausibility limits
  of config/board_driver.yaml, and the peak torque command under its max_command.
Clamping a command to torque_limit is normal operation on the large moves and is not asserted.
"""
import math
import re
from pathlib import Path

import pytest
import yaml

pytest.importorskip("rclpy")

from underact_core.cases import PROTOTYPE_CASES      # noqa: E402
from underact_testing.board import ClosedLoop        # noqa: E402

pytestmark = [pytest.mark.graph, pytest.mark.pty]

ROOT = Path(__file__).resolve().parents[1]
PROTOTYPE_GAINS = ROOT / "config" / "gains_prototype.yaml"
DRIVER_CONFIG = ROOT / "config" / "board_driver.yaml"
DURATION = 3.0       # s of board time
CASES = ("xd1", "xd2", "xd3")
STOPPED = re.compile(r"stopped: .*?; (\d+) frames, .*?safety: (\d+) implausible frames, (\d+) re-zeroes while "
                     r"running, (\d+) commands beyond max_command, (\d+) clamped \(peak ([0-9.]+) N m\), (\d+) blind "
                     r"spells, (\d+) rate mismatches, (\d+) host->board failures")
COUNTS = ("frames", "implausible_frames", "rezeroes_running", "commands_refused", "commands_clamped", "peak_command",
          "blind_spells", "rate_mismatches", "host_link_failures")
SAFETY_COUNTERS = ("implausible_frames", "rezeroes_running", "commands_refused", "blind_spells", "rate_mismatches",
                   "host_link_failures")


def driver_limits() -> dict:
    """The limits config/board_driver.yaml gives the driver: speeds in rad/s, max_command in N m."""
    with open(DRIVER_CONFIG) as f:
        params = yaml.safe_load(f)["board_driver"]["ros__parameters"]
    plausibility = params["plausibility"]
    return {"speed_shoulder": plausibility["free_run_rpm"] * 2.0 * math.pi / 60.0 * plausibility["speed_margin"],
            "speed_elbow": plausibility["elbow_speed"], "max_command": params["max_command"]}


def driver_counts(loop) -> dict:
    line = next((m for m in map(STOPPED.search, reversed(loop.group.lines.get("board_driver", []))) if m), None)
    assert line is not None, "the driver did not report its safety counters on exit\n" + loop.log()
    return {k: float(v) if k == "peak_command" else int(v) for k, v in zip(COUNTS, line.groups())}


@pytest.mark.parametrize("case", CASES)
def test_the_prototype_case_stays_clear_of_every_safety_limit(tmp_path, case):
    limits = driver_limits()
    loop = ClosedLoop(str(ROOT), str(tmp_path), PROTOTYPE_CASES[case], controller_params_files=[str(PROTOTYPE_GAINS)],
                      clock="lockstep")
    try:
        loop.wait_closed()
        loop.run(DURATION)
        trace = loop.trace()
    finally:
        loop.stop()
    counts = driver_counts(loop)
    peak_shoulder = max(abs(s.x[1]) for s in trace.samples)
    peak_elbow = max(abs(s.x[3]) for s in trace.samples)
    print(f"{case}: peak speeds {peak_shoulder:.1f} / {limits['speed_shoulder']:.1f} rad/s (shoulder), "
          f"{peak_elbow:.1f} / {limits['speed_elbow']:.1f} rad/s (elbow); peak command {counts['peak_command']:.2f} / "
          f"{limits['max_command']:g} N m; {counts}")
    assert counts["frames"] >= 0.9 * DURATION * 1000.0, counts        # the loop ran for the whole window
    assert {k: counts[k] for k in SAFETY_COUNTERS} == dict.fromkeys(SAFETY_COUNTERS, 0)
    assert 1.0 < peak_shoulder + peak_elbow                            # the arm moved: the peaks mean something
    assert peak_shoulder < limits["speed_shoulder"] and peak_elbow < limits["speed_elbow"]
    assert 0.0 < counts["peak_command"] < limits["max_command"]
