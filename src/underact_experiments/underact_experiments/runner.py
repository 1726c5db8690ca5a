"""How a study is split and run: chunks of arms, on this machine's cores or on a Dask cluster.

A study turns its grid or its draws into one (N, 4) array of initial states (plus per-arm
plants or gains), cut into chunks of `chunk_size` consecutive arms.  A chunk is a `Job`: a
plain picklable description of one `simulate_batch` call; `run_job` runs it and returns its
per-arm figures.  The chunks go to Dask (`client.map`) and come back in chunk order.

Every arm of a batch is a pure function of its own inputs (underact_core.batch: the same
bits as simulate() for that arm), and all random draws are made once, in the calling
process, from the seed.  So neither the chunk size, nor the number of workers, nor the
cluster changes a single number of a study's results.

- `scheduler=None`: a LocalCluster of one single-threaded worker process per core, on
  127.0.0.1 (the scheduler's HTTP server on a free loopback port, not 8787).
- `scheduler="tcp://HOST:8786"`: that cluster; its workers need this workspace installed
  (the same underact_core and underact_experiments).
- `workers=0`: no Dask at all, the chunks run one after the other in this process.
"""
from __future__ import annotations

import logging
import os
import subprocess
import sys
from dataclasses import dataclass, field

import numpy as np

from underact_core.batch import simulate_batch

FIGURES = ("final_error", "settling_time", "peak_torque", "switches", "diverged", "final_state")
VERSION = "0.1.0"


class StudyError(Exception):
    """A study cannot run as asked; the text is one line that says why."""


@dataclass
class Job:
    """One chunk: arms [start, stop) of a study, as keyword arguments of simulate_batch."""
    start: int
    stop: int
    x0: np.ndarray
    kwargs: dict = field(default_factory=dict)


def run_job(job: Job, threads: int | None = None) -> dict:
    """The chunk's figures; threads: at most this many for the batch kernel (a Dask worker
    is one process per core already), None for all cores."""
    if threads is not None:
        from underact_core import jit
        jit.limit_threads(threads)
    res = simulate_batch(x0=job.x0, **job.kwargs)
    return {name: getattr(res, name) for name in FIGURES}


def chunk_bounds(n: int, chunk_size: int) -> list:
    if chunk_size < 1:
        raise StudyError(f"chunk size must be at least 1, got {chunk_size}")
    return [(s, min(n, s + chunk_size)) for s in range(0, n, chunk_size)]


def software_version() -> dict:
    """The package version and, in a git checkout, the commit (with '+dirty' if modified)."""
    here = os.path.dirname(os.path.realpath(__file__))
    commit = None
    try:
        commit = subprocess.run(["git", "-C", here, "rev-parse", "HEAD"], capture_output=True, text=True,
                                timeout=10).stdout.strip() or None
        if commit:
            dirty = subprocess.run(["git", "-C", here, "status", "--porcelain", "--untracked-files=no"],
                                   capture_output=True, text=True, timeout=10).stdout.strip()
            commit += "+dirty" if dirty else ""
    except (OSError, subprocess.SubprocessError):
        pass
    from underact_core import jit
    return {"underact_experiments": VERSION, "git": commit, "numpy": np.__version__, "numba": jit.numba_version()}


def _progress(total: int, desc: str, enabled: bool):
    from tqdm import tqdm
    return tqdm(total=total, desc=desc, unit="chunk", disable=not enabled, file=sys.stderr, dynamic_ncols=True)


class Runner:
    """Where a study's chunks run; a context manager that starts (and stops) a LocalCluster,
    or connects to --scheduler, once for all of a study's batches."""

    def __init__(self, scheduler: str | None = None, workers: int | None = None, progress: bool = True,
                 connect_timeout: float = 20.0):
        self.scheduler, self.workers, self.progress = scheduler, workers, progress
        self.connect_timeout = connect_timeout
        self.client, self.cluster = None, None

    def __enter__(self):
        if self.workers == 0 and self.scheduler is None:
            return self
        try:
            from dask.distributed import Client, LocalCluster
        except ImportError:
            raise StudyError("dask[distributed] is not installed (requirements.txt)") from None
        logging.getLogger("distributed").setLevel(logging.ERROR)
        if self.scheduler:
            try:
                self.client = Client(self.scheduler, timeout=f"{self.connect_timeout}s")
            except (OSError, TimeoutError, ValueError) as e:
                raise StudyError(f"cannot reach the Dask scheduler at {self.scheduler}: {e}") from None
        else:
            n = self.workers if self.workers else (os.cpu_count() or 1)
            self.cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                                        dashboard_address="127.0.0.1:0", silence_logs=logging.ERROR)
            self.client = Client(self.cluster)
        return self

    def __exit__(self, *exc):
        if self.client is not None:
            self.client.close()
        if self.cluster is not None:
            self.cluster.close()
        self.client = self.cluster = None
        return False

    def map(self, fn, items: list, desc: str = "", **resources) -> list:
        """fn over items, in process or as Dask tasks (with `resources`, e.g. threads=1), the
        results in item order, with a progress bar."""
        results = [None] * len(items)
        bar = _progress(len(items), desc, self.progress)
        try:
            if self.client is None:
                for i, item in enumerate(items):
                    results[i] = fn(item)
                    bar.update(1)
            else:
                from dask.distributed import as_completed
                futures = self.client.map(fn, items, pure=False, **resources)
                index = {f.key: i for i, f in enumerate(futures)}
                for future in as_completed(futures):
                    results[index[future.key]] = future.result()
                    bar.update(1)
        finally:
            bar.close()
        return results

    def run(self, jobs: list, desc: str = "") -> dict:
        """Run the chunks and join their figures in arm order: {figure: array over all arms}."""
        results = self.map(run_job, jobs, desc, threads=1)
        return {name: np.concatenate([r[name] for r in results]) for name in FIGURES}


def runner_for(args) -> Runner:
    return Runner(args.scheduler, args.workers, not args.no_progress, args.connect_timeout)
