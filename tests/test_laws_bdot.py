"""The B-dot laws (controllers/bdot.py) against hand computations and their invariants.

Tolerances: a law is a handful of float operations (products, sums, one
division), each correctly rounded to 2**-53 = 1.1e-16 relative, so a result
compared with the same quantity computed by hand in another order agrees to
a few units in the last place; 1e-15 relative (about 9 ulp) is rounding-level
with margin. Where the inputs are powers of two the operations are exact but
for one division, and the result is compared exactly (==) or at 1e-15.
"""

import math

import numpy as np
import pytest
from hypothesis import given, settings

from controllers.bdot import (
    BangBangBdotGains, BdotBangBang, BdotFiniteDifference, BdotGains, BdotGyro, bdot_gain_avanzini,
)
from law_inputs import B_BODY_T, BANG_BANG_GAINS, BDOT_GAINS, readings
from strategies import fields_t, omegas

REL = 1e-15  # rounding-level, see the module docstring


def test_bdot_gyro_hand_value():
    # omega = (0, 0, 1) rad/s, B = (2^-16, 0, 0) T (15 uT): omega x B = (0, 2^-16, 0),
    # m = k/|B|^2 omega x B = 2^-15 * 2^32 * 2^-16 (0, 1, 0) = (0, 2, 0) A m^2:
    # powers of two, exact. dB/dt = -omega x B = (0, -2^-16, 0): m opposes it.
    cmd = BdotGyro(BdotGains(k=2.0**-15))(readings(omega=(0, 0, 1), b=(2.0**-16, 0, 0)))
    assert cmd.torque_body_nm is None and cmd.wheel_torque_bus_nm == 0.0
    assert np.array_equal(cmd.dipole_body_am2, [0.0, 2.0, 0.0])


@settings(max_examples=200, deadline=None)
@given(omega=omegas, b=fields_t())
def test_bdot_gyro_torque_is_damping_across_the_field(omega, b):
    # m x B = -k (omega - (omega.b) b), b = B/|B| (BAC-CAB): a damping of k N m s
    # on the rate across B, whatever |B|, so omega . (m x B) <= 0. The dipole is
    # rounded to a few ulp of |m|, and |m||B| <= k|omega|, so both checks get
    # 1e-14 (about 45 ulp) of that scale; the power a rounding-level positive slack.
    law = BdotGyro(BDOT_GAINS)
    k = law.gains.k
    m = law(readings(omega=omega, b=b)).dipole_body_am2
    omega = np.asarray(omega)
    tau = np.cross(m, b)
    b_hat = b / np.linalg.norm(b)
    w = math.hypot(*omega)  # [rad/s] hypot, not np.linalg.norm: no underflow at 1e-170 rad/s
    scale = k * w
    np.testing.assert_allclose(tau, -k * (omega - np.dot(omega, b_hat) * b_hat),
                               rtol=0, atol=1e-14 * scale)
    assert float(np.dot(omega, tau)) <= 1e-14 * scale * w
    # The dipole opposes dB/dt = -omega x B.
    assert float(np.dot(m, -np.cross(omega, b))) <= 0.0


@settings(max_examples=100, deadline=None)
@given(omega=omegas, b=fields_t())
def test_bdot_bang_bang_is_full_scale_and_does_negative_work(omega, b):
    # m_i = m_max sign((omega x B)_i): omega.(m x B) = -m . (omega x B)
    # = -m_max sum |(omega x B)_i| <= 0 (the same rounding slack as above).
    m = BdotBangBang(BANG_BANG_GAINS)(readings(omega=omega, b=b)).dipole_body_am2
    c = np.cross(omega, b)
    np.testing.assert_array_equal(m, 0.2 * np.sign(c))
    slack = 1e-14 * 0.2 * math.hypot(*b) * math.hypot(*omega)
    assert float(np.dot(omega, np.cross(m, b))) <= slack


def test_bdot_finite_difference_first_call_then_difference():
    # B1 = (2^-16, 0, 0), B2 = (2^-16, 2^-22, 0) T, dt = 0.125 s, k = 2^-15 N m s:
    # |B2|^2 = 2^-32 (1 + 2^-12); m_y = -k (B2 - B1)_y / (|B2|^2 dt)
    # = -2^-15 2^-22 / (2^-35 (4097/4096)) = -1024/4097 A m^2, the rest zero.
    # Everything but one division is exact on these powers of two (1e-15).
    law = BdotFiniteDifference(BdotGains(k=2.0**-15))
    first = law(readings(b=(2.0**-16, 0, 0), t=100.0))
    assert np.array_equal(first.dipole_body_am2, [0, 0, 0]) and first.wheel_torque_bus_nm == 0.0
    cmd = law(readings(b=(2.0**-16, 2.0**-22, 0), t=100.125))
    assert cmd.torque_body_nm is None and cmd.wheel_torque_bus_nm == 0.0
    np.testing.assert_allclose(cmd.dipole_body_am2, [0.0, -1024 / 4097, 0.0], rtol=REL, atol=0)


def test_bdot_finite_difference_reset_clears_memory():
    law = BdotFiniteDifference(BDOT_GAINS)
    law(readings(b=B_BODY_T, t=0.0))
    assert np.any(law(readings(b=1.01 * B_BODY_T, t=0.1)).dipole_body_am2 != 0)
    law.reset()
    assert np.array_equal(law(readings(b=1.02 * B_BODY_T, t=0.2)).dipole_body_am2, [0, 0, 0])
    assert np.any(law(readings(b=1.03 * B_BODY_T, t=0.3)).dipole_body_am2 != 0)


