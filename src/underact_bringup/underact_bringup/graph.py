"""The node graph of a simulated run, as a list of NodeSpecs (what a launch file would say).

One RunConfig describes a run; `sim_graph` turns it into the processes to start.  The same
values go to the recorder as run metadata.
"""
from __future__ import annotations

import json
import math
import os
import subprocess
from dataclasses import asdict, dataclass

from underact_core.cases import THESIS_CASES
from underact_core.closed_loop import Rates
from underact_core.control_laws import GAIN_FIELDS, THESIS_GAINS
from underact_bag.graph_topics import GRAPH_TOPICS
from underact_core import interfaces as itf
from underact_core.errors import ParameterError

from .processes import NodeSpec

# PID option: the thesis gives no integral gains; ours keep the PD gains and add
# ki = kp * 1 s^-1 (integral time 1 s), which keeps s^3 + kv s^2 + kp s + ki stable.
PID_INTEGRAL_GAINS = {1: THESIS_GAINS[1][0], 2: THESIS_GAINS[2][0]}

# On the board the controllers see filtered encoder velocities, never exactly zero.  They keep
# the exact Coulomb law with a rest-speed deadband of one encoder count through the driver's
# filter at the stream rate (board_rest_speed; docs/friction.md "Measured velocities"): with
# the board's sensing emulated in process it ends x_d1..x_d4 (1 kHz, `realistic`) within
# 0.0044 rad, against 0.0027-0.0092 rad with the regularised tanh(dq / 0.02) compensation the
# board path used before and 0.0061-0.0244 rad with the exact test dq == 0.


def config_dir() -> str:
    """Where the workspace's config/ is: $UNDERACT_CONFIG_DIR, the installed share, or ./config."""
    env = os.environ.get("UNDERACT_CONFIG_DIR")
    if env:
        return env
    try:
        from ament_index_python.packages import get_package_share_directory
        share = os.path.join(get_package_share_directory("underact_bringup"), "config")
        if os.path.isfile(os.path.join(share, "graph.yaml")):
            return share
    except Exception:
        pass
    return os.path.abspath("config")


def config_file(name: str) -> str:
    """A file in config/ by bare name, or the path as given."""
    if os.sep in name or os.path.exists(name):
        path = name
    else:
        path = os.path.join(config_dir(), name)
    if not os.path.isfile(path):
        raise ParameterError(f"parameter file {name!r} not found (looked at {path})")
    return os.path.abspath(path)


