"""numba's compilation of model.py's stick-slip inner loop, made from that very code.

model.py writes the plant's inner loop (`model.STICK_SLIP_FUNCTIONS`) once, on plain floats,
in the part of Python that numba compiles.  The scalar path runs those functions as Python;
`stick_slip_arms()` gives the batch path the same functions compiled: each is copied with
its globals pointing at the compiled copies of the others (and `_arm_range` at
numba.prange, so the arms of a batch run on every core; `range` for the one-thread kernel
a Dask task uses), then handed to numba.njit.  No
second copy of the physics is written anywhere, and the scalar code stays free of numba
(the nodes never import it).

Compiled without fastmath, numba keeps IEEE double arithmetic as written (no reordering,
no fused multiply-add) and takes cos and sin from the C library that Python's math module
uses, so each arm of a batch equals the scalar step to the bit (test_batch.py checks it).
numpy's error model: a division by zero gives inf or NaN, as the numpy batch code did,
instead of raising.

Without numba installed, the batch path runs the Python kernel itself, arm by arm: the same
numbers, at the scalar path's speed.  UNDERACT_JIT=0 asks for that explicitly.
"""
from __future__ import annotations

import functools
import os
import threading
import types

from . import model

_kernels = {}                 # parallel (bool) -> the compiled kernel
_this_thread = threading.local()


@functools.lru_cache(maxsize=1)
def available() -> bool:
    """Whether the batch path runs compiled (numba importable and not switched off); asked
    once per process, since the batch asks at every control sample."""
    if os.environ.get("UNDERACT_JIT", "1") == "0":
        return False
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


def numba_version() -> str | None:
    """numba's version where the batch path runs compiled, else None (stated in study JSON)."""
    if not available():
        return None
    import numba
    return numba.__version__


def stick_slip_arms():
    """model._stick_slip_arms, compiled once per process (Python if numba is not there): its
    arms spread over every core, or one after the other in this thread after
    limit_threads(1)."""
    if not available():
        return model._stick_slip_arms
    parallel = not getattr(_this_thread, "serial", False)
    if parallel not in _kernels:
        _kernels[parallel] = _compile(parallel)
    return _kernels[parallel]


def limit_threads(n: int):
    """At most n threads for the compiled kernel's arms when called from this thread.  One
    (a study's Dask task: the cluster is one process per core already) takes a kernel
    compiled without numba's thread pool, which also makes it safe for a worker that runs
    several tasks at once in threads (numba's default pool accepts one caller at a time)."""
    _this_thread.serial = n <= 1
    if n > 1 and available():
        import numba
        numba.set_num_threads(min(n, numba.config.NUMBA_NUM_THREADS))


def _compile(parallel: bool):
    import numba
    namespace = dict(vars(model))
    namespace["_arm_range"] = numba.prange if parallel else range
    for name in model.STICK_SLIP_FUNCTIONS:
        fn = getattr(model, name)
        clone = types.FunctionType(fn.__code__, namespace, fn.__name__, fn.__defaults__, fn.__closure__)
        options = {"parallel": True} if parallel and name == "_stick_slip_arms" else {}
        namespace[name] = numba.njit(error_model="numpy", **options)(clone)
    return namespace["_stick_slip_arms"]
