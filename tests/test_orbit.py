"""Two-body orbit and orbit frame, against closed forms."""

import numpy as np
import pytest

from aosat_mj.truth.orbit import (
    MU_EARTH_M3_S2,
    R_EARTH_EQ_M,
    OrbitElements,
    TwoBodyOrbit,
    mean_motion_rad_s,
    omega_orbit_eci_rad_s,
    orbital_period_s,
    rot_orbit_to_eci,
    solve_kepler,
)

ELLIPTIC = OrbitElements(semi_major_axis_m=7000e3, eccentricity=0.1,
                         inclination_rad=np.deg2rad(51.6), raan_rad=0.7,
                         arg_perigee_rad=1.9, mean_anomaly_rad=0.3)


def unit(x):
    return x / np.linalg.norm(x, axis=-1, keepdims=True)


def test_period_at_400_km_is_92_6_minutes():
    # Closed form 2 pi sqrt(a^3 / mu); docs/physics.md quotes "about 92.6 min",
    # so 0.05 min is the rounding of that figure.
    a_m = R_EARTH_EQ_M + 400e3
    period_s = orbital_period_s(a_m)
    assert period_s == pytest.approx(2 * np.pi * np.sqrt(a_m**3 / MU_EARTH_M3_S2), rel=1e-15)
    assert abs(period_s / 60 - 92.6) < 0.05


def test_kepler_solver_satisfies_keplers_equation():
    # Newton stops below 1e-14 rad; evaluating E - e sin E - M for |M| up to
    # 20 rad adds a few 1e-15 rad of rounding, hence 1e-13 rad.
    rng = np.random.default_rng(1)
    m = rng.uniform(-20.0, 20.0, 10_000)
    e = rng.uniform(0.0, 0.99, 10_000)
    ecc_anom = solve_kepler(m, e)
    assert ecc_anom.shape == m.shape
    np.testing.assert_allclose(ecc_anom - e * np.sin(ecc_anom), m, rtol=0, atol=1e-13)
    assert solve_kepler(1.25, 0.0) == 1.25  # circular: E = M exactly


def test_energy_and_angular_momentum_are_those_of_the_ellipse():
    # Each sample is a closed-form point of the ellipse (no integration), so
    # only rounding separates it from -mu/2a and sqrt(mu a (1 - e^2)):
    # a few 1e-16 per operation over ~30 operations; 1e-12 is a wide margin.
    a, e = ELLIPTIC.semi_major_axis_m, ELLIPTIC.eccentricity
    t_s = np.linspace(0.0, orbital_period_s(a), 1001)
    r, v = TwoBodyOrbit(ELLIPTIC).state_eci(t_s)
    energy = 0.5 * np.sum(v * v, axis=1) - MU_EARTH_M3_S2 / np.linalg.norm(r, axis=1)
    h = np.cross(r, v)
    np.testing.assert_allclose(energy, -MU_EARTH_M3_S2 / (2 * a), rtol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(h, axis=1),
                               np.sqrt(MU_EARTH_M3_S2 * a * (1 - e**2)), rtol=1e-12)
    np.testing.assert_allclose(unit(h), np.broadcast_to(unit(h[0]), h.shape), atol=1e-12)
    # Perigee and apogee radii a (1 -+ e), to the sampling: 1001 points put
    # a sample within dM = 3.1e-3 rad of each apse, where dr/dM = 0, so the
    # radius misses by at most a e dM^2 / (2 (1 - e)^2), 4.3 m at perigee.
    radius = np.linalg.norm(r, axis=1)
    assert radius.min() == pytest.approx(a * (1 - e), abs=5.0)
    assert radius.max() == pytest.approx(a * (1 + e), abs=5.0)


def test_state_returns_after_one_period():
    # M0 + n T = M0 + 2 pi up to rounding, ~1e-15 rad; times a = 7e6 m that
    # is ~1e-8 m, so 1 micrometre (and 1 nm/s) leaves a wide margin.
    orbit = TwoBodyOrbit(ELLIPTIC)
    r0, v0 = orbit.state_eci(0.0)
    r1, v1 = orbit.state_eci(orbit.period_s)
    np.testing.assert_allclose(r1, r0, rtol=0, atol=1e-6)
    np.testing.assert_allclose(v1, v0, rtol=0, atol=1e-9)