@dataclass
class RunConfig:
    scenario: str = "x3"
    initial_state: tuple = THESIS_CASES["x3"]
    desired_state: tuple = (0.0, 0.0, 0.0, 0.0)
    duration: float = 30.0
    clock_mode: str = "lockstep"
    control_rate: float = 100.0
    physics_rate: float = 1000.0
    torque_limit: float = 1.41
    plant_arm: str = "arm_simulation.yaml"
    controller_arm: str = ""          # empty: the plant's file (no model error)
    outer_loop: str = "pd"            # or "pid"
    hysteresis_ratio: float = 0.0
    hysteresis_band: float = 0.0
    min_dwell: float = 0.0
    terminal_radius: float = 0.0      # rad; 0: the switching rule's own (none for eq. 3.37)
    record: str = ""                  # "": no recording; a path or "auto" (bag directory bags/<date>_<scenario>/)
    record_topics: tuple = ()         # () = every topic of the graph
    timing_report: str = ""
    figures_report: str = ""          # realtime form: the control process writes the run's figures here
    extra_subscribers: int = 0        # other readers of joint_states the plant must wait for
    controller_gains: str = ""        # params file with kp/kv per controller ("" = thesis gains)
    # the hardware path: a serial port replaces the simulator with the board driver
    board_port: str = ""              # "" = simulator; else the board's device (or the emulator's link)
    board_baud: int = 115200
    board_frame_set: str = "full"     # "compact": 5-byte frames each way (PROTOCOL.md), 2048 Hz fits 115200 baud
    emulate_board: bool = False       # also start board_emulator behind board_port (a pty symlink)
    emulator_link: str = "pty"        # "socket": the emulator listens on a Unix socket at board_port
    emulator_args: tuple = ()         # more board_emulator options (its faults: --reverse-motor, ...)
    conditions: str = ""              # "thesis" / "realistic" (underact_core.conditions): sets the limit and motor
    motor_in_loop: bool = False       # the Table 5.2 motor between command and joint
    switching_rule: str = "thesis"    # or "improved" (underact_core.switching.SWITCHING_RULES)
    foxglove_port: int = 0            # 0: no live view; else start foxglove_bridge on this port
    # the form: "graph" (every node a process of its own) or "realtime" (underact_realtime's
    # control_loop: hardware, controllers and supervisor in one loop); "" = graph for the
    # simulator, realtime for the board (only it holds the board's rate)
    form: str = ""
    publish_decimation: int = 1       # realtime form: publish every Nth sample (recording takes all)
    # realtime form in real time: the CPU of the loop's thread (underact_ros/cpu_affinity.py);
    # None = the last CPU when this process may use two or more, -1 = do not pin
    cpu_affinity: int | None = None
    # the identification's excitation (underact_core.excitation, its defaults, clipped to
    # torque_limit) in place of both controllers and the supervisor; realtime form only
    excitation: bool = False
    # "switched" (both controllers and the supervisor) or "trajectory": the optimal-control
    # baseline (underact_core.tracking.TrajectoryController) in their place, in either form
    controller: str = "switched"
    plan_file: str = ""               # trajectory: a saved Plan to track ("" = plan at start)
    plan_source: str = ""             # how the bringup came by plan_file (the bag's record underact.plan)

    def real_time(self) -> bool:
        """Whether the run keeps the wall clock (not lockstep, not the emulator's board time)."""
        return self.clock_mode == "realtime" or bool(self.board_port and not self.emulate_board)

    def loop_cpu(self) -> int:
        """The realtime form's loop CPU: cpu_affinity, or by default the last CPU in real time."""
        if self.cpu_affinity is not None:
            return self.cpu_affinity
        from underact_ros.cpu_affinity import NO_PINNING, default_loop_cpu
        return default_loop_cpu() if self.real_time() else NO_PINNING

    def __post_init__(self):
        if self.outer_loop not in ("pd", "pid"):
            raise ParameterError(f"outer loop must be 'pd' or 'pid', got {self.outer_loop!r}")
        if self.form not in ("", "graph", "realtime"):
            raise ParameterError(f"form must be 'graph' or 'realtime', got {self.form!r}")
        if self.controller not in CONTROLLER_KINDS:
            raise ParameterError(f"controller must be one of {list(CONTROLLER_KINDS)}, got {self.controller!r}")
        if self.controller == "trajectory" and self.excitation:
            raise ParameterError("--controller trajectory and --excitation exclude each other: each replaces the "
                                 "switched controller; drop one")
        if self.plan_file and self.controller != "trajectory":
            raise ParameterError("--plan needs --controller trajectory (it is the trajectory controller's plan)")
        if self.controller == "trajectory":
            other = [t for t in self.record_topics if t.lstrip("/") in SWITCHED_ONLY_TOPICS]
            if other:
                raise ParameterError(f"--controller trajectory runs no controller1, controller2 or supervisor: cannot "
                                     f"record {' '.join(other)}")
        if self.excitation and self.form == "graph":
            raise ParameterError("--excitation runs in the realtime form only (the control process runs it in "
                                 "place of the controllers); drop --form graph")
        if isinstance(self.publish_decimation, bool) or not isinstance(self.publish_decimation, int) \
                or self.publish_decimation < 1:
            raise ParameterError(f"publish decimation must be a whole number >= 1, got {self.publish_decimation!r}")
        if self.clock_mode not in ("lockstep", "realtime"):
            raise ParameterError(f"clock mode must be 'lockstep' or 'realtime', got {self.clock_mode!r}")
        if self.board_port and not self.emulate_board and self.clock_mode == "lockstep":
            raise ParameterError("a real board runs in real time: --clock-mode lockstep needs --emulate")
        if self.emulator_link not in ("pty", "socket"):
            raise ParameterError(f"emulator link must be 'pty' or 'socket', got {self.emulator_link!r}")
        Rates(self.control_rate, self.physics_rate)   # raises ParameterError naming the rate
        if self.conditions:
            from underact_core.conditions import condition_set
            c = condition_set(self.conditions)
            self.torque_limit = c.torque_limit
            self.motor_in_loop = c.motor_in_loop
        if self.excitation:
            excitation_for(self)                      # raises ParameterError if the limit is below its peak
            other = [t for t in self.record_topics if t.lstrip("/") not in (itf.STATE_TOPIC, itf.COMMAND_TOPIC)]
            if other:
                raise ParameterError(f"--excitation publishes only {itf.STATE_TOPIC} and {itf.COMMAND_TOPIC}: "
                                     f"cannot record {' '.join(other)}")
        from underact_core.switching import SWITCHING_RULES
        if self.cpu_affinity is not None:     # a CPU we may not run on: one line now
            from underact_ros.cpu_affinity import checked_cpu
            checked_cpu(self.cpu_affinity, "cpu affinity")
        if self.switching_rule not in SWITCHING_RULES:
            raise ParameterError(f"switching rule must be one of {sorted(SWITCHING_RULES)}, got {self.switching_rule!r}")
        for option, value in (("--hysteresis-ratio", self.hysteresis_ratio), ("--hysteresis-band", self.hysteresis_band),
                              ("--min-dwell", self.min_dwell), ("--terminal-radius", self.terminal_radius)):
            if not (math.isfinite(value) and value >= 0.0):
                raise ParameterError(f"{option} must be a finite number >= 0, got {value!r}")
        for name in ("initial_state", "desired_state"):
            if len(getattr(self, name)) != 4:
                raise ParameterError(f"{name} needs 4 numbers [q1, dq1, q2, dq2], got {list(getattr(self, name))}")


