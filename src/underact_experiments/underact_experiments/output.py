"""Writing a study's results folder: JSON that a rerun reproduces byte for byte, small PNGs."""
from __future__ import annotations

import json
import math
import os

import numpy as np


def plain(value):
    """JSON-ready: arrays to lists, NaN and infinities to None, numpy scalars to Python."""
    if isinstance(value, dict):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return plain(value.tolist())
    if isinstance(value, (np.bool_, bool)):
        return bool(value)
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        v = float(value)
        return v if math.isfinite(v) else None
    return value


def write_json(path: str, data: dict):
    with open(path, "w") as f:
        json.dump(plain(data), f, sort_keys=True, indent=1)
        f.write("\n")


def results_dir(path: str) -> str:
    os.makedirs(path, exist_ok=True)
    return path


def pyplot():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt
