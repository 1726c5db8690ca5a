"""Identification of the base parameters on a simulated arm the identifier does not see.

    python bench/bench_identify.py [--seed 7] [--spread 0.2] [--duration 60] [--rate 2048] [--cutoff 10]
        [--board-duration 60] [--robust-draws 200] [--robust-seed 0] [--controller thesis|improved|optimal]

The plant: Table 5.1 with each mass, length, centre of mass and inertia multiplied by a seeded
draw from U(1 - spread, 1 + spread), the elbow's friction likewise, and shoulder friction
(Table 5.1 has none) drawn from fv1 in U(0.001, 0.003) N m s/rad, fs1 in U(0.005, 0.015) N m.
The excitation (`excitation`'s default Fourier torque) runs on it for --duration s (60 s at
2048 Hz by default: the run the identify_time_s target is stated for); the bag
records what the board driver would publish: encoder-quantised angles (1072 x 4 and
1024 x 4 counts/rev) and the driver's 50 Hz velocity filter.  `identify` reads the bag.

Table (true, identified, 95 % interval, relative error per base parameter), then as its last
line JSON: identify_time_s (wall time of identify: reading the bag, filtering, the fit),
max_rel_error_sim (largest |identified - true| / true over the seven),
robust_share_nominal and robust_share_identified (`study robustness --identify --draws 200
--seed 0`, its defaults otherwise: Table 4.1 +-20 %, x1..x3, rule thesis, set thesis, 30 s,
0.01 rad; each draw excited 20 s at 1 kHz with a 0.15 N m peak through the encoders and
identified in memory: the share within tolerance with the controllers on the nominal model,
and on each draw's identified model; --robust-draws, --robust-seed; --robust-draws 0 skips
it, null; --controller: the switching rule thesis (default) or improved, or optimal: the
optimal tracker, plan + TVLQR, in the rules' place, `study robustness --controller optimal`,
one simulate() per draw: 21 min for 100 draws on 2 shared cores), and
model_error_cases_converged: of x1..x3 on the Table 4.1 arm under the
`thesis` set, with the controllers on the model identified from a (stronger) excitation of
that arm, how many end within 0.01 rad on both joints after 30 s.

max_rel_error_board: the excitation through the board emulator, as commissioning runs it
(`bringup --board B --emulate --excitation --record R.mcap --baud 115200 --control-rate 2048
--frame-set compact --duration 60`: the realtime control process on board time, lockstep,
recording), identified against PROTOTYPE_ARM's base parameters (the emulator's arm): the
largest relative error over the five that Table 5.1 gives nonzero (theta1..theta3, fv2, fs2);
the identified fv1 and fs1, where Table 5.1 has 0, are printed.  --board-duration 0 skips it
(null).
"""

import benchlib  # first: it puts the run in the built workspace

benchlib.enter_workspace()

import os
import sys
import tempfile
import time

import numpy as np

from underact_core.cases import THESIS_CASES
from underact_core.closed_loop import simulate
from underact_core.conditions import THESIS
from underact_core.model import BASE_PARAMETERS, PROTOTYPE_ARM, SIMULATION_ARM, ArmParameters, base_parameters
from underact_experiments import excitation, identify


def perturbed_arm(seed: int, spread: float) -> ArmParameters:
    rng = np.random.default_rng(seed)
    p = PROTOTYPE_ARM
    scaled = {name: getattr(p, name) * rng.uniform(1.0 - spread, 1.0 + spread)
              for name in ("m1", "m2", "l1", "l2", "r1", "r2", "I1", "I2", "fv2", "fs2")}
    return ArmParameters(**scaled, fv1=rng.uniform(0.001, 0.003), fs1=rng.uniform(0.005, 0.015))


# x1..x3 on the Table 4.1 arm: its shoulder is three times heavier than Table 5.1's, so the
# excitation is 2.5 times stronger (with the default 0.06 N m the elbow swings at 1.6 rad/s at
# most, and the noise of the twice-differentiated encoder angles biases the elbow's parameters
# by about 18 %; with 0.15 N m, 6.4 rad/s, they come out within 0.5 %).
MODEL_ERROR_PEAK = 0.15
CONVERGED = 0.01