@pytest.mark.parametrize("t2", [100.0, 99.9, 101.5])  # same time, backwards, gap > 1 s
def test_bdot_finite_difference_restarts_on_a_bad_interval(t2):
    law = BdotFiniteDifference(BDOT_GAINS)
    law(readings(b=B_BODY_T, t=100.0))
    assert np.array_equal(law(readings(b=1.01 * B_BODY_T, t=t2)).dipole_body_am2, [0, 0, 0])
    # ... and the estimate restarts from that reading: 0.1 s later it differences again.
    cmd = law(readings(b=1.02 * B_BODY_T, t=t2 + 0.1))
    np.testing.assert_allclose(cmd.dipole_body_am2,
                               -law.gains.k * 0.01 * B_BODY_T / (1.02**2 * B_BODY_T @ B_BODY_T
                                                                 * ((t2 + 0.1) - t2)),
                               rtol=1e-13)  # cancellation in 1.02 - 1.01: 1e-14 relative


def test_bdot_finite_difference_matches_the_gyro_law_up_to_its_lag():
    # A body turning at w about z sees a fixed inertial field turn at -w:
    # B(t) = Rz(-w t) B0. The backward difference over dt is the chord:
    # magnitude 2 sin(theta/2)/dt of the across-axis part, direction theta/2
    # behind the tangent at t2 (theta = w dt). With r = sin(theta/2)/(theta/2),
    # |m_fd - m_gyro| / |m_gyro| = sqrt(1 + r^2 - 2 r cos(theta/2)) exactly.
    # The difference B2 - B1 cancels ~1/theta = 20 of the digits: 1e-12.
    w, dt = 0.5, 0.1
    theta = w * dt

    def b_at(t):
        c, s = math.cos(-w * t), math.sin(-w * t)
        b0 = np.array([3e-5, 0.0, 2e-5])
        return np.array([c * b0[0] - s * b0[1], s * b0[0] + c * b0[1], b0[2]])

    fd, gyro = BdotFiniteDifference(BDOT_GAINS), BdotGyro(BDOT_GAINS)
    fd(readings(omega=(0, 0, w), b=b_at(1.0), t=1.0))
    r2 = readings(omega=(0, 0, w), b=b_at(1.0 + dt), t=1.0 + dt)
    m_fd = fd(r2).dipole_body_am2
    m_gy = gyro(r2).dipole_body_am2
    r = math.sin(theta / 2) / (theta / 2)
    expected = math.sqrt(1 + r * r - 2 * r * math.cos(theta / 2))
    assert np.linalg.norm(m_fd - m_gy) / np.linalg.norm(m_gy) == pytest.approx(expected, rel=1e-9)
    assert expected == pytest.approx(theta / 2, rel=1e-3)  # the half-period lag, 0.025 rad


@pytest.mark.parametrize("law", [BdotGyro(BDOT_GAINS), BdotFiniteDifference(BDOT_GAINS),
                                 BdotBangBang(BANG_BANG_GAINS)],
                         ids=["gyro", "fd", "bang_bang"])
def test_bdot_zero_field_gives_a_zero_dipole_without_nan(law):
    for t in (0.0, 0.1, 0.2):
        m = law(readings(omega=(1.0, -2.0, 3.0), b=(0.0, 0.0, 0.0), t=t)).dipole_body_am2
        assert np.array_equal(m, [0.0, 0.0, 0.0])


def test_bdot_finite_difference_forgets_a_field_dropout():
    law = BdotFiniteDifference(BDOT_GAINS)
    law(readings(b=B_BODY_T, t=0.0))
    assert np.array_equal(law(readings(b=(0, 0, 0), t=0.1)).dipole_body_am2, [0, 0, 0])
    # The next good reading is a first sample, not differenced against the drop-out.
    assert np.array_equal(law(readings(b=B_BODY_T, t=0.2)).dipole_body_am2, [0, 0, 0])


def test_avanzini_gain_hand_value():
    # n = 1e-3 rad/s, xi = 90 deg (sin = 1 exactly), J = 0.01 kg m^2:
    # k = 2 * 1e-3 * 2 * 0.01 = 4e-5 N m s (two roundings: 1e-15).
    assert bdot_gain_avanzini(1e-3, math.pi / 2, 0.01) == pytest.approx(4e-5, rel=REL)
    # Equatorial (xi = 0): k = 2 n J.
    assert bdot_gain_avanzini(1e-3, 0.0, 0.01) == pytest.approx(2e-5, rel=REL)


@pytest.mark.parametrize("args, name", [
    ((-1e-3, 1.0, 0.01), "mean_motion_rad_s"),
    ((1e-3, -0.1, 0.01), "inclination_rad"),
    ((1e-3, 4.0, 0.01), "inclination_rad"),
    ((1e-3, 1.0, 0.0), "j_min_kgm2"),
    ((float("nan"), 1.0, 0.01), "mean_motion_rad_s"),
])
def test_avanzini_gain_rejects_bad_inputs(args, name):
    with pytest.raises(ValueError, match=rf"^bdot_gain_avanzini\.{name} = .* is not allowed"):
        bdot_gain_avanzini(*args)



@pytest.mark.parametrize("law, gains, name", [
    (BdotGyro, BdotGains(), "bdot.k"), (BdotFiniteDifference, BdotGains(), "bdot.k"),
    (BdotBangBang, BangBangBdotGains(), "bdot_bang_bang.max_dipole_am2")])
def test_a_law_refuses_a_gain_that_was_neither_given_nor_derived(law, gains, name):
    # None is what the scenario holds when aosat_mj.flight_software is to derive it.
    with pytest.raises(ValueError, match=rf"^{name} = None is not allowed: expected "):
        law(gains)
