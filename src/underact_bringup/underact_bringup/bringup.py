"""`bringup`: start the simulated graph as separate processes, as `ros2 launch` would.

Streams every node's log prefixed with its name, stops them all on Ctrl-C or SIGTERM or
when the plant's run ends, and sets ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST unless the
environment already chose a range.

    ros2 run underact_bringup bringup --case x3            # thesis case x3(0), lockstep, 30 s
    ros2 run underact_bringup bringup --initial-state 0 0 2 0 --clock-mode realtime
    ros2 run underact_bringup bringup --print-commands     # the equivalent ros2 run lines
    ros2 run underact_bringup bringup --board /dev/ttyUSB0 --prototype-case xd3   # the real arm
    ros2 run underact_bringup bringup --board /tmp/board --emulate --prototype-case xd1
    ros2 run underact_bringup bringup --board /dev/ttyUSB0 --excitation --record   # for identify
    ros2 run underact_bringup bringup --controller trajectory --case x1 --record  # the optimal-control baseline
    ros2 run underact_bringup bringup --controller trajectory --plan bags/RUN.plan.npz   # a recorded run's plan again
"""
from __future__ import annotations

import argparse
import json
import os
import shlex
import shutil
import sys
import tempfile
import time

from underact_core.errors import ParameterError

from underact_core.cases import PROTOTYPE_CASES, THESIS_CASES
from underact_ros.spin import stop_on_signals

from underact_core.excitation import DEFAULT_DURATION as EXCITATION_DURATION, DEFAULT_RATE as EXCITATION_RATE

from .graph import RunConfig, graph_for, plan_for_graph, record_path, resolved_form
from underact_control.trajectory_node import plan_path_for

BOARD_GAINS = "gains_prototype.yaml"
from .processes import LaunchError, ProcessGroup, how_it_ended


