"""Hypothesis strategies shared by the tests: directions, fields and body rates.

Ranges are physical: a field of 20-60 uT is what a spacecraft sees at 400 km
(docs/physics.md section 4); rates up to 10 rad/s (95 rpm) cover the paper's
35 rpm tumble with margin.
"""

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
