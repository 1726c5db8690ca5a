"""docs/reference/parameters.md is what the nodes' Param tables give, and a changed row makes
the check fail."""
from dataclasses import replace

import pytest

from underact_bringup import param_reference
from underact_sim import plant_simulator

pytestmark = pytest.mark.unit


def test_the_checked_in_page_equals_a_fresh_generation():
    assert param_reference.PAGE.read_text() == param_reference.render(), (
        "docs/reference/parameters.md is stale: run python -m underact_bringup.param_reference")
    assert param_reference.main(["--check"]) == 0


def test_a_changed_row_makes_the_check_fail_in_one_line(monkeypatch, capsys):
    rows = list(plant_simulator.PARAMETERS)
    i = next(k for k, r in enumerate(rows) if r.name == "physics_rate")
    rows[i] = replace(rows[i], default=2000.0)
    monkeypatch.setattr(plant_simulator, "PARAMETERS", tuple(rows))
    assert "| `physics_rate` | float | `2000.0` |" in param_reference.render()
    assert param_reference.main(["--check"]) == 1
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "run python -m underact_bringup.param_reference" in err


def test_every_graph_node_has_a_section_with_its_executable():
    page = param_reference.render()
    for node in ("plant_simulator", "controller1", "controller2", "supervisor", "reference", "board_driver",
                 "recorder", "foxglove_bridge"):
        assert f"### `/{node}`\n" in page
    assert "`ros2 run underact_control noncollocated_controller`" in page
    # the control process's one-off options, read from its source
    assert "| `max_queue` | int | `20000` | a whole number >= 1 |" in page


def test_a_missing_page_is_stale(tmp_path, capsys):
    assert param_reference.main(["--check", "--out", str(tmp_path / "none.md")]) == 1
    assert param_reference.main(["--out", str(tmp_path / "p.md")]) == 0
    assert param_reference.main(["--check", "--out", str(tmp_path / "p.md")]) == 0
