"""The scalar simulate() against the batch simulator, in the same run, on thesis case x3(0).

    nice -n 10 python bench/bench_batch.py [--duration 30] [--large-duration 0.5] [--sizes 1 100 10000 100000]

The case: Table 4.1 arm, x3(0) = [2, 0, 2, 0] to the origin, the `thesis` condition set
(100 Hz control, 1 kHz RK4 physics with the event-located stick-slip friction), eq. 3.37.
Every arm of a batch starts at x3(0).  N up to 100 run the whole `--duration`; larger N
run the first `--large-duration` seconds of it (a full 30 s of 10^5 arms is 3e9 arm-steps).
Arm-steps are physics RK4 steps x arms.  The batch's arms are compared, sample by sample,
with simulate() over the same time span: all arms for N <= 100, 16 of them beyond.

Table, then as its last line JSON: batch_arm_steps_per_s (at the best N),
scalar_arm_steps_per_s, speedup, max_abs_diff_rad.
"""

import benchlib  # first: it puts the run in the built workspace

benchlib.enter_workspace()

import sys
import time

import numpy as np

from underact_core.batch import simulate_batch
from underact_core.cases import THESIS_CASES
from underact_core.closed_loop import simulate
from underact_core.conditions import THESIS
from underact_core.model import SIMULATION_ARM


X3 = THESIS_CASES["x3"]
ORIGIN = (0.0, 0.0, 0.0, 0.0)


def main(argv=None):
    ap = benchlib.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=30.0, help="simulated seconds for N <= 100 and the scalar run")
    ap.add_argument("--large-duration", type=float, default=0.5, help="simulated seconds for N > 100")
    ap.add_argument("--sizes", type=int, nargs="+", default=[1, 100, 10_000, 100_000])
    a = ap.parse_args(argv)
    if a.duration <= 0 or a.large_duration <= 0 or any(n < 1 for n in a.sizes):
        ap.error("durations and sizes must be positive")
    kw = THESIS.simulate_kwargs()
    steps_per_s = kw["rates"].physics_rate

    scalar = {}
    for d in sorted({a.duration, a.large_duration}):
        t0 = time.perf_counter()
        tr = simulate(SIMULATION_ARM, X3, ORIGIN, d, **kw)
        wall = time.perf_counter() - t0
        scalar[d] = (np.array(tr.x), d * steps_per_s / wall)
    scalar_rate = scalar[a.duration][1]

    print(f"{'N':>8} {'sim s':>6} {'wall s':>8} {'arm-steps/s':>12} {'vs scalar':>10} {'max |diff| rad':>15}")
    print(f"{'scalar':>8} {a.duration:6.1f} {a.duration * steps_per_s / scalar_rate:8.2f} {scalar_rate:12.3g} "
          f"{1.0:10.1f} {'':>15}")
    best, worst_diff = 0.0, 0.0
    for n in a.sizes:
        d = a.duration if n <= 100 else a.large_duration
        x0 = np.tile(X3, (n, 1))
        compared = np.arange(n) if n <= 100 else np.linspace(0, n - 1, 16).astype(int)
        t0 = time.perf_counter()
        res = simulate_batch(SIMULATION_ARM, x0, ORIGIN, d, record=n <= 100, **kw)
        wall = time.perf_counter() - t0
        rate = n * d * steps_per_s / wall
        ref = scalar[d][0]
        if res.states is not None:
            diff = float(np.max(np.abs(res.states[compared] - ref[None])))
        else:   # beyond 100 arms only the end state is kept: compare it, and re-run the sample recorded
            sample = simulate_batch(SIMULATION_ARM, x0[compared], ORIGIN, d, record=True, **kw)
            diff = max(float(np.max(np.abs(sample.states - ref[None]))),
                       float(np.max(np.abs(res.final_state[compared] - ref[-1][None]))))
        worst_diff = max(worst_diff, diff)
        best = max(best, rate)
        print(f"{n:>8} {d:6.1f} {wall:8.2f} {rate:12.3g} {rate / scalar_rate:10.1f} {diff:15.3g}", flush=True)
    benchlib.print_result({"batch_arm_steps_per_s": round(best), "scalar_arm_steps_per_s": round(scalar_rate),
                           "speedup": round(best / scalar_rate, 2), "max_abs_diff_rad": worst_diff})
    return 0


if __name__ == "__main__":
    sys.exit(main())
