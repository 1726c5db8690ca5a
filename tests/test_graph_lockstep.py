"""The multi-process graph in lockstep mode against the in-process closed loop."""
import math

import pytest
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from underact_testing.graph import run_specs
from underact_bringup.graph import RunConfig, sim_graph
from underact_core.cases import THESIS_CASES
from underact_core.closed_loop import Rates, simulate
from underact_core.control_laws import OuterLoopGains
from underact_core.model import SIMULATION_ARM
from underact_core.switching import SwitchingConfig

pytestmark = pytest.mark.graph

TOPICS = {"joint_states": JointState, "torque_command": Float64, "supervisor/active_controller": Float64}


@pytest.mark.parametrize("case", ["x1", "x2", "x3"])
def test_lockstep_graph_matches_in_process_loop_and_converges(case):
    run = RunConfig(scenario=case, initial_state=THESIS_CASES[case], duration=30.0, extra_subscribers=1)
    codes, collector, group = run_specs(sim_graph(run), TOPICS)
    assert codes["plant_simulator"] == 0, group.lines["plant_simulator"][-5:]
    states = collector.states()
    commands = [m.data for m in collector.messages["torque_command"]]
    active = [m.data for m in collector.messages["supervisor/active_controller"]]

    expected = simulate(SIMULATION_ARM, THESIS_CASES[case], (0, 0, 0, 0), 30.0, Rates(100.0, 1000.0))
    assert len(states) == len(expected.x) == 3001
    assert [s[0] for s in states] == [round(t * 1e9) for t in expected.t]
    worst = max(abs(a - b) for (_, x, _), xe in zip(states, expected.x) for a, b in zip(x, xe))
    assert worst <= 1e-9, f"graph departs from the in-process loop by {worst:g}"
    # one command per published sample; the plant ignores the one for the final sample
    assert len(commands) == len(active) == 3001
    assert max(abs(a - b) for a, b in zip(commands, expected.command)) <= 1e-9
    assert active[:3000] == [float(a) for a in expected.active]
    # effort of sample k+1 is the saturated torque applied after sample k
    assert max(abs(s[2] - u) for s, u in zip(states[1:], expected.applied)) <= 1e-9

    q1, _, q2, _ = states[-1][1]
    print(f"{case}: final q1 {q1:+.4f} rad, q2 {q2:+.4f} rad, {expected.switches} switches")
    assert abs(q1) < 0.03 and abs(q2) < 0.03


def test_lockstep_graph_with_pid_hysteresis_and_model_error_matches_in_process_loop():
    """The options travel through the graph unchanged: PID, hysteresis, dwell, a controller
    model (Table 5.1) other than the plant's (Table 4.1)."""
    from underact_bringup.graph import PID_INTEGRAL_GAINS
    from underact_core.model import PROTOTYPE_ARM
    run = RunConfig(scenario="x2", initial_state=THESIS_CASES["x2"], duration=5.0, outer_loop="pid",
                    hysteresis_ratio=0.2, hysteresis_band=0.001, min_dwell=0.02,
                    controller_arm="arm_prototype.yaml", extra_subscribers=1)
    codes, collector, group = run_specs(sim_graph(run), TOPICS)
    assert codes["plant_simulator"] == 0
    expected = simulate(SIMULATION_ARM, THESIS_CASES["x2"], (0, 0, 0, 0), 5.0, Rates(100.0, 1000.0),
                        controller_model=PROTOTYPE_ARM,
                        gains1=OuterLoopGains(49.0, 14.0, PID_INTEGRAL_GAINS[1]),
                        gains2=OuterLoopGains(225.0, 30.0, PID_INTEGRAL_GAINS[2]),
                        switching=SwitchingConfig(0.2, 0.001, 0.02))
    states = collector.states()
    assert len(states) == len(expected.x)
    worst = max(abs(a - b) for (_, x, _), xe in zip(states, expected.x) for a, b in zip(x, xe))
    assert worst <= 1e-9
    # and the options did change the run: the thesis configuration gives another trajectory
    plain = simulate(SIMULATION_ARM, THESIS_CASES["x2"], (0, 0, 0, 0), 5.0)
    assert max(abs(a - b) for a, b in zip(plain.x[-1], expected.x[-1])) > 1e-3
    assert all(math.isfinite(v) for v in states[-1][1])


