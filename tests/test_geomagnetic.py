"""The truth geomagnetic field: IGRF-14 to degree 13 against published values and an independent
synthesis, the laws a potential field obeys, and the tilted dipole kept bit for bit."""

import dataclasses
import datetime
import math

import numpy as np
import pytest
from pyIGRF14.calculate import igrf12syn

from aosat_mj.config import ConfigError, Scenario
from aosat_mj.loading import scenario_from_dict
from aosat_mj.constants import (
    IGRF14_G10_NT, IGRF14_G11_NT, IGRF14_H11_NT, IGRF14_SV_G10_NT_YR, IGRF14_SV_G11_NT_YR,
    IGRF14_SV_H11_NT_YR, IGRF_REFERENCE_RADIUS_M, OMEGA_EARTH_RAD_S, R_EARTH_EQ_M,
)
from aosat_mj.truth.environment import magnetic_field_eci_t
from aosat_mj.truth.geomagnetic import (
    FieldParams, GeomagneticField, igrf14_coefficients, magnetic_field_ecef_t,
)
from aosat_mj.truth.orbit_environment import OrbitEnvironment
from controllers.spherical_harmonics import REFERENCE_RADIUS_M, field_ecef_t

WGS84_A_M = 6378137.0  # [m] WGS84 semi-major axis (NIMA TR8350.2)
WGS84_F = 1.0 / 298.257223563  # WGS84 flattening
NT = 1e-9  # [T]


def _geodetic_to_ecef_m(lat_deg, lon_deg, height_m):
    """WGS84 geodetic latitude, longitude and ellipsoidal height to Earth-fixed Cartesian [m]."""
    lat, lon = math.radians(lat_deg), math.radians(lon_deg)
    e2 = WGS84_F * (2.0 - WGS84_F)
    n = WGS84_A_M / math.sqrt(1.0 - e2 * math.sin(lat) ** 2)
    return np.array([(n + height_m) * math.cos(lat) * math.cos(lon),
                     (n + height_m) * math.cos(lat) * math.sin(lon),
                     (n * (1.0 - e2) + height_m) * math.sin(lat)])


def _ned_rows(lat_deg, lon_deg):
    """Rows: the local north, east and down unit vectors in ECEF, for a (geodetic or geocentric) latitude."""
    lat, lon = math.radians(lat_deg), math.radians(lon_deg)
    return np.array([
        [-math.sin(lat) * math.cos(lon), -math.sin(lat) * math.sin(lon), math.cos(lat)],
        [-math.sin(lon), math.cos(lon), 0.0],
        [-math.cos(lat) * math.cos(lon), -math.cos(lat) * math.sin(lon), -math.sin(lat)],
    ])


def _decimal_year(day: datetime.date) -> float:
    """The year at 00:00 UTC of ``day``: year + (day of year - 1) / days in the year."""
    days = (datetime.date(day.year + 1, 1, 1) - datetime.date(day.year, 1, 1)).days
    return day.year + (day.timetuple().tm_yday - 1) / days


# NOAA NCEI Magnetic Field Calculator, IGRF-14 (as quoted in Harmonica's IGRF tests):
# geodetic WGS84 latitude, longitude [deg], height [m], date, and north, east, down [nT].
NOAA_IGRF14 = [
    ("Ulaanbaatar", 47.9, 106.9, 1300.0, datetime.date(2026, 6, 1), (21568.1, -2104.8, 55327.5)),
    ("Addis Ababa", 9.0, 38.7, 2355.0, datetime.date(2026, 8, 2), (35675.0, 1368.9, 2067.7)),
]


@pytest.mark.parametrize("name, lat, lon, height_m, day, ned_nt", NOAA_IGRF14,
                         ids=[row[0] for row in NOAA_IGRF14])
