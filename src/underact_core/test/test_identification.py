"""underact_core.identification and the regressor of model.py: Y p is the model's equations of
motion; noise-free data from model.py give the true base parameters to 1e-6; an excitation
that leaves a parameter undetermined is refused with its name; the arm made from base
parameters has them; the zero-phase filter has no delay."""
import math

import numpy as np
import pytest

from underact_core import identification as idf
from underact_core.errors import ParameterError
from underact_core.model import (BASE_PARAMETERS, PROTOTYPE_ARM, SIMULATION_ARM, ArmParameters,
                                 arm_with_base_parameters, base_parameters, bias_torques, integrate,
                                 joint_accelerations, mass_matrix, regressor_rows)

pytestmark = pytest.mark.unit

# Table 5.1 with shoulder friction too, so that every base parameter is nonzero
ARM = ArmParameters(r2=0.075, I1=0.0003167, fv1=0.002, fs1=0.01)


def random_motion(n=400, seed=3):
    rng = np.random.default_rng(seed)
    q2 = rng.uniform(-math.pi, math.pi, n)
    dq1, dq2 = rng.uniform(0.2, 6.0, n) * rng.choice([-1, 1], n), rng.uniform(0.2, 6.0, n) * rng.choice([-1, 1], n)
    ddq1, ddq2 = rng.normal(0.0, 30.0, n), rng.normal(0.0, 30.0, n)
    return q2, dq1, dq2, ddq1, ddq2