def model_error_cases(rate: float, duration: float, cutoff: float, tmp: str) -> tuple:
    """(cases within CONVERGED rad, {case: (e1, e2)}): x1..x3 under the `thesis` set on the
    Table 4.1 arm, the controllers on the model identified from an encoder-quantised
    excitation of that arm."""
    exc = excitation.fourier_excitation(peak=MODEL_ERROR_PEAK)
    rec = excitation.run(SIMULATION_ARM, exc, duration, rate, sensor=excitation.EncoderSensor())
    excitation.check_limits(rec, exc)
    bag = os.path.join(tmp, "excite_table_4_1")
    excitation.write_bag(bag, rec)
    args = identify.parser().parse_args([bag, "--out", os.path.join(tmp, "id41.yaml"), "--cutoff", str(cutoff)])
    _, model, _, _ = identify.identify(args)
    finals = {}
    for case, x0 in THESIS_CASES.items():
        tr = simulate(SIMULATION_ARM, x0, (0.0, 0.0, 0.0, 0.0), 30.0, controller_model=model,
                      **THESIS.simulate_kwargs())
        finals[case] = (abs(tr.x[-1][0]), abs(tr.x[-1][2]))
    return sum(1 for e in finals.values() if max(e) <= CONVERGED), finals


CONTROLLERS = ("thesis", "improved", "optimal")


def robust_arguments(draws: int, seed: int, controller: str = "thesis") -> list:
    """The `study robustness` command line of robust_shares (its defaults otherwise): the
    rule's (--rule improved; thesis is its default) or the tracker's (--controller optimal)."""
    control = {"thesis": [], "improved": ["--rule", "improved"], "optimal": ["--controller", "optimal"]}[controller]
    return ["robustness", "--identify", "--draws", str(draws), "--seed", str(seed), *control]


def robust_shares(draws: int, seed: int, tmp: str, controller: str = "thesis") -> dict:
    """`study robustness --identify --draws DRAWS --seed SEED` with the controller
    (robust_arguments): its printed summary (success_rate: nominal model;
    success_rate_identified; ...)."""
    from underact_experiments import cli
    from underact_experiments.studies import robustness
    args = cli.parser().parse_args([*robust_arguments(draws, seed, controller),
                                    "--worst", "0", "--no-progress", "--out", os.path.join(tmp, "robustness")])
    return robustness.run(args)


BOARD_RATE = 2048.0
NONZERO = ("theta1", "theta2", "theta3", "fv2", "fs2")     # of PROTOTYPE_ARM's base parameters


def board_identification(duration: float, cutoff: float, tmp: str) -> tuple:
    """(max relative error over NONZERO, {name: (true, identified, relative error or None)},
    wall time of the bringup run): the excitation through the emulated board at 2048 Hz,
    compact frames, 115200 baud, lockstep, recorded by the control process."""
    import subprocess
    from underact_bringup.processes import executable_path, graph_environment
    benchlib.isolate_this_run()
    bag = os.path.join(tmp, "excite_board.mcap")
    started = time.perf_counter()
    result = subprocess.run([executable_path("underact_bringup", "bringup"), "--board", os.path.join(tmp, "board"),
                             "--emulate", "--excitation", "--record", bag, "--baud", "115200",
                             "--control-rate", f"{BOARD_RATE:g}", "--frame-set", "compact",
                             "--duration", f"{duration:g}"], capture_output=True, text=True, env=graph_environment(),
                            timeout=600 + 10 * duration)
    wall = time.perf_counter() - started
    if result.returncode != 0:
        tail = (result.stdout + result.stderr).strip().splitlines()[-5:]
        sys.exit(f"bench_identify.py: the board run failed (exit {result.returncode}): " + " | ".join(tail))
    args = identify.parser().parse_args([bag, "--out", os.path.join(tmp, "id_board.yaml"), "--cutoff", str(cutoff)])
    try:
        fit, _, _, _ = identify.identify(args)
    except identify.IdentifyError as e:
        sys.exit(f"bench_identify.py: error: identify on the board's bag: {e}")
    rows = {}
    for name, t, v in zip(BASE_PARAMETERS, base_parameters(PROTOTYPE_ARM), fit.values):
        rows[name] = (t, float(v), abs(v - t) / abs(t) if name in NONZERO else None)
    return max(r for _, _, r in rows.values() if r is not None), rows, wall