def add_run_arguments(parser: argparse.ArgumentParser):
    parser.add_argument("--case", choices=sorted(THESIS_CASES), default=None,
                        help="thesis simulation case (initial state, target the origin); default x3")
    parser.add_argument("--initial-state", type=float, nargs=4, metavar=("Q1", "DQ1", "Q2", "DQ2"),
                        help="initial state, overrides --case")
    parser.add_argument("--desired-state", type=float, nargs=4, metavar=("Q1", "DQ1", "Q2", "DQ2"),
                        default=None, help="desired state (default the origin)")
    parser.add_argument("--duration", type=float, default=None,
                        help=f"run length in s (default 30; with --excitation {EXCITATION_DURATION:g}, the excitation's)")
    parser.add_argument("--excitation", action="store_true",
                        help="drive the shoulder with the identification's excitation (underact_core.excitation: "
                             "ten harmonics of 0.2 Hz, 0.06 N m peak, a weak hold on 0) in place of the two "
                             "controllers and the supervisor, from rest; realtime form only; record it with "
                             "--record for `identify`")
    parser.add_argument("--controller", choices=("switched", "trajectory"), default="switched",
                        help="switched (default): the two PFL controllers and the supervisor; trajectory: the "
                             "optimal-control baseline in their place (underact_core.planning: a minimum-time plan "
                             "to the desired state, tracked by underact_core.tracking), either form")
    parser.add_argument("--plan", default="", metavar="FILE",
                        help="--controller trajectory: track this saved plan (.npz, e.g. the <bag>.plan.npz a "
                             "recorded run left) instead of planning at start; its goal is the desired state and "
                             "its start the initial state unless given")
    parser.add_argument("--clock-mode", choices=("lockstep", "realtime"), default=None,
                        help="lockstep (default; with --board only for --emulate: board time) or realtime "
                             "(the default for a real board)")
    parser.add_argument("--control-rate", type=float, default=100.0,
                        help="Hz (default 100; 1000 with --board or --excitation)")
    parser.add_argument("--physics-rate", type=float, default=1000.0, help="Hz, a multiple of the control rate")
    parser.add_argument("--torque-limit", type=float, default=1.41, help="N m (default 1.41, the stall torque)")
    parser.add_argument("--plant-arm", default="arm_simulation.yaml",
                        help="params file with the plant's arm.* (default config/arm_simulation.yaml)")
    parser.add_argument("--controller-arm", default="",
                        help="params file with the controllers' model (default: the plant's; give another to study model error)")
    parser.add_argument("--outer-loop", choices=("pd", "pid"), default="pd")
    parser.add_argument("--conditions", choices=("thesis", "realistic"), default="",
                        help="a named condition set (torque limit, motor); overrides --torque-limit")
    parser.add_argument("--switching-rule", choices=("thesis", "improved"), default="thesis",
                        help="improved: normalised energies, hysteresis 2 out of controller 2 and 0.5 into it, "
                             "terminal phase (docs/friction.md)")
    parser.add_argument("--hysteresis-ratio", type=float, default=0.0)
    parser.add_argument("--hysteresis-band", type=float, default=0.0)
    parser.add_argument("--min-dwell", type=float, default=0.0, help="s between switches (default 0)")
    parser.add_argument("--terminal-radius", type=float, default=0.0,
                        help="rad: the elbow's radius of the terminal phase (default 0: the rule's own, 0.004 for "
                             "improved; through the board's encoders 0.0065, README)")
    parser.add_argument("--record", nargs="?", const="auto", default="",
                        help="record a rosbag2 bag directory (default name under bags/), or to the path "
                             "given (a bare MCAP file if it ends in .mcap)")
    parser.add_argument("--record-topics", nargs="+", default=(), metavar="TOPIC",
                        help="record only these topics (default: all)")
    parser.add_argument("--timing-report", default="", help="realtime mode: write latency figures to this JSON")
    parser.add_argument("--foxglove", nargs="?", type=int, const=8765, default=0, metavar="PORT",
                        help="also start foxglove_bridge: a Foxglove WebSocket server on ws://localhost:PORT "
                             "(default 8765)")
    parser.add_argument("--gains", default=None,
                        help="params file with the controllers' kp/kv (default: the thesis gains; with --board "
                             f"config/{BOARD_GAINS})")
    parser.add_argument("--form", choices=("graph", "realtime"), default="",
                        help="graph: every node a process (default for the simulator); realtime: one control "
                             "process at the hardware rate (default with --board)")
    parser.add_argument("--publish-decimation", type=int, default=1,
                        help="realtime form: publish every Nth sample (recording takes every sample)")
    parser.add_argument("--cpu-affinity", type=int, default=None, metavar="CPU",
                        help="realtime form in real time: run the loop's thread on this CPU, and the rest of "
                             "the run off it (default: the last CPU when there are two or more; -1: do not pin)")
    parser.add_argument("--wait-for-readers", type=int, default=0, metavar="N",
                        help="start only when N readers of joint_states besides the run's own are matched (a "
                             "recorder or a ros2 topic echo started on its own, a test), so that they see the run "
                             "from its first sample; either clock mode (a real board's graph form streams at once)")
    hw = parser.add_argument_group("hardware path (the board driver replaces the simulator)")
    hw.add_argument("--board", metavar="PORT", default="",
                    help="serial device of the control board, or the link path of --emulate")
    hw.add_argument("--emulate", action="store_true", help="also start board_emulator behind PORT (a pty symlink)")
    hw.add_argument("--emulator-link", choices=("pty", "socket"), default="pty",
                    help="--emulate: the emulator behind a pty (default, as a serial device) or listening on a "
                         "Unix socket at PORT, which the driver opens as its port (no tty layer in the way)")
    hw.add_argument("--emulator-args", default="", metavar="'ARGS'",
                    help="--emulate: more board_emulator options, one string after '=', e.g. "
                         "--emulator-args='--freeze-encoder 3' or --emulator-args=--reverse-motor (the wiring "
                         "faults the driver must catch; board_emulator --help)")
    hw.add_argument("--baud", type=int, default=115200)
    hw.add_argument("--frame-set", choices=("full", "compact"), default="full",
                    help="board frames: full (10-byte board, 9-byte host frames) or compact (5 bytes each way, "
                         "after a handshake on full ones: 2048 Hz fits 115200 baud; PROTOCOL.md)")
    hw.add_argument("--prototype-case", choices=sorted(PROTOTYPE_CASES),
                    help="chapter V desired state (the arm starts wherever it is: encoders zero at start)")


