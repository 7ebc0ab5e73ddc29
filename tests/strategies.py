"""Hypothesis strategies shared by the tests: directions, fields, body rates and hostile input.

Ranges are physical: a field of 20-60 uT is what a spacecraft sees at 400 km
(docs/physics.md section 4); rates up to 10 rad/s (95 rpm) cover the paper's
35 rpm tumble with margin.
"""

import datetime

import numpy as np
from hypothesis import strategies as st

unit_components = st.floats(-1.0, 1.0, allow_nan=False, allow_infinity=False)
# Not normalised; the norm is kept away from 0 so that normalising is well conditioned.
directions = st.tuples(unit_components, unit_components, unit_components).filter(
    lambda v: np.linalg.norm(v) > 1e-3)
unit_vectors = directions.map(np.array).map(lambda v: v / np.linalg.norm(v))


@st.composite
def fields_t(draw):
    """A field of 20-60 uT (the range at 400 km) in any direction [T], shape (3,)."""
    d = np.array(draw(directions))
    return draw(st.floats(20e-6, 60e-6)) * d / np.linalg.norm(d)


# [rad/s] zero or 1e-12..10 (up to 95 rpm) in either sense: smaller rates mean nothing
# physically and drive products into subnormal numbers, where "1e-14 of the scale" is
# no tolerance at all.
_magnitudes = st.floats(1e-12, 10.0, allow_nan=False, allow_infinity=False)
rates = st.one_of(st.just(0.0), _magnitudes, _magnitudes.map(lambda x: -x))
omegas = st.tuples(rates, rates, rates)


# ---------------------------------------------------------------- hostile input (the boundary fuzzer)
# What a user, a script or a corrupted file can put in a TOML value: every type TOML has,
# and the numbers that break arithmetic (NaN, inf, the largest and smallest floats,
# integers beyond 64 bits), text with any code point but surrogates (TOML has none).

EDGE_NUMBERS = (0, -1, 1, 2**31, 2**63 - 1, 2**63, 2**64, -(2**63) - 1, 10**400, 0.0, -0.0, 1e-300,
                5e-324, 1e300, 1.7976931348623157e308, -1e308, float("nan"), float("inf"), float("-inf"))
hostile_scalars = st.one_of(
    st.floats(),  # NaN, inf, subnormal and huge included
    st.integers(-(2**80), 2**80),
    st.sampled_from(EDGE_NUMBERS),
    st.booleans(),
    st.text(max_size=12),
    st.just(""),
    st.datetimes(timezones=st.none() | st.just(datetime.timezone.utc)),
)
hostile_values = st.one_of(
    hostile_scalars,
    st.lists(hostile_scalars, max_size=4),
    st.dictionaries(st.text(min_size=1, max_size=4), hostile_scalars, max_size=2),
)


def near(default):
    """Values of the type of ``default``, near it and far from it: most load, some fly."""
    factors = st.sampled_from([0.0, -1.0, 0.5, 2.0, 10.0, 1e-6, 1e6, 1e300, -1e300])
    extremes = st.sampled_from([1e300, -1e300, 1e-300, 1e6, -1e6])
    if isinstance(default, bool):
        return st.booleans()
    if isinstance(default, int):
        return st.integers(-2, 3) | st.integers(default - 2, default + 2) | st.just(default * 1000)
    if isinstance(default, float):
        return (factors.map(lambda f: default * f) | st.floats(-10 * abs(default) - 1, 10 * abs(default) + 1)
                | extremes)
    if default is None:
        return st.floats(-1.0, 1.0) | st.floats(1e-6, 1e3) | extremes  # TOML has no null: omit it
    if isinstance(default, tuple):
        component = st.floats(-1e3, 1e3) | st.sampled_from([0.0, 1e-9]) | extremes
        return st.lists(component, min_size=len(default), max_size=len(default))
    return st.just(default)  # a string: its valid choices are the field's own
