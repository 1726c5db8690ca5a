"""`bringup`: start the simulated graph as separate processes, as `ros2 launch` would.

Streams every node's log prefixed with its name, stops them all on Ctrl-C or SIGTERM or
when the plant's run ends, and sets ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST unless the
environment already chose a range.

    ros2 run underact_bringup bringup --case x3            # thesis case x3(0), lockstep, 30 s
    ros2 run underact_bringup bringup --initial-state 0 0 2 0 --clock-mode realtime
    ros2 run underact_bringup bringup --print-commands     # the equivalent ros2 run lines
    ros2 run underact_bringup bringup --board /dev/ttyUSB0 --prototype-case xd3   # the real arm
    ros2 run underact_bringup bringup --board /tmp/board --emulate --prototype-case xd1
"""
from __future__ import annotations

import argparse
import sys
import time

from underact_core.errors import ParameterError

from underact_core.cases import PROTOTYPE_CASES, THESIS_CASES
from underact_ros.spin import stop_on_signals

from .graph import RunConfig, graph_for

BOARD_GAINS = "gains_prototype.yaml"
from .processes import LaunchError, ProcessGroup


def add_run_arguments(parser: argparse.ArgumentParser):
    parser.add_argument("--case", choices=sorted(THESIS_CASES), default="x3",
                        help="thesis simulation case (initial state, target the origin); default x3")
    parser.add_argument("--initial-state", type=float, nargs=4, metavar=("Q1", "DQ1", "Q2", "DQ2"),
                        help="initial state, overrides --case")
    parser.add_argument("--desired-state", type=float, nargs=4, metavar=("Q1", "DQ1", "Q2", "DQ2"),
                        default=None, help="desired state (default the origin)")
    parser.add_argument("--duration", type=float, default=30.0, help="run length in s (default 30)")
    parser.add_argument("--clock-mode", choices=("lockstep", "realtime"), default=None,
                        help="lockstep (default; with --board only for --emulate: board time) or realtime "
                             "(the default for a real board)")
    parser.add_argument("--control-rate", type=float, default=100.0, help="Hz (default 100)")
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
                        help="lockstep: start only when N readers of joint_states besides the run's own are "
                             "matched (a ros2 topic echo, a test), so that they see the run from its first sample")
    hw = parser.add_argument_group("hardware path (the board driver replaces the simulator)")
    hw.add_argument("--board", metavar="PORT", default="",
                    help="serial device of the control board, or the link path of --emulate")
    hw.add_argument("--emulate", action="store_true", help="also start board_emulator behind PORT (a pty symlink)")
    hw.add_argument("--emulator-link", choices=("pty", "socket"), default="pty",
                    help="--emulate: the emulator behind a pty (default, as a serial device) or listening on a "
                         "Unix socket at PORT, which the driver opens as its port (no tty layer in the way)")
    hw.add_argument("--baud", type=int, default=115200)
    hw.add_argument("--frame-set", choices=("full", "compact"), default="full",
                    help="board frames: full (10-byte board, 9-byte host frames) or compact (5 bytes each way, "
                         "after a handshake on full ones: 2048 Hz fits 115200 baud; PROTOCOL.md)")
    hw.add_argument("--prototype-case", choices=sorted(PROTOTYPE_CASES),
                    help="chapter V desired state (the arm starts wherever it is: encoders zero at start)")


def run_config_from(args) -> RunConfig:
    initial = tuple(args.initial_state) if args.initial_state else THESIS_CASES[args.case]
    scenario = args.case if not args.initial_state else "custom"
    desired = tuple(args.desired_state) if args.desired_state else (0.0, 0.0, 0.0, 0.0)
    controller_arm, gains, rate = args.controller_arm, args.gains or "", args.control_rate
    clock_mode = args.clock_mode or ("realtime" if args.board and not args.emulate else "lockstep")
    if args.board:
        # the prototype: Table 5.1 model, gains tuned for it, the board's 1 kHz stream
        controller_arm = controller_arm or "arm_prototype.yaml"
        gains = BOARD_GAINS if args.gains is None else args.gains
        rate = args.control_rate if args.control_rate != 100.0 else 1000.0
        initial = (0.0, 0.0, 0.0, 0.0)
        scenario = "board"
    if args.prototype_case:
        desired = PROTOTYPE_CASES[args.prototype_case]
        scenario = f"{scenario}_{args.prototype_case}"
    elif args.emulate and not args.board:
        raise ParameterError("--emulate needs --board PATH (where the emulator's pty link goes)")
    if args.emulator_link != "pty" and not args.emulate:
        raise ParameterError(f"--emulator-link {args.emulator_link} needs --emulate (it says where the emulator listens)")
    if args.wait_for_readers < 0:
        raise ParameterError(f"--wait-for-readers must be 0 or more, got {args.wait_for_readers}")
    return RunConfig(scenario=scenario, initial_state=initial, desired_state=desired,
                     duration=args.duration, clock_mode=clock_mode, control_rate=rate,
                     physics_rate=args.physics_rate if not args.board else rate,
                     torque_limit=args.torque_limit, plant_arm=args.plant_arm,
                     controller_arm=controller_arm, outer_loop=args.outer_loop,
                     hysteresis_ratio=args.hysteresis_ratio, hysteresis_band=args.hysteresis_band,
                     min_dwell=args.min_dwell, terminal_radius=args.terminal_radius, record=args.record, timing_report=args.timing_report,
                     record_topics=tuple(args.record_topics), controller_gains=gains, board_port=args.board, board_baud=args.baud,
                     board_frame_set=args.frame_set,
                     emulate_board=args.emulate, emulator_link=args.emulator_link, conditions=args.conditions, switching_rule=args.switching_rule,
                     foxglove_port=args.foxglove, form=args.form, publish_decimation=args.publish_decimation,
                     extra_subscribers=args.wait_for_readers, cpu_affinity=args.cpu_affinity)


def run_graph(specs, output=None, timeout=None, run_for=None) -> tuple:
    """Start the specs, wait for the run to end, stop everything; (exit code, group).

    The run ends when a required node (the simulator) exits, or after `run_for` seconds
    when no node is required (the board: it runs until stopped; None = until Ctrl-C).
    SIGINT and SIGTERM only set a flag, which the start-up and the wait look at: a signal
    never lands as an exception in the middle of starting or stopping a process, and a
    second one during the stop does not cut it short (the board's motor-off stage
    included).  Either gives exit code 130.
    """
    group = ProcessGroup(output=output)
    code = 0
    with stop_on_signals() as stopped:
        try:
            for spec in specs:
                if stopped.is_set():
                    break
                proc = group.start(spec)
                if output is not None:
                    print(f"[bringup] started {spec.label} (pid {proc.pid})", file=output, flush=True)
            timed = not any(spec.required for spec in specs)
            ended = None if stopped.is_set() else group.wait_required(run_for if timed else timeout, stop=stopped)
            if stopped.is_set():
                code = 130
            elif ended is None and timed:
                code = 0                      # the board run's time is up: a normal end
            elif ended is None:
                print("bringup: run did not end in time; stopping the graph", file=sys.stderr)
                code = 1
            else:
                code = group.returncodes()[ended] or 0
                if timed:
                    print(f"bringup: {ended} exited (code {code}); stopping the graph", file=sys.stderr)
                    code = code or 1
                time.sleep(0.3)  # let the last messages reach the other nodes
        finally:
            # In stages: the nodes (the board driver sends duty 0 and disables the bridge), then
            # the board emulator (so it still hears that), then the recorder, so it sees
            # everything the others sent.
            last = ("board_emulator", "recorder")
            group.stop(only=[s.label for s in specs if s.executable not in last])
            group.stop(only=[s.label for s in specs if s.executable == "board_emulator"])
            group.stop()
    return code, group


def main(argv=None):
    parser = argparse.ArgumentParser(prog="bringup", description="Start the underact graph: simulator (default) or board (--board).")
    add_run_arguments(parser)
    parser.add_argument("--print-commands", action="store_true", help="print the ros2 run lines and exit")
    args = parser.parse_args(argv)
    try:
        run = run_config_from(args)
        specs = graph_for(run)
        if args.print_commands:
            for spec in specs:
                print(spec.ros2_run_line())
            return 0
        realtime_board = run.board_port and not (run.emulate_board and run.clock_mode == "lockstep")
        run_for = run.duration if (realtime_board and run.duration > 0) else None
        code, _ = run_graph(specs, output=sys.stdout, run_for=run_for)
        return code
    except (ParameterError, LaunchError) as exc:
        print(f"bringup: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
