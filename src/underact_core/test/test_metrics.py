"""Step-response figures on synthetic signals whose answers are worked out by hand."""
import math

import pytest

from underact_core.metrics import (
    DEFAULT_BAND, both_joints_settling_time, format_figures, joint_figures, overshoot, run_figures, settling_time, switching_figures)

pytestmark = pytest.mark.unit

# ----------------------------------------------------------------------------------------
# A hand-built piecewise error, sampled every 0.25 s from 0 to 10 s (exact binary times).
# ----------------------------------------------------------------------------------------
T = [0.25 * k for k in range(41)]
E = ([1.0] * 5                      # t = 0 .. 1
     + [-0.3, 0.2, -0.1, 0.06, 0.04]  # t = 1.25 .. 2.25
     + [0.02] * 26                  # t = 2.5 .. 8.75
     + [0.01, -0.02, 0.03, -0.01, 0.03])  # t = 9 .. 10: the last second
assert len(E) == len(T)


def test_piecewise_settling_time():
    # Last sample outside +-0.05 is 0.06 at t = 2.0; settled from the next sample, t = 2.25.
    assert settling_time(T, E) == 2.25
    assert settling_time(T, E, band=0.25) == 1.5     # last out: -0.3 at 1.25
    assert settling_time(T, E, band=0.06) == 2.0     # |e| == band counts as inside
    assert settling_time(T, E, band=0.0301) == 2.5   # last out: 0.04 at 2.25
    assert settling_time(T, E, band=1.0) == 0.0      # never outside: settled from the start


def test_piecewise_overshoot():
    excursion, percent = overshoot(E, step_size=1.0)
    assert excursion == 0.3
    assert percent == pytest.approx(30.0, rel=1e-15)
    # The step size only matters for a joint that starts on target.
    assert overshoot(E, step_size=123.0) == (excursion, percent)


def test_piecewise_joint_figures():
    fig = joint_figures(T, E, step_size=1.0)
    assert fig.final_error == 0.03
    # Last 1 s: samples at 9, 9.25, 9.5, 9.75, 10 -> mean(0.01, 0.02, 0.03, 0.01, 0.03) = 0.02
    assert fig.steady_state_error == pytest.approx(0.02, rel=1e-12)
    assert fig.settling_time == 2.25
    assert fig.overshoot_rad == 0.3
    assert fig.overshoot_percent == pytest.approx(30.0, rel=1e-15)
    assert fig.max_abs_error == 1.0
    # Longer window: last 2 s = 8 .. 10, samples 8, 8.25, 8.5, 8.75 at 0.02 plus the five above.
    wide = joint_figures(T, E, step_size=1.0, steady_window=2.0)
    assert wide.steady_state_error == pytest.approx((4 * 0.02 + 0.10) / 9, rel=1e-12)


def test_negative_initial_error_overshoots_upwards():
    e = [-2.0, -1.0, 0.5, 0.25, -0.1, 0.0]
    excursion, percent = overshoot(e, step_size=2.0)
    assert excursion == 0.5
    assert percent == 25.0


def test_monotone_approach_has_no_overshoot():
    e = [1.0, 0.5, 0.25, 0.125, 0.0]
    assert overshoot(e, 1.0) == (0.0, 0.0)


# ----------------------------------------------------------------------------------------
# An exponentially decaying sinusoid e(t) = exp(-t) cos(pi t), sampled every 0.5 s.
# At integer t the samples are (-1)^n exp(-n); at half-integers cos(pi t) = 0.
# ----------------------------------------------------------------------------------------
TS = [0.5 * k for k in range(21)]
ES = [math.exp(-t) * math.cos(math.pi * t) for t in TS]


def test_decaying_sinusoid_figures():
    fig = joint_figures(TS, ES, step_size=1.0)
    # Largest excursion below zero: -exp(-1) at t = 1.
    assert fig.overshoot_rad == pytest.approx(math.exp(-1), rel=1e-14)
    assert fig.overshoot_percent == pytest.approx(100 * math.exp(-1), rel=1e-14)   # 36.79 %
    # |e| = exp(-2) = 0.135 > 0.05 at t = 2, exp(-3) = 0.0498 < 0.05 at t = 3: settled at 2.5.
    assert fig.settling_time == 2.5
    assert fig.final_error == pytest.approx(math.exp(-10), rel=1e-12)
    # Last second: t = 9, 9.5, 10 -> (exp(-9) + 0 + exp(-10)) / 3
    assert fig.steady_state_error == pytest.approx((math.exp(-9) + math.exp(-10)) / 3, rel=1e-9)
    assert fig.max_abs_error == 1.0


@pytest.mark.parametrize("band,expected", [(0.2, 1.5), (0.1, 2.5), (0.04, 3.5), (0.01, 4.5)])
def test_decaying_sinusoid_settling_for_other_bands(band, expected):
    # exp(-1)=.368, exp(-2)=.135, exp(-3)=.0498, exp(-4)=.0183, exp(-5)=.0067
    assert settling_time(TS, ES, band=band) == expected


# ----------------------------------------------------------------------------------------
# Never settling, empty input
# ----------------------------------------------------------------------------------------

def test_signal_that_never_settles_gives_none():
    t = [0.1 * k for k in range(50)]
    assert settling_time(t, [0.1] * 50) is None
    # In the band for a while, out again at the very end.
    assert settling_time(t, [0.0] * 49 + [0.06]) is None
    assert joint_figures(t, [0.1] * 50, step_size=1.0).settling_time is None
    assert settling_time([], []) is None


def test_joint_figures_rejects_mismatched_series():
    with pytest.raises(ValueError):
        joint_figures([0.0, 1.0], [0.0], 1.0)
    with pytest.raises(ValueError):
        joint_figures([], [], 1.0)


# ----------------------------------------------------------------------------------------
# Whole run: both joints, torque, switching
# ----------------------------------------------------------------------------------------

RUN_T = [0.0, 0.5, 1.0, 1.5, 2.0, 2.5]
# Desired (1, -0.5).  Shoulder starts 2 rad short of target, elbow starts on target.
RUN_Q = [(-1.0, -0.5), (0.0, -1.0), (1.5, 0.0), (0.9, -0.25), (1.0, -0.5), (1.0, -0.5)]
RUN_DESIRED = (1.0, -0.5)
RUN_TORQUE = [0.4, -1.3, 0.7, math.nan, 0.2]
RUN_ACTIVE = [1, 1, 2, 2, 1, 2]


def run():
    return run_figures(RUN_T, RUN_Q, RUN_DESIRED, RUN_T[:5], RUN_TORQUE, RUN_T, RUN_ACTIVE)


def test_run_figures_per_joint():
    fig = run()
    shoulder, elbow = fig["joints"]["shoulder"], fig["joints"]["elbow"]
    # Shoulder error: 2, 1, -0.5, 0.1, 0, 0 -> overshoot 0.5 rad = 25 % of its 2 rad step.
    assert shoulder["overshoot_rad"] == 0.5
    assert shoulder["overshoot_percent"] == 25.0
    assert shoulder["settling_time"] == 2.0        # last |e| > 0.05 is 0.1 at t = 1.5
    assert shoulder["final_error"] == 0.0
    assert shoulder["max_abs_error"] == 2.0
    # Elbow error: 0, 0.5, -0.5, -0.25, 0, 0.  It starts on target: its excursion is its
    # largest |e|, 0.5 rad, and its percent is against the case's step, 2 rad: 25 %.
    assert elbow["overshoot_rad"] == 0.5
    assert elbow["overshoot_percent"] == 25.0
    assert elbow["settling_time"] == 2.0
    # Last 1 s: t = 1.5, 2, 2.5 -> mean(0.25, 0, 0)
    assert elbow["steady_state_error"] == pytest.approx(0.25 / 3, rel=1e-15)
    assert shoulder["steady_state_error"] == pytest.approx(0.1 / 3, rel=1e-15)


