"""`bringup --excitation` through the emulated board, and `identify` on its bag.

The realtime form (the default with --board): the control process runs the excitation of
underact_core.excitation in place of both controllers and the supervisor.  The emulator and
the driver run on board time (--emulate: lockstep), so the bag and the identified numbers do
not depend on how busy the machine is.

The emulator's arm is PROTOTYPE_ARM (Table 5.1) driven by PROTOTYPE_MOTOR.  Measured on the
5 s run below (`bringup --board B --emulate --excitation --record R.mcap --duration 5`, then
`identify R.mcap --out id.yaml`): theta1 +4.4 %, theta2 -0.25 %, theta3 -0.42 %, fv2 -0.57 %,
fs2 +0.19 %; fv1 1.9e-5 N m s/rad and fs1 -5.8e-5 N m where Table 5.1 has 0.  theta1's bias
is the board's effort: the driver takes the torque of the duty at its filtered (lagging)
shoulder speed, and the back-EMF term (0.030 N m s/rad) times that lag reads as inertia.
Asserted with margin: theta1 within 8 %, the other four within 2 %, |fv1|, |fs1| below 5e-4.
"""
import math
import re
import subprocess

import pytest

from underact_bringup.processes import executable_path, graph_environment

pytestmark = [pytest.mark.graph, pytest.mark.pty]

DURATION = 5.0
RATE = 1000.0
TOLERANCE = {"theta1": 0.08, "theta2": 0.02, "theta3": 0.02, "fv2": 0.02, "fs2": 0.02}   # relative
SHOULDER_FRICTION_BOUND = 5e-4       # fv1 (N m s/rad) and fs1 (N m): Table 5.1 has none


def bringup(*args, timeout=600):
    return subprocess.run([executable_path("underact_bringup", "bringup"), *args], capture_output=True, text=True,
                          timeout=timeout, env=graph_environment())


def test_excitation_through_the_emulated_board_gives_a_bag_identify_takes(tmp_path):
    bag = tmp_path / "excite.mcap"
    result = bringup("--board", str(tmp_path / "board"), "--emulate", "--excitation", "--record", str(bag),
                     "--duration", f"{DURATION:g}")
    out = result.stdout + result.stderr
    assert result.returncode == 0, out[-3000:]
    assert "Traceback" not in out
    # the control process alone (no reference node: the excitation has no target), and in it
    # the excitation in place of the controllers and the supervisor
    assert set(re.findall(r"\[bringup\] started (\S+) \(pid", out)) == {"board_emulator", "control_loop"}
    assert re.search(r"\[excitation\]: excitation in place of the controllers and the supervisor: 10 harmonics of "
                     r"0\.2 Hz, peak feedforward 0\.06 N m", out), out[-2000:]
    assert "[controller1]" not in out and "[supervisor]" not in out
    assert re.search(r"stopped after 5000 samples: motor off \(duty 0 sent and the bridge disabled\)", out)
    assert re.search(r"\[board_emulator\] .*stopped: bridge disabled, duty 0", out), out[-2000:]

    # the bag: every sample from 0 on, and each command is the excitation's torque of its sample
    from underact_bag.reader import iter_decoded
    from underact_core.excitation import fourier_excitation
    states, commands = [], []
    for topic, _, _, msg in iter_decoded(str(bag), ["/joint_states", "/torque_command"]):
        (states if topic == "/joint_states" else commands).append(msg)
    stamps = [m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec for m in states]
    assert stamps[0] == 0 and len(stamps) == 5000, (stamps[:1], len(stamps))
    assert all(b - a == 1_000_000 for a, b in zip(stamps, stamps[1:])), "a gap in the board's stamps"
    assert len(commands) == 5000
    exc = fourier_excitation()
    expected = [exc.torque(s * 1e-9, (m.position[0], m.velocity[0], m.position[1], m.velocity[1]))
                for s, m in zip(stamps, states)]
    assert max(abs(c.data - e) for c, e in zip(commands, expected)) < 1e-12
    assert 0.05 < max(abs(c.data) for c in commands) < 0.2          # the excitation, not a hold at rest

    # identify takes it and gives Table 5.1's base parameters
    from underact_core.model import BASE_PARAMETERS, PROTOTYPE_ARM, base_parameters
    from underact_experiments import identify
    assert identify.main([str(bag), "--out", str(tmp_path / "identified.yaml")]) == 0
    args = identify.parser().parse_args([str(bag), "--out", str(tmp_path / "identified.yaml")])
    fit, _, _, _ = identify.identify(args)
    found = dict(zip(BASE_PARAMETERS, fit.values))
    true = dict(zip(BASE_PARAMETERS, base_parameters(PROTOTYPE_ARM)))
    errors = {name: abs(found[name] - true[name]) / true[name] for name in TOLERANCE}
    assert all(errors[name] <= TOLERANCE[name] for name in TOLERANCE), errors
    assert abs(found["fv1"]) < SHOULDER_FRICTION_BOUND and abs(found["fs1"]) < SHOULDER_FRICTION_BOUND, found


