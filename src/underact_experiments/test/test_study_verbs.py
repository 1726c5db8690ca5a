"""The in-process study verbs (switching, convergence, outer-loop, prototype-gains,
compact-frame) on tiny arguments: each prints its JSON last line with its named keys, and the
figures are those of the runs it names; bad arguments of every verb give one line, exit 2."""
import json
import subprocess
import sys
from pathlib import Path

import pytest

from underact_core.cases import PROTOTYPE_CASES, THESIS_CASES
from underact_core.closed_loop import Rates, simulate
from underact_core.conditions import REALISTIC
from underact_core.control_laws import PROTOTYPE_GAINS, THESIS_GAINS, pd_gains
from underact_core.metrics import both_joints_settling_time
from underact_core.model import PROTOTYPE_ARM, SIMULATION_ARM
from underact_experiments import cli

pytestmark = pytest.mark.unit

ROOT = Path(__file__).resolve().parents[3]
ORIGIN = (0.0, 0.0, 0.0, 0.0)
ROW_KEYS = {"case", "control_rate", "conditions", "rule", "final", "switches", "settling", "model_error"}


def last_json(capsys) -> tuple:
    """(the JSON of stdout's last line, that line)."""
    line = capsys.readouterr().out.strip().splitlines()[-1]
    return json.loads(line), line


def test_switching_writes_every_pd_run_as_a_row_and_its_summary_is_those_rows(tmp_path, capsys):
    argv = ["switching", "--cases", "x1", "--duration", "0.3", "--workers", "0", "--out", str(tmp_path)]
    assert cli.main(argv) == 0
    summary, line = last_json(capsys)
    assert line.startswith('{"x1": {"thesis": {"final": [')           # the keys in the order they were named
    assert list(summary) == ["x1"] and list(summary["x1"]) == ["thesis", "improved"]
    assert list(summary["x1"]["thesis"]) == ["final", "switches", "settling"]
    with open(tmp_path / "switching.json") as f:
        data = json.load(f)
    assert set(data) == {"command", "runs"}
    assert data["command"] == "ros2 run underact_experiments study " + " ".join(argv)
    runs = data["runs"]
    # x1 at 100 Hz: exact and model error, under both condition sets, three rules
    assert len(runs) == 2 * 2 * 3 and all(set(r) == ROW_KEYS for r in runs)
    assert {(r["conditions"], r["rule"], r["model_error"]) for r in runs} == {
        (c, rule, e) for c in ("thesis", "realistic") for rule in ("thesis", "improved", "rollout") for e in (False, True)}
    assert all(r["case"] == "x1" and r["control_rate"] == 100.0 and len(r["final"]) == 2 for r in runs)

    def row(rule):
        return next({k: r[k] for k in ("final", "switches", "settling")} for r in runs
                    if r["conditions"] == "realistic" and r["rule"] == rule and not r["model_error"])
    assert summary["x1"] == {"thesis": row("thesis"), "improved": row("rollout")}
    # and a row is the run it names: eq. 3.37 on x1 under `realistic`, settling by underact_core.metrics
    tr = simulate(SIMULATION_ARM, THESIS_CASES["x1"], ORIGIN, 0.3, **pd_gains(THESIS_GAINS),
                  **REALISTIC.simulate_kwargs(100.0))
    settling = both_joints_settling_time(tr.t, tr.x, ORIGIN)
    assert row("thesis") == {"final": [round(abs(tr.x[-1][0]), 5), round(abs(tr.x[-1][2]), 5)],
                             "switches": tr.switches, "settling": None if settling is None else round(settling, 3)}


def test_convergence_names_its_keys_and_reports_every_case(capsys):
    assert cli.main(["convergence", "--duration", "0.5", "--physics-rates", "1000", "2000",
                     "--control-rates", "100"]) == 0
    summary, _ = last_json(capsys)
    assert list(summary) == ["max_spread_rad", "default_physics_hz", "thesis_ss_error", "improved"]
    assert summary["default_physics_hz"] == 1000.0
    assert 0.0 <= summary["max_spread_rad"] < 0.01           # the stick-slip law hardly moves with the step
    assert set(summary["thesis_ss_error"]) == set(summary["improved"]) == set(THESIS_CASES)
    assert all(set(v) == {"final", "switches"} for v in summary["improved"].values())


