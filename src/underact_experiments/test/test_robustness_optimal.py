"""study robustness --controller optimal: every draw runs the optimal tracker (plan + TVLQR),
one simulate() per draw, on the nominal model and, with --identify, on that draw's identified
model and on its own parameters; the default (--controller switched) is today's study."""
import json
from dataclasses import replace

import numpy as np
import pytest

from underact_core.closed_loop import simulate
from underact_core.conditions import THESIS
from underact_core.model import SIMULATION_ARM
from underact_core.planning import PlanConfig
from underact_core.switching import SWITCHING_RULES
from underact_core.tracking import TrajectoryController
from underact_experiments import cli
from underact_experiments.studies import robustness

pytestmark = pytest.mark.slow

ORIGIN = (0.0, 0.0, 0.0, 0.0)
DURATION = 3.0          # s: short; the figures are compared, not the share


def run_study(tmp_path, capsys, name, *extra):
    out = tmp_path / name
    code = cli.main(["robustness", "--draws", "2", "--duration", f"{DURATION:g}", "--workers", "0", "--no-progress",
                     "--worst", "0", "--out", str(out), *extra])
    assert code == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    return summary, json.loads((out / "robustness.json").read_text())


def drawn(data):
    """The draws' plants and initial states, from robustness.json."""
    per = data["per_draw"]
    plants = [replace(SIMULATION_ARM, **{k: v[i] for k, v in per["parameters"].items()}) for i in range(data["draws"])]
    from underact_core.cases import THESIS_CASES
    return plants, [THESIS_CASES[c] for c in per["case"]]


def tracker_error(plant, x0, model) -> float:
    control = TrajectoryController(model, THESIS.control_rate, ORIGIN, PlanConfig(motor=THESIS.motor))
    tr = simulate(plant, x0, ORIGIN, DURATION, control=control, **THESIS.simulate_kwargs())
    return max(abs(tr.x[-1][0]), abs(tr.x[-1][2]))


@pytest.fixture
def given_models(monkeypatch):
    """The model of every tracker the study makes, in order."""
    models = []
    made = robustness.tracker_for

    def recording(model, rates, motor):
        models.append(model)
        return made(model, rates, motor)
    monkeypatch.setattr(robustness, "tracker_for", recording)
    return models


def test_every_draw_runs_the_tracker_on_the_nominal_model(tmp_path, capsys, given_models):
    summary, data = run_study(tmp_path, capsys, "optimal", "--controller", "optimal")
    assert summary["controller"] == data["controller"] == "optimal" and data["rule"] is None
    assert summary["planning_failed"] == data["planning_failed"] == 0
    assert data["plan_config"] == PlanConfig(motor=THESIS.motor).as_dict()
    assert given_models == [SIMULATION_ARM, SIMULATION_ARM]
    per = data["per_draw"]
    plants, x0 = drawn(data)
    assert per["final_error"] == [tracker_error(p, x, SIMULATION_ARM) for p, x in zip(plants, x0)]
    assert per["switches"] == [0, 0] and per["planning_failed"] == [False, False]
    assert summary["success_rate"] == np.mean(np.array(per["final_error"]) <= 0.01)
    # a switched controller on the same draws ends elsewhere: the tracker did run
    tr = simulate(plants[0], x0[0], ORIGIN, DURATION, controller_model=SIMULATION_ARM,
                  switching=SWITCHING_RULES["thesis"], **THESIS.simulate_kwargs())
    assert per["final_error"][0] != max(abs(tr.x[-1][0]), abs(tr.x[-1][2]))


def test_identified_draws_hand_the_tracker_their_identified_model(tmp_path, capsys, given_models):
    summary, data = run_study(tmp_path, capsys, "identified", "--controller", "optimal", "--identify",
                              "--excitation-duration", "5")
    plants, x0 = drawn(data)
    # the identification the study makes, done again here for each draw
    exc, _ = robustness.excitation_for(cli.parser().parse_args(["robustness", "--excitation-duration", "5"]))
    job = robustness.IdentifyJob(0, 2, tuple(plants), exc, 5.0, 1000.0, SIMULATION_ARM)
    identified = [robustness.identify_plant(p, job)[0] for p in plants]
    assert all(m is not None for m in identified)
    # nominal first, then each draw's identified model, then each plant's own parameters
    assert given_models == [SIMULATION_ARM] * 2 + identified + plants
    assert all(m != SIMULATION_ARM and m != p for m, p in zip(identified, plants))
    per = data["per_draw"]
    assert per["final_error_identified"] == [tracker_error(p, x, m) for p, x, m in zip(plants, x0, identified)]
    assert per["final_error_exact_model"] == [tracker_error(p, x, p) for p, x in zip(plants, x0)]
    assert per["final_error_identified"] != per["final_error"]
    assert summary["planning_failed_identified"] == summary["planning_failed_exact_model"] == 0
    assert summary["identification_failed"] == {"excitation_beyond_limits": 0, "identification_error": 0}
    assert data["identification"]["nominal_success_rate"] == data["success_rate"]


def test_a_failed_plan_is_a_miss_counted_apart(tmp_path, capsys, monkeypatch):
    from underact_core import planning

    def failing(*args, **kwargs):
        raise planning.PlanningError("IPOPT found no plan (test)")
    monkeypatch.setattr("underact_core.tracking.plan_point_to_point", failing)
    summary, data = run_study(tmp_path, capsys, "failed", "--controller", "optimal")
    assert summary["planning_failed"] == data["planning_failed"] == 2
    assert summary["success_rate"] == 0.0
    assert data["per_draw"]["final_error"] == [None, None]
    assert data["first_planning_failure"] == {"draw": 0, "message": "IPOPT found no plan (test)"}


# robustness.json's and the summary's keys before --controller existed
JSON_KEYS = {"study", "seed", "software", "draws", "distribution", "cases", "arm", "rule", "conditions",
             "control_rate", "physics_rate", "duration", "tolerance", "sensor", "chunk_size", "success_rate",
             "diverged", "final_error_quantiles", "worst", "per_draw"}
SUMMARY_KEYS = {"out", "success_rate", "final_error_quantiles"}


def test_the_default_is_the_switched_study_as_before(tmp_path, capsys):
    summary, data = run_study(tmp_path, capsys, "default")
    assert set(summary) == SUMMARY_KEYS and set(data) == JSON_KEYS and data["rule"] == "thesis"
    assert set(data["per_draw"]) == {"case", "final_error", "settling_time", "switches", "parameters"}
    plants, x0 = drawn(data)
    for p, x, e in zip(plants, x0, data["per_draw"]["final_error"]):
        tr = simulate(p, x, ORIGIN, DURATION, controller_model=SIMULATION_ARM, switching=SWITCHING_RULES["thesis"],
                      **THESIS.simulate_kwargs())
        assert e == max(abs(tr.x[-1][0]), abs(tr.x[-1][2]))
    switched_summary, switched = run_study(tmp_path, capsys, "switched", "--controller", "switched")
    for d in (data, switched):
        d.pop("software")
    assert {**switched_summary, "out": None} == {**summary, "out": None} and switched == data


@pytest.mark.parametrize("argv, words", [
    (["--controller", "best"], "--controller"),
    (["--controller", "optimal", "--rule", "improved"], "--rule"),
])
def test_bad_controller_options_give_one_line(argv, words, tmp_path, capsys):
    assert cli.main(["robustness", "--draws", "1", "--workers", "0", "--no-progress", "--out", str(tmp_path),
                     *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and words in err and "Traceback" not in err