def test_excitation_in_simulation_is_the_offline_excitation_sample_for_sample(tmp_path):
    """Without --board the control process runs the simulated plant (lockstep): its bag holds
    the very samples and commands of `excitation`'s offline run on the same arm."""
    from underact_bag.reader import iter_decoded
    from underact_core.model import PROTOTYPE_ARM
    from underact_experiments import excitation
    bag = tmp_path / "sim.mcap"
    result = bringup("--excitation", "--plant-arm", "arm_prototype.yaml", "--duration", "2", "--record", str(bag))
    assert result.returncode == 0, (result.stdout + result.stderr)[-3000:]
    rec = excitation.run(PROTOTYPE_ARM, excitation.fourier_excitation(), 2.0, 1000.0)
    states = [m for _, _, _, m in iter_decoded(str(bag), ["/joint_states"])]
    commands = [m.data for _, _, _, m in iter_decoded(str(bag), ["/torque_command"])]
    assert len(states) == len(rec.t) == 2001 and len(commands) == 2000
    assert [(m.position[0], m.position[1], m.effort[0]) for m in states] == \
        [(y[0], y[2], e) for y, e in zip(rec.published, rec.effort)]
    assert commands == rec.command[:2000]


@pytest.mark.parametrize("args, line", [
    (("--excitation", "--form", "graph"),
     "bringup: --excitation runs in the realtime form only (the control process runs it in place of the "
     "controllers); drop --form graph"),
    (("--board", "/tmp/no-board", "--excitation", "--prototype-case", "xd3"),
     "bringup: --excitation has no target: it drives the shoulder from rest with its own torque; drop "
     "--prototype-case"),
    (("--excitation", "--torque-limit", "0.05"),
     "bringup: --excitation peaks at 0.06 N m: --torque-limit must be above it, got 0.05"),
    (("--excitation", "--record", "x.mcap", "--record-topics", "joint_states", "supervisor/active_controller"),
     "bringup: --excitation publishes only joint_states and torque_command: cannot record "
     "supervisor/active_controller"),
])
def test_excitation_refuses_what_it_cannot_run_in_one_line(args, line):
    result = bringup(*args, "--print-commands", timeout=60)
    assert result.returncode == 2
    assert result.stderr.strip() == line
    assert result.stdout == ""


def test_excitation_default_length_is_the_excitations_own_and_it_starts_from_rest():
    """Without --duration the run is the excitation's 20 s; in simulation it starts at rest
    (not at --case x3's state) and has no reference node."""
    import yaml
    result = bringup("--excitation", "--print-commands", timeout=60)
    assert result.returncode == 0, result.stderr
    (line,) = result.stdout.strip().splitlines()
    assert line.startswith("ros2 run underact_realtime control_loop --ros-args --params-file ")
    with open(line.rsplit(" ", 1)[1]) as f:
        doc = yaml.safe_load(f)
    plant = doc["plant_simulator"]["ros__parameters"]
    assert plant["duration"] == 20.0 and plant["initial_state"] == [0.0, 0.0, 0.0, 0.0]
    from underact_core.excitation import FourierExcitation, fourier_excitation
    assert FourierExcitation.from_json(doc["control_loop"]["ros__parameters"]["excitation"]) == fourier_excitation()


def test_the_excitation_controller_writes_nothing_but_a_finite_torque():
    from underact_core.excitation import ExcitationController, fourier_excitation
    exc = fourier_excitation()
    c = ExcitationController(exc)
    first = c.step(5_000_000_000, (0.1, 0.0, 0.0, 0.0))      # time counts from the first sample
    assert first.command == exc.torque(0.0, (0.1, 0.0, 0.0, 0.0)) and not first.replaced
    assert c.step(5_000_000_000, (9.0, 9.0, 9.0, 9.0)) is first          # a stamp seen again: the same output
    later = c.step(5_500_000_000, (0.1, 0.2, 0.0, 0.0))
    assert later.command == exc.torque(0.5, (0.1, 0.2, 0.0, 0.0))
    broken = c.step(5_501_000_000, (math.nan, 0.0, 0.0, 0.0))
    assert broken.command == 0.0 and broken.replaced