def test_scalar_and_array_times_agree():
    orbit = TwoBodyOrbit(ELLIPTIC)
    t_s = np.array([0.0, 100.0, 3000.0])
    r, v = orbit.state_eci(t_s)
    assert r.shape == v.shape == (3, 3)
    r1, v1 = orbit.state_eci(100.0)
    assert r1.shape == v1.shape == (3,)
    np.testing.assert_array_equal(r1, r[1])
    np.testing.assert_array_equal(v1, v[1])


def test_circular_orbit_starts_at_the_node_with_circular_speed():
    # At raan = 0 and argument of latitude 0: r = a x_hat and
    # v = sqrt(mu/a) (0, cos i, sin i). Rounding only: 1e-12 relative.
    inclination = np.deg2rad(51.6)
    el = OrbitElements.circular(altitude_m=400e3, inclination_rad=inclination)
    a = R_EARTH_EQ_M + 400e3
    r, v = TwoBodyOrbit(el).state_eci(0.0)
    np.testing.assert_allclose(r, [a, 0, 0], rtol=0, atol=1e-12 * a)
    speed = np.sqrt(MU_EARTH_M3_S2 / a)
    np.testing.assert_allclose(v, speed * np.array([0, np.cos(inclination), np.sin(inclination)]),
                               rtol=0, atol=1e-12 * speed)


@pytest.mark.parametrize("field, kwargs", [
    ("semi_major_axis_m", dict(semi_major_axis_m=-1.0)),
    ("eccentricity", dict(eccentricity=1.0)),
    ("eccentricity", dict(eccentricity=-0.1)),
])
def test_invalid_elements_are_refused_naming_the_field(field, kwargs):
    values = dict(semi_major_axis_m=7e6, eccentricity=0.0, inclination_rad=0.0,
                  raan_rad=0.0, arg_perigee_rad=0.0, mean_anomaly_rad=0.0) | kwargs
    with pytest.raises(ValueError, match=field):
        OrbitElements(**values)


def test_orbit_frame_is_right_handed_nadir_and_along_track():
    # Rounding only: 1e-12 on unit vectors.
    el = OrbitElements.circular(raan_rad=0.4, arg_latitude_rad=2.0)
    r, v = TwoBodyOrbit(el).state_eci(np.linspace(0.0, 6000.0, 7))
    rot = rot_orbit_to_eci(r, v)
    assert rot.shape == (7, 3, 3)
    np.testing.assert_allclose(np.swapaxes(rot, 1, 2) @ rot, np.broadcast_to(np.eye(3), rot.shape),
                               atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(rot), 1.0, atol=1e-12)
    np.testing.assert_allclose(rot[:, :, 2], -unit(r), atol=1e-12)  # o3: nadir
    np.testing.assert_allclose(rot[:, :, 0], unit(v), atol=1e-12)  # o1: along v (circular)
    np.testing.assert_allclose(rot[:, :, 1], -unit(np.cross(r, v)), atol=1e-12)


def test_orbit_rate_is_minus_n_o2_on_a_circular_orbit():
    # |omega| = n = sqrt(mu/a^3) and omega = -n o2; rounding only, 1e-12.
    el = OrbitElements.circular(arg_latitude_rad=1.0)
    r, v = TwoBodyOrbit(el).state_eci(1234.0)
    n = mean_motion_rad_s(el.semi_major_axis_m)
    omega = omega_orbit_eci_rad_s(r, v)
    o2 = rot_orbit_to_eci(r, v)[:, 1]
    np.testing.assert_allclose(omega, -n * o2, rtol=0, atol=1e-12 * n)


def test_orbit_rate_matches_the_frame_derivative_on_an_ellipse():
    # dR/dt = [omega]x R, with dR/dt by central differences of step 1 s:
    # truncation ~ |omega|^3 h^2 / 6 < 1e-9 rad/s, rounding ~1e-16 / h,
    # so 1e-8 rad/s (1e-5 of n) is safe and still tests the e = 0.1 rate.
    orbit = TwoBodyOrbit(ELLIPTIC)
    t, h = 1500.0, 1.0
    rot_minus, rot, rot_plus = (rot_orbit_to_eci(*orbit.state_eci(s)) for s in (t - h, t, t + h))
    skew = (rot_plus - rot_minus) / (2 * h) @ rot.T
    omega_fd = np.array([skew[2, 1], skew[0, 2], skew[1, 0]])
    np.testing.assert_allclose(omega_orbit_eci_rad_s(*orbit.state_eci(t)), omega_fd,
                               rtol=0, atol=1e-8)
