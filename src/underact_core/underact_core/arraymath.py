"""Scalar-or-array primitives: what lets one definition of the model, the control laws and
the switching rule run on one arm (Python floats) and on N arms at once (numpy arrays of
shape (N,)), with the same floating-point operations in the same order.

- On floats they are the plain `math` calls and Python conditionals the scalar code always
  used, so the scalar path (the nodes, the realtime process, `simulate()`) keeps its speed.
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


def is_array(v) -> bool:
    return isinstance(v, _ndarray)


def cos(v):
    return np.cos(v) if isinstance(v, _ndarray) else math.cos(v)


def sin(v):
    return np.sin(v) if isinstance(v, _ndarray) else math.sin(v)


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


def minimum(a, b):
    if isinstance(a, _ndarray) or isinstance(b, _ndarray):
        return np.minimum(a, b)
    return min(a, b)


def logical_not(b):
    if isinstance(b, _ndarray):
        return ~b
    return not b


def any_true(b) -> bool:
    if isinstance(b, _ndarray):
        return bool(b.any())
    return bool(b)


def isfinite(v):
    if isinstance(v, _ndarray):
        return np.isfinite(v)
    return math.isfinite(v)


def copysign(a, b):
    if isinstance(a, _ndarray) or isinstance(b, _ndarray):
        return np.copysign(a, b)
    return math.copysign(a, b)


def trig_for(v) -> tuple:
    """(cos, sin) for values like v: numpy's for an array, math's for a float."""
    if isinstance(v, _ndarray):
        return np.cos, np.sin
    return math.cos, math.sin
