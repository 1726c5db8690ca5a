"""Robustness: Monte Carlo over the plant's parameters, with the controllers on the nominal
model (and, with --identify, also on each plant's identified model), and optionally the board
path's sensing (encoder quantisation and the driver's velocity filter, one-sample delay).

    study robustness [--draws 10000] [--spread 0.2] [--distribution FILE.yaml]
                     [--cases x1 x2 x3] [--encoders [--velocity-cutoff 50]] [--delay 1] [--control-rate 2048]
                     [--identify [--excitation-peak N_M] [--excitation-duration 20] [--excitation-rate 1000]]
                     [--controller switched|optimal] ...

Each draw is one plant (every parameter of --parameters drawn independently, uniform within
+-spread of its nominal value, or as the YAML says) and one initial state (one of --cases,
drawn too).  Writes robustness.json (success rate, final-error quantiles, every draw's
figures, the worst draws) and robustness.png (final-error distribution), and for each of
the --worst worst draws a params file with its plant (worst_K_arm.yaml) and the bringup
line that replays it.

--identify: each drawn plant is also identified before it is controlled, as the arm would be:
`excitation`'s default Fourier torque (ten harmonics of 0.2 Hz, seed 1) scaled to
--excitation-peak runs on the plant for --excitation-duration s at --excitation-rate Hz, seen
through the board's encoders and the driver's velocity filter (excitation.EncoderSensor);
underact_core.identification fits the seven base parameters from it in memory (identify's
10 Hz filter and condition limit) and the same draw is run again with the controllers on
that model, and once more on the plant's own parameters (the exact model: the share that
identification can at best reach).  The default peak is 0.15 N m on the Table 4.1 arm
(bench_identify's MODEL_ERROR_PEAK: with 0.06 N m its elbow hardly swings) and 0.06 N m on
Table 5.1.  A draw whose excitation passes the torque or speed limits
(excitation.check_limits) or whose identification fails counts as a miss, and the two are
counted apart.  The identifications run as Dask tasks (or in process with --workers 0)
before the closed-loop chunks; their time per draw is in the printed summary (not in
robustness.json, which a rerun reproduces).  success_rate stays the nominal model's share,
over the same draws.

--controller optimal: every draw runs the optimal tracker instead of the switched controllers
(underact_core.tracking.TrajectoryController: a minimum-time plan, PlanConfig(motor=the
condition set's motor), tracked by TVLQR, replanning at rest), on the nominal model, and
with --identify also on the draw's identified model and on the plant's own parameters.  The
tracker plans per arm, so each draw is one scalar simulate() (one task per draw; a few
seconds each, against a batch's microseconds); the draws, seed, conditions and duration are
the switched path's.  A draw whose first plan fails (planning.PlanningError) is a miss,
counted apart (planning_failed); a failed replan leaves the tracker's hold law running.
robustness.json and the summary keep their keys and add "controller": "optimal" ("rule" is
null); the default, --controller switched, is the switched controllers under --rule.

Distribution YAML (every key optional):
    spread: 0.2                  # default relative half-width, uniform
    parameters:
      m2: 0.3                    # uniform within +-30 % of nominal
      fs2: {low: 0.002, high: 0.008}     # uniform, absolute
      I1: {mean: 0.005, std: 0.0005}     # normal, absolute (redrawn while not positive)
"""
from __future__ import annotations

import os
import time
from dataclasses import dataclass, replace

import numpy as np

from underact_core.batch import Sensor
from underact_core.cases import THESIS_CASES
from underact_core.closed_loop import Rates
from underact_core.model import ArmParameters, BatchArm, ParameterError, base_parameters
from underact_core.planning import PlanConfig
from underact_core.sensing import check_cutoff_hz

from ..output import pyplot, results_dir, write_json
from ..runner import StudyError, runner_for, software_version
from .common import ARMS, ORIGIN, add_common_arguments, check_common, jobs_for, rule

DEFAULT_PARAMETERS = ("m1", "m2", "l1", "r1", "r2", "I1", "I2", "fv2", "fs2")
# --identify: the excitation's peak per arm table (N m), identify's filter (Hz), draws per task
EXCITATION_PEAKS = {"simulation": 0.15, "prototype": 0.06}
IDENTIFY_CUTOFF = 10.0
IDENTIFY_CHUNK = 8
EXCITATION_SEED = 1           # excitation's default Fourier coefficients
CONTROLLERS = ("switched", "optimal")


