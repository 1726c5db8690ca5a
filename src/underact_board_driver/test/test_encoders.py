"""Counts to angles: 16-bit unwrapping over many turns, geometry, the velocity filter."""
import math
import random

import pytest

from underact_board_driver.encoders import (ELBOW_ENCODER, SHOULDER_ENCODER, CounterUnwrapper, EncoderGeometry,
                                            JointChannel, VelocityFilter, signed_delta)
from underact_core.errors import ParameterError

pytestmark = pytest.mark.unit


def test_signed_delta_across_the_wrap():
    assert signed_delta(65530, 4) == 10
    assert signed_delta(4, 65530) == -10
    assert signed_delta(100, 100) == 0
    assert signed_delta(0, 32767) == 32767
    assert signed_delta(0, 32768) == -32768


def test_default_counts_per_revolution_follow_the_thesis():
    assert SHOULDER_ENCODER.counts_per_revolution == 1072 * 4
    assert ELBOW_ENCODER.counts_per_revolution == 1024 * 4
    assert EncoderGeometry(1072, quadrature=1).counts_per_revolution == 1072


@pytest.mark.parametrize("direction", [1, -1])
def test_many_turns_both_ways_stay_continuous(direction):
    """A random walk over +-40 turns of the shoulder (the 16-bit counter wraps ~5 times)."""
    geo = EncoderGeometry(1072, 4, direction)
    rng = random.Random(7)
    unwrap = CounterUnwrapper()
    truth = 0
    unwrap.start(0)
    for leg_target in (40 * 4288, -35 * 4288, 10 * 4288):
        while truth != leg_target:
            step = max(-3000, min(3000, leg_target - truth))
            step = int(step * rng.uniform(0.2, 1.0)) or step
            truth += step
            total = unwrap.update(truth % 65536)
            assert total == truth
            assert geo.angle(total) == pytest.approx(direction * truth * 2 * math.pi / 4288)
    assert abs(geo.angle(unwrap.total)) == pytest.approx(10 * 2 * math.pi)


def test_start_reads_a_freshly_zeroed_counter_as_signed():
    u = CounterUnwrapper()
    assert u.start(65534) == -2
    assert u.update(1) == 1
    assert CounterUnwrapper().start(3) == 3


def test_counts_are_the_edges_passed():
    geo = SHOULDER_ENCODER
    c = geo.radians_per_count
    assert geo.counts(0.0) == 0
    assert geo.counts(0.999 * c) == 0
    assert geo.counts(1.0 * c) == 1
    assert geo.counts(-0.001 * c) == -1
    for k in (-100000, -3, 7, 123456):
        assert geo.counts(geo.angle(k)) == k


def test_bad_geometry_is_refused():
    for kwargs in ({"ppr": 0}, {"ppr": float("nan")}, {"ppr": 100, "quadrature": 3}, {"ppr": 100, "direction": 2}):
        with pytest.raises(ParameterError):
            EncoderGeometry(**kwargs)


def test_velocity_filter_follows_a_ramp_of_quantised_angles():
    geo = SHOULDER_ENCODER
    f = VelocityFilter(30.0)
    dt = 1e-3
    v_true = 2.5
    est = []
    for k in range(2000):
        q = geo.angle(geo.counts(v_true * k * dt))
        est.append(f.update(q, dt))
    tail = est[1000:]
    assert sum(tail) / len(tail) == pytest.approx(v_true, rel=0.01)
    assert max(abs(v - v_true) for v in tail) < 0.5    # one count per 0.59 ms is 2.5 rad/s: filtered


def test_velocity_filter_time_constant_and_raw_mode():
    fc = 10.0
    f = VelocityFilter(fc)
    dt = 1e-4
    f.update(0.0, dt)
    tau = 1.0 / (2 * math.pi * fc)
    n = int(round(tau / dt))
    v = 0.0
    for k in range(1, n + 1):
        v = f.update(k * dt * 1.0, dt)      # unit velocity step
    assert v == pytest.approx(1.0 - math.exp(-1.0), rel=1e-3)
    raw = VelocityFilter(0.0)
    raw.update(1.0, 0.01)
    assert raw.update(1.5, 0.01) == pytest.approx(50.0)


def test_a_lost_frame_is_weighted_by_its_real_time():
    a, b = VelocityFilter(0.0), VelocityFilter(0.0)
    a.update(0.0, 1e-3)
    assert a.update(0.002, 2e-3) == pytest.approx(1.0)
    b.update(0.0, 1e-3)
    assert b.update(0.001, 1e-3) == pytest.approx(1.0)


def test_joint_channel_resume_keeps_the_count_and_restarts_the_velocity():
    ch = JointChannel(ELBOW_ENCODER, 0.0)
    ch.start(0)
    ch.update(100, 1e-3)
    q, v = ch.update(200, 1e-3)
    assert v == pytest.approx(100 * ELBOW_ENCODER.radians_per_count / 1e-3)
    ch.resume(5000)
    assert ch.angle == pytest.approx(5000 * ELBOW_ENCODER.radians_per_count)
    assert ch.filter.velocity == 0.0


@pytest.mark.parametrize("cutoff", [0.0, 50.0])
@pytest.mark.parametrize("delay", [0, 1])
def test_the_batch_sensor_sees_what_the_driver_reports(cutoff, delay):
    """underact_core.batch.Sensor, the robustness study's board path, gives the controllers
    the angles the thesis encoders count and the velocities this driver's filter makes of
    them, to the bit, one sample late with delay 1."""
    import numpy as np
    from underact_core.batch import Sensor
    dt = 1.0 / 2048.0
    sensor = Sensor((SHOULDER_ENCODER.radians_per_count, ELBOW_ENCODER.radians_per_count), delay, cutoff)
    reader = sensor.reader(2, dt)
    t = np.arange(400) * dt
    arms = [(0.9 * np.sin(7.0 * t), 1.7 * np.cos(3.0 * t) - 1.0), (0.2 * t, -0.05 * t * t)]   # (q1, q2) of 2 arms
    expected = []
    for k in range(len(t)):
        row = []
        for arm in arms:
            q1, q2 = arm[0][k], arm[1][k]
            a1 = SHOULDER_ENCODER.angle(SHOULDER_ENCODER.counts(q1))
            a2 = ELBOW_ENCODER.angle(ELBOW_ENCODER.counts(q2))
            row.append((a1, a2))
        expected.append(row)
    driver = [[None, None] for _ in range(len(t))]
    for j, arm in enumerate(arms):
        f1, f2 = VelocityFilter(cutoff), VelocityFilter(cutoff)
        f1.reset(expected[0][j][0])
        f2.reset(expected[0][j][1])
        for k in range(len(t)):
            a1, a2 = expected[k][j]
            driver[k][j] = (a1, f1.update(a1, dt) if k else 0.0, a2, f2.update(a2, dt) if k else 0.0)
    moved = 0.0
    for k in range(len(t)):
        x = tuple(np.array([arm[i // 2][k] if i % 2 == 0 else 0.0 for arm in arms]) for i in range(4))
        y = reader(x)
        want = driver[max(0, k - delay)]
        for j in range(2):
            assert tuple(float(v[j]) for v in y) == want[j], (k, j)
        moved = max(moved, abs(float(y[1][0])))
    assert moved > 1.0                           # the velocities are not all 0


def test_a_bad_sensor_cutoff_is_one_clear_error():
    from underact_core.batch import Sensor
    with pytest.raises(ParameterError, match="velocity_cutoff_hz"):
        Sensor((0.0, 0.0), 0, -1.0)