def test_igrf14_matches_the_noaa_calculator(name, lat, lon, height_m, day, ned_nt):
    # Tolerance 0.1 nT: 0.05 nT from the calculator's rounding to 0.1 nT, plus 0.05 nT
    # for its date convention (evaluated here at 00:00 UTC of the day; half a day at the
    # up to 44 nT/yr secular variation of these components is 0.06 nT). Seen: <= 0.05 nT.
    b_ecef = field_ecef_t(_geodetic_to_ecef_m(lat, lon, height_m), *igrf14_coefficients(_decimal_year(day)))
    np.testing.assert_allclose(_ned_rows(lat, lon) @ b_ecef / NT, ned_nt, rtol=0, atol=0.1)


def _pyigrf_ecef_t(year, r_m, colat_rad, lon_rad):
    """pyIGRF14's scalar synthesis (geocentric, itype 2: X north, Y east, Z down) turned into ECEF [T]."""
    x, y, z, _ = igrf12syn(year, 2, r_m / 1e3, 90.0 - math.degrees(colat_rad), math.degrees(lon_rad))
    return NT * _ned_rows(90.0 - math.degrees(colat_rad), math.degrees(lon_rad)).T @ np.array([x, y, z])


def test_igrf14_matches_pyigrf14_scalar_synthesis():
    # An independent implementation (pyIGRF14's port of the IAGA Fortran igrf13syn, its
    # own coefficient handling) at 300 random points, 300-2000 km, 2025-2030. Both sum
    # the same coefficients in double precision: they agree to rounding, 1e-12 of |B|
    # (seen: 2e-15).
    rng = np.random.default_rng(12)
    points, expected, years = [], [], rng.uniform(2025.0, 2030.0, 300)
    for year in years:
        r_m = IGRF_REFERENCE_RADIUS_M + rng.uniform(300e3, 2000e3)
        colat, lon = math.acos(rng.uniform(-1.0, 1.0)), rng.uniform(0.0, 2.0 * math.pi)
        points.append(r_m * np.array([math.sin(colat) * math.cos(lon), math.sin(colat) * math.sin(lon),
                                      math.cos(colat)]))
        expected.append(_pyigrf_ecef_t(year, r_m, colat, lon))
    for year, r, b_ref in zip(years, points, expected):
        b = field_ecef_t(r, *igrf14_coefficients(year))
        np.testing.assert_allclose(b, b_ref, rtol=0, atol=1e-12 * np.linalg.norm(b_ref))


def test_coefficient_table_is_igrf14():
    # Degree 1 against the IGRF-14 values typed into aosat_mj.constants (docs/physics.md
    # section 4), exactly; the whole table against pyIGRF14's own reader of the same file
    # at 2025.0 and 2029.5 (main field plus 4.5 years of SV), to rounding (1e-9 nT).
    from pyIGRF14.loadCoeffs import get_coeffs

    g, h = igrf14_coefficients(2025.0)
    assert (g[1, 0], g[1, 1], h[1, 1]) == (IGRF14_G10_NT, IGRF14_G11_NT, IGRF14_H11_NT)
    g5, h5 = igrf14_coefficients(2030.0)
    assert g5[1, 0] - g[1, 0] == pytest.approx(5 * IGRF14_SV_G10_NT_YR, abs=1e-9)
    assert g5[1, 1] - g[1, 1] == pytest.approx(5 * IGRF14_SV_G11_NT_YR, abs=1e-9)
    assert h5[1, 1] - h[1, 1] == pytest.approx(5 * IGRF14_SV_H11_NT_YR, abs=1e-9)
    for year in (2025.0, 2029.5):
        g, h = igrf14_coefficients(year)
        g_ref, h_ref = get_coeffs(year)
        for n in range(1, 14):
            for m in range(n + 1):
                assert g[n, m] == pytest.approx(g_ref[n][m], abs=1e-9)
                assert h[n, m] == pytest.approx(h_ref[n][m] if m else 0.0, abs=1e-9)
    assert igrf14_coefficients(2027.0, degree=4)[0].shape == (5, 5)
    assert REFERENCE_RADIUS_M == IGRF_REFERENCE_RADIUS_M