def add_arguments(p):
    add_common_arguments(p)
    p.add_argument("--draws", type=int, default=10_000)
    p.add_argument("--spread", type=float, default=0.2, help="relative half-width of the uniform draws (0.2: +-20 %%)")
    p.add_argument("--parameters", nargs="+", default=list(DEFAULT_PARAMETERS),
                   help=f"arm parameters to draw (default {' '.join(DEFAULT_PARAMETERS)})")
    p.add_argument("--distribution", default=None, help="YAML with the draws' distribution (see above)")
    p.add_argument("--cases", nargs="+", default=sorted(THESIS_CASES), help="initial states drawn from these")
    p.add_argument("--rule", default=None,
                   help="switching rule: thesis (default) or improved (--controller switched only)")
    p.add_argument("--controller", choices=CONTROLLERS, default="switched",
                   help="switched (default: the PFL controllers under --rule, batched) or optimal (the optimal "
                        "tracker, plan + TVLQR, one simulate() per draw; see above)")
    p.add_argument("--encoders", action="store_true",
                   help="controllers see encoder-quantised angles (thesis encoders) and their difference quotients "
                        "through the board driver's velocity filter")
    p.add_argument("--velocity-cutoff", type=float, default=50.0,
                   help="Hz, the velocity filter with --encoders (default 50, the board driver's; 0: raw difference "
                        "quotient)")
    p.add_argument("--delay", type=int, default=0, choices=(0, 1), help="samples of sensing delay")
    p.add_argument("--worst", type=int, default=5, help="worst draws to write out for replay")
    p.add_argument("--identify", action="store_true",
                   help="also run every draw with the controllers on the model identified from an excitation of "
                        "that plant (see above)")
    p.add_argument("--excitation-peak", type=float, default=None,
                   help="N m, the Fourier excitation's peak with --identify (default 0.15 on the simulation arm, "
                        "0.06 on the prototype)")
    p.add_argument("--excitation-duration", type=float, default=20.0, help="s of excitation per draw (default 20)")
    p.add_argument("--excitation-rate", type=float, default=1000.0, help="Hz, its sample rate (default 1000)")


def distribution(a, nominal: ArmParameters) -> dict:
    """{parameter: ("uniform", low, high) | ("normal", mean, std)}, absolute values."""
    spread, per = a.spread, {name: None for name in a.parameters}
    if a.distribution:
        import yaml
        try:
            with open(a.distribution) as f:
                spec = yaml.safe_load(f) or {}
        except (OSError, yaml.YAMLError) as e:
            raise StudyError(f"cannot read --distribution {a.distribution}: {e}".splitlines()[0]) from None
        if not isinstance(spec, dict):
            raise StudyError(f"--distribution {a.distribution} must hold a mapping")
        spread = spec.get("spread", spread)
        per = dict(spec.get("parameters", None) or per)
    if not isinstance(spread, (int, float)) or not 0 <= spread < 1:
        raise StudyError(f"spread must be a number in [0, 1), got {spread!r}")
    out = {}
    for name in sorted(per):
        if name not in BatchArm.FIELDS:
            raise StudyError(f"unknown arm parameter {name!r} (one of {', '.join(BatchArm.FIELDS)})")
        v, spec = getattr(nominal, name), per[name]
        if spec is None or isinstance(spec, (int, float)):
            s = spread if spec is None else float(spec)
            out[name] = ("uniform", v * (1 - s), v * (1 + s))
        elif isinstance(spec, dict) and {"low", "high"} <= set(spec):
            out[name] = ("uniform", float(spec["low"]), float(spec["high"]))
        elif isinstance(spec, dict) and {"mean", "std"} <= set(spec):
            out[name] = ("normal", float(spec["mean"]), float(spec["std"]))
        else:
            raise StudyError(f"distribution of {name}: a number (relative spread), {{low, high}} or {{mean, std}}")
    return out