def main(argv=None):
    ap = benchlib.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=7, help="seed of the plant's draw (default 7)")
    ap.add_argument("--spread", type=float, default=0.2, help="relative spread of the draw (default 0.2)")
    ap.add_argument("--duration", type=float, default=60.0, help="s of excitation (default 60)")
    ap.add_argument("--rate", type=float, default=2048.0, help="sample rate, Hz (default 2048)")
    ap.add_argument("--cutoff", type=float, default=identify.DEFAULT_CUTOFF)
    ap.add_argument("--board-duration", type=float, default=60.0,
                    help="s of excitation through the board emulator at 2048 Hz (default 60; 0: not run)")
    ap.add_argument("--robust-draws", type=int, default=200,
                    help="draws of study robustness --identify (default 200; 0: not run)")
    ap.add_argument("--robust-seed", type=int, default=0, help="its seed (default 0)")
    ap.add_argument("--controller", choices=CONTROLLERS, default="thesis",
                    help="its controllers: the switching rule thesis (default) or improved, or optimal (the optimal "
                         "tracker: study robustness --controller optimal, one simulate() per draw, slow)")
    a = ap.parse_args(argv)
    if not (a.board_duration == 0 or a.board_duration >= 2.0) or not np.isfinite(a.board_duration):
        ap.error(f"--board-duration must be 0 (not run) or at least 2 s, got {a.board_duration!r}")
    if a.robust_draws < 0:
        ap.error(f"--robust-draws must be 0 (not run) or more, got {a.robust_draws}")
    if not 0.0 <= a.spread < 0.9 or a.duration <= 0 or a.rate <= 0 or a.cutoff <= 0:
        ap.error("spread must be in [0, 0.9) and duration, rate and cutoff positive")
    plant = perturbed_arm(a.seed, a.spread)
    exc = excitation.fourier_excitation()
    with tempfile.TemporaryDirectory() as tmp:
        bag = os.path.join(tmp, "excite")
        rec = excitation.run(plant, exc, a.duration, a.rate, sensor=excitation.EncoderSensor())
        try:
            peaks = excitation.check_limits(rec, exc)
        except excitation.ExcitationError as e:
            ap.exit(2, f"bench_identify.py: error: the plant of seed {a.seed}: {e}\n")
        excitation.write_bag(bag, rec)
        args = identify.parser().parse_args([bag, "--out", os.path.join(tmp, "id.yaml"), "--cutoff", str(a.cutoff)])
        started = time.perf_counter()
        try:
            fit, _, _, _ = identify.identify(args)
        except identify.IdentifyError as e:
            ap.exit(2, f"bench_identify.py: error: identify: {e}\n")
        elapsed = time.perf_counter() - started
        converged, finals = model_error_cases(a.rate, a.duration, a.cutoff, tmp)
        board = board_identification(a.board_duration, a.cutoff, tmp) if a.board_duration > 0 else None
        robust = robust_shares(a.robust_draws, a.robust_seed, tmp, a.controller) if a.robust_draws > 0 else None
    true = np.array(base_parameters(plant))
    rel = np.abs(fit.values - true) / np.abs(true)
    print(f"plant: Table 5.1 drawn with seed {a.seed}, spread {a.spread:g}; {a.duration:g} s at {a.rate:g} Hz, "
          f"encoders quantised, driver velocity filter; peak shoulder speed {peaks['shoulder_speed']:.2f} rad/s")
    print(f"{'parameter':<9} {'true':>12} {'identified':>12} {'+- 95 %':>10} {'rel. error':>10}")
    for name, t, v, h, r in zip(BASE_PARAMETERS, true, fit.values, fit.half_width, rel):
        print(f"{name:<9} {t:12.5g} {v:12.5g} {h:10.2g} {100 * r:9.2f} %")
    print(f"condition number {fit.condition_number:.3g}; rows {fit.rows[0]} shoulder, {fit.rows[1]} elbow; "
          f"identify {elapsed:.2f} s")
    print("x1..x3 on Table 4.1, controllers on the model identified from it (final |e| q1 / q2, rad): "
          + ", ".join(f"{c} {e1:.4f} / {e2:.4f}" for c, (e1, e2) in finals.items()))
    if board is not None:
        print(f"through the board emulator ({a.board_duration:g} s at {BOARD_RATE:g} Hz, compact frames, 115200 baud, "
              f"lockstep; the run took {board[2]:.1f} s), against Table 5.1:")
        for name, (t, v, r) in board[1].items():
            print(f"{name:<9} {t:12.5g} {v:12.5g} {'' if r is None else f'{100 * r:9.2f} %'}")
    if robust is not None:
        planning = ("" if a.controller != "optimal" else
                    f"; planning failed {robust['planning_failed']} nominal, {robust['planning_failed_identified']} "
                    f"identified, {robust['planning_failed_exact_model']} exact; the study took {robust['wall_s']} s")
        print(f"study {' '.join(robust_arguments(a.robust_draws, a.robust_seed, a.controller))}: within 0.01 rad "
              f"{100 * robust['success_rate']:.1f} % nominal, {100 * robust['success_rate_identified']:.1f} % "
              f"identified, {100 * robust['success_rate_exact_model']:.1f} % on the exact plant; identification failed "
              f"{robust['identification_failed']}; excitation + identification per draw (mean, max) "
              f"{robust['identify_s_per_draw_mean_max']} s{planning}")
    benchlib.print_result({"max_rel_error_sim": round(float(rel.max()), 5),
                           "max_rel_error_board": None if board is None else round(float(board[0]), 5),
                           "robust_share_nominal": None if robust is None else robust["success_rate"],
                           "robust_share_identified": None if robust is None else robust["success_rate_identified"],
                           "model_error_cases_converged": converged, "identify_time_s": round(elapsed, 3)})


if __name__ == "__main__":
    sys.exit(main())
