"""bringup --emulator-args: board_emulator's own options (its wiring faults) reach the
emulator's command line, and only with --emulate."""
import argparse

import pytest

from underact_core.errors import ParameterError
from underact_bringup.bringup import add_run_arguments, run_config_from
from underact_bringup.graph import plant_specs

pytestmark = pytest.mark.unit


def run_config(*argv):
    parser = argparse.ArgumentParser()
    add_run_arguments(parser)
    return run_config_from(parser.parse_args(list(argv)))


def emulator_command(run):
    (spec,) = [s for s in plant_specs(run) if s.executable == "board_emulator"]
    return spec.args


def test_the_emulator_gets_the_options_given_after_its_own():
    run = run_config("--board", "/tmp/b", "--emulate", "--prototype-case", "xd1",
                     "--emulator-args=--freeze-encoder 3 --seed 5")
    args = emulator_command(run)
    assert args[:2] == ["--link", "/tmp/b"]
    assert args[-4:] == ["--freeze-encoder", "3", "--seed", "5"]


def test_without_emulator_args_the_emulator_command_is_unchanged():
    run = run_config("--board", "/tmp/b", "--emulate", "--prototype-case", "xd1")
    assert "--freeze-encoder" not in emulator_command(run) and run.emulator_args == ()


@pytest.mark.parametrize("argv, words", [
    (("--board", "/dev/ttyUSB0", "--emulator-args=--reverse-motor"), "--emulator-args needs --emulate"),
    (("--board", "/tmp/b", "--emulate", "--emulator-args=--seed 'unclosed"), "--emulator-args"),
])
def test_emulator_args_without_an_emulator_or_unparsable_are_refused_in_one_line(argv, words):
    with pytest.raises(ParameterError) as err:
        run_config(*argv)
    assert words in str(err.value) and "\n" not in str(err.value)