def test_regressor_times_base_parameters_is_m_ddq_plus_h():
    q2, dq1, dq2, ddq1, ddq2 = random_motion()
    p = np.array(base_parameters(ARM))
    y1, y2 = regressor_rows(q2, dq1, dq2, ddq1, ddq2)
    m11, m12, m22 = mass_matrix(ARM, q2)
    h1, h2 = bias_torques(ARM, (0.0 * q2, dq1, q2, dq2))
    np.testing.assert_allclose(np.stack(y1, 1) @ p, m11 * ddq1 + m12 * ddq2 + h1, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(np.stack(y2, 1) @ p, m12 * ddq1 + m22 * ddq2 + h2, rtol=1e-12, atol=1e-15)
    # and on floats, one sample
    r1, _ = regressor_rows(float(q2[0]), float(dq1[0]), float(dq2[0]), float(ddq1[0]), float(ddq2[0]))
    assert sum(a * b for a, b in zip(r1, p)) == pytest.approx(float(m11[0] * ddq1[0] + m12[0] * ddq2[0] + h1[0]),
                                                             rel=1e-12)


def trajectory_samples(arm, seconds=6.0, rate=200.0):
    """States along a simulated trajectory under a multi-sine torque, with the exact
    accelerations of model.py (joint_accelerations) at each: noise-free data."""
    x = (0.0, 0.3, 0.5, -0.2)
    rows = []
    for k in range(int(seconds * rate)):
        t = k / rate
        tau = 0.05 * math.sin(2.0 * math.pi * 0.7 * t) + 0.03 * math.cos(2.0 * math.pi * 1.9 * t) + 0.01
        a1, a2 = joint_accelerations(arm, x, tau)
        rows.append((x[2], x[1], x[3], a1, a2, tau))
        x = integrate(arm, x, tau, 1e-3, int(1000 / rate))
    return np.array(rows).T


def test_noise_free_data_from_the_model_give_the_true_base_parameters_to_1e_6():
    for arm in (ARM, ArmParameters(fv1=0.004, fs1=0.02, coulomb_velocity_scale=0.0)):
        q2, dq1, dq2, ddq1, ddq2, tau = trajectory_samples(arm)
        moving1, moving2 = dq1 != 0.0, dq2 != 0.0     # rows of joints at rest are no equations
        assert moving1.sum() > 100 and moving2.sum() > 100
        fit = idf.solve(idf.regressor(q2, dq1, dq2, ddq1, ddq2, tau, moving1, moving2))
        true = np.array(base_parameters(arm))
        np.testing.assert_allclose(fit.values, true, rtol=1e-6)
        assert fit.names == BASE_PARAMETERS
        assert np.all(fit.half_width < 1e-6 * np.abs(true))        # and the data say so
        assert fit.condition_number < 1e3


def test_an_elbow_that_never_moves_is_refused_naming_what_cannot_be_identified():
    # the elbow held at q2 = 0.4: the shoulder alone turns; its rows see only theta1 + theta2 + 2 theta3 cos q2
    rng = np.random.default_rng(5)
    n = 300
    q2 = np.full(n, 0.4)
    dq1, ddq1 = rng.uniform(0.5, 5.0, n) * rng.choice([-1, 1], n), rng.normal(0.0, 30.0, n)
    dq2 = ddq2 = np.zeros(n)
    y1, _ = regressor_rows(q2, dq1, dq2, ddq1, ddq2)
    tau = np.stack(y1, 1) @ np.array(base_parameters(ARM))
    reg = idf.regressor(q2, dq1, dq2, ddq1, ddq2, tau, elbow_rows=dq2 != 0.0)
    with pytest.raises(idf.IdentificationError) as err:
        idf.solve(reg)
    text = str(err.value)
    assert "\n" not in text
    assert text.startswith("cannot identify fv2, fs2 (no sample excites them")
    assert "theta1, theta2, theta3 (only a combination of them is excited" in text
    assert "fv1" not in text and "fs1" not in text


def test_arm_with_base_parameters_has_them_and_refuses_an_impossible_arm():
    for arm in (SIMULATION_ARM, PROTOTYPE_ARM, ARM):
        base = base_parameters(arm)
        made = arm_with_base_parameters(base)
        np.testing.assert_allclose(base_parameters(made), base, rtol=1e-12)
    # inertias far from the template's still give a valid arm (m2 and r1 are moved)
    odd = (0.0012, 0.002, 0.0009, 0.0, 0.0, 0.001, 0.0)
    made = arm_with_base_parameters(odd)
    np.testing.assert_allclose(base_parameters(made), odd, rtol=1e-12)
    with pytest.raises(ParameterError, match="M\\(q\\) would not be positive definite"):
        arm_with_base_parameters((0.001, 0.001, 0.002, 0.0, 0.0, 0.0, 0.0))
    with pytest.raises(ParameterError, match="theta2 = -0.001 is not positive"):
        arm_with_base_parameters((0.001, -0.001, 0.0, 0.0, 0.0, 0.0, 0.0))
    made, zeroed = idf.arm_parameters((*base_parameters(ARM)[:4], -1e-5, *base_parameters(ARM)[5:]))
    assert zeroed == ["fs1"] and made.fs1 == 0.0


def test_the_confidence_interval_covers_the_truth_at_about_95_percent():
    q2, dq1, dq2, ddq1, ddq2 = random_motion(n=300, seed=11)
    p = np.array(base_parameters(ARM))
    y1, y2 = (np.stack(r, 1) for r in regressor_rows(q2, dq1, dq2, ddq1, ddq2))
    rng = np.random.default_rng(2)
    covered, trials = 0, 200
    for _ in range(trials):
        b1 = y1 @ p + rng.normal(0.0, 2e-3, len(q2))
        b2 = y2 @ p + rng.normal(0.0, 5e-4, len(q2))     # the elbow's rows: another noise level
        reg = idf.Regressor(np.vstack([y1, y2]), np.concatenate([b1, b2]),
                            np.concatenate([np.zeros(len(q2), int), np.ones(len(q2), int)]),
                            np.concatenate([np.arange(len(q2))] * 2))
        fit = idf.solve(reg)
        covered += int(abs(fit.values[2] - p[2]) <= fit.half_width[2])
    assert 0.88 <= covered / trials <= 0.99


def test_zero_phase_lowpass_passes_slow_signals_without_delay_and_removes_fast_ones():
    rate = 1000.0
    t = np.arange(0.0, 4.0, 1.0 / rate)
    slow, fast = np.sin(2.0 * np.pi * 1.0 * t), 0.3 * np.sin(2.0 * np.pi * 150.0 * t)
    y = idf.zero_phase_lowpass(slow + fast, 10.0, rate)
    inner = slice(500, -500)
    assert np.max(np.abs(y[inner] - slow[inner])) < 2e-3
    with pytest.raises(idf.IdentificationError, match="below half the sample rate"):
        idf.zero_phase_lowpass(slow, 600.0, rate)


def test_prepare_leaves_out_the_rows_of_a_joint_at_rest_and_splits_at_gaps():
    rate = 500.0
    t = np.arange(0.0, 6.0, 1.0 / rate)
    q1 = np.sin(2.0 * np.pi * 0.5 * t)
    q2 = np.where(t < 3.0, 0.2, 0.2 + 0.5 * np.sin(2.0 * np.pi * 0.5 * (t - 3.0)) ** 2)   # at rest, then moving
    s = idf.prepare(t, q1, q2, np.zeros(len(t) - 1), cutoff_hz=10.0)
    assert not s.elbow_rows[s.t < 2.9].any() and s.elbow_rows[s.t > 3.2].any()
    assert s.shoulder_rows.any() and s.segments == 1
    keep = (t < 2.0) | (t > 2.5)                                  # half a second lost
    s2 = idf.prepare(t[keep], q1[keep], q2[keep], np.zeros(int(keep.sum()) - 1), cutoff_hz=10.0)
    assert s2.segments == 2
    with pytest.raises(idf.IdentificationError, match="too short"):
        idf.prepare(t[:200], q1[:200], q2[:200], np.zeros(199), cutoff_hz=10.0)