def draw(a, nominal: ArmParameters, dist: dict):
    """The plants and initial states of every draw, from the seed alone (never from chunks)."""
    rng = np.random.default_rng(a.seed)
    values = {}
    for name, (kind, p1, p2) in dist.items():      # sorted names: a fixed order of draws
        if kind == "uniform":
            values[name] = rng.uniform(p1, p2, a.draws)
        else:
            v = rng.normal(p1, p2, a.draws)
            for _ in range(100):
                bad = v <= 0.0
                if not bad.any():
                    break
                v[bad] = rng.normal(p1, p2, int(bad.sum()))
            values[name] = v
    case_index = rng.integers(0, len(a.cases), a.draws)
    try:
        plants = [replace(nominal, **{k: float(v[i]) for k, v in values.items()}) for i in range(a.draws)]
    except ParameterError as e:
        raise StudyError(f"a drawn plant is invalid: {e}") from None
    x0 = np.array([THESIS_CASES[a.cases[k]] for k in case_index])
    return plants, x0, case_index, values


# ------------------------------------------------------------------------------------------
# --identify: excite each drawn plant, fit its base parameters, give the controllers that model
# ------------------------------------------------------------------------------------------

FAILURES = ("excitation_beyond_limits", "identification_error")


@dataclass(frozen=True)
class IdentifyJob:
    """Draws [start, stop): their plants, the excitation and how long and how fast it runs."""
    start: int
    stop: int
    plants: tuple
    excitation: object            # underact_core.excitation.FourierExcitation
    duration: float
    rate: float
    template: ArmParameters       # the identified arm keeps its m1, l1, l2 (only the base parameters matter)


def identify_plant(plant: ArmParameters, job: IdentifyJob) -> tuple:
    """(identified ArmParameters or None, fitted base parameters or None, failure kind or '', message)."""
    from underact_core import identification as idf

    from .. import excitation as ex
    rec = ex.run(plant, job.excitation, job.duration, job.rate, sensor=ex.EncoderSensor())
    try:
        ex.check_limits(rec, job.excitation)
    except ex.ExcitationError as e:
        return None, None, "excitation_beyond_limits", str(e)
    try:
        samples = idf.prepare(*rec.arrays(), cutoff_hz=IDENTIFY_CUTOFF)
        fit = idf.solve(samples.regressor(), max_condition=ex.MAX_CONDITION)
        model, _ = idf.arm_parameters(fit, job.template)
    except idf.IdentificationError as e:
        return None, None, "identification_error", str(e)
    return model, tuple(float(v) for v in fit.values), "", ""


def identify_chunk(job: IdentifyJob) -> dict:
    """identify_plant for each draw of the job, with its wall time (excitation + fit, s)."""
    out = {"models": [], "base": [], "failure": [], "message": [], "seconds": []}
    for plant in job.plants:
        started = time.perf_counter()
        model, base, failure, message = identify_plant(plant, job)
        out["seconds"].append(time.perf_counter() - started)
        for key, v in (("models", model), ("base", base), ("failure", failure), ("message", message)):
            out[key].append(v)
    return out


def excitation_for(a):
    """The excitation of --identify, or StudyError naming the bad option."""
    from underact_core.closed_loop import STALL_TORQUE

    from ..excitation import fourier_excitation
    peak = EXCITATION_PEAKS.get(a.arm, EXCITATION_PEAKS["prototype"]) if a.excitation_peak is None \
        else a.excitation_peak
    if not (np.isfinite(peak) and 0.0 < peak <= STALL_TORQUE):
        raise StudyError(f"--excitation-peak must be above 0 and at most the stall torque {STALL_TORQUE:g} N m, "
                         f"got {peak!r}")
    if not (np.isfinite(a.excitation_duration) and a.excitation_duration > 0.0):
        raise StudyError(f"--excitation-duration must be a positive number of seconds, got {a.excitation_duration!r}")
    if not (np.isfinite(a.excitation_rate) and a.excitation_rate > 2.0 * IDENTIFY_CUTOFF):
        raise StudyError(f"--excitation-rate must be above {2.0 * IDENTIFY_CUTOFF:g} Hz (twice identify's "
                         f"{IDENTIFY_CUTOFF:g} Hz filter), got {a.excitation_rate!r}")
    return fourier_excitation(peak, seed=EXCITATION_SEED), peak


