"""The run_metadata parameter: sectioned or flat JSON, values as strings that decode back."""
import pytest

from underact_bag.reader import BagInfo, run_metadata
from underact_bag.runinfo import RunMetadataError, parse_run_metadata

pytestmark = pytest.mark.unit


def test_sections_become_records_with_string_values():
    out = parse_run_metadata('{"run": {"desired_state": [0, 0, 1.5, 0], "scenario": "x3"}, "plant": {"m1": 0.12}}')
    assert out == {"run": {"desired_state": "[0, 0, 1.5, 0]", "scenario": "x3"}, "plant": {"m1": "0.12"}}


def test_a_flat_object_is_one_run_record():
    assert parse_run_metadata('{"scenario": "x1", "rate": 100}') == {"run": {"scenario": "x1", "rate": "100"}}
    assert parse_run_metadata("") == {}


@pytest.mark.parametrize("text, words", [
    ("{not json", "not valid JSON"),
    ("[1, 2]", "JSON object"),
    ('{"a": {"x": 1}, "b": 2}', "either all sections"),
    ('{"bad name": {"x": 1}}', "section name"),
])
def test_bad_metadata_is_one_clear_error(text, words):
    with pytest.raises(RunMetadataError, match=words):
        parse_run_metadata(text)


def test_reader_decodes_json_values_of_underact_records_only():
    info = BagInfo("x", True, 0, 0, 0, metadata={
        "underact.run": {"desired_state": "[0.0, 0.0, 1.5, 0.0]", "scenario": "x3"},
        "rosbag2": {"serialized_metadata": "{}"}})
    assert run_metadata(info) == {"run": {"desired_state": [0.0, 0.0, 1.5, 0.0], "scenario": "x3"}}
