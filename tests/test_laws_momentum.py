"""The momentum de-tumble laws (controllers/momentum.py) against hand values and invariants.

Tolerances as in test_laws_bdot.py: a law is a handful of correctly rounded
float operations, so a result recomputed by hand in another order agrees to
a few ulp; 1e-14 of the scale (about 45 ulp) is rounding-level with margin.
"""

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings

from controllers.momentum import MomentumBangBang, MomentumDamping, MomentumGains, momentum_gain_per_s
from law_inputs import readings
from strategies import fields_t, omegas

J = (0.0351, 0.0350, 0.00637)  # [kg m^2] AOSAT-1's principal moments, stowed
GAINS = MomentumGains(k_per_s=4e-3, inertia_kgm2=J, max_dipole_am2=0.2)


def test_bang_bang_hand_value():
    # H = J omega = (0.0351, 0, 0) N m s for omega = (1, 0, 0); B = (0, 0, 3e-5):
    # H x B = (0 - 0, 0 - 0.0351 * 3e-5, 0) -> m = (0, -0.2, 0); torque m x B =
    # (-0.2 * 3e-5 - 0, 0, 0) = (-6e-6, 0, 0): against H, the whole of it.
    cmd = MomentumBangBang(GAINS)(readings(omega=(1, 0, 0), b=(0, 0, 3e-5)))
    assert cmd.wheel_torque_bus_nm == 0.0 and cmd.torque_body_nm is None
    assert np.array_equal(cmd.dipole_body_am2, [0.0, -0.2, 0.0])
    assert np.allclose(np.cross(cmd.dipole_body_am2, (0, 0, 3e-5)), (-6e-6, 0, 0), rtol=1e-15, atol=0)


def test_damping_hand_value_below_saturation():
    # omega = (0.01, 0, 0), B = (0, 0, 3e-5): H x B = (0, -0.000351 * 3e-5, 0),
    # m = k / |B|^2 (H x B) = 4e-3 / 9e-10 * (-1.053e-8) = -0.0468 A m^2 on y,
    # inside the 0.2 limit; its torque -k H_perp = (-1.404e-6, 0, 0) N m.
    cmd = MomentumDamping(GAINS)(readings(omega=(0.01, 0, 0), b=(0, 0, 3e-5)))
    np.testing.assert_allclose(cmd.dipole_body_am2, [0.0, -4e-3 / 9e-10 * 0.000351 * 3e-5, 0.0], rtol=1e-14)
    np.testing.assert_allclose(np.cross(cmd.dipole_body_am2, (0, 0, 3e-5)), (-4e-3 * 0.000351, 0, 0),
                               rtol=1e-14)


@settings(max_examples=200, deadline=None)
@given(omega=omegas, b=fields_t())
def test_damping_torque_is_minus_k_h_perp_or_clipped_per_axis(omega, b):
    # Unsaturated: m x B = -k (H - (H.b) b). Saturated: each axis is the
    # unsaturated value clipped to +-m_max, so signs are kept and |m_i| <= m_max.
    law = MomentumDamping(GAINS)
    m = law(readings(omega=omega, b=b)).dipole_body_am2
    h = np.multiply(J, omega)
    raw = 4e-3 / np.dot(b, b) * np.cross(h, b)
    np.testing.assert_allclose(m, np.clip(raw, -0.2, 0.2), rtol=1e-14, atol=1e-14 * np.max(np.abs(raw)))
    assert np.all(np.abs(m) <= 0.2)


@settings(max_examples=200, deadline=None)
@given(omega=omegas, b=fields_t())
def test_neither_law_ever_adds_momentum(omega, b):
    # d|H|^2/dt = 2 H . (m x B) <= 0, up to rounding of the scale |H| m_max |B|.
    h = np.multiply(J, omega)
    for law in (MomentumDamping(GAINS), MomentumBangBang(GAINS)):
        m = law(readings(omega=omega, b=b)).dipole_body_am2
        assert np.dot(h, np.cross(m, b)) <= 1e-14 * np.linalg.norm(h) * 0.2 * np.linalg.norm(b)


@settings(max_examples=100, deadline=None)
@given(omega=omegas, b=fields_t())
def test_bang_bang_is_the_best_corner_of_the_box(omega, b):
    # m . (B x H) is linear in m, so its minimum over the box is at a corner: the
    # law's dipole gives the smallest d|H|^2/dt of all eight (to rounding).
    h = np.multiply(J, omega)
    m = MomentumBangBang(GAINS)(readings(omega=omega, b=b)).dipole_body_am2
    rate = np.dot(m, np.cross(b, h))
    best = min(np.dot(0.2 * np.array(c), np.cross(b, h)) for c in itertools.product((-1, 1), repeat=3))
    assert rate <= best + 1e-14 * 0.2 * np.linalg.norm(b) * np.linalg.norm(h) * 3


def test_weak_or_missing_field_commands_zero():
    for law in (MomentumDamping(GAINS), MomentumBangBang(GAINS)):
        assert not np.any(law(readings(omega=(1, 1, 1), b=(1e-7, 0, 0))).dipole_body_am2)
        assert not np.any(law(readings(omega=(1, 1, 1), b=(0, 0, 0))).dipole_body_am2)


def test_gain_is_avanzini_rate():
    # 2 n (1 + sin xi): n = 1.13e-3 rad/s, xi = 60.8 deg -> 4.236e-3 1/s.
    n, xi = 1.1313666536110223e-3, math.radians(51.6 + 9.21)
    assert momentum_gain_per_s(n, xi) == pytest.approx(2 * n * (1 + math.sin(xi)), rel=1e-15)


@pytest.mark.parametrize("kwargs, field", [
    ({"k_per_s": -1.0}, "momentum.k_per_s"),
    ({"k_per_s": math.nan}, "momentum.k_per_s"),
    ({"inertia_kgm2": (0.03, 0.03)}, "momentum.inertia_kgm2"),
    ({"inertia_kgm2": (0.03, 0.0, 0.006)}, "momentum.inertia_kgm2"),
    ({"max_dipole_am2": 0.0}, "momentum.max_dipole_am2"),
    ({"min_field_t": -1e-6}, "momentum.min_field_t"),
])
def test_bad_gains_name_the_field(kwargs, field):
    with pytest.raises(ValueError, match=field.replace(".", r"\.")):
        MomentumGains(**kwargs)


def test_laws_refuse_gains_not_derived():
    with pytest.raises(ValueError, match="momentum.inertia_kgm2"):
        MomentumBangBang(MomentumGains(max_dipole_am2=0.2))
    with pytest.raises(ValueError, match="momentum.k_per_s"):
        MomentumDamping(MomentumGains(inertia_kgm2=J, max_dipole_am2=0.2))
