"""`excitation`: a periodic excitation of the shoulder for identification, run on the simulated
arm and recorded to a bag that `identify` reads.

    ros2 run underact_experiments excitation --out BAG [--duration 20] [--rate 1000] [--arm FILE]
        [--peak 0.06] [--harmonics 10] [--period 5] [--seed 1] [--encoders] [--motor]

The excitation is a torque: a Fourier series of `harmonics` harmonics of 1 / period, with
seeded coefficients falling as 1 / k and scaled to a peak of `peak` N m, plus a weak PD hold
of the shoulder on 0 (kp 0.02 N m/rad, kd 0.002 N m s/rad) so the arm settles into a periodic
motion instead of drifting.  The recorded effort is the whole torque applied, so the hold
does not disturb the identification.  Checked before the run, on the arm model it is given:
the torque stays within the stall torque and each joint's speed within its limit (shoulder:
the gearbox's 150 rpm free run; elbow: the board driver's plausibility limit); the
regressor's condition number over the run is printed (`condition`).  The signal
(FourierExcitation, fourier_excitation) lives in underact_core.excitation, which the realtime
control process runs too (`bringup --excitation`); it is re-exported here.

Length: 20 s by default, four periods of 5 s: the period puts the harmonics at 0.2 to 2 Hz,
five times below the identification's 10 Hz filter; four periods of data give intervals of
a few 0.1 % of each parameter with encoder quantisation (bench/bench_identify.py), and the
thesis's prototype runs last 20 s.

The plant is model.py's (SimulatedHardware, exact stick-slip friction); --encoders records
the angles as the board's encoders count them and the velocities through the driver's
velocity filter (underact_board_driver.encoders), as board_driver publishes them; --motor
puts the DC motor of Table 5.2 between the command and the joint (effort is then the
motor's torque at each sample).  The bag holds joint_states (effort = the applied torque)
and torque_command, as a recorded graph run does.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
from dataclasses import asdict, dataclass, field

import numpy as np
import yaml

from underact_bag.bagfile import BagError, BagWriter
from underact_board_driver.encoders import ELBOW_ENCODER, SHOULDER_ENCODER, VelocityFilter
from underact_board_driver.session import FREE_RUN_RPM, RPM, SessionConfig
from underact_core import identification as idf
from underact_core import interfaces as itf
from underact_core.errors import ParameterError
# the signal itself is pure math in underact_core (the realtime control process runs it too)
from underact_core.excitation import (DEFAULT_DURATION, DEFAULT_RATE, ExcitationError, FourierExcitation,  # noqa: F401
                                      fourier_excitation)
from underact_core.hardware import SimulatedHardware
from underact_core.model import PROTOTYPE_ARM, PROTOTYPE_MOTOR, ArmParameters
from underact_ros import cdr

from .arguments import OneLineParser

SPEED_LIMITS = (FREE_RUN_RPM * RPM, SessionConfig().speed_limits[1])   # rad/s: shoulder, elbow
MAX_CONDITION = 100.0       # of the scaled regressor: above it identify calls the excitation too little


@dataclass
class Recording:
    """A simulated excitation: sample times, the true states, what was published, the effort."""
    t: list = field(default_factory=list)
    x: list = field(default_factory=list)           # true (q1, dq1, q2, dq2)
    published: list = field(default_factory=list)   # (q1, dq1, q2, dq2) as joint_states carries it
    effort: list = field(default_factory=list)      # torque over the period that ended at the sample
    command: list = field(default_factory=list)     # torque asked after the sample

    def arrays(self) -> tuple:
        """(t, q1, q2, tau_held) as identification.prepare takes them, from what was published."""
        p = np.asarray(self.published)
        return np.asarray(self.t), p[:, 0], p[:, 2], np.asarray(self.effort[1:])


class EncoderSensor:
    """The board's view of the arm: encoder counts -> angle, the driver's velocity filter."""

    def __init__(self, cutoff_hz: float = SessionConfig().velocity_cutoff_hz):
        self.geometry = (SHOULDER_ENCODER, ELBOW_ENCODER)
        self.filters = (VelocityFilter(cutoff_hz), VelocityFilter(cutoff_hz))

    def measure(self, x, dt: float) -> tuple:
        q = [g.angle(g.counts(x[i])) for g, i in zip(self.geometry, (0, 2))]
        v = [f.update(qi, dt) for f, qi in zip(self.filters, q)]
        return (q[0], v[0], q[1], v[1])


def run(arm: ArmParameters, excitation: FourierExcitation, duration: float = DEFAULT_DURATION,
        rate: float = DEFAULT_RATE, motor=None, sensor: EncoderSensor | None = None) -> Recording:
    """The excitation on the simulated arm from rest at 0, one sample per control period; the
    torque of a period is computed from the sample published at its start."""
    if not (duration > 0.0 and math.isfinite(duration)):
        raise ExcitationError(f"--duration must be a positive number of seconds, got {duration!r}")
    try:
        hw = SimulatedHardware(arm, rate, rate, torque_limit=excitation.torque_limit, motor=motor)
    except ParameterError as exc:
        raise ExcitationError(str(exc)) from None
    out = Recording()
    dt = 1.0 / rate
    for k in range(int(round(duration * rate)) + 1):
        s = hw.read()
        y = sensor.measure(s.x, dt) if sensor is not None else s.x
        t = s.stamp * 1e-9
        out.t.append(t)
        out.x.append(s.x)
        out.published.append(y)
        out.effort.append(s.effort)
        u = excitation.torque(t, y)
        out.command.append(u)
        hw.write(u)
    return out


def check_limits(rec: Recording, excitation: FourierExcitation, limits=SPEED_LIMITS) -> dict:
    """Peak torque and speeds of a run; ExcitationError if one is beyond its limit."""
    x = np.asarray(rec.x)
    peaks = {"torque": float(np.max(np.abs(rec.command))), "shoulder_speed": float(np.max(np.abs(x[:, 1]))),
             "elbow_speed": float(np.max(np.abs(x[:, 3])))}
    if peaks["torque"] >= excitation.torque_limit:
        raise ExcitationError(f"the excitation reaches the torque limit {excitation.torque_limit:g} N m; lower --peak")
    for key, limit, joint in (("shoulder_speed", limits[0], "shoulder"), ("elbow_speed", limits[1], "elbow")):
        if peaks[key] > limit:
            raise ExcitationError(f"the {joint} reaches {peaks[key]:.3g} rad/s, beyond its limit {limit:.3g} rad/s; "
                                  f"lower --peak")
    return peaks


def condition(arm: ArmParameters, excitation: FourierExcitation, duration: float = DEFAULT_DURATION,
              rate: float = DEFAULT_RATE, cutoff_hz: float = 10.0) -> dict:
    """What the excitation gives on the arm model: the regressor's condition number (columns
    scaled; identification.condition_number over the rows identify would use), the rows, and
    the peaks of check_limits."""
    rec = run(arm, excitation, duration, rate)
    peaks = check_limits(rec, excitation)
    samples = idf.prepare(*rec.arrays(), cutoff_hz=cutoff_hz)
    reg = samples.regressor()
    return {"condition_number": idf.condition_number(reg.Y), "rows": list(reg.rows), **peaks}


# ------------------------------------------------------------------------------------------
# The bag: joint_states and torque_command in CDR, written with underact_bag's BagWriter
# ------------------------------------------------------------------------------------------

def write_bag(path: str, rec: Recording, metadata: dict | None = None) -> str:
    """The recording as a bag directory (or a bare .mcap file): /joint_states (positions and
    velocities as published, effort (applied, 0)) and /torque_command."""
    bag = BagWriter(path)
    state, command = "/" + itf.STATE_TOPIC, "/" + itf.COMMAND_TOPIC
    bag.add_topic(state, "sensor_msgs/msg/JointState")
    bag.add_topic(command, "std_msgs/msg/Float64")
    for name, record in (metadata or {}).items():
        bag.add_metadata(name, record)
    base = 1_700_000_000 * 10**9
    for k, (t, y, e) in enumerate(zip(rec.t, rec.published, rec.effort)):
        stamp = int(round(t * 1e9))
        bag.write(state, cdr.joint_state_of(stamp, itf.JOINT_NAMES, [y[0], y[2]], [y[1], y[3]], [e, 0.0]),
                  base + stamp + 1000)
        bag.write(command, cdr.float64(rec.command[k]), base + stamp + 2000, stamp)
    bag.finish()
    return path


# ------------------------------------------------------------------------------------------
# The command
# ------------------------------------------------------------------------------------------

def load_arm(path: str) -> ArmParameters:
    """The arm.* rows of a ROS params file (config/arm_prototype.yaml's form)."""
    try:
        with open(path) as f:
            doc = yaml.safe_load(f) or {}
        values = doc.get("/**", {}).get("ros__parameters", {}).get("arm", {})
        if not values:
            raise ExcitationError(f"{path} has no /**: ros__parameters: arm: rows")
        return ArmParameters(**values)
    except OSError as exc:
        raise ExcitationError(f"cannot read {path}: {exc.strerror}") from None
    except (yaml.YAMLError, TypeError, AttributeError, ParameterError) as exc:
        raise ExcitationError(f"{path}: {str(exc).splitlines()[0]}") from None


def parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog="excitation", description=__doc__.splitlines()[0],
                      formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", required=True, help="the bag to write (a directory, or a file ending in .mcap)")
    p.add_argument("--duration", type=float, default=DEFAULT_DURATION, help="seconds (default 20: four periods)")
    p.add_argument("--rate", type=float, default=DEFAULT_RATE, help="samples per second (default 1000)")
    p.add_argument("--arm", default="", help="arm params file of the simulated plant (default Table 5.1)")
    p.add_argument("--peak", type=float, default=0.06, help="peak of the Fourier torque, N m (default 0.06)")
    p.add_argument("--harmonics", type=int, default=10)
    p.add_argument("--period", type=float, default=5.0, help="s (default 5)")
    p.add_argument("--seed", type=int, default=1, help="seed of the Fourier coefficients")
    p.add_argument("--encoders", action="store_true", help="record encoder counts and the driver's velocity filter")
    p.add_argument("--motor", action="store_true", help="the DC motor of Table 5.2 between command and joint")
    return p


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        args = parser().parse_args(argv)
    except SystemExit as e:
        return e.code if isinstance(e.code, int) else 2
    try:
        arm = load_arm(args.arm) if args.arm else PROTOTYPE_ARM
        if not (args.rate > 0 and math.isfinite(args.rate)):
            raise ExcitationError(f"--rate must be a positive number, got {args.rate!r}")
        if os.path.exists(args.out):
            raise ExcitationError(f"{args.out} exists already; choose another --out")
        exc = fourier_excitation(args.peak, args.harmonics, args.period, args.seed)
        rec = run(arm, exc, args.duration, args.rate, PROTOTYPE_MOTOR if args.motor else None,
                  EncoderSensor() if args.encoders else None)
        peaks = check_limits(rec, exc)
        samples = idf.prepare(*rec.arrays())
        reg = samples.regressor()
        cond = idf.condition_number(reg.Y)
        why = idf.unidentified(reg.Y, max_condition=MAX_CONDITION)
        if why:
            raise ExcitationError(why)
        write_bag(args.out, rec, {"underact.excitation": {
            "excitation": json.dumps(asdict(exc)), "duration": repr(args.duration), "rate": repr(args.rate),
            "encoders": json.dumps(args.encoders), "motor": json.dumps(args.motor)}})
    except (ExcitationError, idf.IdentificationError, BagError) as e:
        print(f"excitation: {e}", file=sys.stderr)
        return 2
    print(f"excitation: {args.duration:g} s at {args.rate:g} Hz, {args.harmonics} harmonics of "
          f"{1.0 / args.period:g} Hz, peak feedforward {args.peak:g} N m")
    print(f"  peak torque {peaks['torque']:.3f} N m (limit {exc.torque_limit:g}), shoulder "
          f"{peaks['shoulder_speed']:.2f} rad/s (limit {SPEED_LIMITS[0]:.1f}), elbow {peaks['elbow_speed']:.2f} "
          f"rad/s (limit {SPEED_LIMITS[1]:.0f})")
    print(f"  regressor condition number {cond:.3g} over {reg.rows[0]} shoulder and {reg.rows[1]} elbow rows")
    print(f"  bag: {args.out}")
    print(json.dumps({"bag": args.out, "condition_number": cond, "rows": list(reg.rows), **peaks}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