CONTROLLER_KINDS = ("switched", "trajectory")
# what only the switched controller publishes
SWITCHED_ONLY_TOPICS = (itf.CONTROLLER_TORQUE_TOPIC.format(1), itf.CONTROLLER_TORQUE_TOPIC.format(2),
                        itf.CONTROLLER_COMMAND_TOPIC.format(1), itf.CONTROLLER_COMMAND_TOPIC.format(2),
                        itf.ACTIVE_TOPIC, itf.ENERGY_TOPIC.format(1), itf.ENERGY_TOPIC.format(2),
                        "supervisor/reference")
# the trajectory controller's graph: what its recorder takes by default (the desired state
# with its type: it is not one of the switched graph's topics)
TRAJECTORY_GRAPH_TOPICS = (itf.STATE_TOPIC, itf.COMMAND_TOPIC, itf.REFERENCE_TOPIC,
                           f"{itf.TRAJECTORY_DESIRED_TOPIC}:sensor_msgs/msg/JointState")


def excitation_for(run: RunConfig):
    """The run's excitation: underact_core.excitation's default, clipped to the run's torque limit."""
    from underact_core.excitation import DEFAULT_PEAK, ExcitationError, fourier_excitation
    if not (math.isfinite(run.torque_limit) and run.torque_limit > DEFAULT_PEAK):
        raise ParameterError(f"--excitation peaks at {DEFAULT_PEAK:g} N m: --torque-limit must be above it, got "
                             f"{run.torque_limit!r}")
    try:
        return fourier_excitation(torque_limit=float(run.torque_limit))
    except ExcitationError as exc:
        raise ParameterError(str(exc)) from None


