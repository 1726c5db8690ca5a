"""The batch simulator: every arm of a batch is simulate() for that arm, to the bit.

Short runs per switching rule and condition set on a few arms (x1..x3 and arms that start
away from them), per-arm plants and gains, and one 30 s run on two arms.  The comparison
is over every sample of the run, and the switch counts must agree exactly.
"""
import math

import numpy as np
import pytest

from underact_core import arraymath as am
from underact_core import jit, model
from underact_core.batch import BatchGains, simulate_batch
from underact_core.closed_loop import Rates, simulate
from underact_core.conditions import CONDITION_SETS, THESIS
from underact_core.control_laws import OuterLoopGains
from underact_core.model import (PROTOTYPE_ARM, SIMULATION_ARM, ArmParameters, BatchArm, ParameterError,
                                 integrate, integrate_batch)
from underact_core.switching import SWITCHING_RULES, SwitchingConfig

pytestmark = pytest.mark.slow

ORIGIN = (0.0, 0.0, 0.0, 0.0)
SAMPLE_ARMS = np.array([[2.0, 0.0, 0.0, 0.0], [0.0, 0.0, 2.0, 0.0], [2.0, 0.0, 2.0, 0.0],
                        [-2.7, 0.4, 1.1, -0.8]])
TOL = 1e-12


def assert_arms_equal_simulate(result, x0, plants, kwargs_per_arm, duration, **shared):
    worst = 0.0
    trajectories = []
    for i in range(len(x0)):
        tr = simulate(plants[i], tuple(x0[i]), ORIGIN, duration, **kwargs_per_arm[i], **shared)
        trajectories.append(tr)
        scalar = np.array(tr.x)
        assert scalar.shape == result.states[i].shape
        worst = max(worst, float(np.max(np.abs(scalar - result.states[i]))))
        assert result.switches[i] == tr.switches, f"arm {i}: {result.switches[i]} switches, simulate {tr.switches}"
    assert worst <= TOL, f"largest difference from simulate(): {worst} rad"
    return trajectories


def test_numpy_trigonometry_is_math_to_the_bit():
    # the batch path's bit-identity rests on this (numpy's tanh is not, and is not used)
    x = np.random.default_rng(0).uniform(-50.0, 50.0, 20000)
    assert np.array_equal(np.cos(x), np.array([math.cos(v) for v in x]))
    assert np.array_equal(np.sin(x), np.array([math.sin(v) for v in x]))
    assert np.array_equal(am.tanh(x), np.array([math.tanh(v) for v in x]))


@pytest.mark.parametrize("rule", sorted(SWITCHING_RULES))
@pytest.mark.parametrize("condition_set", sorted(CONDITION_SETS))
def test_each_arm_equals_simulate(rule, condition_set):
    kw = dict(switching=SWITCHING_RULES[rule], **CONDITION_SETS[condition_set].simulate_kwargs())
    result = simulate_batch(SIMULATION_ARM, SAMPLE_ARMS, ORIGIN, 1.5, record=True, **kw)
    assert_arms_equal_simulate(result, SAMPLE_ARMS, [SIMULATION_ARM] * 4, [{}] * 4, 1.5, **kw)


def test_thirty_seconds_equal_simulate():
    x0 = SAMPLE_ARMS[1:3]
    kw = THESIS.simulate_kwargs()
    result = simulate_batch(SIMULATION_ARM, x0, ORIGIN, 30.0, record=True, **kw)
    trajectories = assert_arms_equal_simulate(result, x0, [SIMULATION_ARM] * 2, [{}] * 2, 30.0, **kw)
    # and the figures it keeps are those of the trajectory
    for i, tr in enumerate(trajectories):
        assert result.final_error[i] == max(abs(tr.x[-1][0]), abs(tr.x[-1][2]))
        assert result.peak_torque[i] == max(abs(u) for u in tr.command)    # thesis set: no limit


def test_per_arm_plants_and_gains_equal_simulate():
    plants = [SIMULATION_ARM, PROTOTYPE_ARM, ArmParameters(m2=0.06, fs2=0.0048, l1=0.11),
              ArmParameters(fs1=0.002, fv1=0.001)]   # the last one: shoulder stick-slip too
    gains1 = [OuterLoopGains(49.0, 14.0), OuterLoopGains(64.0, 16.0), OuterLoopGains(36.0, 9.0, ki=36.0),
              OuterLoopGains(49.0, 14.0)]
    gains2 = [OuterLoopGains(225.0, 30.0), OuterLoopGains(100.0, 20.0), OuterLoopGains(400.0, 40.0, ki=400.0),
              OuterLoopGains(225.0, 30.0)]
    kw = dict(switching=SWITCHING_RULES["improved"], **THESIS.simulate_kwargs())
    result = simulate_batch(BatchArm(plants), SAMPLE_ARMS, ORIGIN, 1.5, controller_model=SIMULATION_ARM,
                            gains1=BatchGains.of(gains1), gains2=BatchGains.of(gains2), record=True, **kw)
    per_arm = [{"gains1": g1, "gains2": g2, "controller_model": SIMULATION_ARM} for g1, g2 in zip(gains1, gains2)]
    assert_arms_equal_simulate(result, SAMPLE_ARMS, plants, per_arm, 1.5, **kw)