def identify_all(a, runner, plants, excitation, template) -> tuple:
    """Identify every plant (Dask tasks of IDENTIFY_CHUNK draws): ({models, base, failure,
    message, seconds: one entry per draw}, wall time s)."""
    n = len(plants)
    tasks = [IdentifyJob(s, e, tuple(plants[s:e]), excitation, a.excitation_duration, a.excitation_rate, template)
             for s, e in [(s, min(n, s + IDENTIFY_CHUNK)) for s in range(0, n, IDENTIFY_CHUNK)]]
    started = time.perf_counter()
    parts = runner.map(identify_chunk, tasks, "identify")
    wall = time.perf_counter() - started
    return {key: [v for part in parts for v in part[key]] for key in parts[0]}, wall


def identified_runs(a, runner, plants, x0, batch_arm, base_kwargs, chunk, excitation, template,
                    tracker=None) -> dict:
    """Identify every plant (identify_all), then run the identified draws with the controllers
    on their own models, and every draw on its plant's own parameters.  tracker: the optimal
    path's tracker_runs(indices, models, desc) in place of the batches.  Per-draw arrays over
    all draws (NaN / '' where identification failed)."""
    n = len(plants)
    got, wall = identify_all(a, runner, plants, excitation, template)
    idx = np.array([i for i, m in enumerate(got["models"]) if m is not None], dtype=np.int64)
    err = np.full(n, np.nan)
    diverged = np.zeros(n, bool)
    planning_failed = np.zeros(n, bool)
    if idx.size and tracker is not None:
        r = tracker(idx, [got["models"][i] for i in idx], "robustness, identified")
        err[idx], diverged[idx], planning_failed[idx] = r["final_error"], r["diverged"], r["planning_failed"]
    elif idx.size:
        model_arm = BatchArm([got["models"][i] for i in idx])
        jobs = jobs_for(x0[idx], chunk, base_kwargs,
                        per_arm=lambda s, e: {"plant": batch_arm.take(idx[s:e]),
                                              "controller_model": model_arm.take(np.arange(s, e))})
        r = runner.run(jobs, desc="robustness, identified")
        err[idx], diverged[idx] = r["final_error"], r["diverged"]
    # the bound identification can reach: the controllers on each plant's own parameters
    if tracker is not None:
        exact = tracker(np.arange(n), plants, "robustness, exact model")
    else:
        exact = runner.run(jobs_for(x0, chunk, base_kwargs,
                                    per_arm=lambda s, e: {"plant": batch_arm.take(np.arange(s, e)),
                                                          "controller_model": batch_arm.take(np.arange(s, e))}),
                           desc="robustness, exact model")
    rel = np.full(n, np.nan)
    for i in idx:
        true = np.array(base_parameters(plants[i]))
        nonzero = true != 0.0
        rel[i] = float(np.max(np.abs(np.array(got["base"][i])[nonzero] - true[nonzero]) / np.abs(true[nonzero])))
    seconds = np.array(got["seconds"])
    return {"final_error": err, "diverged": diverged, "identified": np.isin(np.arange(n), idx),
            "failure": got["failure"], "message": got["message"], "max_rel_error": rel,
            "seconds": seconds, "wall_s": wall, "exact_final_error": exact["final_error"],
            "exact_ok": ~exact["diverged"] & (exact["final_error"] <= a.tolerance),
            "planning_failed": planning_failed,
            "exact_planning_failed": exact.get("planning_failed", np.zeros(n, bool))}


# ------------------------------------------------------------------------------------------
# --controller optimal: the optimal tracker, one scalar simulate() per draw
# ------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class TrackerJob:
    """One draw with the optimal tracker: the plant, its initial state, the tracker's model and
    simulate()'s conditions (rates, torque_limit, motor, sensor)."""
    index: int
    plant: ArmParameters
    x0: tuple
    model: ArmParameters
    duration: float
    kwargs: dict
    band: float


def tracker_for(model: ArmParameters, rates: Rates, motor):
    """The tracker a draw runs: study controllers' (controller_for "optimal") on `model`."""
    from underact_core.tracking import TrajectoryController
    return TrajectoryController(model, rates.control_rate, ORIGIN, PlanConfig(motor=motor))


