"""S6 wiring and feedback checks: the faults that run a motor away on a first bring-up.

Pure functions over the previous and the current sample and the arm and motor model
(underact_core.model: ArmParameters, DCMotor); the session (session.py) keeps the little
state they carry from frame to frame (`FrozenTrack`, `ReverseTrack`, the recent DRIVEs) and
acts on their verdicts.  Nothing here reads a clock: time is board time, frame index /
stream rate, so the verdicts are the same in real time, in lockstep and under load.

  frozen encoder   the shoulder's counter stands while the duty applied gives a torque that,
                   on the slowest arm the model allows (the most inertia: elbow straight,
                   plus the rotor's n^2 Jm; the most friction: friction_torque; back-EMF and
                   rotor drag), must have moved it frozen_counts counts.
  reversed sign    the shoulder's motion needs a torque against the applied one that friction
                   cannot give: the residual of the shoulder's equation of motion (row 1 of
                   M ddq + h + f = tau, accelerations from second differences of the counts,
                   so no velocity-filter lag) is beyond the friction bound plus the model's and
                   the counts' error, against the applied torque, for reverse_time.
  duty not applied the duty a full frame reports is none of the duties the host sent in the
                   frames it could have come from, for duty_frames frames in a row (compact
                   frames carry no duty: this check needs full frames).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from underact_core.errors import ParameterError
from underact_core.model import PROTOTYPE_ARM, ArmParameters, DCMotor, mass_matrix

from .drive import torque_for_duty

# Why the defaults (README "Safety rules", S6):
# friction_torque: the model's shoulder has no Coulomb friction (fs1 = 0, Table 5.1); the
# allowance is for the gearbox and bearings of the real joint: 0.1 N m, 7 % of the stall
# torque (1.34 N m by Table 5.2), 25 x the elbow's fs2.
FRICTION_TORQUE = 0.1
# frozen_counts: from the moment the count last changed the arm may have been moving against
# the torque within one count; reaching 8 counts of the slowest motion it still leaves the
# count it started in (8 - 2 sqrt(8) = 2.3 counts past it), so a working encoder must have counted.
FROZEN_COUNTS = 8.0
# reverse_window: half-span of the second difference (s): 20 ms makes one count of error 3.7
# rad/s^2 (0.012 N m on the shoulder's inertia), and the window is shorter than the closed
# loop's fastest time constant (1/50 rad/s); reverse_time: the residual must stay beyond the
# bound for 0.1 s, over twice the window, so one torque step (a controller switch) never trips it.
REVERSE_WINDOW = 0.02
REVERSE_TIME = 0.1
# duty_frames: 10 frames in a row (10 ms at 1 kHz) beyond the latency window below.
DUTY_FRAMES = 10
DUTY_TOLERANCE = 8              # 1/2047 of the supply: the board applies the duty it got
DUTY_LATENCY_FRAMES = 8         # the reported duty may be any DRIVE sent over the last 8 frames


@dataclass(frozen=True)
class WiringConfig:
    arm: ArmParameters = PROTOTYPE_ARM
    motor: DCMotor = DCMotor()
    friction_torque: float = FRICTION_TORQUE
    frozen_counts: float = FROZEN_COUNTS
    reverse_window: float = REVERSE_WINDOW
    reverse_time: float = REVERSE_TIME
    duty_frames: int = DUTY_FRAMES
    enabled: bool = True

    def __post_init__(self):
        for name in ("friction_torque", "frozen_counts", "reverse_window", "reverse_time"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise ParameterError(f"parameter wiring.{name} must be a positive number, got {v!r}")
        n = self.duty_frames
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ParameterError(f"parameter wiring.duty_frames must be a whole number >= 1, got {n!r}")

    # the model's constants the checks use
    @property
    def rotor_inertia(self) -> float:
        """n^2 Jm: the rotor's inertia at the link (the arm model leaves it out)."""
        m = self.motor
        return m.gear_ratio ** 2 * m.Jm

    @property
    def largest_inertia(self) -> float:
        """The most inertia the shoulder can have: m11 with the elbow straight, plus n^2 Jm."""
        return mass_matrix(self.arm, 0.0)[0] + self.rotor_inertia

    @property
    def drag(self) -> float:
        """Viscous drag at the link the arm model leaves out: the rotor's n^2 Bm, plus fv1."""
        m = self.motor
        return m.gear_ratio ** 2 * m.Bm + self.arm.fv1


# ------------------------------------------------------------------------- frozen encoder
@dataclass(frozen=True)
class FrozenTrack:
    """The slowest motion the model allows since the shoulder's count last changed."""
    count: int | None = None     # the raw count it stands at
    speed: float = 0.0           # rad/s of the slowest arm
    travel: float = 0.0          # rad it must have moved


