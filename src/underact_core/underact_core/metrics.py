"""Step-response figures of a run, per joint, from sampled signals (no ROS needed).

Definitions (the thesis does not give them; these are ours, stated in docs/design.md):
- error e(t) = q_d - q(t) of the joint.
- final error: |e| at the last sample.
- steady-state error: mean |e| over the last `steady_window` seconds (default 1 s).
- settling time: the earliest time after which |e| stays inside the band until the end;
  the band is absolute, +-`band` rad (default 0.05 rad); None if the joint never settles.
- overshoot: the largest excursion past the target, on the side opposite the initial
  error, in rad and in percent of the initial error |e(0)|.  A joint that starts on its
  target has no side to overshoot from: its excursion is its largest |e|, and its percent
  is taken against the case's step size, the largest initial error of all joints.
- max torque: the largest |applied torque|.
- switches: changes of the active controller; time spent with each controller.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass

DEFAULT_BAND = 0.05          # rad
DEFAULT_STEADY_WINDOW = 1.0  # s


@dataclass
class JointFigures:
    final_error: float
    steady_state_error: float
    settling_time: float | None
    overshoot_rad: float
    overshoot_percent: float | None
    max_abs_error: float


def settling_time(t, error, band: float = DEFAULT_BAND):
    """Earliest time after which |error| stays within band; None if the last sample is out."""
    if len(t) == 0:
        return None
    last_out = None
    for i in range(len(t) - 1, -1, -1):
        if abs(error[i]) > band:
            last_out = i
            break
    if last_out is None:
        return t[0]
    if last_out == len(t) - 1:
        return None
    return t[last_out + 1]


def both_joints_settling_time(t, states, x_desired, band: float = DEFAULT_BAND):
    """Earliest time after which q1 and q2 both stay within band of x_desired's; None if either
    never does.  states: [q1, dq1, q2, dq2] per sample time."""
    times = [settling_time(t, [x_desired[i] - x[i] for x in states], band) for i in (0, 2)]
    return None if None in times else max(times)


def overshoot(error, step_size: float):
    """(excursion in rad, percent of the step or None when the step is zero)."""
    e0 = error[0]
    if abs(e0) > 0.0:
        sign = 1.0 if e0 > 0 else -1.0
        excursion = max(0.0, max(-sign * e for e in error))
        return excursion, 100.0 * excursion / abs(e0)
    excursion = max(abs(e) for e in error)
    return excursion, (100.0 * excursion / step_size) if step_size > 0 else None


def joint_figures(t, error, step_size: float, band: float = DEFAULT_BAND,
                  steady_window: float = DEFAULT_STEADY_WINDOW) -> JointFigures:
    if len(t) == 0 or len(t) != len(error):
        raise ValueError("joint_figures needs equally long, non-empty time and error series")
    t_end = t[-1]
    tail = [abs(e) for ti, e in zip(t, error) if ti >= t_end - steady_window]
    ex, pct = overshoot(error, step_size)
    return JointFigures(final_error=abs(error[-1]),
                        steady_state_error=sum(tail) / len(tail),
                        settling_time=settling_time(t, error, band),
                        overshoot_rad=ex, overshoot_percent=pct,
                        max_abs_error=max(abs(e) for e in error))


def switching_figures(t, active):
    """(number of switches, {controller: seconds active}) from a sampled active index.

    Each sample's controller is taken to hold until the next sample.
    """
    switches = sum(1 for a, b in zip(active, active[1:]) if a != b)
    time_in = {}
    for i in range(len(active)):
        dt = (t[i + 1] - t[i]) if i + 1 < len(t) else 0.0
        time_in[active[i]] = time_in.get(active[i], 0.0) + dt
    return switches, time_in


def run_figures(t, positions, desired, torque_t, torque, active_t=(), active=(),
                band: float = DEFAULT_BAND, steady_window: float = DEFAULT_STEADY_WINDOW) -> dict:
    """All figures of a run: positions is a list of (q1, q2), desired is (qd1, qd2)."""
    errors = [[desired[j] - p[j] for p in positions] for j in range(2)]
    step = max(abs(errors[0][0]), abs(errors[1][0])) if len(positions) else 0.0
    joints = {name: asdict(joint_figures(t, errors[j], step, band, steady_window))
              for j, name in enumerate(("shoulder", "elbow"))}
    switches, time_in = switching_figures(list(active_t), list(active)) if len(active) else (0, {})
    return {
        "band_rad": band,
        "steady_window_s": steady_window,
        "duration_s": (t[-1] - t[0]) if len(t) else 0.0,
        "joints": joints,
        "max_abs_torque": max((abs(u) for u in torque if math.isfinite(u)), default=0.0),
        "switches": switches,
        "time_in_controller_s": {str(k): v for k, v in sorted(time_in.items())},
    }


def format_figures(fig: dict) -> str:
    """Human-readable table of run_figures output."""
    lines = [f"settling band +-{fig['band_rad']:g} rad; steady-state error = mean |e| over the last "
             f"{fig['steady_window_s']:g} s",
             f"{'joint':<9}{'final err':>11}{'steady err':>11}{'settling':>10}{'overshoot':>16}"]
    for name, j in fig["joints"].items():
        st = "never" if j["settling_time"] is None else f"{j['settling_time']:.2f} s"
        pct = "" if j["overshoot_percent"] is None else f" ({j['overshoot_percent']:.0f} %)"
        lines.append(f"{name:<9}{j['final_error']:>9.4f} r{j['steady_state_error']:>9.4f} r{st:>10}"
                     f"{j['overshoot_rad']:>9.3f} r{pct}")
    tin = ", ".join(f"C{k} {v:.2f} s" for k, v in fig["time_in_controller_s"].items())
    lines.append(f"max |torque| {fig['max_abs_torque']:.3f} N m; switches {fig['switches']}"
                 + (f"; time in {tin}" if tin else ""))
    return "\n".join(lines)