# options of the switched controller alone, with their defaults: (option, attribute, default)
SWITCHED_OPTIONS = (("--switching-rule", "switching_rule", "thesis"), ("--hysteresis-ratio", "hysteresis_ratio", 0.0),
                    ("--hysteresis-band", "hysteresis_band", 0.0), ("--min-dwell", "min_dwell", 0.0),
                    ("--terminal-radius", "terminal_radius", 0.0), ("--outer-loop", "outer_loop", "pd"),
                    ("--gains", "gains", None))


def trajectory_choices(args):
    """--controller trajectory's checks, one line each; with --plan, the plan's start and goal
    as the run's initial and desired state where they are not given: (initial, desired) or
    (None, None)."""
    if args.plan and args.controller != "trajectory":
        raise ParameterError("--plan needs --controller trajectory (it is the trajectory controller's plan)")
    if args.controller != "trajectory":
        return None, None
    if args.excitation:
        raise ParameterError("--controller trajectory and --excitation exclude each other: each replaces the "
                             "switched controller; drop one")
    given = [option for option, name, default in SWITCHED_OPTIONS if getattr(args, name) != default]
    if given:
        raise ParameterError(f"{' and '.join(given)} set the switched controller: --controller trajectory runs no "
                             f"supervisor and no PFL outer loop; drop {'them' if len(given) > 1 else 'it'}")
    if not args.plan:
        return None, None
    from underact_control.trajectory_node import load_plan, same_state
    plan = load_plan(args.plan, "--plan")
    start, goal = tuple(float(v) for v in plan.x0), tuple(float(v) for v in plan.x_goal)
    desired = tuple(args.desired_state) if args.desired_state else (
        PROTOTYPE_CASES[args.prototype_case] if args.prototype_case else None)
    if desired is not None and not same_state(desired, goal):
        raise ParameterError(f"--plan {args.plan} goes to {list(goal)}, not to the desired state {list(desired)}; "
                             f"drop --desired-state / --prototype-case, or plan again without --plan")
    initial = tuple(args.initial_state) if args.initial_state else (
        THESIS_CASES[args.case] if args.case else None)
    if args.board:
        initial = (0.0, 0.0, 0.0, 0.0)          # the arm starts at the zeroed encoders
    if initial is not None and not same_state(initial, start, 1e-6):
        raise ParameterError(f"--plan {args.plan} starts at {list(start)}, not at the run's initial state "
                             f"{list(initial)}" + ("" if args.board else "; drop --case / --initial-state"))
    return start, goal


