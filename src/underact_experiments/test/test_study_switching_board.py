"""`study switching-board` drives both rules through `bringup --board --emulate` (lockstep, board
time) and reports each run from its own recording: a short run of xd1 per rule."""
import json

import pytest

pytest.importorskip("rclpy")

from underact_core.cases import PROTOTYPE_CASES     # noqa: E402
from underact_experiments import cli                # noqa: E402

pytestmark = [pytest.mark.graph, pytest.mark.pty]


def test_switching_board_reports_both_rules_from_their_recordings(capsys):
    assert cli.main(["switching-board", "--cases", "xd1", "--duration", "1.5"]) == 0
    line = capsys.readouterr().out.strip().splitlines()[-1]
    summary = json.loads(line)
    assert list(summary) == ["xd1"] and list(summary["xd1"]) == ["thesis", "improved"]
    for rule, r in summary["xd1"].items():
        assert list(r) == ["final", "switches", "settling"], rule
        e1, e2 = r["final"]
        # 1.5 s into the 2 rad shoulder move (the recording is of the encoder angles): most of
        # the way there, and the elbow, which starts on target, kept near it
        assert 0.0 <= e1 < 0.25 * PROTOTYPE_CASES["xd1"][0] and 0.0 <= e2 < 0.2, (rule, r)
        assert isinstance(r["switches"], int) and r["switches"] > 0