def test_the_breakaway_gains_file_brings_x1_home_through_the_graph_despite_model_error():
    """config/gains_breakaway.yaml reaches controller 2 through the bringup (ki, clamp and the
    at-rest condition), and the graph equals the in-process loop with the same gains: x1 under
    `realistic`, controllers on Table 5.1, improved rule, both joints home within 5 mrad."""
    from underact_core.conditions import REALISTIC
    from underact_core.model import PROTOTYPE_ARM
    from underact_core.switching import IMPROVED_SWITCHING
    run = RunConfig(scenario="x1", initial_state=THESIS_CASES["x1"], duration=30.0, conditions="realistic",
                    controller_arm="arm_prototype.yaml", switching_rule="improved",
                    controller_gains="gains_breakaway.yaml", extra_subscribers=1)
    codes, collector, group = run_specs(sim_graph(run), TOPICS)
    assert codes["plant_simulator"] == 0, group.lines["plant_simulator"][-5:]
    gains2 = OuterLoopGains(225.0, 30.0, ki=225.0, integral_limit=0.2, integral_stuck_speed=0.01,
                            integral_deadband=0.004)
    expected = simulate(SIMULATION_ARM, THESIS_CASES["x1"], (0, 0, 0, 0), 30.0, controller_model=PROTOTYPE_ARM,
                        switching=IMPROVED_SWITCHING, gains2=gains2, **REALISTIC.simulate_kwargs(100.0))
    states = collector.states()
    assert len(states) == len(expected.x) == 3001
    worst = max(abs(a - b) for (_, x, _), xe in zip(states, expected.x) for a, b in zip(x, xe))
    assert worst <= 1e-9, f"graph departs from the in-process loop by {worst:g}"
    q1, _, q2, _ = states[-1][1]
    print(f"x1, model error, breakaway integral: final q1 {q1:+.4f} rad, q2 {q2:+.4f} rad")
    assert abs(q1) <= 0.005 and abs(q2) <= 0.005


def test_a_runs_metadata_records_the_integral_its_gains_file_sets():
    from underact_bringup.graph import run_metadata
    controllers = run_metadata(RunConfig(scenario="x1", controller_gains="gains_breakaway.yaml"))["controllers"]
    assert (controllers["kp2"], controllers["ki2"], controllers["ki1"]) == ("225.0", "225.0", "0.0")
    assert (controllers["integral_limit2"], controllers["integral_stuck_speed2"],
            controllers["integral_deadband2"]) == ("0.2", "0.01", "0.004")
    assert "integral_stuck_speed1" not in controllers
    assert "integral_stuck_speed2" not in run_metadata(RunConfig(scenario="x1"))["controllers"]


def test_lockstep_graph_at_the_thesis_hardware_rate_2048_hz():
    """Control at 1/2048 s (chapter V's sample time), physics at 4096 Hz: stamps that are not
    whole nanoseconds still pair, and the graph still equals the in-process loop."""
    run = RunConfig(scenario="x3", initial_state=THESIS_CASES["x3"], duration=1.0, control_rate=2048.0,
                    physics_rate=4096.0, extra_subscribers=1)
    codes, collector, group = run_specs(sim_graph(run), TOPICS)
    assert codes["plant_simulator"] == 0
    expected = simulate(SIMULATION_ARM, THESIS_CASES["x3"], (0, 0, 0, 0), 1.0, Rates(2048.0, 4096.0))
    states = collector.states()
    assert len(states) == len(expected.x) == 2049
    assert states[1][0] == 488281  # round(1e9 / 2048) ns
    worst = max(abs(a - b) for (_, x, _), xe in zip(states, expected.x) for a, b in zip(x, xe))
    assert worst <= 1e-9


def test_lockstep_graph_under_realistic_conditions_with_the_improved_rule_matches_in_process_loop():
    """bringup --conditions realistic --switching-rule improved: the plant node puts the Table 5.2
    motor and the 1.41 N m limit in the loop and the supervisor runs the improved rule, exactly
    as simulate() does with the same condition set."""
    from underact_core.conditions import REALISTIC
    from underact_core.switching import IMPROVED_SWITCHING
    run = RunConfig(scenario="x3", initial_state=THESIS_CASES["x3"], duration=5.0, conditions="realistic",
                    switching_rule="improved", extra_subscribers=1)
    assert run.torque_limit == 1.41 and run.motor_in_loop
    codes, collector, group = run_specs(sim_graph(run), TOPICS)
    assert codes["plant_simulator"] == 0, group.lines["plant_simulator"][-5:]
    expected = simulate(SIMULATION_ARM, THESIS_CASES["x3"], (0, 0, 0, 0), 5.0, switching=IMPROVED_SWITCHING,
                        **REALISTIC.simulate_kwargs())
    states = collector.states()
    assert len(states) == len(expected.x)
    worst = max(abs(a - b) for (_, x, _), xe in zip(states, expected.x) for a, b in zip(x, xe))
    assert worst <= 1e-9, f"graph departs from the in-process loop by {worst:g}"
    assert max(abs(s[2] - u) for s, u in zip(states[1:], expected.applied)) <= 1e-9
    # the conditions did act: without the motor the trajectory is another one
    plain = simulate(SIMULATION_ARM, THESIS_CASES["x3"], (0, 0, 0, 0), 5.0, switching=IMPROVED_SWITCHING)
    assert max(abs(a - b) for a, b in zip(plain.x[-1], expected.x[-1])) > 1e-3
