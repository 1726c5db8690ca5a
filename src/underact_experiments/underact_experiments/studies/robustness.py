"""Robustness: Monte Carlo over the plant's parameters, with the controllers on the nominal
model, and optionally the board path's sensing (encoder quantisation and the driver's velocity
filter, one-sample delay).

    study robustness [--draws 10000] [--spread 0.2] [--distribution FILE.yaml]
                     [--cases x1 x2 x3] [--encoders [--velocity-cutoff 50]] [--delay 1] [--control-rate 2048] ...

Each draw is one plant (every parameter of --parameters drawn independently, uniform within
+-spread of its nominal value, or as the YAML says) and one initial state (one of --cases,
drawn too).  Writes robustness.json (success rate, final-error quantiles, every draw's
figures, the worst draws) and robustness.png (final-error distribution), and for each of
the --worst worst draws a params file with its plant (worst_K_arm.yaml) and the bringup
line that replays it.

Distribution YAML (every key optional):
    spread: 0.2                  # default relative half-width, uniform
    parameters:
      m2: 0.3                    # uniform within +-30 % of nominal
      fs2: {low: 0.002, high: 0.008}     # uniform, absolute
      I1: {mean: 0.005, std: 0.0005}     # normal, absolute (redrawn while not positive)
"""
from __future__ import annotations

import os
from dataclasses import replace

import numpy as np

from underact_core.batch import Sensor
from underact_core.cases import THESIS_CASES
from underact_core.model import ArmParameters, BatchArm, ParameterError
from underact_core.sensing import check_cutoff_hz

from ..output import pyplot, results_dir, write_json
from ..runner import StudyError, runner_for, software_version
from .common import ARMS, ORIGIN, add_common_arguments, check_common, jobs_for, rule

DEFAULT_PARAMETERS = ("m1", "m2", "l1", "r1", "r2", "I1", "I2", "fv2", "fs2")


def add_arguments(p):
    add_common_arguments(p)
    p.add_argument("--draws", type=int, default=10_000)
    p.add_argument("--spread", type=float, default=0.2, help="relative half-width of the uniform draws (0.2: +-20 %%)")
    p.add_argument("--parameters", nargs="+", default=list(DEFAULT_PARAMETERS),
                   help=f"arm parameters to draw (default {' '.join(DEFAULT_PARAMETERS)})")
    p.add_argument("--distribution", default=None, help="YAML with the draws' distribution (see above)")
    p.add_argument("--cases", nargs="+", default=sorted(THESIS_CASES), help="initial states drawn from these")
    p.add_argument("--rule", default="thesis", help="switching rule: thesis (default) or improved")
    p.add_argument("--encoders", action="store_true",
                   help="controllers see encoder-quantised angles (thesis encoders) and their difference quotients "
                        "through the board driver's velocity filter")
    p.add_argument("--velocity-cutoff", type=float, default=50.0,
                   help="Hz, the velocity filter with --encoders (default 50, the board driver's; 0: raw difference "
                        "quotient)")
    p.add_argument("--delay", type=int, default=0, choices=(0, 1), help="samples of sensing delay")
    p.add_argument("--worst", type=int, default=5, help="worst draws to write out for replay")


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


def run(a) -> dict:
    cond, kw = check_common(a)
    if a.draws < 1:
        raise StudyError(f"--draws must be at least 1, got {a.draws}")
    unknown = [c for c in a.cases if c not in THESIS_CASES]
    if unknown:
        raise StudyError(f"unknown case {unknown[0]!r} (one of {', '.join(sorted(THESIS_CASES))})")
    if a.worst < 0:
        raise StudyError(f"--worst must be 0 or more, got {a.worst}")
    software = software_version()          # before the run: the code that computed it
    nominal = ARMS[a.arm]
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
    jobs = jobs_for(x0, chunk, dict(x_desired=ORIGIN, duration=a.duration, switching=rule(a.rule), band=a.band,
                                    controller_model=nominal, sensor=sensor, **kw),
                    per_arm=lambda s, e: {"plant": batch_arm.take(np.arange(s, e))})
    with runner_for(a) as runner:
        r = runner.run(jobs, desc="robustness")
    ok = ~r["diverged"] & (r["final_error"] <= a.tolerance)
    err = r["final_error"]
    order = np.lexsort((np.arange(a.draws), -np.where(np.isfinite(err), err, np.inf)))   # worst first, stable
    worst = []
    for rank, i in enumerate(order[:a.worst], 1):
        arm_file = os.path.join(out, f"worst_{rank}_arm.yaml")
        write_arm_params(arm_file, plants[i])
        xs = " ".join(f"{v:g}" for v in x0[i])
        worst.append({"draw": int(i), "case": a.cases[case_index[i]], "initial_state": x0[i],
                      "final_error": err[i], "diverged": r["diverged"][i],
                      "plant": {k: float(values[k][i]) for k in values}, "arm_file": arm_file,
                      "bringup": f"ros2 run underact_bringup bringup --initial-state {xs} --plant-arm {arm_file} "
                                 f"--controller-arm arm_{a.arm}.yaml --switching-rule {a.rule} "
                                 f"--conditions {cond.name} --duration {a.duration:g}"})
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
    write_json(os.path.join(out, "robustness.json"), data)
    plot(data, err, os.path.join(out, "robustness.png"))
    return {"out": out, "success_rate": round(data["success_rate"], 4), "final_error_quantiles": q}


def write_arm_params(path, arm: ArmParameters):
    lines = ["# A plant drawn by study robustness (ROS 2 params file: the plant node reads arm.*).",
             "/**:", "  ros__parameters:", "    arm:"]
    lines += [f"      {k}: {v!r}" for k, v in arm.as_dict().items()]
    with open(path, "w") as f:
        f.write("\n".join(lines) + "\n")


def plot(data, err, path):
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 3.6))
    shown = np.clip(np.where(np.isfinite(err), err, 10.0), 1e-5, 10.0)
    ax.hist(shown, bins=np.logspace(-5, 1, 61), color="tab:blue")
    ax.set_xscale("log")
    ax.axvline(data["tolerance"], color="red", lw=1, label=f"tolerance {data['tolerance']:g} rad")
    ax.set_xlabel("final error, worse joint (rad; diverged at 10)")
    ax.set_ylabel("draws")
    ax.set_title(f"{data['draws']} draws, rule {data['rule']}, {data['conditions']} set: "
                 f"{100 * data['success_rate']:.1f} % within tolerance", fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=72)
    plt.close(fig)