def run_tracker(job: TrackerJob) -> dict:
    """The draw's figures, as a batch's (runner.FIGURES' final_error, settling_time,
    peak_torque, switches, diverged) and planning_failed / message: its first plan failed
    (final_error NaN, a miss)."""
    from underact_core.closed_loop import simulate
    from underact_core.model import saturate
    from underact_core.planning import PlanningError
    control = tracker_for(job.model, job.kwargs["rates"], job.kwargs["motor"])
    try:
        tr = simulate(job.plant, job.x0, ORIGIN, job.duration, control=control, **job.kwargs)
    except PlanningError as e:
        return {"final_error": np.nan, "settling_time": np.nan, "peak_torque": np.nan, "switches": 0,
                "diverged": False, "planning_failed": True, "message": str(e)}
    x = np.array(tr.x)
    final = max(abs(x[-1, 0] - ORIGIN[0]), abs(x[-1, 2] - ORIGIN[2]))
    diverged = not np.isfinite(final)
    with np.errstate(invalid="ignore"):         # simulate_batch's settling: the first sample after the last out of band
        out = (np.abs(x[:, 0] - ORIGIN[0]) > job.band) | (np.abs(x[:, 2] - ORIGIN[2]) > job.band) \
            | ~np.isfinite(x[:, 0] + x[:, 2])
    last = int(np.flatnonzero(out)[-1]) if out.any() else -1
    steps = len(tr.x) - 1
    settling = tr.t[0] if last < 0 else (np.nan if last >= steps else tr.t[last + 1])
    peak = max((abs(saturate(u, job.kwargs["torque_limit"])) for u in tr.command), default=0.0)
    return {"final_error": np.inf if diverged else float(final), "settling_time": float(settling),
            "peak_torque": float(peak), "switches": int(tr.switches), "diverged": bool(diverged),
            "planning_failed": False, "message": ""}


def tracker_runs(runner, plants, x0, duration, sim_kwargs, band):
    """tracker(indices, models, desc): the draws `indices` with the tracker on `models` (one
    per draw), one task per draw; {figure: array over those draws, message: list}."""
    def tracker(indices, models, desc) -> dict:
        jobs = [TrackerJob(int(i), plants[i], tuple(float(v) for v in x0[i]), m, duration, sim_kwargs, band)
                for i, m in zip(indices, models)]
        parts = runner.map(run_tracker, jobs, desc)
        out = {key: np.array([p[key] for p in parts]) for key in parts[0] if key != "message"}
        out["message"] = [p["message"] for p in parts]
        return out
    return tracker


