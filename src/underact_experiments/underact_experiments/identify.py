"""`identify`: the arm's base parameters from recorded bags, and a params file for the nodes.

    ros2 run underact_experiments identify BAG [BAG ...] --out identified.yaml
        [--plot identified.png] [--cutoff 10] [--stick-speed 0.05] [--template FILE]
        [--max-condition 100]

Each bag's joint_states (positions; effort = the applied shoulder torque, held over the period
that ended at the sample) goes through underact_core.identification: zero-phase low-pass of
the angles and the torque, two central differences, the rows of joints at rest and near
stops and reversals left out, weighted least squares over all bags together.  The recorded
velocities are not used (the board's are filtered and late): speeds come from the angles.

Prints each base parameter with its 95 % interval, the residuals and the condition number,
writes `--out` (the arm.* rows that the nodes and `bringup --controller-arm FILE` read, with
the base parameters and intervals as comments), and draws measured against predicted
shoulder torque and elbow acceleration (`--plot`, default beside --out as .png).  The last
line is one JSON object.  Bad input (no joint_states, no effort, a run too short, too little
excitation, an elbow that never moves) is one line on stderr naming what is missing, exit 2.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time

import numpy as np

from underact_bag.bagfile import BagError
from underact_bag.signals import extract_signals
from underact_core import identification as idf
from underact_core.model import PROTOTYPE_ARM, joint_accelerations

from .arguments import OneLineParser
from .excitation import MAX_CONDITION, ExcitationError, load_arm

DEFAULT_CUTOFF = 10.0
DEFAULT_MAX_CONDITION = MAX_CONDITION
MIN_SECONDS = 2.0


class IdentifyError(ValueError):
    """One line: what the data lack."""


def parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog="identify", description=__doc__.splitlines()[0],
                      formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("bags", nargs="+", metavar="BAG", help="bag directories or .mcap files")
    p.add_argument("--out", required=True, help="the params file to write (arm.* rows)")
    p.add_argument("--plot", default=None, help="PNG of measured against predicted (default: --out with .png)")
    p.add_argument("--cutoff", type=float, default=DEFAULT_CUTOFF, help="zero-phase low-pass, Hz (default 10)")
    p.add_argument("--stick-speed", type=float, default=0.05,
                   help="a joint slower than this (rad/s) is taken as at rest (default 0.05)")
    p.add_argument("--template", default="",
                   help="params file whose m1, l1, l2 the written arm keeps (default Table 5.1)")
    p.add_argument("--max-condition", type=float, default=DEFAULT_MAX_CONDITION,
                   help="largest condition number of the scaled regressor accepted (default 100)")
    return p


def _samples_of_bag(path: str, args) -> idf.Samples:
    try:
        sig = extract_signals(path, progress=False)
    except BagError as exc:
        raise IdentifyError(str(exc)) from None
    n = len(sig.t)
    if not sig.torque or not any(math.isfinite(u) for u in sig.torque):
        raise IdentifyError(f"{path}: joint_states carries no effort (the applied shoulder torque)")
    if n < 3 or sig.t[-1] < MIN_SECONDS:
        raise IdentifyError(f"{path}: too short: {sig.t[-1] if n else 0:.2f} s of joint_states, need at least "
                            f"{MIN_SECONDS:g} s")
    q = np.asarray(sig.positions)
    try:
        return idf.prepare(sig.t, q[:, 0], q[:, 1], sig.torque, cutoff_hz=args.cutoff,
                           stick_speed=args.stick_speed)
    except idf.IdentificationError as exc:
        raise IdentifyError(f"{path}: {exc}") from None


def merge(samples: list) -> idf.Samples:
    """Samples of several runs as one set of rows (their order does not matter to the fit)."""
    cat = {name: np.concatenate([getattr(s, name) for s in samples])
           for name in ("t", "q1", "q2", "dq1", "dq2", "ddq1", "ddq2", "tau1", "shoulder_rows", "elbow_rows")}
    return idf.Samples(**cat, rate_hz=samples[0].rate_hz, segments=sum(s.segments for s in samples))


def identify(args) -> tuple:
    """(fit, arm, zeroed frictions, samples) of the bags; IdentifyError on bad input."""
    for name, value in (("--cutoff", args.cutoff), ("--stick-speed", args.stick_speed),
                        ("--max-condition", args.max_condition)):
        if not (value > 0 and math.isfinite(value)):
            raise IdentifyError(f"{name} must be a positive number, got {value!r}")
    try:
        template = load_arm(args.template) if args.template else PROTOTYPE_ARM
    except ExcitationError as exc:
        raise IdentifyError(str(exc)) from None
    samples = merge([_samples_of_bag(b, args) for b in args.bags])
    if not samples.elbow_rows.any():
        raise IdentifyError(f"the elbow never moved (|dq2| < {args.stick_speed:g} rad/s away from stops in every "
                            f"sample): theta2, theta3, fv2 and fs2 need it to swing; excite the shoulder harder")
    if not samples.shoulder_rows.any():
        raise IdentifyError(f"the shoulder never moved (|dq1| < {args.stick_speed:g} rad/s in every sample)")
    reg = samples.regressor()
    why = idf.unidentified(reg.Y, max_condition=args.max_condition)
    if why:
        raise IdentifyError(f"too little excitation: {why}")
    try:
        fit = idf.solve(reg, max_condition=args.max_condition)
        arm, zeroed = idf.arm_parameters(fit, template)
    except idf.IdentificationError as exc:
        raise IdentifyError(str(exc)) from None
    return fit, arm, zeroed, samples


def params_file_text(fit: idf.Fit, arm, zeroed, command: str) -> str:
    lines = ["# Identified by: " + command,
             "# Only the base parameters are meaningful; m1, m2, l1, l2, r1, r2, I1, I2 below are one arm",
             "# that has them (underact_core.model.arm_with_base_parameters).",
             "# base parameter          value    95 % interval"]
    for name, value, half, unit in zip(fit.names, fit.values, fit.half_width, fit.units):
        note = "  (below 0: written as 0)" if name in zeroed else ""
        lines.append(f"#   {name:<8} {value:14.6g} +- {half:.3g} {unit}{note}")
    lines.append(f"# residual rms: shoulder {fit.residual_rms[0]:.3g} N m, elbow {fit.residual_rms[1]:.3g} N m; "
                 f"condition number {fit.condition_number:.3g}")
    lines += ["/**:", "  ros__parameters:", "    arm:"]
    for key, value in arm.as_dict().items():
        lines.append(f"      {key}: {float(value)!r}")
    return "\n".join(lines) + "\n"


def plot(path: str, fit: idf.Fit, arm, samples: idf.Samples):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    reg = samples.regressor()
    predicted = reg.Y @ fit.values
    sh = reg.joint == idf.SHOULDER
    t_sh = samples.t[reg.sample[sh]]
    x = (samples.q1, samples.dq1, samples.q2, samples.dq2)
    _, ddq2_model = joint_accelerations(arm, x, samples.tau1)
    used2 = samples.elbow_rows      # where the elbow slides: at rest the model's sgn(0) means nothing
    fig, axes = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    axes[0].plot(samples.t, samples.tau1, ".", ms=1, color="0.6", label="measured (filtered effort)")
    axes[0].plot(t_sh, predicted[sh], ".", ms=1, color="C0", label="predicted Y p (rows used)")
    axes[0].set_ylabel("shoulder torque (N m)")
    axes[0].legend(loc="upper right", markerscale=8)
    axes[1].plot(samples.t, samples.ddq2, ".", ms=1, color="0.6", label="measured (differentiated)")
    axes[1].plot(samples.t[used2], ddq2_model[used2], ".", ms=1, color="C1",
                 label="identified model, measured torque (rows used)")
    axes[1].set_ylabel("elbow acceleration (rad/s^2)")
    axes[1].set_xlabel("t (s) in its run")
    axes[1].legend(loc="upper right", markerscale=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        args = parser().parse_args(argv)
    except SystemExit as e:
        return e.code if isinstance(e.code, int) else 2
    command = " ".join(["ros2 run underact_experiments identify", *argv])
    started = time.perf_counter()
    try:
        fit, arm, zeroed, samples = identify(args)
    except IdentifyError as e:
        print(f"identify: {e}", file=sys.stderr)
        return 2
    elapsed = time.perf_counter() - started
    png = args.plot or os.path.splitext(args.out)[0] + ".png"
    try:
        with open(args.out, "w") as f:
            f.write(params_file_text(fit, arm, zeroed, command))
        plot(png, fit, arm, samples)
    except OSError as e:
        print(f"identify: cannot write {e.filename}: {e.strerror}", file=sys.stderr)
        return 2
    print(f"identify: {len(args.bags)} bag(s), {fit.rows[0]} shoulder and {fit.rows[1]} elbow rows, "
          f"filter {args.cutoff:g} Hz, condition number {fit.condition_number:.3g}")
    print(f"  {'parameter':<9} {'value':>12} {'95 % interval':>28}")
    for name, value, half, unit in zip(fit.names, fit.values, fit.half_width, fit.units):
        lo, hi = value - half, value + half
        note = "  below 0: written as 0" if name in zeroed else ""
        print(f"  {name:<9} {value:12.5g} [{lo:12.5g}, {hi:12.5g}] {unit}{note}")
    print(f"  residual rms: shoulder {fit.residual_rms[0]:.3g} N m ({100 * fit.relative_residual[0]:.2f} % of the "
          f"torque), elbow {fit.residual_rms[1]:.3g} N m ({100 * fit.relative_residual[1]:.2f} % of its inertial torque)")
    print(f"  wrote {args.out} and {png}")
    summary = fit.as_dict()
    summary.update({"out": args.out, "plot": png, "zeroed": zeroed, "identify_time_s": elapsed})
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
