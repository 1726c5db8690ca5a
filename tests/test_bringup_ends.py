"""How a bringup run ends: a node that dies is named in one line, the rest stops in its staged
order and the exit status says so; every run ends with its figures."""
import os
import re
import signal
import subprocess
import time

import pytest

from underact_bringup.processes import executable_path, graph_environment
from underact_testing.domain import process_alive

pytestmark = [pytest.mark.graph, pytest.mark.pty]


def bringup(*args, env=None):
    return subprocess.Popen([executable_path("underact_bringup", "bringup"), *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=graph_environment(env))


@pytest.mark.parametrize("args, victim, started", [
    # the realtime form on the simulator, run until stopped: the control process dies
    (("--form", "realtime", "--duration", "0"), "control_loop", "sim hardware at"),
    # the graph form on the emulated board, until stopped: a controller dies mid-run
    (("--form", "graph", "--emulate", "--prototype-case", "xd1", "--duration", "0"), "controller1",
     "graph matched; opening the port"),
])
def test_a_node_killed_by_sigkill_is_named_and_the_rest_stops_motor_first(tmp_path, args, victim, started):
    if "--emulate" in args:
        args = ("--board", str(tmp_path / "board"), *args)
    proc = bringup(*args)
    pids, lines = {}, []
    deadline = time.monotonic() + 120
    try:
        while time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line:
                break
            lines.append(line)
            m = re.match(r"\[bringup\] started (\S+) \(pid (\d+)\)", line)
            if m:
                pids[m.group(1)] = int(m.group(2))
            if started in line:
                break
        assert victim in pids and started in lines[-1], "".join(lines)[-3000:]
        time.sleep(0.5)          # the run is under way (lockstep: nothing here depends on how far)
        os.kill(pids[victim], signal.SIGKILL)
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        for pid in pids.values():
            if process_alive(pid):
                os.kill(pid, signal.SIGKILL)
    out = "".join(lines) + out
    assert proc.returncode == 1, (out[-3000:], err)
    assert "Traceback" not in out + err
    suffix = "" if victim == "control_loop" else " before the run ended"     # the run's own node, or another
    assert err.splitlines()[0] == f"bringup: {victim} was killed by SIGKILL{suffix}; stopping the graph", err
    assert len(err.splitlines()) == 1, err                 # the others stopped cleanly: nothing more to say
    assert not [label for label, pid in pids.items() if process_alive(pid)]
    if "--emulate" in args:
        # the staged stop: the driver first (duty 0, bridge disabled), then the emulator, which heard it
        assert re.search(r"\[board_emulator\] .*stopped: bridge disabled, duty 0", out), out[-3000:]


def test_every_run_ends_with_its_figures_and_the_bag_they_match(tmp_path):
    """`bringup --board X --emulate --prototype-case xd4 --duration 3` (the realtime form on
    board time) ends with the figures block of `make demo`, computed by the control process
    from every sample it took; its recording, analysed by underact_bag.analysis, gives the
    same figures.  The graph form, recording nothing, gets its figures from a recorder the
    bringup adds, and leaves no bag behind."""
    from underact_bag.analysis import analyze
    from underact_core.metrics import format_figures
    bag = tmp_path / "xd4.mcap"
    proc = bringup("--board", str(tmp_path / "board"), "--emulate", "--prototype-case", "xd4", "--duration", "3",
                   "--record", str(bag))
    out, err = proc.communicate(timeout=600)
    assert proc.returncode == 0, (out[-3000:], err)
    tail = out[out.rindex("figures of the run (from every sample of the control process):"):].splitlines()
    report = analyze(str(bag), figures=False)
    assert tail[1:6] == format_figures(report).splitlines(), (tail, format_figures(report))
    assert tail[6] == f"bag:       {bag}"
    # the final error is the recording's last sample against x_d4 = [1, 0, 1, 0], which the arm
    # has come most of the way to from rest at 0 in 3 s of board time
    from underact_bag.reader import iter_decoded
    *_, (_, _, _, last) = iter_decoded(str(bag), ["/joint_states"])
    final = {name: j["final_error"] for name, j in report["joints"].items()}
    assert final == {"shoulder": abs(1.0 - last.position[0]), "elbow": abs(1.0 - last.position[1])}
    assert final["shoulder"] < 0.5 and final["elbow"] < 0.5, final
    assert report["duration_s"] == pytest.approx(2.999) and report["switches"] > 0     # 3000 samples at 1 kHz

    scratch = tmp_path / "tmp"           # the bringup's temporary files go here (TMPDIR)
    scratch.mkdir()
    proc = bringup("--case", "x1", "--duration", "2", env={**os.environ, "TMPDIR": str(scratch)})
    out, err = proc.communicate(timeout=600)
    assert proc.returncode == 0, (out[-3000:], err)
    block = out[out.rindex("figures of the run (from joint_states, torque_command and the active controller"):]
    lines = block.splitlines()
    assert lines[2].split()[0] == "joint" and lines[3].split()[0] == "shoulder" and lines[4].split()[0] == "elbow"
    assert "bag:" not in block
    assert not [n for n in os.listdir(scratch) if n.startswith("underact-bringup-")], os.listdir(scratch)
