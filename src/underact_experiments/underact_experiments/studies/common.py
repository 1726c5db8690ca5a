"""What the batch studies share: the arm tables, the condition sets, the rules."""
from __future__ import annotations

import numpy as np

from underact_core.conditions import condition_set
from underact_core.model import PROTOTYPE_ARM, SIMULATION_ARM
from underact_core.switching import SWITCHING_RULES

from ..runner import Job, StudyError, chunk_bounds

ARMS = {"simulation": SIMULATION_ARM, "prototype": PROTOTYPE_ARM}
ORIGIN = (0.0, 0.0, 0.0, 0.0)


def add_common_arguments(p, duration=30.0):
    p.add_argument("--out", default=None, help="results folder (default results/<study>)")
    p.add_argument("--duration", type=float, default=duration, help=f"s per run (default {duration:g})")
    p.add_argument("--conditions", default="thesis", help="condition set: thesis (default) or realistic")
    p.add_argument("--control-rate", type=float, default=None,
                   help="Hz; default the condition set's (100); 2048 runs one physics step per period")
    p.add_argument("--arm", default="simulation",
                   help="arm table: simulation (4.1, default), prototype (5.1), or a params file with arm.* rows "
                        "(identify's --out: the identified model of a real arm)")
    p.add_argument("--tolerance", type=float, default=0.01, help="converged: final |e| of both joints within this (rad)")
    p.add_argument("--band", type=float, default=0.05, help="settling band (rad, default 0.05)")
    p.add_argument("--seed", type=int, default=0, help="random seed (studies with draws; stated in every JSON)")
    p.add_argument("--chunk-size", type=int, default=None, help="arms per Dask task")
    p.add_argument("--scheduler", default=None, metavar="tcp://HOST:8786",
                   help="run on this Dask cluster (default: a local cluster, one worker per core)")
    p.add_argument("--connect-timeout", type=float, default=20.0, help="s to wait for --scheduler (default 20)")
    p.add_argument("--workers", type=int, default=None, help="local workers (default: all cores; 0: no Dask)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def check_common(a):
    if not (a.duration > 0 and np.isfinite(a.duration)):
        raise StudyError(f"--duration must be a positive number of seconds, got {a.duration}")
    a.arm_parameters = arm_of(a.arm)
    if not a.tolerance > 0 or not a.band > 0:
        raise StudyError("--tolerance and --band must be positive")
    if a.workers is not None and a.workers < 0:
        raise StudyError(f"--workers must be 0 or more, got {a.workers}")
    if a.chunk_size is not None and a.chunk_size < 1:
        raise StudyError(f"--chunk-size must be at least 1, got {a.chunk_size}")
    try:
        cond = condition_set(a.conditions)
        kw = cond.simulate_kwargs(a.control_rate)
    except ValueError as e:          # ParameterError: one line naming the value
        raise StudyError(str(e)) from None
    return cond, kw


def arm_of(name: str):
    """The ArmParameters of --arm: a table's name (ARMS) or a params file's arm.* rows (the
    file identify writes); StudyError, one line, otherwise."""
    if name in ARMS:
        return ARMS[name]
    if not str(name).endswith((".yaml", ".yml")):
        raise StudyError(f"--arm must be one of {sorted(ARMS)} or a params file (.yaml), got {name!r}")
    from ..excitation import ExcitationError, load_arm
    try:
        return load_arm(name)
    except ExcitationError as e:
        raise StudyError(f"--arm: {e}") from None


def rule(name: str):
    try:
        return SWITCHING_RULES[name]
    except KeyError:
        raise StudyError(f"switching rule must be one of {sorted(SWITCHING_RULES)}, got {name!r}") from None


def jobs_for(x0, chunk_size, kwargs, per_arm=None):
    """Cut the arms into Jobs; per_arm(start, stop) gives each chunk's per-arm keyword arguments."""
    jobs = []
    for s, e in chunk_bounds(len(x0), chunk_size):
        kw = dict(kwargs)
        if per_arm is not None:
            kw.update(per_arm(s, e))
        jobs.append(Job(s, e, np.ascontiguousarray(x0[s:e]), kw))
    return jobs