def run_config_from(args) -> RunConfig:
    plan_start, plan_goal = trajectory_choices(args)
    if args.excitation:
        given = [name for name, value in (("--case", args.case), ("--prototype-case", args.prototype_case),
                                          ("--desired-state", args.desired_state)) if value]
        if given:
            raise ParameterError(f"--excitation has no target: it drives the shoulder from rest with its own torque; "
                                 f"drop {' and '.join(given)}")
    case = args.case or "x3"
    initial = tuple(args.initial_state) if args.initial_state else (
        (0.0, 0.0, 0.0, 0.0) if args.excitation else THESIS_CASES[case])
    scenario = ("excitation" if args.excitation else case) if not args.initial_state else "custom"
    if plan_start is not None and not (args.initial_state or args.case):
        initial, scenario = plan_start, "plan"      # where the plan starts
    duration = args.duration if args.duration is not None else (EXCITATION_DURATION if args.excitation else 30.0)
    desired = tuple(args.desired_state) if args.desired_state else (plan_goal or (0.0, 0.0, 0.0, 0.0))
    controller_arm, gains, rate = args.controller_arm, args.gains or "", args.control_rate
    if args.excitation and args.control_rate == 100.0:
        rate = EXCITATION_RATE      # the excitation's samples: what identify is tested on
    clock_mode = args.clock_mode or ("realtime" if args.board and not args.emulate else "lockstep")
    if args.board:
        # the prototype: Table 5.1 model, gains tuned for it, the board's 1 kHz stream
        controller_arm = controller_arm or "arm_prototype.yaml"
        gains = BOARD_GAINS if args.gains is None else args.gains
        rate = args.control_rate if args.control_rate != 100.0 else 1000.0
        initial = (0.0, 0.0, 0.0, 0.0)
        scenario = "board_excitation" if args.excitation else "board"
    if args.prototype_case:
        desired = PROTOTYPE_CASES[args.prototype_case]
        scenario = f"{scenario}_{args.prototype_case}"
    elif args.emulate and not args.board:
        raise ParameterError("--emulate needs --board PATH (where the emulator's pty link goes)")
    try:
        emulator_args = tuple(shlex.split(args.emulator_args))
    except ValueError as exc:
        raise ParameterError(f"--emulator-args {args.emulator_args!r}: {exc}") from None
    if emulator_args and not args.emulate:
        raise ParameterError("--emulator-args needs --emulate (they are board_emulator's options)")
    if args.emulator_link != "pty" and not args.emulate:
        raise ParameterError(f"--emulator-link {args.emulator_link} needs --emulate (it says where the emulator listens)")
    if args.wait_for_readers < 0:
        raise ParameterError(f"--wait-for-readers must be 0 or more, got {args.wait_for_readers}")
    return RunConfig(scenario=scenario, initial_state=initial, desired_state=desired,
                     duration=duration, clock_mode=clock_mode, control_rate=rate, excitation=args.excitation,
                     physics_rate=args.physics_rate if not args.board else rate,
                     torque_limit=args.torque_limit, plant_arm=args.plant_arm,
                     controller_arm=controller_arm, outer_loop=args.outer_loop,
                     hysteresis_ratio=args.hysteresis_ratio, hysteresis_band=args.hysteresis_band,
                     min_dwell=args.min_dwell, terminal_radius=args.terminal_radius, record=args.record, timing_report=args.timing_report,
                     record_topics=tuple(args.record_topics), controller_gains=gains, board_port=args.board, board_baud=args.baud,
                     board_frame_set=args.frame_set,
                     emulate_board=args.emulate, emulator_link=args.emulator_link, emulator_args=emulator_args, conditions=args.conditions, switching_rule=args.switching_rule,
                     foxglove_port=args.foxglove, form=args.form, publish_decimation=args.publish_decimation,
                     extra_subscribers=args.wait_for_readers, cpu_affinity=args.cpu_affinity,
                     controller=args.controller, plan_file=os.path.abspath(args.plan) if args.plan else "")


# bringup's exit status (docs/guide/simulation.md, "Exit status")
EXIT_OK = 0            # the run ended and every node stopped cleanly
EXIT_NODE_FAILED = 1   # a node died, failed, or had to be killed; or the run did not end in time
EXIT_BAD_INPUT = 2     # a bad option or a node that cannot be started: one line, nothing started
EXIT_INTERRUPTED = 130  # Ctrl-C or SIGTERM