def test_brakes_and_tanh_friction_equal_simulate():
    # hysteresis band, dwell, a 2 ms control period, and the regularised Coulomb law
    plant = ArmParameters(coulomb_velocity_scale=0.02)
    kw = dict(switching=SwitchingConfig(hysteresis_ratio=0.5, hysteresis_band=0.01, min_dwell=0.02),
              rates=Rates(500.0, 1000.0), torque_limit=1.41)
    result = simulate_batch(plant, SAMPLE_ARMS, ORIGIN, 1.0, record=True, **kw)
    assert_arms_equal_simulate(result, SAMPLE_ARMS, [plant] * 4, [{}] * 4, 1.0, **kw)


def test_integrate_batch_handles_events_per_arm():
    # one arm at rest and held, one sliding to a stop inside the step, one moving freely
    x = [(0.0, 0.0, 0.3, 0.0), (0.0, 0.0, 0.1, 0.004), (0.5, 1.0, -0.2, 2.0)]
    tau = [0.001, 0.0, 0.05]
    batch = integrate_batch(SIMULATION_ARM, tuple(np.array(c) for c in zip(*x)), np.array(tau), 1e-3, 10)
    for i in range(3):
        assert tuple(v[i] for v in batch) == integrate(SIMULATION_ARM, x[i], tau[i], 1e-3, 10)
    assert batch[3][0] == 0.0 and batch[3][1] == 0.0    # the elbow stays stuck, the second stops


def _random_arms(n, seed):
    """States that stick, slip and move freely: a third of the velocities exactly 0."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(-3.0, 3.0, (n, 4))
    x[:, 1] *= rng.integers(0, 3, n) > 0
    x[:, 3] *= rng.integers(0, 3, n) > 0
    tau = rng.uniform(-0.05, 0.05, n)
    return x, tau


def test_the_stick_slip_step_of_a_batch_is_compiled_by_numba():
    # numba is a dependency: a batch that silently fell back to the Python kernel would be
    # a hundred times slower
    assert jit.available()
    assert jit.stick_slip_arms() is not model._stick_slip_arms
    assert type(jit.stick_slip_arms()).__module__.startswith("numba")


@pytest.mark.parametrize("plant", [SIMULATION_ARM, ArmParameters(fs1=0.002, fv1=0.001)], ids=["elbow", "both joints"])
def test_compiled_and_python_stick_slip_arms_equal_the_scalar_step_to_the_bit(plant):
    x, tau = _random_arms(300, 7)
    x[5] = (np.nan, 0.0, 0.0, 0.0)                     # a diverged arm stays NaN
    constants = model._batch_constants(plant, len(x))
    drive = np.stack([tau, np.full(len(x), 0.3)])   # the motor's back-EMF term too
    compiled, python = np.empty((4, len(x))), np.empty((4, len(x)))
    jit.stick_slip_arms()(constants, np.ascontiguousarray(x.T), drive, 1e-3, 3, compiled)
    model._stick_slip_arms(constants, np.ascontiguousarray(x.T), drive, 1e-3, 3, python)
    assert np.array_equal(compiled, python, equal_nan=True)
    for i in range(len(x)):
        y = tuple(float(v) for v in x[i])
        for _ in range(3):
            y = model.stick_slip_step(plant, y, (float(tau[i]), 0.3), 1e-3) if i != 5 else (math.nan,) * 4
        assert tuple(compiled[:, i]) == y or (i == 5 and np.all(np.isnan(compiled[:, i]))), i


def test_one_thread_kernels_in_concurrent_worker_threads_equal_the_parallel_kernel():
    # a Dask worker may run several tasks at once in threads: each takes the one-thread kernel
    import threading
    x, tau = _random_arms(200, 3)
    state = tuple(np.ascontiguousarray(x[:, i]) for i in range(4))
    parallel = integrate_batch(SIMULATION_ARM, state, tau, 1e-3, 5)
    results, kernels = [None, None], [None, None]

    def task(j):
        jit.limit_threads(1)
        kernels[j] = jit.stick_slip_arms()
        results[j] = integrate_batch(SIMULATION_ARM, state, tau, 1e-3, 5)
    threads = [threading.Thread(target=task, args=(j,)) for j in (0, 1)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert kernels[0] is kernels[1] is not jit.stick_slip_arms()    # this thread keeps the parallel one
    for r in results:
        assert all(np.array_equal(a, b) for a, b in zip(r, parallel))


def test_bad_batch_input_is_one_clear_error():
    with pytest.raises(ParameterError, match=r"shape \(N, 4\)"):
        simulate_batch(SIMULATION_ARM, np.zeros((3, 3)), ORIGIN, 1.0)
    with pytest.raises(ParameterError, match="finite"):
        simulate_batch(SIMULATION_ARM, [[np.nan, 0, 0, 0]], ORIGIN, 1.0)
    with pytest.raises(ParameterError, match="controller_model"):
        simulate_batch(BatchArm([SIMULATION_ARM]), [[1, 0, 0, 0]], ORIGIN, 1.0)
    with pytest.raises(ParameterError, match="coulomb_velocity_scale"):
        BatchArm([SIMULATION_ARM, ArmParameters(coulomb_velocity_scale=0.01)])
    with pytest.raises(ParameterError, match="kp has 2 values for 1 arms"):
        simulate_batch(SIMULATION_ARM, [[1, 0, 0, 0]], ORIGIN, 1.0, gains1=BatchGains([1.0, 2.0], 1.0))
