"""The realtime control process on a full disk: it refuses to start below its min_free_mb
(the parameter its message names), and when the disk fills during a run it says so at
once in one ERROR line, keeps its bag valid with every sample up to the stop, runs on with
the motor as before, and the bringup's exit status says the recording was cut short."""
import re
import subprocess

import pytest

from underact_bringup.processes import executable_path, graph_environment
from tiny_disk import tmpfs

pytestmark = [pytest.mark.graph, pytest.mark.slow]


def test_a_disk_that_fills_mid_run_stops_the_recording_at_once_and_the_exit_status_says_so(tmp_path):
    with tmpfs(tmp_path / "tiny", "17m") as disk:          # 1 MiB above the 16 MiB floor
        bag = disk / "run.mcap"
        result = subprocess.run([executable_path("underact_bringup", "bringup"), "--form", "realtime",
                                 "--duration", "150", "--record", str(bag)],
                                capture_output=True, text=True, timeout=900, env=graph_environment())
        out, err = result.stdout, result.stderr
        assert result.returncode == 1, (out[-3000:], err)
        assert "Traceback" not in out + err
        assert err.splitlines() == ["bringup: control_loop exited with code 3: its recording was cut short; "
                                 "stopping the graph"], err
        loop = [line for line in out.splitlines() if line.startswith("[control_loop] ")]
        errors = [i for i, line in enumerate(loop) if "[ERROR]" in line]
        # one ERROR line, when it happened: before the loop's end (its timing line), not only after
        (at,) = errors
        assert "recording stopped (noticed at sample " in loop[at] and "the run goes on" in loop[at], loop[at]
        assert "KiB left on the disk of" in loop[at], loop[at]
        noticed = int(re.search(r"noticed at sample (\d+)", loop[at]).group(1))
        assert noticed < 15000
        assert at < next(i for i, line in enumerate(loop) if "timing: " in line)
        # the run went on with the motor as before: every sample, then motor off
        assert any("stopped after 15000 samples: motor off (torque 0)" in line for line in loop), loop[-5:]
        # the bag is valid (summary, indexes) and holds every sample from 0 up to the stop, without a gap
        from underact_bag.reader import bag_info, iter_decoded
        info = bag_info(str(bag))
        stamps = [m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
                  for _, _, _, m in iter_decoded(str(bag), ["/joint_states"])]
        assert info.topics["/joint_states"]["count"] == len(stamps)
        assert 1000 < len(stamps) < 15001, len(stamps)
        assert stamps == [k * 10_000_000 for k in range(len(stamps))]
        assert len(stamps) <= noticed + 1
        # and the run still ends with its figures, from every sample (the recording was not needed)
        assert "figures of the run (from every sample of the control process):" in out
        assert f"bag:       {bag} (cut short: only " in out


def test_below_min_free_mb_at_start_the_message_names_a_parameter_that_exists(tmp_path):
    with tmpfs(tmp_path / "tiny", "4m") as disk:
        def control_loop(*params):
            cmd = [executable_path("underact_realtime", "control_loop"), "--ros-args", "--params-file",
                   str(short_run(tmp_path)), "-p", f"record:={disk / 'run.mcap'}", *params]
            return subprocess.run(cmd, capture_output=True, text=True, timeout=300, env=graph_environment())
        refused = control_loop()
        assert refused.returncode == 2, refused.stderr
        assert "Traceback" not in refused.stderr
        (line,) = [line for line in refused.stderr.splitlines() if not line.startswith("[INFO]")]
        assert re.fullmatch(r"error: only \d+ KiB free in \S+, need at least 16384 KiB \(parameter min_free_mb\)",
                            line), line
        assert not list(disk.iterdir())          # nothing left behind
        # the parameter it names: 1 MiB lets it record
        ran = control_loop("-p", "min_free_mb:=1.0")
        assert ran.returncode == 0, ran.stderr[-2000:]
        assert (disk / "run.mcap").stat().st_size > 0


def short_run(tmp_path):
    """A params file for a 0.5 s simulated run of the control process."""
    path = tmp_path / "short.yaml"
    path.write_text("plant_simulator:\n  ros__parameters:\n    duration: 0.5\n")
    return path