def run(a) -> dict:
    cond, kw = check_common(a)
    if a.draws < 1:
        raise StudyError(f"--draws must be at least 1, got {a.draws}")
    unknown = [c for c in a.cases if c not in THESIS_CASES]
    if unknown:
        raise StudyError(f"unknown case {unknown[0]!r} (one of {', '.join(sorted(THESIS_CASES))})")
    if a.worst < 0:
        raise StudyError(f"--worst must be 0 or more, got {a.worst}")
    optimal = a.controller == "optimal"
    if optimal and a.rule is not None:
        raise StudyError("--rule is the switched controllers' (--controller switched), not the optimal tracker's")
    a.rule = None if optimal else (a.rule or "thesis")
    excitation, peak = excitation_for(a) if a.identify else (None, None)
    software = software_version()          # before the run: the code that computed it
    nominal = a.arm_parameters
    dist = distribution(a, nominal)
    plants, x0, case_index, values = draw(a, nominal, dist)
    sensor = None
    if a.encoders or a.delay:
        from underact_board_driver.encoders import ELBOW_ENCODER, SHOULDER_ENCODER
        res = (SHOULDER_ENCODER.radians_per_count, ELBOW_ENCODER.radians_per_count) if a.encoders else (0.0, 0.0)
        try:
            cutoff = check_cutoff_hz(a.velocity_cutoff, "--velocity-cutoff") if a.encoders else 0.0
        except ParameterError as e:
            raise StudyError(str(e)) from None
        sensor = Sensor(res, a.delay, cutoff)
    batch_arm = BatchArm(plants)
    out = results_dir(a.out or os.path.join("results", "robustness"))
    chunk = a.chunk_size or 2048   # large batches run fastest (bench_batch); results do not depend on it
    base_kwargs = None if optimal else dict(x_desired=ORIGIN, duration=a.duration, switching=rule(a.rule),
                                            band=a.band, controller_model=nominal, sensor=sensor, **kw)
    started = time.perf_counter()
    with runner_for(a) as runner:
        tracker = tracker_runs(runner, plants, x0, a.duration, dict(sensor=sensor, **kw), a.band) if optimal else None
        if optimal:
            r = tracker(np.arange(a.draws), [nominal] * a.draws, "robustness")
        else:
            jobs = jobs_for(x0, chunk, base_kwargs, per_arm=lambda s, e: {"plant": batch_arm.take(np.arange(s, e))})
            r = runner.run(jobs, desc="robustness")
        ident = (identified_runs(a, runner, plants, x0, batch_arm, base_kwargs, chunk, excitation, nominal, tracker)
                 if a.identify else None)
    wall = time.perf_counter() - started
    ok = ~r["diverged"] & (r["final_error"] <= a.tolerance)
    err = r["final_error"]
    order = np.lexsort((np.arange(a.draws), -np.where(np.isfinite(err), err, np.inf)))   # worst first, stable
    worst = []
    for rank, i in enumerate(order[:a.worst], 1):
        arm_file = os.path.join(out, f"worst_{rank}_arm.yaml")
        write_arm_params(arm_file, plants[i])
        xs = " ".join(f"{v:g}" for v in x0[i])
        control = "--controller trajectory" if optimal else f"--switching-rule {a.rule}"
        worst.append({"draw": int(i), "case": a.cases[case_index[i]], "initial_state": x0[i],
                      "final_error": err[i], "diverged": r["diverged"][i],
                      "plant": {k: float(values[k][i]) for k in values}, "arm_file": arm_file,
                      "bringup": f"ros2 run underact_bringup bringup --initial-state {xs} --plant-arm {arm_file} "
                                 f"--controller-arm {a.arm if a.arm not in ARMS else f'arm_{a.arm}.yaml'} {control} "
                                 f"--conditions {cond.name} --duration {a.duration:g}"})
        if optimal and r["planning_failed"][i]:
            worst[-1]["planning_error"] = r["message"][i]
    finite = err[np.isfinite(err)]
    q = {f"p{p}": float(np.percentile(finite, p)) if finite.size else None for p in (50, 90, 99)}
    data = {"study": "robustness", "seed": a.seed, "software": software, "draws": a.draws,
            "distribution": {k: list(v) for k, v in dist.items()}, "cases": a.cases, "arm": a.arm,
            "rule": a.rule, "conditions": cond.name, "control_rate": kw["rates"].control_rate,
            "physics_rate": kw["rates"].physics_rate, "duration": a.duration, "tolerance": a.tolerance,
            "sensor": None if sensor is None else {"radians_per_count": sensor.radians_per_count,
                                                   "delay_samples": sensor.delay_samples,
                                                   "velocity_cutoff_hz": sensor.velocity_cutoff_hz},
            "chunk_size": chunk, "success_rate": float(ok.mean()), "diverged": int(r["diverged"].sum()),
            "final_error_quantiles": q, "worst": worst,
            "per_draw": {"case": [a.cases[k] for k in case_index], "final_error": err,
                         "settling_time": r["settling_time"], "switches": r["switches"], "parameters": values}}
    summary = {"out": out, "success_rate": round(data["success_rate"], 4), "final_error_quantiles": q}
    if optimal:
        # the tracker's: stated, its planning failures counted apart (misses), and the run's wall
        # time (printed only: robustness.json is what a rerun reproduces)
        plan_failed = r["planning_failed"]
        data.update({"controller": "optimal",
                     "plan_config": PlanConfig(motor=kw["motor"]).as_dict(),
                     "planning_failed": int(plan_failed.sum()),
                     "first_planning_failure": ({"draw": int(np.flatnonzero(plan_failed)[0]),
                                                 "message": r["message"][int(np.flatnonzero(plan_failed)[0])]}
                                                if plan_failed.any() else None)})
        data["per_draw"]["planning_failed"] = plan_failed
        summary.update({"controller": "optimal", "planning_failed": int(plan_failed.sum()),
                        "wall_s": round(wall, 1)})
    err_id = None
    if ident is not None:
        err_id = ident["final_error"]
        ok_id = ident["identified"] & ~ident["diverged"] & (np.nan_to_num(err_id, nan=np.inf) <= a.tolerance)
        failed = {kind: int(sum(f == kind for f in ident["failure"])) for kind in FAILURES}
        first = {kind: {"draw": ident["failure"].index(kind), "message": ident["message"][ident["failure"].index(kind)]}
                 for kind in FAILURES if failed[kind]}
        data["identification"] = {
            "excitation": {"peak": peak, "harmonics": len(excitation.sine),
                           "period": excitation.period, "seed": EXCITATION_SEED, "duration": a.excitation_duration,
                           "rate": a.excitation_rate, "sensor": "encoders, the board driver's velocity filter"},
            "cutoff_hz": IDENTIFY_CUTOFF, "success_rate": float(ok_id.mean()),
            "nominal_success_rate": data["success_rate"], "exact_model_success_rate": float(ident["exact_ok"].mean()),
            "diverged": int(ident["diverged"].sum()),
            "failed": failed, "first_failure": first}
        if optimal:
            data["identification"].update({"planning_failed": int(ident["planning_failed"].sum()),
                                           "exact_model_planning_failed": int(ident["exact_planning_failed"].sum())})
            data["per_draw"]["planning_failed_identified"] = ident["planning_failed"]
            summary.update({"planning_failed_identified": int(ident["planning_failed"].sum()),
                            "planning_failed_exact_model": int(ident["exact_planning_failed"].sum())})
        data["per_draw"].update({"final_error_identified": err_id, "final_error_exact_model": ident["exact_final_error"],
                                 "identification_failure": ident["failure"],
                                 "identified_max_rel_error": ident["max_rel_error"]})
        finite_rel = ident["max_rel_error"][np.isfinite(ident["max_rel_error"])]
        summary.update({
            "success_rate_identified": round(float(ok_id.mean()), 4), "identification_failed": failed,
            "success_rate_exact_model": round(float(ident["exact_ok"].mean()), 4),
            "identified_max_rel_error_p50_max": [round(float(np.median(finite_rel)), 5),
                                                 round(float(finite_rel.max()), 5)] if finite_rel.size else None,
            "identify_s_per_draw_mean_max": [round(float(ident["seconds"].mean()), 3),
                                             round(float(ident["seconds"].max()), 3)],
            "identify_wall_s": round(ident["wall_s"], 1)})
    write_json(os.path.join(out, "robustness.json"), data)
    plot(data, err, os.path.join(out, "robustness.png"), err_id)
    return summary


