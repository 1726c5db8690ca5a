"""The conftest's safety net: a process a test module left running in this run's domain is
found and killed; another domain's, or another workspace's, is left alone."""
import os
import subprocess
import sys
import time

import pytest

from underact_testing.domain import processes_in_this_domain, stop_leftover_processes

pytestmark = pytest.mark.graph


def sleeper(tmp_path, domain, name):
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    script = tmp_path / name / "install" / "node.py"     # an installed program's path names it
    script.parent.mkdir(parents=True)
    script.write_text("import time\ntime.sleep(120)\n")
    return subprocess.Popen([sys.executable, str(script)], env=env)


def test_a_leftover_in_this_domain_is_found_and_killed_and_others_are_not(tmp_path):
    ours = int(os.environ["ROS_DOMAIN_ID"])
    mine = sleeper(tmp_path, ours, "ws")
    other_domain = sleeper(tmp_path, ours + 101, "ws_other_domain")   # outside the claimed 1..100
    try:
        time.sleep(0.2)
        install = str(tmp_path / "ws" / "install")
        found = [pid for pid, _ in processes_in_this_domain(install)]
        assert found == [mine.pid]
        assert processes_in_this_domain(str(tmp_path / "elsewhere" / "install")) == []
        assert [pid for pid, _ in stop_leftover_processes(install)] == [mine.pid]
        assert mine.wait(10) == -9
        assert other_domain.poll() is None
    finally:
        for proc in (mine, other_domain):
            if proc.poll() is None:
                proc.kill()
            proc.wait()
