"""Scalar-or-array primitives: what lets one definition of the model, the control laws and
the switching rule run on one arm (Python floats) and on N arms at once (numpy arrays of
shape (N,)), with the same floating-point operations in the same order.

- On floats they are the plain `math` calls and Python conditionals the scalar code always
  used.  The hot scalar functions do not even call these: they test `isinstance(v,
  numpy.ndarray)` inline or use operators that mean the same on bools and bool arrays
  (switching.py), so the scalar path (the nodes, the realtime process, `simulate()`) keeps
  its speed (docs/diagnostics.md, "The scalar path's cost").
- On arrays they are the elementwise numpy equivalents.  numpy's float64 `+ - * /`, `cos`
  and `sin` give the same bits as Python's `math` here (IEEE arithmetic; checked by
  test_batch.py against math.cos / math.sin); numpy's `tanh` does not, so `tanh` of an
  array calls math.tanh per element.
- A per-arm decision is a mask: `select(c, a, b)` is `a if c else b` on a bool and
  `numpy.where` on an array.
"""
from __future__ import annotations

import math

import numpy as np

_ndarray = ndarray = np.ndarray
_math_tanh = np.frompyfunc(math.tanh, 1, 1)


def tanh(v):
    if isinstance(v, _ndarray):
        return _math_tanh(v).astype(np.float64)
    return math.tanh(v)


def sign(v):
    """sgn(v) with sgn(0) = 0: an int on a float (as the scalar code had it), floats on an array."""
    if isinstance(v, _ndarray):
        return (v > 0.0).astype(np.float64) - (v < 0.0)
    return (v > 0.0) - (v < 0.0)


def select(condition, if_true, if_false):
    """`if_true if condition else if_false`, per element when the condition is an array."""
    if isinstance(condition, _ndarray):
        return np.where(condition, if_true, if_false)
    return if_true if condition else if_false


def clip(v, lo, hi):
    """max(lo, min(hi, v)), per element on arrays."""
    if isinstance(v, _ndarray) or isinstance(lo, _ndarray) or isinstance(hi, _ndarray):
        return np.maximum(lo, np.minimum(hi, v))
    return max(lo, min(hi, v))


def isfinite(v):
    if isinstance(v, _ndarray):
        return np.isfinite(v)
    return math.isfinite(v)