def write_arm_params(path, arm: ArmParameters):
    lines = ["# A plant drawn by study robustness (ROS 2 params file: the plant node reads arm.*).",
             "/**:", "  ros__parameters:", "    arm:"]
    lines += [f"      {k}: {v!r}" for k, v in arm.as_dict().items()]
    with open(path, "w") as f:
        f.write("\n".join(lines) + "\n")


def plot(data, err, path, err_identified=None):
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 3.6))
    bins = np.logspace(-5, 1, 61)
    shown = np.clip(np.where(np.isfinite(err), err, 10.0), 1e-5, 10.0)
    ax.hist(shown, bins=bins, color="tab:blue", label="nominal model")
    title = f"{100 * data['success_rate']:.1f} % within tolerance"
    if err_identified is not None:
        shown = np.clip(np.where(np.isfinite(err_identified), err_identified, 10.0), 1e-5, 10.0)
        ax.hist(shown, bins=bins, histtype="step", color="tab:orange", lw=1.5,
                label="identified model (failed identifications at 10)")
        title = (f"within tolerance: {100 * data['success_rate']:.1f} % nominal, "
                 f"{100 * data['identification']['success_rate']:.1f} % identified")
    ax.set_xscale("log")
    ax.axvline(data["tolerance"], color="red", lw=1, label=f"tolerance {data['tolerance']:g} rad")
    ax.set_xlabel("final error, worse joint (rad; diverged at 10)")
    ax.set_ylabel("draws")
    control = "optimal tracker" if data.get("controller") == "optimal" else f"rule {data['rule']}"
    ax.set_title(f"{data['draws']} draws, {control}, {data['conditions']} set: {title}", fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=72)
    plt.close(fig)
