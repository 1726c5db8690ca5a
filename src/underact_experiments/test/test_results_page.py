"""docs/results.md is what docs/results/ gives; each section renders its study's JSON, and a
section whose file is absent is left out."""
import json

import pytest

from underact_experiments import results_page

pytestmark = pytest.mark.unit

SWITCHING = {
    "command": "study switching --out DIR",
    "runs": [
        {"case": "xd1", "control_rate": 1000.0, "conditions": "realistic", "rule": "thesis",
         "final": [0.0012, 0.0312], "switches": 412, "settling": None, "model_error": False},
        {"case": "xd1", "control_rate": 1000.0, "conditions": "realistic", "rule": "improved",
         "final": [0.0011, 0.0021], "switches": 9, "settling": 3.25, "model_error": False},
        {"case": "xd1", "control_rate": 1000.0, "conditions": "realistic", "rule": "rollout",
         "final": [0.0010, 0.0019], "switches": 7, "settling": 2.5, "model_error": False},
        {"case": "x1", "control_rate": 100.0, "conditions": "thesis", "rule": "thesis",
         "final": [0.004, 0.0056], "switches": 254, "settling": 1.93, "model_error": True},
    ],
}


def test_the_checked_in_page_is_in_sync_with_docs_results():
    assert results_page.PAGE.read_text() == results_page.render(), (
        "docs/results.md is stale: run python -m underact_experiments.results_page")
    assert results_page.main(["--check"]) == 0


def test_a_changed_result_makes_the_check_fail_in_one_line(tmp_path, capsys):
    results = tmp_path / "results"
    results.mkdir()
    (results / "hardware_rate.json").write_text(json.dumps({"command": "python bench/x.py", "board_late_share": 0.25}))
    page = tmp_path / "results.md"
    assert results_page.main(["--results", str(results), "--out", str(page)]) == 0
    assert results_page.main(["--check", "--results", str(results), "--out", str(page)]) == 0
    (results / "hardware_rate.json").write_text(json.dumps({"command": "python bench/x.py", "board_late_share": 0.5}))
    assert results_page.main(["--check", "--results", str(results), "--out", str(page)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "run python -m underact_experiments.results_page" in err[0]


def test_the_switching_section_puts_the_rules_of_one_run_side_by_side_with_its_command(tmp_path):
    (tmp_path / "switching.json").write_text(json.dumps(SWITCHING))
    page = results_page.render(tmp_path, tmp_path)
    assert "## The switching rules" in page
    assert "Command: `study switching --out DIR`" in page
    assert ("| xd1 | 1000 Hz | `realistic` | no | 0.0012 / 0.0312 rad, 412 switches, not settled | "
            "0.0011 / 0.0021 rad, 9 switches, 3.25 s | 0.0010 / 0.0019 rad, 7 switches, 2.50 s |") in page
    # a run that lacks a rule gets a dash in that rule's column
    assert "| x1 | 100 Hz | `thesis` | yes | 0.0040 / 0.0056 rad, 254 switches, 1.93 s | - | - |" in page


def test_a_section_whose_file_is_absent_is_left_out(tmp_path):
    page = results_page.render(tmp_path, tmp_path)
    for heading in ("Table 4.2", "switching rules", "Region of attraction", "Robustness", "2048 Hz"):
        assert heading not in page


def test_take_keeps_the_summary_and_the_command_and_leaves_the_arrays_out(tmp_path):
    study = tmp_path / "roa.json"
    study.write_text(json.dumps({"grid": {}, "software": {"git": "0" * 40, "numpy": "2"},
                                 "rules": {"thesis": {"converged_share": 0.5, "final_error": [[1.0, 2.0]]}}}))
    assert results_page.main(["--take", "roa", str(study), "--command", "study roa --grid 2",
                              "--results", str(tmp_path / "kept")]) == 0
    kept = json.loads((tmp_path / "kept" / "roa.json").read_text())
    assert kept["command"] == "study roa --grid 2"
    assert kept["rules"]["thesis"] == {"converged_share": 0.5}
    assert kept["software"] == {"numpy": "2"}
    assert "rules.*.final_error" in kept["left_out"]


def test_bad_input_is_one_line(tmp_path, capsys):
    (tmp_path / "not.json").write_text("no json here\n")
    assert results_page.main(["--take", "roa", str(tmp_path / "not.json"), "--command", "x",
                              "--results", str(tmp_path)]) == 1
    assert results_page.main(["--take", "gains", str(tmp_path / "not.json"), "--command", "x",
                              "--results", str(tmp_path)]) == 1
    (tmp_path / "roa.json").write_text(json.dumps({"command": "x"}))       # no "grid"
    assert results_page.main(["--results", str(tmp_path), "--out", str(tmp_path / "p.md")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 3 and all(line.startswith("error: ") for line in err)
