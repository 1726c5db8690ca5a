"""`study controllers`: the four controllers on a case, its table, JSON and bad options."""
import json

import pytest

from underact_experiments.cli import main

pytestmark = pytest.mark.slow


def test_controllers_study_runs_every_controller_and_writes_its_json(tmp_path, capsys):
    out = tmp_path / "controllers.json"
    assert main(["controllers", "--cases", "x3", "--duration", "2", "--draws", "2", "--robust-duration", "2",
                 "--workers", "0", "--out", str(out)]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    summary = json.loads(lines[-1])
    runs = {(r["conditions"], r["controller"]): r for r in summary["runs"]}
    assert set(runs) == {(s, c) for s in ("thesis", "realistic") for c in ("thesis", "improved", "rollout", "optimal")}
    optimal = runs[("realistic", "optimal")]
    assert optimal["switches"] == 0 and optimal["settling"] is not None and optimal["settling"] <= 3.0
    assert max(optimal["final"]) <= 0.005 and optimal["peak_torque"] <= 1.41
    assert set(summary["robust_share"]["realistic"]) == {"thesis", "improved", "optimal", "rollout"}
    assert summary["robust_share"]["realistic"]["rollout"] is None        # --rollout-draws 0
    assert json.loads(out.read_text())["runs"] == summary["runs"]


@pytest.mark.parametrize("argv, word", [
    (["--cases", "x9"], "unknown case"), (["--draws", "2", "--rollout-draws", "3"], "--rollout-draws"),
    (["--duration", "0"], "--duration"), (["--workers", "-1"], "--workers"),
])
def test_controllers_study_bad_options_are_one_line(argv, word, capsys):
    assert main(["controllers", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert word in err and len(err.splitlines()) == 1
