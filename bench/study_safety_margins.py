"""How close the normal closed loop comes to the board driver's safety limits (issue 8).

Runs each prototype case (x_d1..x_d4, prototype gains, 1 kHz / 115200 baud) through
board_emulator + board_driver + controllers + supervisor, and reports, per case: the arm's
peak true joint speeds (emulator trace) against the plausibility limits (62.8 and 200 rad/s
by default), the peak torque command against max_command (7.05 N m), how many commands were
clamped, and the driver's safety counters, which must all be 0 in a normal run (implausible
frames, re-zeroes while running, commands refused, blind spells, rate mismatches).

    nice -n 10 python bench/study_safety_margins.py [--seconds 20] [--clock lockstep|realtime]
        [--cases x_d1,x_d2,x_d3,x_d4] [--max-command N_M] [--torque-limit N_M]

The last line is JSON: {"cases": {case: {...}}, "limits": {...}}.
"""
from __future__ import annotations

import argparse
import json
import re
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CASES = {"x_d1": (2.0, 0.0, 0.0, 0.0), "x_d2": (0.0, 0.0, 1.5, 0.0),
         "x_d3": (1.0, 0.0, -1.0, 0.0), "x_d4": (1.0, 0.0, 1.0, 0.0)}
STOPPED = re.compile(r"stopped: .*?; (\d+) frames, .*?safety: (\d+) implausible frames, (\d+) re-zeroes while "
                     r"running, (\d+) commands beyond max_command, (\d+) clamped \(peak ([0-9.]+) N m\), (\d+) blind "
                     r"spells, (\d+) rate mismatches, (\d+) host->board failures")
KEYS = ("frames", "implausible_frames", "rezeroes_running", "commands_refused", "commands_clamped", "peak_command",
        "blind_spells", "rate_mismatches", "host_link_failures")


def run(case: str, seconds: float, clock: str, driver_params=None) -> dict:
    from underact_testing.board import ClosedLoop
    with tempfile.TemporaryDirectory() as tmp:
        loop = ClosedLoop(str(ROOT), tmp, CASES[case], controller_params_files=[str(ROOT / "config" /
                                                                                    "gains_prototype.yaml")],
                          clock=clock, driver_params=driver_params)
        try:
            loop.wait_closed()
            loop.run(seconds)
            error = loop.final_error(seconds)
            trace = loop.trace()
        finally:
            loop.stop()
        line = next((m for m in map(STOPPED.search, reversed(loop.group.lines.get("board_driver", []))) if m), None)
        if line is None:
            raise SystemExit(f"error: {case}: the driver did not report its safety counters on exit")
        out = dict(zip(KEYS, (float(v) if k == "peak_command" else int(v) for k, v in zip(KEYS, line.groups()))))
        out["peak_speed_shoulder"] = round(max(abs(s.x[1]) for s in trace.samples), 2)
        out["peak_speed_elbow"] = round(max(abs(s.x[3]) for s in trace.samples), 2)
        out["final_error"] = [round(e, 4) for e in error]
        return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--clock", choices=("lockstep", "realtime"), default="lockstep")
    ap.add_argument("--cases", default=",".join(CASES))
    ap.add_argument("--max-command", type=float, default=None, help="the driver's max_command (N m)")
    ap.add_argument("--torque-limit", type=float, default=None, help="the driver's torque_limit (N m)")
    args = ap.parse_args(argv)
    cases = [c for c in args.cases.split(",") if c]
    unknown = [c for c in cases if c not in CASES]
    if unknown or args.seconds <= 0:
        print(f"error: unknown case(s) {unknown}, or --seconds not positive; cases are {list(CASES)}",
              file=sys.stderr)
        return 2
    from underact_board_driver.session import SessionConfig
    c = SessionConfig()
    limits = {"speed_shoulder": round(c.speed_limits[0], 2), "speed_elbow": c.speed_limits[1],
              "max_command": c.max_command if args.max_command is None else args.max_command,
              "torque_limit": c.torque_limit if args.torque_limit is None else args.torque_limit}
    results = {}
    for case in cases:
        params = {k: v for k, v in (("max_command", args.max_command), ("torque_limit", args.torque_limit))
                  if v is not None}
        r = run(case, args.seconds, args.clock, params)
        results[case] = r
        print(f"{case} ({args.clock}): peak speeds {r['peak_speed_shoulder']} / {limits['speed_shoulder']} rad/s "
              f"(shoulder), {r['peak_speed_elbow']} / {limits['speed_elbow']} rad/s (elbow); peak command "
              f"{r['peak_command']} / {limits['max_command']} N m, {r['commands_clamped']} clamped; implausible "
              f"{r['implausible_frames']}, re-zeroes {r['rezeroes_running']}, refused {r['commands_refused']}, "
              f"blind spells {r['blind_spells']}, rate mismatches {r['rate_mismatches']}, host->board failures "
              f"{r['host_link_failures']}; final error {r['final_error']} rad", flush=True)
    print(json.dumps({"cases": results, "limits": limits}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