def software_version() -> str:
    here = os.path.dirname(os.path.abspath(__file__))
    try:
        out = subprocess.run(["git", "-C", here, "describe", "--always", "--dirty", "--abbrev=12"],
                             capture_output=True, text=True, timeout=5)
        if out.returncode == 0 and out.stdout.strip():
            return out.stdout.strip()
    except (OSError, subprocess.SubprocessError):
        pass
    return "unknown"


def run_metadata(run: RunConfig) -> dict:
    """The run's conditions, for the recorder's MCAP metadata records."""
    from underact_core.model import ArmParameters
    import yaml

    def arm_of(path):
        with open(path) as f:
            doc = yaml.safe_load(f)
        values = doc.get("/**", {}).get("ros__parameters", {}).get("arm", {})
        return ArmParameters(**values).as_dict()

    plant_file = config_file(run.plant_arm)
    controller_file = config_file(run.controller_arm) if run.controller_arm else plant_file
    ki = {1: 0.0, 2: 0.0}
    gains = {1: THESIS_GAINS[1], 2: THESIS_GAINS[2]}
    integral = {}     # what a gains file sets of the integral's other fields (gains_breakaway.yaml)
    if run.controller_gains:
        with open(config_file(run.controller_gains)) as f:
            doc = yaml.safe_load(f) or {}
        for which in (1, 2):
            p = doc.get(f"controller{which}", {}).get("ros__parameters", {})
            gains[which] = (float(p.get("kp", gains[which][0])), float(p.get("kv", gains[which][1])))
            ki[which] = float(p.get("ki", 0.0))
            integral.update({f"{name}{which}": repr(float(p[name]))   # the fields beside kp, kv, ki
                             for name in GAIN_FIELDS if name not in ("kp", "kv", "ki") and name in p})
    if run.outer_loop == "pid":
        ki = dict(PID_INTEGRAL_GAINS)
    ki1, ki2 = ki[1], ki[2]
    extra = {"excitation": {"excitation": excitation_for(run).to_json()}} if run.excitation else {}
    if run.plan_file:           # the plan tracked (the realtime process writes its own record again)
        from underact_control.trajectory_node import load_plan, plan_record
        extra["plan"] = plan_record(load_plan(run.plan_file, "--plan"), os.path.abspath(run.plan_file),
                                    run.plan_source or "given to the bringup")
    return {
        **extra,
        "run": {k: json.dumps(v) if not isinstance(v, str) else v for k, v in asdict(run).items()},
        "plant_arm": {k: repr(v) for k, v in arm_of(plant_file).items()},
        "controller_arm": {k: repr(v) for k, v in arm_of(controller_file).items()},
        "controllers": {"kp1": repr(gains[1][0]), "kv1": repr(gains[1][1]), "ki1": repr(ki1),
                        "kp2": repr(gains[2][0]), "kv2": repr(gains[2][1]), "ki2": repr(ki2), **integral},
        "software": {"version": software_version()},
    }


def plan_torque_limit(run: RunConfig) -> float:
    """The plan's torque limit: the run's, or where the plant has none (--torque-limit 0, the
    thesis set) the stall torque: a plan needs a bound."""
    from underact_core.closed_loop import STALL_TORQUE
    return float(run.torque_limit) if run.torque_limit > 0 else STALL_TORQUE


def plan_conditions(run: RunConfig) -> str:
    """The condition set the plan respects: the run's, or on a board (none given) `realistic`:
    the Table 5.2 motor stands between the command and the arm there, so the plan must keep
    within its voltage as well as its torque."""
    return run.conditions or ("realistic" if run.board_port else "")


def controller_model_of(run: RunConfig):
    """The controllers' arm (the plant's file without --controller-arm), from its params file."""
    import yaml
    from underact_core.model import ArmParameters
    path = config_file(run.controller_arm) if run.controller_arm else config_file(run.plant_arm)
    with open(path) as f:
        doc = yaml.safe_load(f) or {}
    return ArmParameters(**doc.get("/**", {}).get("ros__parameters", {}).get("arm", {}))