def test_run_figures_torque_and_switching():
    fig = run()
    assert fig["max_abs_torque"] == 1.3               # non-finite samples are ignored
    # 1,1,2,2,1,2: three changes.  Each sample holds until the next: C1 over [0,1) and
    # [2,2.5) = 1.5 s, C2 over [1,2) = 1.0 s; the last sample holds for no time.
    assert fig["switches"] == 3
    assert fig["time_in_controller_s"] == {"1": 1.5, "2": 1.0}
    assert fig["duration_s"] == 2.5
    assert fig["band_rad"] == DEFAULT_BAND


def test_switching_figures_direct():
    switches, time_in = switching_figures([0.0, 0.25, 0.5, 0.75], [2, 2, 2, 2])
    assert switches == 0 and time_in == {2: 0.75}
    switches, time_in = switching_figures([0.0, 0.25, 0.5, 0.75], [1, 2, 1, 2])
    assert switches == 3 and time_in == {1: 0.5, 2: 0.25}


def test_run_without_active_signal_has_no_switches():
    fig = run_figures(RUN_T, RUN_Q, RUN_DESIRED, RUN_T[:5], RUN_TORQUE)
    assert fig["switches"] == 0 and fig["time_in_controller_s"] == {}


def test_both_joints_on_target_have_no_percent():
    q = [(1.0, -0.5), (1.1, -0.4), (1.0, -0.5)]
    fig = run_figures([0.0, 1.0, 2.0], q, RUN_DESIRED, [], [])
    for joint in fig["joints"].values():
        assert joint["overshoot_rad"] == pytest.approx(0.1, rel=1e-12)
        assert joint["overshoot_percent"] is None
    assert fig["max_abs_torque"] == 0.0


def test_format_figures_shows_never_and_percent():
    t = [0.25 * k for k in range(9)]
    q = [(2.0, 0.0)] + [(0.5, 0.1)] * 8      # shoulder stuck 0.5 rad out: never settles
    text = format_figures(run_figures(t, q, (0.0, 0.0), t, [0.1] * 9, t, [1] * 9))
    lines = text.splitlines()
    shoulder = next(line for line in lines if line.startswith("shoulder"))
    elbow = next(line for line in lines if line.startswith("elbow"))
    assert "never" in shoulder
    assert "(5 %)" in elbow           # 0.1 rad of a 2 rad step
    assert "switches 0" in text and "C1 2.00 s" in text


def test_run_figures_accepts_numpy_arrays():
    """Bag readers hand over numpy arrays; the figures must not depend on list truthiness."""
    import numpy as np
    from underact_core.metrics import run_figures
    t = np.linspace(0.0, 2.0, 201)
    q1 = 1.0 - np.exp(-3.0 * t)
    positions = np.stack([q1, np.zeros_like(q1)], axis=1)
    as_arrays = run_figures(t, positions, (1.0, 0.0), t, np.ones_like(t), t, np.ones_like(t))
    as_lists = run_figures(list(t), [tuple(p) for p in positions], (1.0, 0.0), list(t), [1.0] * len(t),
                           list(t), [1.0] * len(t))
    assert as_arrays == as_lists
    assert as_arrays["joints"]["shoulder"]["settling_time"] is not None


def test_both_joints_settle_when_the_later_joint_does_and_never_if_one_never_does():
    t = [0.0, 0.1, 0.2, 0.3]
    xd = (1.0, 0.0, 0.0, 0.0)
    # q1 enters the band at 0.1 s, q2 at 0.3 s; the velocities play no part
    states = [(0.0, 9.0, 0.5, 9.0), (0.99, 9.0, 0.2, 9.0), (1.01, 9.0, -0.1, 9.0), (1.0, 9.0, 0.01, 9.0)]
    assert both_joints_settling_time(t, states, xd) == 0.3
    assert both_joints_settling_time(t, states, xd, band=0.2) == 0.1    # q2 at 0.2 rad is inside
    assert both_joints_settling_time(t[:3], states[:3], xd) is None     # q2 still 0.1 off at the end
