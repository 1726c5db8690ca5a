"""`--controller trajectory` without starting anything: the bringup's one-line refusals, the
nodes each form would start, the plan's file beside a recording, and the parameter page.

In-process (bringup.main with --print-commands, graph_for, param_reference): no process, no
ROS graph.  The plan files here are made by planning.plan_point_to_point once per module."""
import os

import pytest

from underact_bringup import bringup
from underact_bringup.graph import RunConfig, graph_for, realtime_params_file
from underact_control.trajectory_node import plan_path_for

pytestmark = pytest.mark.unit

XD1 = (2.0, 0.0, 0.0, 0.0)


@pytest.fixture(scope="module")
def xd1_plan(tmp_path_factory):
    """A plan from rest at 0 to x_d1 on the simulation arm, saved."""
    from underact_core.model import SIMULATION_ARM
    from underact_core.planning import plan_point_to_point
    path = tmp_path_factory.mktemp("plan") / "xd1.plan.npz"
    plan_point_to_point(SIMULATION_ARM, (0.0, 0.0, 0.0, 0.0), XD1).save(str(path))
    return str(path)


def refusal(capsys, *args):
    """bringup's exit code and its whole stderr for these options (nothing is started)."""
    code = bringup.main([*args, "--print-commands"])
    captured = capsys.readouterr()
    return code, captured.err, captured.out


@pytest.mark.parametrize("args, line", [
    (("--controller", "trajectory", "--excitation"),
     "bringup: --controller trajectory and --excitation exclude each other: each replaces the switched controller; "
     "drop one"),
    (("--plan", "x.plan.npz"),
     "bringup: --plan needs --controller trajectory (it is the trajectory controller's plan)"),
    (("--controller", "trajectory", "--switching-rule", "improved"),
     "bringup: --switching-rule set the switched controller: --controller trajectory runs no supervisor and no PFL "
     "outer loop; drop it"),
    (("--controller", "trajectory", "--outer-loop", "pid", "--min-dwell", "0.1"),
     "bringup: --min-dwell and --outer-loop set the switched controller: --controller trajectory runs no supervisor "
     "and no PFL outer loop; drop them"),
    (("--controller", "trajectory", "--record", "r.mcap", "--record-topics", "joint_states",
      "supervisor/active_controller"),
     "bringup: --controller trajectory runs no controller1, controller2 or supervisor: cannot record "
     "supervisor/active_controller"),
    (("--controller", "trajectory", "--plan", "/nonexistent/p.npz"),
     "bringup: --plan: plan file /nonexistent/p.npz does not exist"),
])
def test_bad_combinations_are_refused_in_one_line(capsys, args, line):
    code, err, out = refusal(capsys, *args)
    assert code == bringup.EXIT_BAD_INPUT
    assert err.strip() == line
    assert out == ""


def test_a_plan_that_disagrees_with_the_run_is_refused_in_one_line(capsys, xd1_plan, tmp_path):
    code, err, _ = refusal(capsys, "--controller", "trajectory", "--plan", xd1_plan, "--desired-state", "1", "0", "0",
                           "0")
    assert code == 2 and err.strip() == (
        f"bringup: --plan {xd1_plan} goes to [2.0, 0.0, 0.0, 0.0], not to the desired state [1.0, 0.0, 0.0, 0.0]; "
        f"drop --desired-state / --prototype-case, or plan again without --plan")
    code, err, _ = refusal(capsys, "--controller", "trajectory", "--plan", xd1_plan, "--case", "x3")
    assert code == 2 and err.strip() == (
        f"bringup: --plan {xd1_plan} starts at [0.0, 0.0, 0.0, 0.0], not at the run's initial state "
        f"[2.0, 0.0, 2.0, 0.0]; drop --case / --initial-state")
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a plan")
    code, err, _ = refusal(capsys, "--controller", "trajectory", "--plan", str(junk))
    assert code == 2 and len(err.strip().splitlines()) == 1 and err.startswith(f"bringup: --plan: plan file {junk} "
                                                                             f"is not a plan")


def run_of(*args) -> RunConfig:
    import argparse
    parser = argparse.ArgumentParser()
    bringup.add_run_arguments(parser)
    return bringup.run_config_from(parser.parse_args(list(args)))


def test_the_graph_form_runs_the_trajectory_controller_in_place_of_three_nodes(capsys, xd1_plan):
    """--plan: the plan's start and goal are the run's; no controller1, controller2, supervisor."""
    code, err, out = refusal(capsys, "--controller", "trajectory", "--plan", xd1_plan)
    assert code == 0, err
    assert [line.split()[3] for line in out.strip().splitlines()] == ["plant_simulator", "trajectory_controller",
                                                                      "reference"]
    run = run_of("--controller", "trajectory", "--plan", xd1_plan)
    assert (run.initial_state, run.desired_state, run.scenario) == ((0.0, 0.0, 0.0, 0.0), XD1, "plan")
    specs = {s.name: s for s in graph_for(run)}
    assert set(specs) == {"plant_simulator", "trajectory_controller", "reference"}
    p = specs["trajectory_controller"].params
    assert p["plan_file"] == xd1_plan and p["desired_state"] == list(XD1)
    assert p["replan_in_background"] is False             # lockstep: replanned within the sample
    assert p["torque_limit"] == 1.41 and p["conditions"] == ""
    assert specs["plant_simulator"].params["lockstep_subscribers"] == 1     # one controller reads joint_states
    # the thesis set has no torque limit; the plan keeps the stall torque
    thesis = graph_for(run_of("--controller", "trajectory", "--conditions", "thesis", "--clock-mode", "realtime"))
    p = {s.name: s for s in thesis}["trajectory_controller"].params
    assert p["torque_limit"] == 1.41 and p["conditions"] == "thesis" and p["replan_in_background"] is True