def run_graph(specs, output=None, timeout=None, run_for=None, errors=None) -> tuple:
    """Start the specs, wait for the run to end, stop everything; (exit code, group).

    The run ends when a required node (the simulator) exits with code 0, or after `run_for`
    seconds when no node is required (the board: it runs until stopped; None = until Ctrl-C).
    Any other node that ends before that (a crash, a SIGKILL, a recorder that stopped) is a
    failure: one line on `errors` (default stderr) names it and how it ended, the rest is
    stopped in the staged order (motor off first) and the code is EXIT_NODE_FAILED.  So is a
    node that ends the stop with a code other than 0, or that had to be killed.
    SIGINT and SIGTERM only set a flag, which the start-up and the wait look at: a signal
    never lands as an exception in the middle of starting or stopping a process, and a
    second one during the stop does not cut it short (the board's motor-off stage
    included).  Either gives EXIT_INTERRUPTED.
    """
    errors = sys.stderr if errors is None else errors
    group = ProcessGroup(output=output)
    code = EXIT_OK
    reported = set()

    def failed(label, why):
        reported.add(label)
        print(f"bringup: {label} {why}", file=errors, flush=True)

    with stop_on_signals() as stopped:
        try:
            for spec in specs:
                if stopped.is_set():
                    break
                proc = group.start(spec)
                if output is not None:
                    print(f"[bringup] started {spec.label} (pid {proc.pid})", file=output, flush=True)
            timed = not any(spec.required for spec in specs)
            ended = None if stopped.is_set() else group.wait_required(run_for if timed else timeout, stop=stopped,
                                                                      any_node=True)
            if stopped.is_set():
                code = EXIT_INTERRUPTED
            elif ended is None and timed:
                code = EXIT_OK                # the board run's time is up: a normal end
            elif ended is None:
                print("bringup: the run did not end in time; stopping the graph", file=errors, flush=True)
                code = EXIT_NODE_FAILED
            else:
                returncode = group.returncodes()[ended]
                if group.specs[ended].required and returncode == 0:
                    time.sleep(0.3)  # the run's end: let the last messages reach the other nodes
                else:
                    failed(ended, how_it_ended(returncode) + explained(group.specs[ended], returncode)
                           + ("" if group.specs[ended].required else " before the run ended") + "; stopping the graph")
                    code = EXIT_NODE_FAILED
        finally:
            # In stages: the nodes (the board driver sends duty 0 and disables the bridge), then
            # the board emulator (so it still hears that), then the recorder, so it sees
            # everything the others sent.
            last = ("board_emulator", "recorder")
            group.stop(only=[s.label for s in specs if s.executable not in last])
            group.stop(only=[s.label for s in specs if s.executable == "board_emulator"])
            group.stop()
    for label, returncode in group.returncodes().items():
        if label in reported:
            continue
        if label in group.escalated:
            failed(label, f"did not stop when asked and was killed ({group.escalated[label]})")
        elif returncode:
            failed(label, how_it_ended(returncode) + explained(group.specs[label], returncode))
        else:
            continue
        code = code if code != EXIT_OK else EXIT_NODE_FAILED
    return code, group


def explained(spec, returncode: int) -> str:
    """What a node's own exit code means, where the node defines one."""
    from underact_bag.recording_process import EXIT_RECORDING_CUT_SHORT
    if spec.executable == "control_loop" and returncode == EXIT_RECORDING_CUT_SHORT:
        return ": its recording was cut short"
    return ""


# what the bringup records for the run's figures when the user records nothing (graph form)
FIGURE_TOPICS = ("joint_states", "torque_command", "supervisor/active_controller", "reference")
TRAJECTORY_FIGURE_TOPICS = ("joint_states", "torque_command", "reference")     # no supervisor in that graph
FIGURE_SOURCES = {FIGURE_TOPICS: "joint_states, torque_command and the active controller",
                  TRAJECTORY_FIGURE_TOPICS: "joint_states and torque_command"}


def arrange_figures(run: RunConfig, workdir: str) -> dict:
    """Set the run up so that it ends with its figures; returns where they will come from:
    {"bag": path or "", "keep_bag": the user's recording, "report": the control process's
    figures JSON or ""}.  The realtime form knows every sample and writes them itself; the
    graph form's come from its recording, or from a recorder of FIGURE_TOPICS that the
    bringup adds (behind the same barrier as any recording) and removes at the end."""
    source = {"bag": "", "keep_bag": bool(run.record), "report": "", "topics": ()}
    if run.record:
        run.record = source["bag"] = record_path(run)
    if resolved_form(run) == "realtime":
        run.figures_report = source["report"] = os.path.join(workdir, "figures.json")
    elif not run.record:
        run.record = source["bag"] = os.path.join(workdir, "figures_bag")
        run.record_topics = source["topics"] = FIGURE_TOPICS if run.controller == "switched" \
            else TRAJECTORY_FIGURE_TOPICS
    return source