def _random_points_m(rng, count, low_m=300e3, high_m=2000e3):
    u = rng.normal(size=(count, 3))
    return u / np.linalg.norm(u, axis=1, keepdims=True) * (R_EARTH_EQ_M + rng.uniform(low_m, high_m, (count, 1)))


def test_degree_one_is_the_tilted_dipole():
    # The degree-1 potential is the dipole's: the same field to rounding, 1e-13 of |B|.
    rng = np.random.default_rng(1)
    r = _random_points_m(rng, 500)
    for year in (2025.0, 2027.3, 2030.0):
        b_dipole = magnetic_field_ecef_t(r, year)
        b = field_ecef_t(r, *igrf14_coefficients(year, degree=1))
        np.testing.assert_allclose(b, b_dipole, rtol=0, atol=1e-13 * np.abs(b_dipole).max())


def test_dipole_model_is_bit_identical_to_the_old_path():
    # model = "dipole" runs exactly the code of the tilted dipole: equal, not close.
    rng = np.random.default_rng(2)
    r_eci, theta = _random_points_m(rng, 64), rng.uniform(0, 2 * math.pi, 64)
    dipole = GeomagneticField(FieldParams(model="dipole"))
    np.testing.assert_array_equal(magnetic_field_eci_t(r_eci, theta, 2027.0, dipole),
                                  magnetic_field_eci_t(r_eci, theta, 2027.0))
    scenario = dataclasses.replace(Scenario(), geomagnetic=FieldParams(model="dipole"))
    env = OrbitEnvironment(scenario.orbit, scenario.geomagnetic, 0.1)
    t_s = np.array([0.0, 0.1, 4000.0, 86400.0])
    r, _ = env.orbit.state_eci(t_s)
    np.testing.assert_array_equal(
        env.at_times(t_s)["b_eci_t"],
        magnetic_field_eci_t(r, env.gmst0_rad + OMEGA_EARTH_RAD_S * t_s, env.decimal_year))


def test_default_truth_is_igrf14_degree_13():
    assert Scenario().geomagnetic == FieldParams("igrf14", 13)
    env = OrbitEnvironment(Scenario().orbit, Scenario().geomagnetic, 0.1)
    t_s = np.array([0.0, 3000.0])
    r, _ = env.orbit.state_eci(t_s)
    theta = env.gmst0_rad + OMEGA_EARTH_RAD_S * t_s
    g, h = igrf14_coefficients(env.decimal_year)
    # Same arithmetic along another route (ECI -> ECEF by hand): rounding, 1e-14 of |B|.
    r_ecef = np.stack([np.cos(theta) * r[:, 0] + np.sin(theta) * r[:, 1],
                       -np.sin(theta) * r[:, 0] + np.cos(theta) * r[:, 1], r[:, 2]], axis=1)
    b_ecef = field_ecef_t(r_ecef, g, h)
    b_eci = np.stack([np.cos(theta) * b_ecef[:, 0] - np.sin(theta) * b_ecef[:, 1],
                      np.sin(theta) * b_ecef[:, 0] + np.cos(theta) * b_ecef[:, 1], b_ecef[:, 2]], axis=1)
    np.testing.assert_allclose(env.at_times(t_s)["b_eci_t"], b_eci, rtol=0, atol=1e-14 * 6e-5)


def _jacobian(r, g, h, step_m):
    """dB_i/dx_j [T/m] by central differences."""
    columns = [(field_ecef_t(r + step_m * e, g, h) - field_ecef_t(r - step_m * e, g, h)) / (2 * step_m)
               for e in np.eye(3)]
    return np.stack(columns, axis=-1)