def start_state(run: RunConfig) -> tuple:
    """The state of the run's sample 0: the simulator's initial state, the origin on the board
    (its handshake zeroes the encoders of the arm at rest)."""
    return (0.0, 0.0, 0.0, 0.0) if run.board_port else tuple(float(v) for v in run.initial_state)


def plan_for_graph(run: RunConfig, path: str, out=None):
    """The graph form's plan, made (or --plan copied) by the bringup before any node starts,
    saved at `path` and given to the trajectory_controller node as its plan_file: the nodes of a
    real-time graph run from their start, and the recorder needs the plan's record at its start.
    ParameterError, one line, when no plan can be made."""
    import shutil
    from underact_core.planning import PlanningError, plan_point_to_point
    from underact_control.trajectory_node import describe_plan, plan_config_for
    os.makedirs(os.path.dirname(path) or ".", exist_ok=True)
    if os.path.exists(path):
        raise ParameterError(f"the plan's file {path} beside the recording exists already; choose another --record")
    if run.plan_file:
        shutil.copyfile(run.plan_file, path)
        run.plan_source = f"loaded from {os.path.abspath(run.plan_file)}"
    else:
        x0, goal = start_state(run), tuple(float(v) for v in run.desired_state)
        try:
            plan = plan_point_to_point(controller_model_of(run), x0, goal,
                                       plan_config_for(plan_torque_limit(run), plan_conditions(run)))
            plan.save(path)
        except PlanningError as exc:
            raise ParameterError(f"no plan from {list(x0)} to {list(goal)}: {exc}") from None
        run.plan_source = "planned by the bringup"
        if out is not None:
            print(f"[bringup] {describe_plan(plan)}; saved to {path}", file=out, flush=True)
    run.plan_file = os.path.abspath(path)
    return run.plan_file


def trajectory_spec(run: RunConfig, graph_file: str, controller_arm: str) -> NodeSpec:
    """The trajectory_controller node in place of both controllers and the supervisor."""
    params = {"control_rate": float(run.control_rate), "desired_state": [float(v) for v in run.desired_state],
              "torque_limit": plan_torque_limit(run), "conditions": plan_conditions(run),
              "plan_file": os.path.abspath(run.plan_file) if run.plan_file else "",
              # real time: a new reference is planned in a thread while the pose is held; lockstep
              # and board time: within its sample, deterministic
              "replan_in_background": run.real_time()}
    return NodeSpec("underact_control", "trajectory_controller", "trajectory_controller",
                    params_files=[graph_file, controller_arm], params=params)


# s from the sample a realtime graph's supervisor takes a new /reference at to the first it applies to
REALTIME_REFERENCE_LEAD = 0.2

EMULATOR_PRIORITY = 90     # board_emulator's SCHED_FIFO priority in real time (the loop asks 80)


def board_rest_speed(run: RunConfig) -> list:
    """The controllers' rest_speed on the board path (rad/s, shoulder and elbow): one encoder
    count through the driver's velocity filter, underact_core.sensing.rest_speed, from
    board_driver.yaml's encoder (ppr, quadrature) and velocity_cutoff_hz at the stream rate,
    which is the run's control rate (plant_specs)."""
    from underact_board_driver.encoders import EncoderGeometry
    from underact_core.sensing import rest_speed
    v = node_parameters([config_file("board_driver.yaml")], "board_driver")
    ppr, quadrature = v.get("encoder.ppr", [1072.0, 1024.0]), int(v.get("encoder.quadrature", 4))
    cutoff = float(v.get("velocity_cutoff_hz", 50.0))
    return [rest_speed(EncoderGeometry(float(n), quadrature).radians_per_count, cutoff, 1.0 / float(run.control_rate))
            for n in ppr]