def run_figures_of(source: dict) -> tuple:
    """(figures dict, where they came from) or (None, why there are none)."""
    if source["report"] and os.path.isfile(source["report"]):
        with open(source["report"]) as f:
            return json.load(f), "every sample of the control process"
    if not source["bag"] or not os.path.exists(source["bag"]):
        return None, "the run recorded no sample"
    from underact_bag.bagfile import BagError
    from underact_bag.signals import extract_signals, figures_of
    try:
        return figures_of(extract_signals(source["bag"], progress=False)), (
            "its recording" if source["keep_bag"] else f"{FIGURE_SOURCES.get(source['topics'], 'its topics')}, "
                                                       f"recorded for them")
    except (BagError, ValueError, OSError) as exc:
        return None, str(exc)


def print_run_figures(source: dict, out=None, excitation: bool = False):
    """The block `make demo` prints (underact_core.metrics.format_figures), then the bag.  An
    excitation has no target to measure against: its run prints the peak torque and the bag,
    and the command that identifies from it."""
    from underact_core.metrics import format_figures
    out = sys.stdout if out is None else out
    fig, origin = run_figures_of(source)
    print(file=out)
    if excitation:
        if fig is None:
            print(f"bringup: no figures: {origin}", file=out)
        else:
            print(f"excitation run: {fig.get('samples', 0)} samples over {fig.get('duration_s', 0.0):.3f} s, "
                  f"max |torque| {fig.get('max_abs_torque', float('nan')):.3f} N m", file=out)
        if source["keep_bag"]:
            cut = (fig or {}).get("bag_error")
            print(f"bag:       {source['bag']}" + (f" (cut short: {cut})" if cut else ""), file=out)
            print(f"identify:  ros2 run underact_experiments identify {source['bag']} --out identified.yaml", file=out)
        out.flush()
        return
    if fig is None:
        print(f"bringup: no figures: {origin}", file=out)
    else:
        print(f"figures of the run (from {origin}):", file=out)
        print(format_figures(fig), file=out)
    if source["keep_bag"]:
        cut = (fig or {}).get("bag_error")
        print(f"bag:       {source['bag']}" + (f" (cut short: {cut})" if cut else ""), file=out)
    out.flush()


def main(argv=None):
    parser = argparse.ArgumentParser(prog="bringup", description="Start the underact graph: simulator (default) or board (--board).",
                                     epilog="Exit status: 0 the run ended and every node stopped cleanly; 1 a node "
                                            "died, failed or had to be killed (one line names it and how it ended), "
                                            "the recording was cut short, or the run did not end in time; 2 a bad "
                                            "option; 130 Ctrl-C or SIGTERM.")
    add_run_arguments(parser)
    parser.add_argument("--print-commands", action="store_true", help="print the ros2 run lines and exit")
    args = parser.parse_args(argv)
    workdir = None
    try:
        run = run_config_from(args)
        if args.print_commands:
            for spec in graph_for(run):
                print(spec.ros2_run_line())
            return EXIT_OK
        workdir = tempfile.mkdtemp(prefix="underact-bringup-")
        source = arrange_figures(run, workdir)
        if run.controller == "trajectory" and resolved_form(run) == "graph":
            # the graph's plan is made before any node starts, beside the recording (or in workdir)
            plan_for_graph(run, plan_path_for(run.record or os.path.join(workdir, "run")), out=sys.stdout)
        specs = graph_for(run)
        realtime_board = run.board_port and not (run.emulate_board and run.clock_mode == "lockstep")
        run_for = run.duration if (realtime_board and run.duration > 0) else None
        code, _ = run_graph(specs, output=sys.stdout, run_for=run_for)
        print_run_figures(source, excitation=run.excitation)
        return code
    except (ParameterError, LaunchError) as exc:
        print(f"bringup: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    finally:
        if workdir:
            shutil.rmtree(workdir, ignore_errors=True)


if __name__ == "__main__":
    raise SystemExit(main())
