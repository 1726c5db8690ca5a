"""study robustness --identify: each draw's plant is excited and identified, and its share is
reported beside the nominal one; a large model error the nominal controllers miss is one the
identified controllers do not; a failed identification is a miss, counted apart."""
import json
from dataclasses import replace

import pytest
import yaml

from underact_core.cases import THESIS_CASES
from underact_core.closed_loop import simulate
from underact_core.conditions import THESIS
from underact_core.model import SIMULATION_ARM
from underact_core.switching import SWITCHING_RULES
from underact_experiments import cli

pytestmark = pytest.mark.slow

# Table 4.1 with the shoulder's inertia 1.4 times nominal: from x1 the nominal controllers end
# 0.014 rad off after 30 s, the exact model's within 0.006 rad.
HEAVY_I1 = 1.4 * SIMULATION_ARM.I1
TOLERANCE = 0.01


def run_study(tmp_path, name, *extra):
    dist = tmp_path / "heavy_i1.yaml"
    dist.write_text(yaml.safe_dump({"parameters": {"I1": {"low": HEAVY_I1, "high": HEAVY_I1}}}))
    out = tmp_path / name
    code = cli.main(["robustness", "--identify", "--draws", "2", "--cases", "x1", "--distribution", str(dist),
                     "--workers", "0", "--no-progress", "--worst", "0", "--out", str(out), *extra])
    return code, out


def test_identified_controllers_reach_the_plant_the_nominal_ones_miss(tmp_path, capsys):
    code, out = run_study(tmp_path, "heavy")
    assert code == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    data = json.loads((out / "robustness.json").read_text())
    per = data["per_draw"]
    assert per["parameters"]["I1"] == [HEAVY_I1, HEAVY_I1]
    # the nominal share and the identified one, side by side, of the same draws
    assert summary["success_rate"] == data["success_rate"] == data["identification"]["nominal_success_rate"] == 0.0
    assert summary["success_rate_identified"] == data["identification"]["success_rate"] == 1.0
    assert min(per["final_error"]) > TOLERANCE
    assert max(per["final_error_identified"]) <= TOLERANCE
    assert summary["identification_failed"] == {"excitation_beyond_limits": 0, "identification_error": 0}
    assert max(per["identified_max_rel_error"]) < 0.02
    assert data["identification"]["excitation"]["peak"] == 0.15
    # the exact-model runs (a batch whose controllers have one model per arm) are simulate()'s
    plant = replace(SIMULATION_ARM, I1=HEAVY_I1)
    tr = simulate(plant, THESIS_CASES["x1"], (0.0, 0.0, 0.0, 0.0), 30.0, controller_model=plant,
                  switching=SWITCHING_RULES["thesis"], **THESIS.simulate_kwargs())
    assert per["final_error_exact_model"][0] == max(abs(tr.x[-1][0]), abs(tr.x[-1][2]))


def test_a_failed_identification_is_a_miss_counted_apart(tmp_path, capsys):
    # 0.5 s of excitation is shorter than the 10 Hz filter's start-up at both ends (0.6 s)
    code, out = run_study(tmp_path, "short", "--excitation-duration", "0.5", "--duration", "2")
    assert code == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    data = json.loads((out / "robustness.json").read_text())
    assert summary["identification_failed"] == {"excitation_beyond_limits": 0, "identification_error": 2}
    assert summary["success_rate_identified"] == 0.0
    assert data["per_draw"]["identification_failure"] == ["identification_error"] * 2
    assert all(e is None for e in data["per_draw"]["final_error_identified"])
    assert "too short" in data["identification"]["first_failure"]["identification_error"]["message"]


@pytest.mark.parametrize("argv, words", [
    (["--excitation-peak", "-1"], "--excitation-peak"),
    (["--excitation-duration", "0"], "--excitation-duration"),
    (["--excitation-rate", "15"], "--excitation-rate"),
])
def test_bad_excitation_options_give_one_line(argv, words, tmp_path, capsys):
    assert cli.main(["robustness", "--identify", "--draws", "1", "--workers", "0", "--no-progress",
                     "--out", str(tmp_path), *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and words in err and "Traceback" not in err
