"""Element-wise transcendentals that give the same bits on every x86-64 CPU.

NumPy dispatches ``np.exp``, ``np.arctan2``, ``np.arcsin``, ``np.arccos``, ``x ** 3``
and their kin to a SIMD loop chosen by CPU at run time; its AVX-512 loops (Intel's
SVML) and its AVX2 loops differ in the last bit. The functions here apply the C
library's (``math``) to each element instead, which is what a scalar sine or a
MuJoCo step uses anyway: one source of rounding for the whole run. Arrays of any
shape in, float arrays of the same shape out; a few tens of nanoseconds an element.
"""

from __future__ import annotations

import math

import numpy as np


def _map(f, *arrays) -> np.ndarray:
    arrays = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in arrays))
    shape = arrays[0].shape
    flat = [a.ravel().tolist() for a in arrays]
    return np.fromiter(map(f, *flat), dtype=float, count=math.prod(shape)).reshape(shape)


def _exp(v: float) -> float:
    return math.exp(v) if v < 709.78 else math.inf  # math.exp raises past the largest double


def exp(x) -> np.ndarray:
    """e^x."""
    return _map(_exp, x)


def arctan2(y, x) -> np.ndarray:
    """atan2(y, x) [rad], in [-pi, pi]."""
    return _map(math.atan2, y, x)


def arcsin(x) -> np.ndarray:
    """asin(x) [rad] for x in [-1, 1]."""
    return _map(math.asin, x)


def arccos(x) -> np.ndarray:
    """acos(x) [rad] for x in [-1, 1]."""
    return _map(math.acos, x)


def cube(x) -> np.ndarray:
    """x^3 as x x x (``x ** 3`` goes to a dispatched power loop)."""
    x = np.asarray(x, dtype=float)
    return x * x * x
