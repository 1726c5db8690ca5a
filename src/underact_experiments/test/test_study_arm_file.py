"""The batch studies' --arm takes an identified model's params file as well as a table's name:
`study gains --arm identified.yaml` tunes on what `identify` wrote (commissioning, step 5)."""
import json
from dataclasses import asdict

import pytest
import yaml

from underact_core.model import PROTOTYPE_ARM
from underact_experiments import cli

pytestmark = pytest.mark.unit

GRID = ["--wn1", "14", "--wn2", "50", "--zeta1", "1", "--zeta2", "1", "--cases", "x1", "--duration", "0.5",
        "--workers", "0", "--no-progress"]


def write_arm(path, arm):
    with open(path, "w") as f:
        yaml.safe_dump({"/**": {"ros__parameters": {"arm": asdict(arm)}}}, f)
    return str(path)


def gains_figures(out):
    with open(out / "gains.json") as f:
        data = json.load(f)
    return data, [{k: v for k, v in s.items()} for s in data["sets"]]


def test_gains_on_an_arm_file_equals_gains_on_the_same_table(tmp_path):
    by_name, by_file = tmp_path / "name", tmp_path / "file"
    assert cli.main(["gains", "--arm", "prototype", "--out", str(by_name), *GRID]) == 0
    arm_file = write_arm(tmp_path / "identified.yaml", PROTOTYPE_ARM)
    assert cli.main(["gains", "--arm", arm_file, "--out", str(by_file), *GRID]) == 0
    named, named_sets = gains_figures(by_name)
    filed, filed_sets = gains_figures(by_file)
    assert filed["arm"] == arm_file and named["arm"] == "prototype"
    assert filed_sets == named_sets and named_sets


def test_gains_on_another_arm_file_gives_other_figures(tmp_path):
    from dataclasses import replace
    heavy = write_arm(tmp_path / "heavy.yaml", replace(PROTOTYPE_ARM, m2=2.0 * PROTOTYPE_ARM.m2))
    assert cli.main(["gains", "--arm", "prototype", "--out", str(tmp_path / "a"), *GRID]) == 0
    assert cli.main(["gains", "--arm", heavy, "--out", str(tmp_path / "b"), *GRID]) == 0
    assert gains_figures(tmp_path / "a")[1] != gains_figures(tmp_path / "b")[1]


@pytest.mark.parametrize("arm, words", [("lunar", "--arm must be one of"), ("/nonexistent/x.yaml", "--arm: cannot read")])
def test_a_bad_arm_is_one_line(tmp_path, capsys, arm, words):
    assert cli.main(["gains", "--arm", arm, "--out", str(tmp_path), *GRID]) == 2
    err = capsys.readouterr().err.strip()
    assert words in err and len(err.splitlines()) == 1, err