def test_outer_loop_reports_each_loop_on_each_case(capsys):
    assert cli.main(["outer-loop", "--duration", "0.5"]) == 0
    summary, _ = last_json(capsys)
    assert summary["duration"] == 0.5
    assert list(summary["loops"])[0] == "PD (thesis)" and len(summary["loops"]) == 6
    for cells in summary["loops"].values():
        assert set(cells) == set(THESIS_CASES)
        assert all(set(c) == {"final", "settling", "switches"} and c["final"] >= 0.0 for c in cells.values())


def test_prototype_gains_at_wn_14_and_50_are_the_prototype_gains(capsys):
    assert cli.main(["prototype-gains", "--duration", "0.2", "--wn", "14", "50"]) == 0
    summary, _ = last_json(capsys)
    assert summary["duration"] == 0.2 and len(summary["gains"]) == 1
    cell = summary["gains"][0]
    assert (cell["wn1"], cell["wn2"]) == (14.0, 50.0) and set(cell["final"]) == set(PROTOTYPE_CASES)
    xd = PROTOTYPE_CASES["xd2"]
    tr = simulate(PROTOTYPE_ARM, ORIGIN, xd, 0.2, Rates(1000.0, 1000.0), **pd_gains(PROTOTYPE_GAINS))
    assert cell["final"]["xd2"] == round(max(abs(tr.x[-1][0] - xd[0]), abs(tr.x[-1][2] - xd[2])), 5)


def test_compact_frame_detects_every_error_of_up_to_three_bits(capsys):
    assert cli.main(["compact-frame", "--frames", "500", "--exhaustive-frames", "1", "--byte-trials", "5"]) == 0
    summary, _ = last_json(capsys)
    assert summary["board_undetected_1to3_bit"] == 0 and summary["host_undetected_1to3_bit"] == 0
    assert 0.0 <= summary["board_undetected_4_bit_share"] < 0.01
    flip = summary["compact_flip1pct"]
    assert flip["frames"] == 500 and flip["undetected"] == 0 and flip["lost"] >= flip["damaged"] > 0
    for key in ("compact_lost_byte", "compact_inserted_byte", "compact_lost_byte_step_check",
                "compact_inserted_byte_step_check"):
        assert summary[key]["cases"] == 5 * 5
    assert "seconds" in summary


@pytest.mark.parametrize("argv, words", [
    (["switching", "--cases", "x9"], "unknown case"),
    (["switching", "--variants", "--grid"], "give one"),
    (["switching", "--variants", "--out", "somewhere"], "default study"),
    (["switching", "--duration", "abc"], "invalid float value"),
    (["switching", "--workers", "-1"], "--workers"),
    (["convergence", "--physics-rates", "2000", "1000"], "ascending"),
    (["convergence", "--control-rates", "0"], "--control-rates"),
    (["outer-loop", "--duration", "0"], "--duration"),
    (["prototype-gains", "--wn", "14"], "pairs"),
    (["compact-frame", "--max-step", "0"], "--max-step"),
    (["compact-frame", "--frames", "0"], "--frames"),
    (["switching-board", "--cases", "x1"], "unknown case"),
    (["switching-board", "--duration", "-1"], "--duration"),
    (["switching-board", "--terminal-radius", "-0.1"], "--terminal-radius"),
    (["no-such-study"], "invalid choice"),
])
def test_bad_arguments_of_the_verbs_give_one_line_and_exit_2(argv, words, capsys):
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and words in err and "Traceback" not in err


def test_the_bench_wrapper_runs_the_verb():
    """python bench/study_switching.py ARGS is study switching ARGS: the verb's own one-line error."""
    out = subprocess.run([sys.executable, str(ROOT / "bench" / "study_switching.py"), "--cases", "x9"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 2
    assert out.stderr.strip() == "study switching: unknown case 'x9' (one of x1, x2, x3, xd1, xd2, xd3, xd4)"
