"""Identification of the arm's base parameters from recorded motion and shoulder torque.

Pure numpy, no ROS.  The physics is model.py's: `regressor_rows` writes the equations of
motion as rows linear in the seven base parameters (model.BASE_PARAMETERS)

    p = (theta1, theta2, theta3, fv1, fs1, fv2, fs2),    Y(q, dq, ddq) p = (tau1, 0)

and this module stacks those rows over the samples of a run, solves the least-squares
problem, and says how well each parameter is determined.

What is identifiable (from the shoulder torque and both joints' motion, elbow passive):

- The elbow's row has no torque on its right side: alone it fixes theta3, fv2 and fs2 only
  relative to theta2 (scaling all four leaves it true).  The shoulder's row holds theta1,
  theta2, theta3, fv1, fs1 against the measured torque and so fixes the scale.  Stacked,
  all seven base parameters are identifiable once the motion excites them: the elbow must
  swing (its friction, and theta2 against theta3 through cos q2 and sin q2), and each
  joint must move both ways (a Coulomb term is told apart from a constant only by its
  sign changes).
- Only these seven combinations are: m1, m2, l1, r1, r2, I1, I2 enter the motion only
  through theta1..theta3, and l2 not at all.  `arm_parameters` returns an ArmParameters
  with the identified seven (model.arm_with_base_parameters chooses masses and lengths
  consistent with them); its masses and lengths mean nothing on their own.
- The motor: the torque the identification reads is joint_states' effort, which the board
  driver computes from the applied duty with the DCMotor model (n kt (V - ke n dq1) / Ra).
  If the real motor's torque is g times that and its back-EMF damping differs by db, the
  recorded motion obeys effort = Y (p / g) + (db / g) dq1: the identification returns every
  base parameter divided by the unknown torque gain g, and fv1 + db in place of fv1.  The
  motor's constants are not identifiable from effort and motion (a gain on the torque and a
  scale on every inertia and friction give the same motion); what is identified is the model
  in units of the torque the controllers command, which is the model they need.  A known mass
  (a weighed payload) would fix g; nothing here does that yet.
- A joint at rest holds with any friction in [-fs, fs]: its row is no equation of p, so the
  rows of a joint whose speed is below `stick_speed` are left out, and so are the rows of
  both joints near every stop, start and reversal (the accelerations jump there, and the
  zero-phase filter smears the jump over about 1 / cutoff either side).

The solve is least squares in two passes: ordinary, then each joint's rows weighted by the
inverse of that joint's residual standard deviation.  The 95 % interval of each parameter
is 1.96 sqrt(diag(sigma^2 (Y^T W Y)^-1)) (normal quantile: the fits have thousands of rows);
sigma^2 is the weighted residual variance.  The condition number is that of Y with each
column scaled to unit norm (scale free: it does not change with the units of a parameter).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .errors import ParameterError
from .model import (BASE_PARAMETER_UNITS, BASE_PARAMETERS, PROTOTYPE_ARM, ArmParameters,
                    arm_with_base_parameters, regressor_rows)

Z95 = 1.959963984540054          # two-sided 95 % quantile of the normal distribution
SHOULDER, ELBOW = 0, 1
MAX_CONDITION = 1e6              # numerical rank: above this a direction of p is not determined


class IdentificationError(ParameterError):
    """The data cannot give the parameters; one line that says what is missing."""


# ----------------------------------------------------------------------------------------
# The regressor and the solve
# ----------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Regressor:
    """Stacked rows: Y (m, 7) p = b (m,); joint[i] SHOULDER or ELBOW, sample[i] its sample."""
    Y: np.ndarray
    b: np.ndarray
    joint: np.ndarray
    sample: np.ndarray

    @property
    def rows(self) -> tuple:
        return int(np.sum(self.joint == SHOULDER)), int(np.sum(self.joint == ELBOW))


def regressor(q2, dq1, dq2, ddq1, ddq2, tau1, shoulder_rows=None, elbow_rows=None) -> Regressor:
    """The stacked regressor of N samples (arrays of shape (N,)).  shoulder_rows, elbow_rows:
    boolean masks of the samples whose shoulder / elbow row enters (default all)."""
    arrays = [np.asarray(v, dtype=np.float64) for v in (q2, dq1, dq2, ddq1, ddq2, tau1)]
    n = len(arrays[0])
    if any(a.shape != (n,) for a in arrays):
        raise IdentificationError("q2, dq1, dq2, ddq1, ddq2 and tau1 must be 1-D arrays of one length")
    q2, dq1, dq2, ddq1, ddq2, tau1 = arrays
    use1 = np.ones(n, bool) if shoulder_rows is None else np.asarray(shoulder_rows, bool)
    use2 = np.ones(n, bool) if elbow_rows is None else np.asarray(elbow_rows, bool)
    y1, y2 = regressor_rows(q2, dq1, dq2, ddq1, ddq2)
    y1, y2 = np.stack(y1, axis=1), np.stack(y2, axis=1)
    idx = np.arange(n)
    return Regressor(np.vstack([y1[use1], y2[use2]]),
                     np.concatenate([tau1[use1], np.zeros(int(use2.sum()))]),
                     np.concatenate([np.full(int(use1.sum()), SHOULDER), np.full(int(use2.sum()), ELBOW)]),
                     np.concatenate([idx[use1], idx[use2]]))


def _column_norms(Y: np.ndarray) -> np.ndarray:
    return np.sqrt(np.sum(Y * Y, axis=0))


def condition_number(Y: np.ndarray) -> float:
    """2-norm condition number of Y with its columns scaled to unit norm; inf if a column is 0."""
    Y = np.asarray(Y, dtype=np.float64)
    if Y.shape[0] < Y.shape[1]:
        return math.inf
    norms = _column_norms(Y)
    if not np.all(norms > 0.0):
        return math.inf
    s = np.linalg.svd(Y / norms, compute_uv=False)
    return float(s[0] / s[-1]) if s[-1] > 0.0 else math.inf


def unidentified(Y: np.ndarray, names=BASE_PARAMETERS, max_condition: float = MAX_CONDITION) -> str:
    """'' if every parameter is determined by Y (scaled condition number <= max_condition), else
    one line naming those that are not: parameters no row excites (their column is 0), then
    those that only a combination of is excited (the directions of Y's smallest singular
    values, scaled, that fall below 1 / max_condition)."""
    Y = np.asarray(Y, dtype=np.float64)
    names = list(names)
    if Y.shape[0] < Y.shape[1]:
        return f"only {Y.shape[0]} rows for {Y.shape[1]} parameters"
    norms = _column_norms(Y)
    biggest = float(norms.max()) if norms.size else 0.0
    dead = [i for i in range(len(names)) if not norms[i] > 1e-12 * biggest]
    live = [i for i in range(len(names)) if i not in dead]
    tied, cond = [], 1.0
    if live:
        Ys = Y[:, live] / norms[live]
        _, s, vt = np.linalg.svd(Ys, full_matrices=False)
        cond = float(s[0] / s[-1]) if s[-1] > 0.0 else math.inf
        weak = [k for k in range(len(s)) if not s[k] * max_condition >= s[0]]
        weight = np.max(np.abs(vt[weak]), axis=0) if weak else np.zeros(len(live))
        tied = [live[j] for j in range(len(live)) if weight[j] >= 0.2]
    parts = []
    if dead:
        parts.append(f"{', '.join(names[i] for i in dead)} (no sample excites them: their columns are 0)")
    if tied:
        parts.append(f"{', '.join(names[i] for i in tied)} (only a combination of them is excited: "
                     f"condition number {cond:.3g} > {max_condition:.3g})")
    return ("cannot identify " + "; ".join(parts)) if parts else ""


@dataclass
class Fit:
    """The identified base parameters and how well the data determine them."""
    names: tuple
    units: tuple
    values: np.ndarray
    half_width: np.ndarray          # 95 % interval: values +- half_width
    covariance: np.ndarray
    residual_rms: tuple             # (shoulder N m, elbow N m), unweighted
    relative_residual: tuple        # (shoulder: rms residual / rms tau1, elbow: / rms inertial torque)
    condition_number: float         # of Y, columns scaled
    rows: tuple                     # (shoulder rows, elbow rows)
    extra: dict = field(default_factory=dict)

    def value(self, name: str) -> float:
        return float(self.values[self.names.index(name)])

    def interval(self, name: str) -> tuple:
        i = self.names.index(name)
        return float(self.values[i] - self.half_width[i]), float(self.values[i] + self.half_width[i])

    @property
    def base(self) -> tuple:
        return tuple(float(v) for v in self.values)

    def as_dict(self) -> dict:
        return {"parameters": {n: {"value": float(v), "ci95": [float(v - h), float(v + h)], "unit": u}
                               for n, v, h, u in zip(self.names, self.values, self.half_width, self.units)},
                "residual_rms": {"shoulder": self.residual_rms[0], "elbow": self.residual_rms[1]},
                "relative_residual": {"shoulder": self.relative_residual[0], "elbow": self.relative_residual[1]},
                "condition_number": self.condition_number,
                "rows": {"shoulder": self.rows[0], "elbow": self.rows[1]}, **self.extra}


def _rms(v) -> float:
    return float(np.sqrt(np.mean(np.square(v)))) if len(v) else math.nan


def solve(reg: Regressor, names=BASE_PARAMETERS, units=BASE_PARAMETER_UNITS,
          max_condition: float = MAX_CONDITION, weighted: bool = True) -> Fit:
    """Least squares for p in Y p = b, with 95 % intervals.  IdentificationError naming the
    parameters the rows cannot determine (see `unidentified`)."""
    Y, b = reg.Y, reg.b
    if not (np.all(np.isfinite(Y)) and np.all(np.isfinite(b))):
        raise IdentificationError("the regressor or the torque holds values that are not finite")
    why = unidentified(Y, names, max_condition)
    if why:
        raise IdentificationError(why)
    m, n = Y.shape
    if m <= n:
        raise IdentificationError(f"only {m} rows for {n} parameters")
    p, *_ = np.linalg.lstsq(Y, b, rcond=None)
    w = np.ones(m)
    if weighted:
        scale = _rms(b) + 1e-300
        for g in (SHOULDER, ELBOW):
            mask = reg.joint == g
            if mask.sum() > n:
                sigma = max(_rms((b - Y @ p)[mask]), 1e-12 * scale)
                w[mask] = 1.0 / sigma
        p, *_ = np.linalg.lstsq(Y * w[:, None], b * w, rcond=None)
    yw, bw = Y * w[:, None], b * w
    r = bw - yw @ p
    sigma2 = float(r @ r) / (m - n)
    u, s, vt = np.linalg.svd(yw, full_matrices=False)
    cov = (vt.T / (s * s)) @ vt * sigma2
    half = Z95 * np.sqrt(np.maximum(np.diag(cov), 0.0))
    res = b - Y @ p
    sh, el = reg.joint == SHOULDER, reg.joint == ELBOW
    inertial = Y[el][:, :3] @ p[:3]
    return Fit(tuple(names), tuple(units), p, half, cov, (_rms(res[sh]), _rms(res[el])),
               (_rms(res[sh]) / (_rms(b[sh]) or math.inf), _rms(res[el]) / (_rms(inertial) or math.inf)),
               condition_number(Y), reg.rows)


def arm_parameters(fit_or_base, template: ArmParameters = PROTOTYPE_ARM) -> tuple:
    """(ArmParameters with the identified base parameters, [names of frictions set to 0]).

    A friction identified below 0 is set to 0 (a friction cannot push; its interval says
    whether 0 is within the data's reach).  IdentificationError if no arm has the inertias."""
    base = list(fit_or_base.base if isinstance(fit_or_base, Fit) else fit_or_base)
    zeroed = []
    for i, name in enumerate(BASE_PARAMETERS):
        if name.startswith("f") and base[i] < 0.0:
            base[i] = 0.0
            zeroed.append(name)
    try:
        return arm_with_base_parameters(base, template), zeroed
    except ParameterError as exc:
        raise IdentificationError(str(exc)) from None


# ----------------------------------------------------------------------------------------
# From sampled angles to the rows: zero-phase filtering, differentiation, row selection
# ----------------------------------------------------------------------------------------

def zero_phase_lowpass(x, cutoff_hz: float, rate_hz: float) -> np.ndarray:
    """x filtered forward and backward by a second-order Butterworth low-pass (zero phase,
    fourth order in magnitude; scipy.signal.filtfilt with Gustafsson's initial conditions
    at the ends)."""
    from scipy.signal import butter, filtfilt
    if not (0.0 < cutoff_hz < 0.5 * rate_hz):
        raise IdentificationError(f"filter cutoff {cutoff_hz:g} Hz must be above 0 and below half the "
                                  f"sample rate ({0.5 * rate_hz:g} Hz)")
    x = np.asarray(x, dtype=np.float64)
    b, a = butter(2, cutoff_hz, fs=rate_hz)
    return filtfilt(b, a, x, method="gust")


@dataclass
class Samples:
    """Filtered signals at the kept samples and which rows of each enter."""
    t: np.ndarray
    q1: np.ndarray
    q2: np.ndarray
    dq1: np.ndarray
    dq2: np.ndarray
    ddq1: np.ndarray
    ddq2: np.ndarray
    tau1: np.ndarray
    shoulder_rows: np.ndarray
    elbow_rows: np.ndarray
    rate_hz: float = 0.0
    segments: int = 0

    def regressor(self) -> Regressor:
        return regressor(self.q2, self.dq1, self.dq2, self.ddq1, self.ddq2, self.tau1,
                         self.shoulder_rows, self.elbow_rows)


def _near(events: np.ndarray, n: int, guard: int) -> np.ndarray:
    """Samples within `guard` of a sample where `events` is True."""
    if guard <= 0 or not events.any():
        return events.copy()
    kernel = np.ones(2 * guard + 1)
    return np.convolve(events.astype(np.float64), kernel, mode="same")[:n] > 0.0


def split_segments(t, max_gap: float = 1.5) -> list:
    """[(start, stop)] index ranges of t without a step longer than max_gap median steps."""
    t = np.asarray(t, dtype=np.float64)
    if len(t) < 2:
        return [(0, len(t))]
    dt = np.diff(t)
    step = float(np.median(dt))
    cuts = np.flatnonzero((dt > max_gap * step) | (dt <= 0.0)) + 1
    bounds = [0, *cuts.tolist(), len(t)]
    return [(bounds[i], bounds[i + 1]) for i in range(len(bounds) - 1)]


def prepare(t, q1, q2, tau_held, cutoff_hz: float = 15.0, stick_speed: float = 0.05,
            guard_periods: float = 1.0) -> Samples:
    """The samples of a run ready for the regressor.

    t, q1, q2: sample times (s) and joint angles (rad), N each; tau_held: N - 1 shoulder
    torques, tau_held[k] held over [t_k, t_k+1] (joint_states effort of sample k + 1).  The
    torque at sample k is the mean of the two held on either side of it.  Angles and torque go
    through the same zero-phase low-pass (cutoff_hz), the angles are differentiated twice
    (central differences).  A step longer than 1.5 sample periods (a lost frame) splits the
    run into segments, each filtered alone.  Left out: the first and last 3 / cutoff s of each
    segment (filter start-up); a joint's rows where |dq| < stick_speed (rad/s); both joints'
    rows within guard_periods / cutoff s of a sample where a joint stops, starts or reverses."""
    t = np.asarray(t, dtype=np.float64)
    q1 = np.asarray(q1, dtype=np.float64)
    q2 = np.asarray(q2, dtype=np.float64)
    tau_held = np.asarray(tau_held, dtype=np.float64)
    n = len(t)
    if len(q1) != n or len(q2) != n or len(tau_held) != n - 1:
        raise IdentificationError(f"need N times and angles and N - 1 torques, got {n}, {len(q1)}, {len(q2)}, "
                                  f"{len(tau_held)}")
    if n < 3 or not (np.all(np.isfinite(t)) and np.all(np.isfinite(q1)) and np.all(np.isfinite(q2))):
        raise IdentificationError("the run has fewer than 3 samples or angles that are not finite")
    tau = np.empty(n)
    tau[1:-1] = 0.5 * (tau_held[:-1] + tau_held[1:])
    tau[0], tau[-1] = tau_held[0], tau_held[-1]
    parts = {k: [] for k in ("t", "q1", "q2", "dq1", "dq2", "ddq1", "ddq2", "tau1", "s", "e")}
    rates, used = [], 0
    for start, stop in split_segments(t):
        m = stop - start
        seg_t = t[start:stop]
        if m < 3:
            continue
        rate = 1.0 / float(np.median(np.diff(seg_t)))
        edge = int(math.ceil(3.0 * rate / cutoff_hz))
        if m <= 2 * edge + 1:
            continue
        ok = np.isfinite(tau[start:stop])
        filtered = {}
        for name, sig in (("q1", q1), ("q2", q2), ("tau1", tau)):
            x = sig[start:stop]
            if name == "tau1" and not ok.all():
                x = np.where(ok, x, 0.0)
            filtered[name] = zero_phase_lowpass(x, cutoff_hz, rate)
        dt = 1.0 / rate
        dq1 = np.gradient(filtered["q1"], dt)
        dq2 = np.gradient(filtered["q2"], dt)
        ddq1 = np.gradient(dq1, dt)
        ddq2 = np.gradient(dq2, dt)
        guard = int(math.ceil(guard_periods * rate / cutoff_hz))
        moving1, moving2 = np.abs(dq1) >= stick_speed, np.abs(dq2) >= stick_speed
        events = np.zeros(m, bool)
        for moving, v in ((moving1, dq1), (moving2, dq2)):
            mode = np.where(moving, np.sign(v), 0.0)
            events[1:] |= mode[1:] != mode[:-1]
        near = _near(events, m, guard) | _near(~ok, m, guard)
        keep = np.zeros(m, bool)
        keep[edge:m - edge] = True
        use1 = keep & moving1 & ~near
        use2 = keep & moving2 & ~near
        sel = keep
        for key, v in (("t", seg_t), ("q1", filtered["q1"]), ("q2", filtered["q2"]), ("dq1", dq1), ("dq2", dq2),
                       ("ddq1", ddq1), ("ddq2", ddq2), ("tau1", filtered["tau1"]), ("s", use1), ("e", use2)):
            parts[key].append(v[sel])
        rates.append(rate)
        used += 1
    if not used:
        raise IdentificationError(f"the run is too short: no stretch of it is longer than twice the filter's "
                                  f"start-up ({3.0 / cutoff_hz:.2f} s at {cutoff_hz:g} Hz)")
    cat = {k: np.concatenate(v) for k, v in parts.items()}
    return Samples(cat["t"], cat["q1"], cat["q2"], cat["dq1"], cat["dq2"], cat["ddq1"], cat["ddq2"],
                   cat["tau1"], cat["s"], cat["e"], float(np.median(rates)), used)


def identify(t, q1, q2, tau_held, cutoff_hz: float = 15.0, stick_speed: float = 0.05,
             guard_periods: float = 1.0, max_condition: float = MAX_CONDITION) -> tuple:
    """prepare() then solve(): (Fit, Samples)."""
    samples = prepare(t, q1, q2, tau_held, cutoff_hz, stick_speed, guard_periods)
    return solve(samples.regressor(), max_condition=max_condition), samples
