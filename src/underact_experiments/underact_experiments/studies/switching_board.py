"""Switching board: the two switching rules through the emulated board.

    study switching-board [--duration 20] [--terminal-radius 0.0065] [--cases xd1 xd2 xd3 xd4]

`study switching` compares eq. 3.37 with the improved rule on exact states.  This runs both
rules the way a user drives the prototype: `bringup --board PATH --emulate` (board emulator
and realtime control process in lockstep, 1 kHz over 115200 baud, the prototype gains of
config/gains_prototype.yaml) from rest at 0 to each of --cases (default xd1..xd4),
--duration s of board time each.  The controllers see what the driver makes of the encoders
(1072 / 1024 ppr, filtered differences), not the arm's state.  --terminal-radius gives the
improved rule's runs that elbow radius of the terminal phase (bringup --terminal-radius;
default: the rule's own, 0.004 rad).  The runs use this shell's ROS domain (ROS_DOMAIN_ID),
as bringup does.

Per run, from the run's own recording of joint_states (the driver's encoder angles): the
final |e| of q1 / q2 (rad), the switches (the control process's timing report), settling
(both joints within +-0.05 rad to the end, underact_core.metrics.both_joints_settling_time,
s; "never" if a joint is outside the band at the end).

Last line, JSON: {case: {"thesis": {"final": [q1, q2], "switches": n, "settling": s},
"improved": {...}}}.
"""
from __future__ import annotations

import json
import math
import os
import subprocess
import tempfile

from underact_bag.reader import iter_decoded
from underact_bringup.processes import executable_path, graph_environment
from underact_core.cases import PROTOTYPE_CASES
from underact_core.metrics import both_joints_settling_time

from ..runner import StudyError
from .switching import fmt

SORT_SUMMARY_KEYS = False     # the last line's keys in the order the study builds them
RULES = ("thesis", "improved")


def add_arguments(p):
    p.add_argument("--duration", type=float, default=20.0, help="s of board time per run (default 20)")
    p.add_argument("--terminal-radius", type=float, default=0.0,
                   help="rad: the improved rule's terminal radius for the elbow (0: its own)")
    p.add_argument("--cases", nargs="+", default=list(PROTOTYPE_CASES), metavar="CASE",
                   help=f"prototype cases (default {' '.join(PROTOTYPE_CASES)})")


def board_run(case: str, rule: str, duration: float, workdir: str, terminal_radius: float = 0.0) -> dict:
    mcap, timing = os.path.join(workdir, "run.mcap"), os.path.join(workdir, "timing.json")
    cmd = [executable_path("underact_bringup", "bringup"), "--board", os.path.join(workdir, "board"), "--emulate",
           "--prototype-case", case, "--duration", f"{duration:g}", "--switching-rule", rule,
           "--record", mcap, "--record-topics", "joint_states", "--timing-report", timing,
           "--terminal-radius", f"{terminal_radius:g}"]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=600, env=graph_environment())
    if out.returncode != 0 or not os.path.exists(timing):
        last = ((out.stdout + out.stderr).strip().splitlines() or ["no output"])[-1]
        raise StudyError(f"bringup failed on {case} ({rule}, exit {out.returncode}): {last}")
    with open(timing) as f:
        switches = json.load(f)["switches"]
    xd = PROTOTYPE_CASES[case]
    t, x = [], []          # the encoder angles as a trajectory: t from the first sample, (q1, 0, q2, 0)
    for _, _, _, msg in iter_decoded(mcap, ["/joint_states"]):
        t.append(msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9)
        x.append((msg.position[0], 0.0, msg.position[1], 0.0))
    if not x:
        raise StudyError(f"the recording of {case} ({rule}) holds no joint_states")
    t = [v - t[0] for v in t]
    settling = both_joints_settling_time(t, x, xd)
    final = (abs(xd[0] - x[-1][0]), abs(xd[2] - x[-1][2]))
    return {"final": [round(v, 5) for v in final], "switches": switches,
            "settling": None if settling is None else round(settling, 3)}


def run(a) -> dict:
    if not (a.duration > 0 and math.isfinite(a.duration)):
        raise StudyError(f"--duration must be a positive number of seconds, got {a.duration}")
    if not (a.terminal_radius >= 0 and math.isfinite(a.terminal_radius)):
        raise StudyError(f"--terminal-radius must be 0 or more, got {a.terminal_radius}")
    unknown = [c for c in a.cases if c not in PROTOTYPE_CASES]
    if unknown:
        raise StudyError(f"unknown case {unknown[0]!r} (one of {', '.join(PROTOTYPE_CASES)})")
    summary = {}
    print(f"{'case':<6}{'eq. 3.37: final q1 / q2, switches, settling':<44}{'improved: final q1 / q2, switches, settling'}")
    for case in dict.fromkeys(a.cases):
        summary[case] = {}
        for rule in RULES:
            with tempfile.TemporaryDirectory() as workdir:
                radius = a.terminal_radius if rule == "improved" else 0.0
                summary[case][rule] = board_run(case, rule, a.duration, workdir, radius)
        print(f"{case:<6}{fmt(summary[case]['thesis']):<44}{fmt(summary[case]['improved'])}", flush=True)
    return summary