def plant_specs(run: RunConfig) -> list:
    """The simulator, or on the hardware path the board driver (and the emulator if asked)."""
    # the two controllers (or the trajectory controller)
    subscribers = (1 if run.controller == "trajectory" else 2) + run.extra_subscribers + (1 if run.record else 0)
    if run.board_port:
        # a real board runs in real time; the emulator also on board time (lockstep), where the
        # driver ends the run after `duration` board seconds, as the lockstep plant does
        lockstep = run.emulate_board and run.clock_mode == "lockstep"
        specs = []
        if run.emulate_board:
            # in real time the emulator stands for the board's own processor: above the loop
            specs.append(NodeSpec("underact_board_driver", "board_emulator", "board_emulator", ros=False,
                                  args=["--link" if run.emulator_link == "pty" else "--socket", run.board_port,
                                        "--baud", str(run.board_baud),
                                        "--clock", "lockstep" if lockstep else "realtime",
                                        *(() if lockstep else ("--sched-priority", str(EMULATOR_PRIORITY))),
                                        *run.emulator_args]))
        params = {"port": run.board_port, "baud": int(run.board_baud), "stream_rate": float(run.control_rate),
                  "clock_mode": "lockstep" if lockstep else "realtime", "frame_set": run.board_frame_set}
        if lockstep:
            params.update(lockstep_subscribers=subscribers, duration=float(run.duration))
        specs.append(NodeSpec("underact_board_driver", "board_driver", "board_driver",
                              params_files=[config_file("board_driver.yaml")], params=params, required=lockstep))
        return specs
    return [NodeSpec("underact_sim", "plant_simulator", "plant_simulator",
                     params_files=[config_file("graph.yaml"), config_file(run.plant_arm)], required=True,
                     params={"clock_mode": run.clock_mode, "control_rate": float(run.control_rate),
                             "physics_rate": float(run.physics_rate), "duration": float(run.duration),
                             "initial_state": [float(v) for v in run.initial_state],
                             "torque_limit": float(run.torque_limit), "lockstep_subscribers": subscribers,
                             "motor_in_loop": bool(run.motor_in_loop),
                             "timing_report": run.timing_report})]


def sim_graph(run: RunConfig) -> list:
    """NodeSpecs for plant (or board driver), both controllers, supervisor and reference
    (plus the recorder)."""
    graph_file = config_file("graph.yaml")
    plant_arm = config_file(run.plant_arm)
    controller_arm = config_file(run.controller_arm) if run.controller_arm else plant_arm
    gains = [config_file(run.controller_gains)] if run.controller_gains else []
    desired = [float(v) for v in run.desired_state]
    specs = plant_specs(run)
    if run.controller == "trajectory":
        specs.append(trajectory_spec(run, graph_file, controller_arm))
    else:
        rest_speed = board_rest_speed(run) if run.board_port else [0.0, 0.0]
        for which, exe in ((1, "collocated_controller"), (2, "noncollocated_controller")):
            # --outer-loop pid sets ki; pd leaves it to the files (0 in graph.yaml; a gains file
            # such as gains_breakaway.yaml may set it)
            pid = {"ki": PID_INTEGRAL_GAINS[which]} if run.outer_loop == "pid" else {}
            specs.append(NodeSpec("underact_control", exe, f"controller{which}",
                                  params_files=[graph_file, controller_arm, *gains],
                                  params={**pid, "control_rate": float(run.control_rate), "desired_state": desired,
                                          "compensation_velocity_scale": 0.0, "rest_speed": list(rest_speed)}))
        specs.append(NodeSpec("underact_control", "supervisor", "supervisor", params_files=[graph_file],
                              params={"desired_state": desired, "switching_rule": run.switching_rule,
                                      "hysteresis_ratio": float(run.hysteresis_ratio),
                                      "hysteresis_band": float(run.hysteresis_band),
                                      "min_dwell": float(run.min_dwell),
                                      "terminal_radius": float(run.terminal_radius),
                                      # real time: a new /reference applies 0.2 s after the supervisor
                                      # takes it, by which time every controller holds it (docs/design.md)
                                      "reference_lead": REALTIME_REFERENCE_LEAD if run.real_time() else 0.0}))
    specs.append(NodeSpec("underact_control", "reference", "reference", params_files=[graph_file],
                          params={"desired_state": desired}))
    if run.record:
        specs.insert(0, recorder_spec(run))
    if run.foxglove_port:
        # first, so that its /robot_description is there for the recorder from the start
        specs.insert(0, NodeSpec("underact_foxglove", "foxglove_bridge", "foxglove_bridge",
                                 params={"port": int(run.foxglove_port)}))
    return specs