def test_the_realtime_form_composes_the_trajectory_controllers_parameters(tmp_path, xd1_plan):
    import yaml
    run = RunConfig(scenario="plan", initial_state=(0.0, 0.0, 0.0, 0.0), desired_state=XD1, form="realtime",
                    controller="trajectory", plan_file=xd1_plan, clock_mode="realtime")
    specs = graph_for(run)
    assert [s.executable for s in specs] == ["control_loop", "reference"]
    with open(realtime_params_file(run, str(tmp_path))) as f:
        doc = yaml.safe_load(f)
    assert set(doc) == {"plant_simulator", "trajectory_controller", "control_loop"}
    assert doc["control_loop"]["ros__parameters"]["controller"] == "trajectory"
    p = doc["trajectory_controller"]["ros__parameters"]
    assert p["plan_file"] == xd1_plan and p["desired_state"] == list(XD1) and p["replan_in_background"] is True
    assert p["arm"]["m1"] == 0.12


def test_on_a_board_the_plan_keeps_within_the_motor_unless_told_otherwise(tmp_path):
    """Through the board the Table 5.2 motor stands between the command and the arm: the plan
    respects its voltage (the realistic set) unless --conditions says which set."""
    import yaml
    for given, expected in (("", "realistic"), ("thesis", "thesis")):
        run = RunConfig(scenario="xd1", initial_state=(0.0, 0.0, 0.0, 0.0), desired_state=XD1, controller="trajectory",
                        board_port=str(tmp_path / "board"), emulate_board=True, conditions=given)
        with open(realtime_params_file(run, str(tmp_path))) as f:
            p = yaml.safe_load(f)["trajectory_controller"]["ros__parameters"]
        assert p["conditions"] == expected, given
    simulated = RunConfig(scenario="xd1", initial_state=(0.0, 0.0, 0.0, 0.0), desired_state=XD1,
                          controller="trajectory")
    assert {s.name: s for s in graph_for(simulated)}["trajectory_controller"].params["conditions"] == ""


def test_the_plan_goes_beside_the_recording():
    assert plan_path_for("/b/run.mcap") == "/b/run.plan.npz"
    assert plan_path_for("/b/2024_x3") == "/b/2024_x3.plan.npz"
    assert plan_path_for("/b/2024_x3/") == "/b/2024_x3.plan.npz"


def test_the_bringup_plans_for_the_graph_and_records_where(tmp_path):
    """plan_for_graph: the plan is made before the nodes start, saved beside the bag, given to
    the node and written into the recorder's run metadata."""
    import json
    from underact_bringup.graph import plan_for_graph, sim_graph
    from underact_core.planning import Plan
    bag = str(tmp_path / "bag")
    run = RunConfig(scenario="xd1", initial_state=(0.0, 0.0, 0.0, 0.0), desired_state=XD1, controller="trajectory",
                    record=bag, duration=3.0)
    path = plan_for_graph(run, plan_path_for(bag))
    assert path == bag + ".plan.npz" and Plan.load(path).x_goal == XD1
    specs = {s.name: s for s in sim_graph(run)}
    assert set(specs) == {"recorder", "plant_simulator", "trajectory_controller", "reference"}
    assert specs["trajectory_controller"].params["plan_file"] == path
    recorder = specs["recorder"].params
    assert recorder["topics"] == ["joint_states", "torque_command", "reference",
                                  "trajectory/desired:sensor_msgs/msg/JointState"]
    assert recorder["ready_topics"] == ["torque_command", "reference", "trajectory/desired"]
    plan = json.loads(recorder["run_metadata"])["plan"]
    assert plan["file"] == path and plan["source"] == "planned by the bringup"
    assert json.loads(plan["plan.x_goal"]) == list(XD1)
    with pytest.raises(Exception, match="exists already"):
        plan_for_graph(RunConfig(**{**run.__dict__, "plan_file": ""}), path)


def test_the_parameter_page_lists_the_trajectory_controller_and_is_in_sync():
    from underact_bringup import param_reference
    page = param_reference.render()
    assert "### `/trajectory_controller`" in page and "### `/trajectory_controller` (control process)" in page
    assert param_reference.main(["--check"]) == 0, "docs/reference/parameters.md is stale: run " \
                                                   "python -m underact_bringup.param_reference"
    assert os.path.isfile(param_reference.PAGE)
