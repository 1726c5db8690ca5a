"""The workspace conftest's layer-mark check: a test with none of unit, graph, pty, slow stops
the collection with one line that names its file."""
import importlib.util
from pathlib import Path

import pytest

pytestmark = pytest.mark.unit

ROOT = Path(__file__).resolve().parents[3]


def root_conftest():
    spec = importlib.util.spec_from_file_location("workspace_conftest", ROOT / "conftest.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


class Item:
    """What the check reads of a collected test: its node id and its marks."""

    def __init__(self, nodeid, *marks):
        self.nodeid = nodeid
        self.marks = set(marks)

    def get_closest_marker(self, name):
        return name if name in self.marks else None


def test_the_registered_marks_are_the_layer_marks():
    ini = (ROOT / "pytest.ini").read_text()
    for mark in root_conftest().LAYER_MARKS:
        assert f"\n    {mark}: " in ini, mark


def test_an_unmarked_test_stops_the_collection_naming_its_file_once():
    conftest = root_conftest()
    items = [Item("tests/test_a.py::test_one", "graph"), Item("src/p/test/test_b.py::test_two"),
             Item("src/p/test/test_b.py::test_three[x]"), Item("tests/test_c.py::test_four", "parametrize")]
    assert conftest.unmarked_files(items) == ["src/p/test/test_b.py", "tests/test_c.py"]
    with pytest.raises(pytest.UsageError) as raised:
        conftest.pytest_collection_modifyitems(None, items)
    message = str(raised.value)
    assert "\n" not in message
    assert message.startswith("src/p/test/test_b.py, tests/test_c.py: no layer mark")


def test_marked_tests_pass_the_check():
    conftest = root_conftest()
    items = [Item("a.py::t", "unit"), Item("b.py::t", "graph", "pty"), Item("c.py::t", "slow")]
    assert conftest.unmarked_files(items) == []
    conftest.pytest_collection_modifyitems(None, items)