def test_field_is_curl_free_and_divergence_free():
    # B = -grad V with V harmonic: div B = 0 and curl B = 0. Central differences with
    # h = 1 km err by about (n h / r)^2 / 6 of the gradient, n <= 16 (degree 13 and the
    # 1/r^3 fall-off): 1e-6. Tolerance 1e-5 of the Jacobian's norm; a wrong sign or
    # factor in any one term shows at 1e-4 or more.
    g, h = igrf14_coefficients(2027.0)
    rng = np.random.default_rng(3)
    for r in _random_points_m(rng, 8):
        jac = _jacobian(r, g, h, 1e3)
        scale = np.linalg.norm(jac)
        assert abs(np.trace(jac)) < 1e-5 * scale
        np.testing.assert_allclose(jac - jac.T, 0.0, atol=1e-5 * scale)


@pytest.mark.parametrize("sign", [1.0, -1.0], ids=["north", "south"])
def test_poles_are_finite_and_continuous(sign):
    # On the axis: pyIGRF14 at latitude +-90, longitude 0, to rounding (1e-12 of |B|);
    # 1 mm off the axis in any azimuth the field moves by about 1 mm x 3 |B| / r,
    # 5e-10 of |B|: tolerance 1e-9 of |B|.
    g, h = igrf14_coefficients(2027.0)
    r_m = R_EARTH_EQ_M + 400e3
    on_axis = np.array([0.0, 0.0, sign * r_m])
    b_pole = field_ecef_t(on_axis, g, h)
    assert np.all(np.isfinite(b_pole))
    colat = 0.0 if sign > 0 else math.pi
    np.testing.assert_allclose(b_pole, _pyigrf_ecef_t(2027.0, r_m, colat, 0.0),
                               rtol=0, atol=1e-12 * np.linalg.norm(b_pole))
    azimuths = np.linspace(0, 2 * math.pi, 7)
    nearby = on_axis + 1e-3 * np.stack([np.cos(azimuths), np.sin(azimuths), 0 * azimuths], axis=1)
    np.testing.assert_allclose(field_ecef_t(nearby, g, h), np.broadcast_to(b_pole, nearby.shape),
                               rtol=0, atol=1e-9 * np.linalg.norm(b_pole))


def test_vectorised_equals_point_by_point():
    # 1000 points cross the synthesis' passes of a few hundred; each point alone must give
    # the same field to rounding (the matrix products may sum in another order): 1e-15 |B|.
    g, h = igrf14_coefficients(2028.0)
    r = _random_points_m(np.random.default_rng(4), 1000)
    r[0] = [0.0, 0.0, 7e6]  # the axis inside a batch too
    b = field_ecef_t(r, g, h)
    assert b.shape == r.shape and field_ecef_t(r[5], g, h).shape == (3,)
    for i in range(0, 1000, 37):
        np.testing.assert_allclose(b[i], field_ecef_t(r[i], g, h), rtol=0, atol=1e-15 * np.linalg.norm(b[i]))


@pytest.mark.parametrize("section, text", [
    ({"model": "x"}, "geomagnetic.model = 'x' is not allowed: expected 'igrf14' or 'dipole'"),
    ({"degree": 0}, "geomagnetic.degree = 0 is not allowed: expected an integer in [1, 13]"),
    ({"degree": 14}, "geomagnetic.degree = 14 is not allowed: expected an integer in [1, 13]"),
])
def test_bad_field_parameters_are_one_line_errors(section, text):
    for make in (lambda: FieldParams(**section), lambda: scenario_from_dict({"geomagnetic": section})):
        with pytest.raises(ConfigError) as error:
            make()
        assert text in str(error.value) and "\n" not in str(error.value)


@pytest.mark.parametrize("year", [2024.99, 2030.01])
def test_year_outside_igrf14_is_refused(year):
    with pytest.raises(ValueError, match=rf"^decimal_year = {year} is not allowed: expected a year in "
                                         r"\[2025.0, 2030.0\][^\n]*$"):
        igrf14_coefficients(year)
    with pytest.raises(ValueError, match="degree = 14 is not allowed"):
        igrf14_coefficients(2027.0, degree=14)
