"""Validation of gains and limits, and fast access to 3-vectors, shared by the laws.

A bad value is a one-line ``ValueError``: "SECTION.FIELD = VALUE is not
allowed: expected ...", which the scenario loader passes on as a
``ConfigError``. What each field may be is declared once, as a ``Bound`` in its
dataclass's ``BOUNDS`` (checked by ``check_bounds``); the simulation's table of
scenario keys reads the same declarations (``aosat_mj.keys``).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np


def is_real(value) -> bool:
    """A finite int or float (a bool is not a number here)."""
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


# Name endings and the units they mean, longest first where one ends another.
_UNITS = (("_rad_s2_rthz", "rad/s^2/sqrt(Hz)"), ("_rad_s_rthz", "rad/s/sqrt(Hz)"),
          ("_nm_per_rad_s", "N m/(rad/s)"), ("_t_per_am2", "T/(A m^2)"), ("_per_s", "1/s"),
          ("_rad_s2", "rad/s^2"), ("_rad_s", "rad/s"), ("_m_s", "m/s"), ("_kg_m3", "kg/m^3"),
          ("_kgm2", "kg m^2"), ("_nms", "N m s"), ("_nm", "N m"), ("_am2", "A m^2"), ("_rpm", "rpm"),
          ("_deg", "deg"), ("_rad", "rad"), ("_km", "km"), ("_kg", "kg"), ("_m", "m"), ("_s", "s"),
          ("_t", "T"), ("_utc", "UTC"), ("_nt", "nT"))


def unit_of(name: str) -> str:
    """The unit a key's name says (``"-"`` where it says none)."""
    for ending, unit in _UNITS:
        if name.endswith(ending):
            return unit
    return "-"


@dataclass(frozen=True)
class Bound:
    """A number's allowed interval (each element's, for a list); None: no bound on that side.

    ``ceiling``: the upper bound of a safety limit, past which the run it guards is not physics.
    ``why``: what the bound means, said in the message after the interval. ``unit``: where
    the field's name does not say it (a gain's ``kp``, N m).
    """

    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    ceiling: bool = False
    why: str = ""
    unit: str = ""

    @property
    def integer(self) -> bool:
        """Bounds given as integers: the key is a count."""
        given = [b for b in (self.low, self.high) if b is not None]
        return bool(given) and all(isinstance(b, int) for b in given)

    def holds(self, x: float) -> bool:
        if self.low is not None and (x <= self.low if self.low_open else x < self.low):
            return False
        return self.high is None or (x < self.high if self.high_open else x <= self.high)

    def allows(self, value) -> bool:
        """``value`` (each element of a list) a finite number in the interval, an integer if it counts."""
        values = value if isinstance(value, (tuple, list)) else (value,)
        return all(is_real(x) and self.holds(x) and (isinstance(x, int) or not self.integer) for x in values)

    def expected(self, name: str, value=None) -> str:
        """What a message says is expected of ``name`` (and of each element, for a list ``value``)."""
        kind = ("an integer" if self.integer else "finite values" if isinstance(value, (tuple, list))
                else "a number")
        text = self.text(self.unit or unit_of(name)).replace("a value", kind, 1)
        if isinstance(value, (tuple, list)):
            text = text.replace(":", " each:", 1) if ":" in text else text + " each"
        return text

    def text(self, unit: str) -> str:
        """``"a value in (0, 0.1]"`` and the unit, as the message's "expected" says it."""
        unit = "" if unit == "-" else f" {unit}"
        low, high = _number(self.low), _number(self.high)
        if self.high is None and self.low is None:
            core = f"any value{unit}"
        elif self.high is None:
            core = f"a value {'>' if self.low_open else '>='} {low}{unit}"
        elif self.low is None:
            core = f"a value {'<' if self.high_open else '<='} {high}{unit}"
        else:
            core = f"a value in {'(' if self.low_open else '['}{low}, {high}{')' if self.high_open else ']'}{unit}"
        return f"{core}: {self.why}" if self.why else core


def _number(x: float | None) -> str:
    return "" if x is None else str(x) if isinstance(x, int) else f"{x:g}"


POSITIVE = Bound(0.0, None, low_open=True)
NON_NEGATIVE = Bound(0.0)


def positive(unit: str = "", why: str = "") -> Bound:
    return Bound(0.0, None, low_open=True, unit=unit, why=why)


def non_negative(unit: str = "", why: str = "") -> Bound:
    return Bound(0.0, unit=unit, why=why)


def changed_first(obj: Any, names: Sequence[str]) -> list[str]:
    """A joint rule's field names, those changed from their defaults first: the message of a
    rule over two keys leads with the one the user wrote."""
    defaults = {f.name: f.default for f in dataclasses.fields(obj)}
    return sorted(names, key=lambda name: getattr(obj, name) == defaults.get(name))


def check_bounds(obj, section: str) -> None:
    """Check each field that ``type(obj).BOUNDS`` names against its Bound (None: not given)."""
    for name, bound in type(obj).BOUNDS.items():
        value = getattr(obj, name)
        if value is not None and not bound.allows(value):
            reject(section, name, list(value) if isinstance(value, tuple) else value, bound.expected(name, value))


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