# the graph's topics that every graph (plant or board driver, both controllers, supervisor,
# reference) publishes from its start: all but joint_states itself and the lockstep plant's
# /clock.  In lockstep the recorder takes joint_states, and so lets the run begin, only when
# it has matched a writer on each of them that it records
ALWAYS_PUBLISHED = tuple(t for t in GRAPH_TOPICS if t not in (itf.STATE_TOPIC, "/clock"))


def record_path(run: RunConfig) -> str:
    """Where the run records: the path given, or for 'auto' a new name under bags/ (a bag
    directory in the graph form, an MCAP file in the realtime form); '' for no recording."""
    if not run.record:
        return ""
    if run.record != "auto":
        return os.path.abspath(run.record)
    from underact_bag.bagfile import default_bag_name
    from underact_bag.runinfo import default_bag_dir
    suffix = {} if resolved_form(run) == "realtime" else {"suffix": ""}
    return os.path.join(default_bag_dir(), default_bag_name(run.scenario, **suffix))


def recorder_spec(run: RunConfig) -> NodeSpec:
    params = {"scenario": run.scenario, "run_metadata": json.dumps(run_metadata(run))}
    trajectory = run.controller == "trajectory"
    topics = run.record_topics or (TRAJECTORY_GRAPH_TOPICS if trajectory else ())
    if topics:
        params["topics"] = [str(t) for t in topics]
    # the barrier in both clock modes: the plant (lockstep or realtime) starts when it sees its
    # joint_states readers, and the recorder's comes only once it has matched a writer on every
    # other topic it records, so the bag has every topic from the run's first sample
    published = ((itf.COMMAND_TOPIC, itf.REFERENCE_TOPIC, itf.TRAJECTORY_DESIRED_TOPIC) if trajectory
                 else ALWAYS_PUBLISHED)
    recorded = {t.split(":", 1)[0].lstrip("/") for t in topics} if topics else set(ALWAYS_PUBLISHED)
    ready = [t for t in published if t in recorded]
    if ready:
        params["ready_topics"] = ready
    if run.record != "auto":
        params["output"] = os.path.abspath(run.record)
    return NodeSpec("underact_bag", "recorder", "recorder", params=params)


# ----------------------------------------------------------------------------- the realtime form
REALTIME_NODES = ("control_loop", "plant_simulator", "board_driver", "controller1", "controller2", "supervisor",
                  "trajectory_controller")


def resolved_form(run: RunConfig) -> str:
    return run.form or ("realtime" if run.board_port or run.excitation else "graph")


def graph_for(run: RunConfig) -> list:
    """The NodeSpecs of the run in its form (see RunConfig.form)."""
    return realtime_graph(run) if resolved_form(run) == "realtime" else sim_graph(run)


def _nested(flat: dict) -> dict:
    out = {}
    for key, value in flat.items():
        d = out
        *parents, leaf = key.split(".")
        for name in parents:
            d = d.setdefault(name, {})
        d[leaf] = value
    return out


def _flat(tree: dict, prefix: str = "") -> dict:
    out = {}
    for key, value in (tree or {}).items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(_flat(value, name + "."))
        else:
            out[name] = value
    return out


