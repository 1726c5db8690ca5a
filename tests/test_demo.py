"""`demo` (what `make demo` runs) records its run, analyses it and says where things are."""
import os
import subprocess

import pytest

from underact_bringup.processes import executable_path, graph_environment

pytestmark = pytest.mark.graph


def test_demo_records_analyses_and_reports(tmp_path):
    bag = tmp_path / "demo.mcap"
    result = subprocess.run([executable_path("underact_bringup", "demo"), "--duration", "2", "--quiet",
                             "--bag", str(bag)], capture_output=True, text=True, timeout=120, env=graph_environment())
    assert result.returncode == 0, result.stdout + result.stderr
    out = result.stdout
    for joint in ("shoulder", "elbow"):
        assert joint in out
    assert "settling band +-0.05 rad" in out and "switches" in out and "max |torque|" in out
    assert bag.exists() and bag.stat().st_size > 0
    listed = [line.split(None, 1)[1] for line in out.splitlines() if line.split(":")[0] in
              ("json", "markdown", "angles", "velocities", "torque", "active")]
    assert len(listed) == 6 and all(os.path.exists(p) for p in listed)


def test_demo_rejects_an_unknown_case():
    result = subprocess.run([executable_path("underact_bringup", "demo"), "--case", "x9"],
                            capture_output=True, text=True, timeout=30, env=graph_environment())
    assert result.returncode == 2 and "invalid choice: 'x9'" in result.stderr and "Traceback" not in result.stderr
