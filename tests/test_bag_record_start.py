"""`bringup --record` in real time loses nothing of the run: the plant starts when the
recorder has matched a writer on every topic it records (its ready_topics barrier, in both
clock modes), so the bag has every sample the plant published, from the first one, and the
controllers' answers from the first sample on.  Counts, not timing: the verdicts do not
depend on how busy the machine is."""
import json
import subprocess

import pytest

from underact_bringup.processes import executable_path, graph_environment

pytestmark = pytest.mark.graph


def stamps(bag, topic):
    from underact_bag.reader import iter_decoded
    return [m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec for _, _, _, m in iter_decoded(str(bag), [topic])]


def test_a_recorded_realtime_clock_graph_run_has_every_sample_from_sample_0(tmp_path):
    bag, timing = tmp_path / "run", tmp_path / "timing.json"
    result = subprocess.run([executable_path("underact_bringup", "bringup"), "--clock-mode", "realtime",
                             "--duration", "3", "--record", str(bag), "--timing-report", str(timing)],
                            capture_output=True, text=True, timeout=600, env=graph_environment())
    assert result.returncode == 0, (result.stdout[-3000:], result.stderr)
    published = json.loads(timing.read_text())["samples"]      # the plant's count of samples it published
    assert published == 301                                     # 3 s at 100 Hz, and the last one
    states = stamps(bag, "/joint_states")
    assert len(states) == published and len(set(states)) == published and states == sorted(states)
    # each controller's command carries the stamp of the state it answers: the first one recorded
    # answers the first sample, so the recorder had those topics from the run's start too
    for which in (1, 2):
        answered = stamps(bag, f"/controller{which}/command")
        assert answered and answered[0] == states[0], (which, answered[:1], states[:1])
        assert set(answered) <= set(states)
