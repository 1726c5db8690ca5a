"""The studies: a Dask cluster gives the local run's numbers; reruns repeat them; the
figures a study reports are those of the batch runs; bad arguments give one line."""
import json
import os

import numpy as np
import pytest
import yaml

from underact_core.batch import simulate_batch
from underact_core.conditions import THESIS
from underact_core.model import SIMULATION_ARM
from underact_core.switching import SWITCHING_RULES
from underact_experiments import cli
from underact_experiments.studies.gains import pareto_front

pytestmark = pytest.mark.slow

TINY_ROA = ["roa", "--grid", "3", "--duration", "1", "--rules", "improved", "--no-progress"]


def load(path):
    with open(path) as f:
        data = json.load(f)
    data.pop("chunk_size")          # the one entry that says how the work was cut
    return data


def test_roa_on_a_two_worker_local_cluster_equals_the_serial_run(tmp_path):
    assert cli.main(TINY_ROA + ["--workers", "0", "--out", str(tmp_path / "serial")]) == 0
    assert cli.main(TINY_ROA + ["--workers", "2", "--chunk-size", "2", "--out", str(tmp_path / "dask")]) == 0
    serial, dask = load(tmp_path / "serial" / "roa.json"), load(tmp_path / "dask" / "roa.json")
    assert serial == dask
    assert os.path.getsize(tmp_path / "dask" / "roa.png") > 0
    # and the map is the batch simulator's: the grid point (pi, -pi) under the improved rule
    r = simulate_batch(SIMULATION_ARM, [[np.pi, 0.0, -np.pi, 0.0]], (0, 0, 0, 0), 1.0,
                       switching=SWITCHING_RULES["improved"], **THESIS.simulate_kwargs())
    assert dask["rules"]["improved"]["final_error"][0][2] == r.final_error[0]
    share = np.mean(np.array(dask["rules"]["improved"]["final_error"]) <= 0.01)
    assert dask["rules"]["improved"]["converged_share"] == share


def test_robustness_rerun_is_identical_and_the_seed_matters(tmp_path):
    args = ["robustness", "--draws", "4", "--duration", "1", "--workers", "0", "--no-progress", "--worst", "2",
            "--encoders", "--delay", "1"]
    for name, seed in (("a", "1"), ("b", "1"), ("c", "2")):
        assert cli.main(args + ["--seed", seed, "--out", str(tmp_path / name)]) == 0
    a, b, c = (load(tmp_path / n / "robustness.json") for n in "abc")
    for run in (a, b):          # the replay files are written into each run's own folder
        for w in run["worst"]:
            w["bringup"] = w["bringup"].replace(w.pop("arm_file"), "ARM_FILE")
    assert a == b
    assert a["per_draw"]["parameters"] != c["per_draw"]["parameters"]
    assert a["seed"] == 1 and a["sensor"]["delay_samples"] == 1
    assert a["sensor"]["velocity_cutoff_hz"] == 50.0        # the board driver's filter by default
    # the filter is really on the controllers' path: without it the same draws end elsewhere
    assert cli.main(args + ["--seed", "1", "--velocity-cutoff", "0", "--out", str(tmp_path / "raw")]) == 0
    raw = load(tmp_path / "raw" / "robustness.json")
    assert raw["sensor"]["velocity_cutoff_hz"] == 0.0
    assert raw["per_draw"]["parameters"] == a["per_draw"]["parameters"]
    assert raw["per_draw"]["final_error"] != a["per_draw"]["final_error"]
    m1 = np.array(a["per_draw"]["parameters"]["m1"])
    assert np.all((m1 >= 0.12 * 0.8) & (m1 <= 0.12 * 1.2))
    assert a["worst"][0]["final_error"] == max(a["per_draw"]["final_error"])
    worst = json.loads((tmp_path / "c" / "robustness.json").read_text())["worst"][0]
    with open(worst["arm_file"]) as f:
        arm = yaml.safe_load(f)["/**"]["ros__parameters"]["arm"]
    assert arm["m1"] == worst["plant"]["m1"]
    assert f"--plant-arm {worst['arm_file']}" in worst["bringup"]


def test_pareto_front_keeps_exactly_the_undominated_points():
    pts = np.array([[1.0, 5.0, 3.0], [2.0, 2.0, 2.0], [3.0, 3.0, 3.0], [1.0, 5.0, 4.0], [4.0, 1.0, 9.0]])
    assert pareto_front(pts).tolist() == [0, 1, 4]


def test_gains_study_writes_the_chosen_gains_as_a_params_file(tmp_path):
    out = tmp_path / "g"
    assert cli.main(["gains", "--wn1", "7", "10", "--wn2", "15", "--zeta1", "1", "--zeta2", "1", "--cases", "x1",
                     "--duration", "4", "--tolerance", "0.05", "--workers", "0", "--no-progress",
                     "--out", str(out)]) == 0
    data = json.loads((out / "gains.json").read_text())
    chosen = data["sets"][data["chosen"]]
    assert data["chosen"] in data["pareto_front"]
    params = yaml.safe_load((out / "chosen_gains.yaml").read_text())
    assert params["controller1"]["ros__parameters"] == {"kp": chosen["kp1"], "kv": chosen["kv1"]}
    assert params["controller2"]["ros__parameters"] == {"kp": chosen["kp2"], "kv": chosen["kv2"]}
    assert chosen["kp1"] == chosen["wn1"] ** 2 and chosen["kv1"] == 2 * chosen["zeta1"] * chosen["wn1"]


@pytest.mark.parametrize("argv, words", [
    (["roa", "--grid", "1"], "--grid"),
    (["roa", "--rules", "fastest"], "switching rule"),
    (["roa", "--duration", "-1"], "--duration"),
    (["robustness", "--cases", "x9"], "unknown case"),
    (["robustness", "--draws", "2", "--encoders", "--velocity-cutoff", "-5"], "--velocity-cutoff"),
    (["roa", "--conditions", "lunar"], "condition set"),
    (["roa", "--grid", "2", "--duration", "0.1", "--scheduler", "tcp://127.0.0.1:9",
      "--connect-timeout", "2"], "cannot reach the Dask scheduler"),
])
def test_bad_arguments_give_one_line(argv, words, capsys, tmp_path):
    assert cli.main(argv + ["--out", str(tmp_path), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and words in err and "Traceback" not in err
