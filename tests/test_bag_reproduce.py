"""reproduce_thesis end to end on one short case: graph run through the bringup, bag,
analysis, report with our figures beside the thesis's Table 4.2."""
import json
import os
import subprocess

import pytest

from underact_bag.analysis import analyze

from underact_experiments.reproduce import THESIS_TABLE_4_2, case_figures
from underact_bringup.processes import executable_path

pytestmark = [pytest.mark.graph, pytest.mark.pty]


def test_one_short_case_is_run_recorded_analysed_and_reported(tmp_path):
    out = subprocess.run([executable_path("underact_experiments", "reproduce_thesis"), "--cases", "x1",
                          "--outer-loops", "pd", "--duration", "2", "--out-dir", str(tmp_path),
                          "--conditions", "thesis", "realistic"],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout + out.stderr
    report = next(p for p in os.listdir(tmp_path) if p.endswith("_thesis_report.md"))
    summary = json.load(open(tmp_path / report.replace(".md", ".json")))
    by_set = {c["conditions"]: c for c in summary["cases"]}
    assert sorted(by_set) == ["realistic", "thesis"]
    case = by_set["thesis"]
    assert case["case"] == "x1" and case["outer_loop"] == "pd"
    assert os.path.isfile(os.path.join(case["bag"], "metadata.yaml")) and case["bag"].startswith(str(tmp_path))
    fig = json.load(open(case["figures"]["paths"]["json"]))
    assert fig["duration_s"] == 2.0, fig
    assert fig["desired_state"] == [0.0, 0.0, 0.0, 0.0], fig["desired_source"]
    assert fig["run_metadata"]["run"]["outer_loop"] == "pd"
    assert fig["run_metadata"]["run"]["initial_state"] == [2.0, 0.0, 0.0, 0.0]
    for key in ("angles", "velocities", "torque", "active"):
        assert os.path.isfile(fig["paths"][key])
    text = open(tmp_path / report).read()
    thesis = THESIS_TABLE_4_2[("pd", "x1")]
    overshoot, settling, steady = case_figures(fig)
    row = next(line for line in text.splitlines() if line.startswith("| PD | x1(0) |"))
    assert f"| {thesis[0]:g} % | {overshoot:.0f} % (" in row
    assert f"| {thesis[2]:g} rad | {steady:.4f} rad (" in row
    assert os.path.basename(fig["paths"]["angles"]) in text
    # the realistic run went through the motor and the limit, the thesis run did not
    real = json.load(open(by_set["realistic"]["figures"]["paths"]["json"]))
    assert real["run_metadata"]["run"]["conditions"] == "realistic"
    assert fig["run_metadata"]["run"]["conditions"] == "thesis"
    assert real["run_metadata"]["run"]["motor_in_loop"] is True and real["max_abs_torque"] <= 1.41
    # the terminal gets Table 4.2 beside both sets
    table_row = next(line for line in out.stdout.splitlines() if line.startswith("PD   x1"))
    assert f"{case_figures(fig)[2]:.4f} (" in table_row
    assert f"{case_figures(real)[2]:.4f} (" in table_row


def test_a_prototype_case_runs_through_the_emulated_board_and_is_reported(tmp_path):
    # the default form, the realtime control process, as bringup --board runs it (the node
    # graph's board path is the bringup test's and the board closed-loop tests')
    out = subprocess.run([executable_path("underact_experiments", "reproduce_thesis"), "--prototype", "--cases", "xd4",
                          "--gains", "prototype", "--duration", "12", "--out-dir", str(tmp_path), "--no-figures"],
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stdout + out.stderr
    report = next(line.split(": ", 1)[1] for line in out.stdout.splitlines() if line.startswith("report: "))
    text = open(report).read()
    row = next(line for line in text.splitlines() if line.startswith("| xd4 | prototype |"))
    finals = [float(v) for v in row.split("|")[3].split("/")]
    bags = [p for p in os.listdir(tmp_path) if os.path.isdir(os.path.join(tmp_path, p))]   # bag directories
    assert len(bags) == 1 and "prototype_xd4_prototype" in bags[0]
    # the report says what the bag holds: the driver's states at 1 kHz of board time, and the
    # loop (lockstep: the recorder's CPU cannot upset it) reaches x_d4
    fig = analyze(os.path.join(tmp_path, bags[0]), figures=False)
    assert finals == [round(j["final_error"], 4) for j in fig["joints"].values()]
    assert max(abs(v) for v in finals) < 0.05, finals
    assert list(fig["desired_state"]) == [1.0, 0.0, 1.0, 0.0]
    assert fig["duration_s"] > 8.0 and fig["switches"] > 0


def test_form_is_refused_without_prototype():
    out = subprocess.run([executable_path("underact_experiments", "reproduce_thesis"), "--form", "graph"],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2
    assert out.stderr.strip() == "error: --form is for --prototype runs (the simulation cases run through the node graph)"


def test_a_simulation_case_name_is_refused_for_the_prototype():
    out = subprocess.run([executable_path("underact_experiments", "reproduce_thesis"), "--prototype", "--cases", "x1"],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2
    assert out.stderr.strip() == "error: case x1 is not a prototype case (xd1, xd2, xd3, xd4)"


def test_a_bag_shorter_than_the_run_is_refused_not_reported():
    """A recorder that fell behind leaves a bag without the end of the run; its figures would
    be those of a shorter run."""
    import pytest
    from underact_experiments.reproduce import CaseFailed, check_complete
    check_complete({"duration_s": 30.000000000000004}, 30.0, "x1", "pd")
    with pytest.raises(CaseFailed) as excinfo:
        check_complete({"duration_s": 14.5}, 30.0, "x2", "pid")
    message = str(excinfo.value)
    assert "x2" in message and "14.50 s" in message and "30 s" in message and "\n" not in message