def node_parameters(files, node: str, params: dict | None = None) -> dict:
    """A node's parameters from params files as rcl reads them (the '/**' section, then the
    node's own, file after file; later values win), then explicit -p values."""
    import yaml
    values = {}
    for path in files:
        with open(path) as f:
            doc = yaml.safe_load(f) or {}
        for key in ("/**", node, f"/{node}"):
            values.update(_flat((doc.get(key) or {}).get("ros__parameters", {})))
    values.update(params or {})
    return values


def _plain_dumper():
    import yaml

    class PlainDumper(yaml.SafeDumper):
        def ignore_aliases(self, data):      # rcl's params parser knows no YAML anchors
            return True
    return PlainDumper


def realtime_params_file(run: RunConfig, directory: str | None = None) -> str:
    """One params file keyed by node name for the control process, composed from the same
    files and values the graph form gives each node (so both forms run the same set-up)."""
    import tempfile
    specs = sim_graph(RunConfig(**{**asdict(run), "record": ""}))
    if run.board_port:
        for spec in specs:
            if spec.executable == "board_driver":
                spec.params = {**spec.params, "duration": float(run.duration)}
    loop = {"hardware": "board" if run.board_port else "sim", "publish_decimation": int(run.publish_decimation),
            "wait_for_subscribers": int(run.extra_subscribers), "timing_report": run.timing_report,
            "cpu_affinity": int(run.loop_cpu())}
    if run.excitation:
        loop["excitation"] = excitation_for(run).to_json()
    if run.controller != "switched":
        loop["controller"] = run.controller
    if run.figures_report:
        loop["figures_report"] = os.path.abspath(run.figures_report)
    if run.record:
        loop["record"] = record_path(run)
        loop["scenario"] = run.scenario
        loop["run_metadata"] = json.dumps(run_metadata(run))
        if run.record_topics:
            loop["record_topics"] = [t.lstrip("/") for t in run.record_topics]
    directory = directory or tempfile.mkdtemp(prefix="underact-realtime-")
    return compose_control_process_params(specs, loop, os.path.join(directory, f"control_loop_{run.scenario}.yaml"))


def compose_control_process_params(specs, loop: dict, path: str) -> str:
    """Write the control process's params file: each node of `specs` (the graph form's
    NodeSpecs) that the process holds, keyed by its name, with the parameters its params
    files and values give it, plus the control_loop node's own `loop` parameters."""
    import yaml
    by_name = {spec.name or spec.executable: spec for spec in specs}
    doc = {}
    for name in REALTIME_NODES[1:]:
        spec = by_name.get(name)
        if spec is not None:
            doc[name] = {"ros__parameters": _nested(node_parameters(spec.params_files, name, spec.params))}
    doc["control_loop"] = {"ros__parameters": loop}
    with open(path, "w") as f:
        f.write("# Composed by underact_bringup.graph from config/*.yaml and the run's options\n")
        yaml.dump(doc, f, Dumper=_plain_dumper(), sort_keys=False)
    return path


def realtime_graph(run: RunConfig, directory: str | None = None) -> list:
    """The realtime form: one control process (plus the board emulator, if asked, and the
    reference node, so `ros2 param set /reference desired_state` works as in the graph)."""
    specs = [s for s in plant_specs(run) if s.executable == "board_emulator"] if run.board_port else []
    if run.loop_cpu() >= 0 and run.real_time():
        for spec in specs:          # the emulator stands for the board's processor: off the loop's CPU
            spec.args = [*spec.args, "--avoid-cpu", str(run.loop_cpu())]
    board_time = run.board_port and run.emulate_board and run.clock_mode == "lockstep"
    specs.append(NodeSpec("underact_realtime", "control_loop",   # no __node remap: it holds several nodes
                          params_files=[realtime_params_file(run, directory)],
                          required=not run.board_port or bool(board_time)))
    if not run.excitation:      # the excitation has no target
        specs.append(NodeSpec("underact_control", "reference", "reference", params_files=[config_file("graph.yaml")],
                              params={"desired_state": [float(v) for v in run.desired_state]}))
    return specs
