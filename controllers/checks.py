"""Validation of gains and limits, and fast access to 3-vectors, shared by the laws.

A bad value is a one-line ``ValueError``: "SECTION.FIELD = VALUE is not
allowed: expected ...", which the scenario loader passes on as a
``ConfigError``.
"""

from __future__ import annotations

import math

import numpy as np


def is_real(value) -> bool:
    """A finite int or float (a bool is not a number here)."""
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def reject(section: str, name: str, value, expected: str):
    """Raise the one-line ValueError naming ``section.name``, the value and what is allowed."""
    raise ValueError(f"{section}.{name} = {value!r} is not allowed: expected {expected}")


def check_positive(section: str, name: str, value, expected: str, zero_ok: bool = False):
    """``value`` is finite and > 0 (>= 0 with ``zero_ok``), or reject it."""
    ok = is_real(value) and (value >= 0.0 if zero_ok else value > 0.0)
    if not ok:
        reject(section, name, value, expected + " (finite)")


def given(gains, name: str, expected: str):
    """A derived value a law needs from its gains: refuse None (neither given nor derived)."""
    value = getattr(gains, name)
    if value is None:
        reject(gains._section, name, value, expected)
    return value


def store_floats(obj, names) -> None:
    """Store validated numbers as floats on a frozen dataclass (kp=0 -> 0.0); None stays None."""
    for name in names:
        value = getattr(obj, name)
        if value is not None:
            object.__setattr__(obj, name, float(value))


def xyz(v):
    """A 3-vector as Python floats (``tolist`` is ~10x faster than indexing an ndarray)."""
    if type(v) is np.ndarray:
        return v.tolist()
    x, y, z = v
    return float(x), float(y), float(z)


def xyz4(q):
    """A quaternion as four Python floats, in its own order."""
    if type(q) is np.ndarray:
        return q.tolist()
    w, x, y, z = q
    return float(w), float(x), float(y), float(z)
