"""The two switching rules through the emulated board (not a timing benchmark).

    python bench/study_switching_board.py [--duration 20] [--terminal-radius 0.0065]

bench/study_switching.py compares eq. 3.37 with the improved rule on exact states.  This runs
both rules the way a user drives the prototype: `bringup --board PATH --emulate` (board
emulator and realtime control process in lockstep, 1 kHz over 115200 baud, the prototype
gains of config/gains_prototype.yaml) from rest at 0 to x_d1..x_d4, --duration s of board
time each.  The controllers see what the driver makes of the encoders (1072 / 1024 ppr,
filtered differences), not the arm's state.  --terminal-radius gives the improved rule's
runs that elbow radius of the terminal phase (bringup --terminal-radius; default: the rule's own,
0.004 rad).

Per run, from the run's own recording of joint_states (the driver's encoder angles): the
final |e| of q1 / q2 (rad), the switches (the control process's timing report), settling
(+-0.05 rad, both joints, s; "never" if a joint is outside the band at the end).
Last line: JSON {case: {"thesis": {"final": [q1, q2], "switches": n, "settling": s},
"improved": {...}}}.
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile
from types import SimpleNamespace

from underact_bag.reader import iter_decoded
from underact_bringup.processes import executable_path, graph_environment
from underact_core.cases import PROTOTYPE_CASES
from underact_testing.domain import isolate_this_run

from study_switching import fmt, settling_time     # the exact-state study's cells and settling rule

RULES = ("thesis", "improved")


def board_run(case: str, rule: str, duration: float, workdir: str, terminal_radius: float = 0.0) -> dict:
    mcap, timing = os.path.join(workdir, "run.mcap"), os.path.join(workdir, "timing.json")
    cmd = [executable_path("underact_bringup", "bringup"), "--board", os.path.join(workdir, "board"), "--emulate",
           "--prototype-case", case, "--duration", f"{duration:g}", "--switching-rule", rule,
           "--record", mcap, "--record-topics", "joint_states", "--timing-report", timing,
           "--terminal-radius", f"{terminal_radius:g}"]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=600, env=graph_environment())
    if out.returncode != 0 or not os.path.exists(timing):
        sys.exit(f"study_switching_board: bringup failed on {case} ({rule}): {(out.stdout + out.stderr)[-800:]}")
    with open(timing) as f:
        switches = json.load(f)["switches"]
    xd = PROTOTYPE_CASES[case]
    run = SimpleNamespace(t=[], x=[])      # the encoder angles as a trajectory: t from the first sample, (q1, 0, q2, 0)
    for _, _, _, msg in iter_decoded(mcap, ["/joint_states"]):
        run.t.append(msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9)
        run.x.append((msg.position[0], 0.0, msg.position[1], 0.0))
    if not run.x:
        sys.exit(f"study_switching_board: the recording of {case} ({rule}) holds no joint_states")
    run.t = [t - run.t[0] for t in run.t]
    settling = settling_time(run, xd)
    final = (abs(xd[0] - run.x[-1][0]), abs(xd[2] - run.x[-1][2]))
    return {"final": [round(v, 5) for v in final], "switches": switches,
            "settling": None if settling is None else round(settling, 3)}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=20.0, help="s of board time per run")
    parser.add_argument("--terminal-radius", type=float, default=0.0,
                        help="rad: the improved rule's terminal radius for the elbow (0: its own)")
    args = parser.parse_args()
    if not args.duration > 0:
        parser.error("--duration must be positive")
    if not args.terminal_radius >= 0:
        parser.error("--terminal-radius must be 0 or more")
    isolate_this_run()
    summary = {}
    print(f"{'case':<6}{'eq. 3.37: final q1 / q2, switches, settling':<44}{'improved: final q1 / q2, switches, settling'}")
    for case in PROTOTYPE_CASES:
        summary[case] = {}
        for rule in RULES:
            with tempfile.TemporaryDirectory() as workdir:
                radius = args.terminal_radius if rule == "improved" else 0.0
                summary[case][rule] = board_run(case, rule, args.duration, workdir, radius)
        print(f"{case:<6}{fmt(summary[case]['thesis']):<44}{fmt(summary[case]['improved'])}", flush=True)
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
