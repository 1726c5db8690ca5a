"""Bag -> signals -> figures -> reports, end to end on synthetic bags whose figures are known.

The synthetic joint j starts x0[j] away from its target, crosses it and reaches
-overshoot[j]*x0[j] at settle[j]/2, then moves linearly back onto the target at settle[j]
and stays there; so its overshoot is overshoot[j]*x0[j] rad, and it enters a band of +-b
for good at settle[j] - (settle[j]/2) * b / (overshoot[j]*x0[j]).
"""
import json
import math

import pytest
from mcap_ros2.writer import Writer

from underact_bag.analysis import analyze
from underact_bag.msgdefs import full_definition
from underact_bag.signals import extract_signals
from underact_core import interfaces as itf

pytestmark = pytest.mark.unit

def step_response(t: float, x0: float, overshoot: float, settle: float) -> float:
    """A known signal that starts at x0, crosses 0 and reaches -overshoot*x0 at t=settle/2,
    then decays linearly into 0 at t=settle and stays there."""
    half = settle / 2.0
    if t <= half:
        return x0 + (-overshoot * x0 - x0) * (t / half)
    if t <= settle:
        return -overshoot * x0 * (1.0 - (t - half) / half)
    return 0.0


def write_step_bag(path: str, duration: float = 10.0, rate: float = 100.0, x0=(2.0, 1.0),
                   overshoot=(0.5, 0.25), settle=(4.0, 6.0), desired=(0.0, 0.0), switch_at=(3.0, 7.0),
                   torque=lambda t: 1.2 * math.exp(-t), with_reference_topic: bool = True,
                   metadata: dict | None = None):
    """A bag, written with the mcap-ros2 encoder (no ROS needed), of a made-up run whose
    figures are known: joint j starts at desired+x0[j], overshoots by overshoot[j]*x0[j] and
    settles exactly at settle[j]; controller 1 is active until switch_at[0], 2 until
    switch_at[1], then 1 again; torque follows `torque`."""
    with open(path, "wb") as f:
        w = Writer(f)
        js = w.register_msgdef("sensor_msgs/msg/JointState", full_definition("sensor_msgs/msg/JointState"))
        fl = w.register_msgdef("std_msgs/msg/Float64", full_definition("std_msgs/msg/Float64"))
        for name, record in (metadata or {}).items():
            w.add_metadata(name, record)
        base = 1_700_000_000 * 10**9
        if with_reference_topic:
            w.write_message("/" + itf.REFERENCE_TOPIC, js, {
                "header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""},
                "name": list(itf.JOINT_NAMES), "position": list(desired), "velocity": [0.0, 0.0], "effort": []},
                log_time=base, publish_time=0)
        n = int(round(duration * rate))
        for k in range(n + 1):
            t = k / rate
            s = itf.sample_time_ns(k, rate)
            q = [desired[j] + step_response(t, x0[j], overshoot[j], settle[j]) for j in range(2)]
            u = torque(t)
            applied = torque(t - 1.0 / rate) if k > 0 else 0.0  # held over the period that ended at t
            w.write_message("/" + itf.STATE_TOPIC, js, {
                "header": {"stamp": {"sec": s // 10**9, "nanosec": s % 10**9}, "frame_id": ""},
                "name": list(itf.JOINT_NAMES), "position": q, "velocity": [0.0, 0.0], "effort": [applied, 0.0]},
                log_time=base + s + 1000, publish_time=s)
            if k < n:
                active = 1.0 if t < switch_at[0] or t >= switch_at[1] else 2.0
                w.write_message("/" + itf.COMMAND_TOPIC, fl, {"data": u}, log_time=base + s + 2000, publish_time=s)
                w.write_message("/" + itf.ACTIVE_TOPIC, fl, {"data": active}, log_time=base + s + 2000, publish_time=s)
        w.finish()
    return path


RATE = 100.0
X0 = (2.0, 1.0)
OVERSHOOT = (0.5, 0.25)
SETTLE = (4.0, 6.0)


def entry_time(j, band):
    half = SETTLE[j] / 2
    return SETTLE[j] - half * band / (OVERSHOOT[j] * X0[j])


@pytest.fixture(scope="module")
def step_bag(tmp_path_factory):
    path = tmp_path_factory.mktemp("bags") / "step.mcap"
    return str(write_step_bag(str(path), duration=10.0, rate=RATE, x0=X0, overshoot=OVERSHOOT, settle=SETTLE,
                              switch_at=(3.0, 7.0), torque=lambda t: 1.2 * math.exp(-t)))


@pytest.mark.parametrize("band", [0.05, 0.2])
def test_figures_of_a_synthetic_bag_are_the_known_ones(step_bag, tmp_path, band):
    fig = analyze(step_bag, band=band, steady_window=1.0, figures=False, out_dir=str(tmp_path))
    for j, name in enumerate(("shoulder", "elbow")):
        joint = fig["joints"][name]
        assert joint["overshoot_rad"] == pytest.approx(OVERSHOOT[j] * X0[j], abs=1e-9)
        assert joint["overshoot_percent"] == pytest.approx(100 * OVERSHOOT[j], abs=1e-6)
        # the first sample inside the band for good: at most one sample after the crossing
        assert entry_time(j, band) - 1e-9 <= joint["settling_time"] <= entry_time(j, band) + 1 / RATE + 1e-9
        assert joint["steady_state_error"] == pytest.approx(0.0, abs=1e-12)
    assert fig["switches"] == 2
    # decisions at 0.00 .. 9.99 s: controller 2 from 3 s to 7 s, controller 1 otherwise
    assert fig["time_in_controller_s"]["2"] == pytest.approx(4.0, abs=1e-9)
    assert fig["time_in_controller_s"]["1"] == pytest.approx(6.0 - 1 / RATE, abs=1e-9)
    assert fig["max_abs_torque"] == pytest.approx(1.2, abs=1e-12)   # applied torque, first period
    assert fig["duration_s"] == pytest.approx(10.0)
    assert fig["desired_source"].startswith("topic /reference")


def test_reports_and_figures_are_written_next_to_the_bag(step_bag):
    fig = analyze(step_bag, figures=True)
    paths = fig["paths"]
    assert set(paths) == {"json", "markdown", "angles", "velocities", "torque", "active"}
    assert all(p.startswith(step_bag[:-len(".mcap")]) for p in paths.values())
    for key in ("angles", "velocities", "torque", "active"):
        with open(paths[key], "rb") as f:
            assert f.read(8) == b"\x89PNG\r\n\x1a\n"
    with open(paths["json"]) as f:
        saved = json.load(f)
    assert saved["joints"] == fig["joints"] and saved["switches"] == 2
    md = open(paths["markdown"]).read()
    assert "| shoulder | 1.0000 | 50.0 |" in md and "| elbow | 0.2500 | 25.0 |" in md
    assert "![angles](step.angles.png)" in md


def test_the_desired_state_comes_from_the_run_metadata_when_the_bag_has_no_reference(tmp_path):
    desired = (0.5, -0.25)
    path = write_step_bag(str(tmp_path / "meta.mcap"), desired=desired, with_reference_topic=False,
                          metadata={"underact.run": {"desired_state": "[0.5, 0.0, -0.25, 0.0]", "scenario": "m"}})
    sig = extract_signals(path)
    assert sig.desired == (0.5, 0.0, -0.25, 0.0) and "run metadata" in sig.desired_source
    fig = analyze(path, figures=False)
    assert fig["joints"]["shoulder"]["overshoot_rad"] == pytest.approx(1.0, abs=1e-9)
    assert fig["joints"]["elbow"]["settling_time"] == pytest.approx(entry_time(1, 0.05), abs=1 / RATE + 1e-9)
    assert fig["run_metadata"]["run"]["scenario"] == "m"


def test_a_bag_without_states_or_with_bad_options_is_a_clear_error(tmp_path, step_bag):
    from underact_bag.bagfile import BagError
    path = tmp_path / "empty.mcap"
    with open(path, "wb") as f:
        w = Writer(f)
        s = w.register_msgdef("std_msgs/msg/Float64", full_definition("std_msgs/msg/Float64"))
        w.write_message("/torque_command", s, {"data": 1.0}, log_time=1)
        w.finish()
    with pytest.raises(BagError, match="no joint_states"):
        analyze(str(path))
    with pytest.raises(ValueError, match="band"):
        analyze(step_bag, band=0)


def test_the_command_prints_the_figures_and_shows_progress(step_bag, tmp_path, capsys):
    from underact_bag.analysis import main
    assert main([step_bag, "--no-figures", "--progress", "--out-dir", str(tmp_path), "--band", "0.2"]) == 0
    out, err = capsys.readouterr()
    assert "settling band +-0.2 rad" in out and "switches 2" in out
    assert "reading step.mcap:" in err and "(100 %)" in err
    assert main([str(tmp_path / "missing.mcap")]) == 1
    assert capsys.readouterr().err.strip().startswith("error: cannot read bag")


def test_a_split_bag_directory_gives_the_figures_of_the_bare_file(step_bag, tmp_path):
    from underact_bag.bagfile import BagWriter
    from underact_bag.reader import bag_files, iter_raw
    w = BagWriter(str(tmp_path / "split"), max_bag_duration=3.0, free_space=lambda d: 10**12)
    for schema, channel, message in iter_raw(step_bag):
        if not w.has_topic(channel.topic):
            w.add_topic(channel.topic, schema.name, channel.metadata.get("offered_qos_profiles", ""),
                        definition=schema.data.decode())
        w.write(channel.topic, message.data, message.log_time)
    w.finish()
    assert len(bag_files(str(tmp_path / "split"))) == 4          # 10 s in files of 3 s
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    from_file = analyze(step_bag, figures=False, out_dir=str(tmp_path / "a"))
    from_dir = analyze(str(tmp_path / "split") + "/", figures=False, out_dir=str(tmp_path / "b"))
    for key in ("joints", "switches", "time_in_controller_s", "max_abs_torque", "duration_s", "desired_state"):
        assert from_dir[key] == from_file[key]
    assert from_dir["paths"]["json"] == str(tmp_path / "b" / "split.analysis.json")
