"""The wiring faults of a first bring-up, played by the emulated board, caught by S6.

Each fault runs x_d1 (the shoulder's 2 rad move) with the prototype gains through the
realtime control process (hardware board: what `bringup --board --emulate` runs) against
board_emulator on the lockstep clock, so the verdicts are in board time and do not depend
on machine load.  Within 0.5 s of board time after the fault takes effect the board must
get a DRIVE without ENABLE, no ENABLE after it, the bridge off in the board's own frames,
and the control process's log must name the fault.
"""
from pathlib import Path

import pytest

pytestmark = [pytest.mark.graph, pytest.mark.pty]

pytest.importorskip("rclpy")

from underact_board_driver.protocol import CMD_DRIVE, DRIVE_ENABLE, FLAG_ENABLED   # noqa: E402
from underact_core.cases import PROTOTYPE_CASES                                   # noqa: E402
from underact_testing.board import ClosedLoop                                     # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
PROTOTYPE_GAINS = ROOT / "config" / "gains_prototype.yaml"
RATE = 1000.0
REACTION = 0.5          # s of board time from the fault to the motor off
RUN = 1.5               # s of board time after the loop closed

FAULTS = {
    "frozen encoder": (("--freeze-encoder", "0.3"), "freeze-encoder", "shoulder encoder frozen"),
    "reversed motor": (("--reverse-motor",), "reverse-motor", "shoulder does not follow the applied torque"),
    "duty not applied": (("--ignore-duty", "1800", "--ignore-duty-after", "0.3"), "ignore-duty",
                         "not applying the DRIVE frames"),
}


@pytest.mark.parametrize("fault", list(FAULTS))
def test_a_wiring_fault_has_the_motor_off_and_is_named(tmp_path, fault):
    args, name, words = FAULTS[fault]
    loop = ClosedLoop(str(ROOT), str(tmp_path), PROTOTYPE_CASES["xd1"], stream_rate=RATE, baud=115200,
                      emulator_args=("--firmware", "python", *args), controller_params_files=[str(PROTOTYPE_GAINS)],
                      form="realtime")
    try:
        closed = loop.wait_closed()
        loop.run(RUN)
        trace = loop.trace()
    finally:
        loop.stop()
    log = loop.log()
    took = [t for t, n in trace.wiring if n == name]
    assert took, f"the emulator never applied {name}\n{log}"
    # the fault acts from when it takes effect and the motor is driven (the swapped leads are
    # there from power-up, the loop closes after the handshake)
    start = max(took[0], closed)
    drives = [a for a in trace.applied if a.command == CMD_DRIVE]
    before = [a for a in drives if a.t <= start]
    assert any(a.flags & DRIVE_ENABLE and a.duty != 0 for a in before), "the motor was never driven before the fault"
    off = next((a.t for a in drives if a.t > start and not a.flags & DRIVE_ENABLE), None)
    assert off is not None and off - start <= REACTION, f"motor not off within {REACTION} s: {off} vs {start}\n{log}"
    after = [a for a in drives if a.t >= off]
    assert after and not any(a.flags & DRIVE_ENABLE for a in after), "ENABLE again after the fault"
    assert trace.samples[-1].t > off + 0.5                   # the run went on with the motor off
    latched = [s for s in trace.samples if s.t > off]
    assert latched and all(not s.flags & FLAG_ENABLED and s.duty == 0 for s in latched)
    lines = loop.group.lines.get("control_loop", [])
    assert any(words in line for line in lines), f"no log line names the fault ({words!r})\n{log}"
    print(f"{fault}: takes effect at {start:.3f} s of board time, motor off at {off:.3f} s "
          f"({(off - start) * 1000:.0f} ms later)")
