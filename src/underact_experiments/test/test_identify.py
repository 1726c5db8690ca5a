"""`excitation` and `identify` end to end in process: the excitation on a simulated arm the
identifier does not see is recorded to a bag; identify reads it back and finds that arm's
base parameters within their intervals' reach; the params file it writes is one the bringup
reads; bad input is one line and exit 2."""
import json

import numpy as np
import pytest
import yaml

from underact_bag.reader import bag_info, iter_decoded
from underact_core.model import ArmParameters, base_parameters
from underact_experiments import excitation, identify

pytestmark = pytest.mark.slow

# Table 5.1 with heavier elbow friction and some shoulder friction: not the default the tools assume
PLANT = ArmParameters(r2=0.07, I1=0.00035, I2=0.00022, fv1=0.001, fs1=0.006, fv2=0.007, fs2=0.005)


def write_plant(path):
    path.write_text(yaml.safe_dump({"/**": {"ros__parameters": {"arm": PLANT.as_dict()}}}))
    return str(path)


@pytest.fixture(scope="module")
def excited_bag(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("excite")
    bag = str(tmp / "excite")
    code = excitation.main(["--out", bag, "--arm", write_plant(tmp / "plant.yaml"), "--encoders",
                            "--duration", "12"])
    assert code == 0
    return bag


def last_json(capsys):
    return json.loads(capsys.readouterr().out.strip().splitlines()[-1])


def test_the_excitation_bag_holds_joint_states_with_the_applied_torque(excited_bag):
    info = bag_info(excited_bag)
    assert info.topics["/joint_states"]["count"] == 12 * 1000 + 1
    assert info.topics["/torque_command"]["count"] == 12 * 1000 + 1
    msgs = [m for _, _, _, m in iter_decoded(excited_bag, ["/joint_states"])][:200]
    assert list(msgs[0].name) == ["shoulder", "elbow"]
    efforts = np.array([m.effort[0] for m in msgs])
    assert efforts[0] == 0.0 and np.max(np.abs(efforts)) > 0.005
    # quantised angles: whole encoder counts
    q2 = np.array([m.position[1] for m in msgs])
    counts = q2 / (2 * np.pi / 4096)
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-6)


def test_identify_finds_the_plants_base_parameters_and_writes_a_params_file(excited_bag, tmp_path, capsys):
    out = tmp_path / "identified.yaml"
    assert identify.main([excited_bag, "--out", str(out)]) == 0
    summary = last_json(capsys)
    true = dict(zip(("theta1", "theta2", "theta3", "fv1", "fs1", "fv2", "fs2"), base_parameters(PLANT)))
    for name, value in true.items():
        got = summary["parameters"][name]["value"]
        # encoder quantisation differentiated twice biases the fit by about 2 % here (bench_identify.py)
        assert got == pytest.approx(value, rel=0.04), name
    assert summary["condition_number"] < 20
    assert (tmp_path / "identified.png").stat().st_size > 10_000
    doc = yaml.safe_load(out.read_text())
    arm = ArmParameters(**doc["/**"]["ros__parameters"]["arm"])
    ident = [summary["parameters"][n]["value"] for n in true]
    np.testing.assert_allclose(base_parameters(arm), [max(v, 0.0) for v in ident], rtol=1e-9)
    # the file is one the bringup's controller-arm option takes
    from underact_bringup.graph import RunConfig, run_metadata
    meta = run_metadata(RunConfig(controller_arm=str(out)))
    assert float(meta["controller_arm"]["fs2"]) == pytest.approx(arm.fs2)


def test_two_bags_identify_together(excited_bag, tmp_path, capsys):
    assert identify.main([excited_bag, excited_bag, "--out", str(tmp_path / "two.yaml")]) == 0
    two = last_json(capsys)
    assert identify.main([excited_bag, "--out", str(tmp_path / "one.yaml")]) == 0
    one = last_json(capsys)
    assert two["rows"]["shoulder"] == 2 * one["rows"]["shoulder"]
    assert two["parameters"]["theta1"]["value"] == pytest.approx(one["parameters"]["theta1"]["value"], rel=1e-9)


def test_an_elbow_stuck_throughout_is_one_line_and_exit_2(tmp_path, capsys):
    # so much elbow friction that the elbow never slips
    stuck = ArmParameters(r2=0.075, I1=0.0003167, fs2=1.0)
    arm_file = tmp_path / "stuck.yaml"
    arm_file.write_text(yaml.safe_dump({"/**": {"ros__parameters": {"arm": stuck.as_dict()}}}))
    bag = str(tmp_path / "stuck")
    assert excitation.main(["--out", bag, "--arm", str(arm_file), "--duration", "4"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("excitation: cannot identify fv2, fs2") and "\n" not in err
    rec = excitation.run(stuck, excitation.fourier_excitation(), 4.0)
    excitation.write_bag(bag, rec)
    assert identify.main([bag, "--out", str(tmp_path / "x.yaml")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("identify: the elbow never moved") and "\n" not in err


@pytest.mark.parametrize("make, expected", [
    ("missing", "identify: cannot read bag"),
    ("no_states", "has no joint_states topic"),
    ("short", "too short: 0.50 s of joint_states"),
    ("weak", "identify: too little excitation: cannot identify"),
])
def test_bad_input_is_one_line_naming_what_is_missing(make, expected, tmp_path, capsys):
    bag = str(tmp_path / "bag")
    if make == "no_states":
        from underact_bag.bagfile import BagWriter
        w = BagWriter(bag)
        w.add_topic("/torque_command", "std_msgs/msg/Float64")
        w.write("/torque_command", b"\x00\x01\x00\x00" + bytes(8), 1)
        w.finish()
    elif make == "short":
        excitation.write_bag(bag, excitation.run(PLANT, excitation.fourier_excitation(), 0.5))
    elif make == "weak":
        # one small harmonic: the elbow swings a little, cos q2 hardly changes
        exc = excitation.fourier_excitation(peak=0.02, harmonics=1, period=2.0)
        excitation.write_bag(bag, excitation.run(PLANT, exc, 6.0))
    assert identify.main([bag, "--out", str(tmp_path / "x.yaml")]) == 2
    err = capsys.readouterr().err.strip()
    assert expected in err and "\n" not in err and "Traceback" not in err
    assert not (tmp_path / "x.yaml").exists()


def test_excitation_refuses_to_exceed_the_speed_limit_and_bad_options(tmp_path, capsys):
    assert excitation.main(["--out", str(tmp_path / "fast"), "--peak", "0.5", "--duration", "3"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("excitation: the shoulder reaches") and "beyond its limit 15.7 rad/s" in err
    assert not (tmp_path / "fast").exists()
    assert excitation.main(["--out", str(tmp_path / "x"), "--peak", "2"]) == 2
    assert "--peak must be above 0 and at most the torque limit" in capsys.readouterr().err
    assert identify.main(["--out", "x.yaml"]) == 2


def test_condition_reports_the_regressor_condition_number_of_an_excitation():
    rich = excitation.condition(PLANT, excitation.fourier_excitation(), 8.0)
    poor = excitation.condition(PLANT, excitation.fourier_excitation(peak=0.02, harmonics=1, period=2.0), 8.0)
    assert rich["condition_number"] < 30 and poor["condition_number"] > excitation.MAX_CONDITION
    assert rich["shoulder_speed"] < excitation.SPEED_LIMITS[0] and rich["torque"] < 1.41