def frozen_step(c: WiringConfig, track: FrozenTrack, count: int, duty: int, driven: bool, dt: float,
                radians_per_count: float) -> tuple:
    """One frame: (new track, travel in counts).  `duty` is what the board applied over the
    frame (driven: bridge enabled, no watchdog); `dt` the board time since the last frame."""
    if count != track.count:
        return FrozenTrack(count), 0.0
    w, d = track.speed, track.travel
    steps = max(1, math.ceil(dt / 1e-3))
    h = dt / steps
    J, drag, fs = c.largest_inertia, c.drag, c.friction_torque
    for _ in range(steps):
        tau = torque_for_duty(c.motor, duty, w) if driven else 0.0    # back-EMF at the slowest arm's speed
        tau -= drag * w
        if w == 0.0 and abs(tau) <= fs:
            continue                                                  # stiction holds it
        direction = math.copysign(1.0, w if w != 0.0 else tau)
        a = (tau - fs * direction) / J
        w2 = w + a * h
        if w != 0.0 and w2 * w < 0.0:
            w2 = 0.0                                                  # friction stops it, never reverses it
        d += 0.5 * (w + w2) * h
        w = w2
    return FrozenTrack(count, w, d), abs(d) / radians_per_count


# ------------------------------------------------------------------------- reversed sign
def shoulder_residual(c: WiringConfig, q_a, q_b, q_c, span: float, torque: float, rad_per_count: tuple) -> tuple:
    """(residual, bound) of the shoulder's equation of motion over a window.

    q_a, q_b, q_c: (q1, q2) at board times t - 2 span, t - span, t; `torque`: the applied
    link torque averaged with the second difference's triangle weights over the window.
    residual = m11 ddq1 + m12 ddq2 + h1 - torque, which with the model right is -f1, the
    shoulder's friction (|f1| <= friction_torque + drag |dq1|).  The bound adds the counts'
    error (two counts per joint in a second difference, rad_per_count per joint), the rotor's unmodelled inertia and a
    quarter of the Coriolis term (velocities from first differences are the window's mean)."""
    arm = c.arm
    a1 = (q_c[0] - 2.0 * q_b[0] + q_a[0]) / (span * span)
    a2 = (q_c[1] - 2.0 * q_b[1] + q_a[1]) / (span * span)
    dq1 = (q_c[0] - q_a[0]) / (2.0 * span)
    dq2 = (q_c[1] - q_a[1]) / (2.0 * span)
    m11, m12, _ = mass_matrix(arm, q_b[1])
    h1 = -arm.theta3 * math.sin(q_b[1]) * (2.0 * dq1 * dq2 + dq2 * dq2)
    residual = m11 * a1 + m12 * a2 + h1 - torque
    counts_error = 2.0 * (m11 * rad_per_count[0] + abs(m12) * rad_per_count[1]) / (span * span)
    bound = (c.friction_torque + c.drag * abs(dq1) + arm.fv1 * abs(dq1) + counts_error
             + c.rotor_inertia * abs(a1) + 0.25 * abs(h1))
    return residual, bound


@dataclass(frozen=True)
class ReverseTrack:
    since: float | None = None     # board time the residual first went beyond the bound against the torque
    worst: float = 0.0             # largest -residual*sign / bound seen in this episode


def reverse_step(c: WiringConfig, track: ReverseTrack, residual: float, bound: float, torque: float,
                 t: float) -> tuple:
    """(new track, tripped): against the applied torque beyond the bound, for reverse_time."""
    if abs(torque) < 0.02 or -math.copysign(1.0, torque) * residual <= bound:
        return ReverseTrack(), False
    since = t if track.since is None else track.since
    ratio = -math.copysign(1.0, torque) * residual / bound
    return ReverseTrack(since, max(track.worst, ratio)), t - since >= c.reverse_time


# ------------------------------------------------------------------------- duty not applied
def duty_applied(reported: int, sent: list, index: int) -> bool:
    """Whether a full frame's reported duty (frame `index`, the board sequence continued) is
    one the host sent in the DRIVEs it could have come from: `sent` holds (index of the latest
    frame the host had when it sent the DRIVE, duty, enable), oldest first.  Candidates: every
    DRIVE sent since frame index - DUTY_LATENCY_FRAMES, and the two before them (in force then)."""
    older = 0
    for tag, duty, enable in reversed(sent):
        if tag < index - DUTY_LATENCY_FRAMES:
            older += 1
            if older > 2:
                break
        if abs(duty - reported) <= DUTY_TOLERANCE:      # a DRIVE without ENABLE is kept as duty 0
            return True
    return False


def torque_of(c: WiringConfig, duty: int, driven: bool, speed: float) -> float:
    """The link torque of the applied duty at the measured speed (0 with the bridge off)."""
    return torque_for_duty(c.motor, duty, speed) if driven else 0.0
