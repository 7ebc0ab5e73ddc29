"""Earth environment models, against published examples and closed forms.

"Vallado" is Vallado, Fundamentals of Astrodynamics and Applications,
4th ed. (2013).
"""

import numpy as np
import pytest

from aosat_mj.truth.environment import (
    IGRF_REFERENCE_RADIUS_M,
    air_velocity_relative_eci_m_s,
    atmosphere_density_kg_m3,
    dipole_b0_t,
    dipole_moment_unit_ecef,
    gmst_rad,
    in_eclipse_cylindrical,
    julian_date,
    julian_date_from_iso,
    magnetic_field_ecef_t,
    magnetic_field_eci_t,
    rot_ecef_to_eci,
    sun_direction_eci,
    sun_position_eci_m,
)
from aosat_mj.truth.orbit import OMEGA_EARTH_RAD_S, R_EARTH_EQ_M

ONE_ARCSEC = np.deg2rad(1 / 3600)
YEAR = 2027.0
R_400_KM = R_EARTH_EQ_M + 400e3


def angle_between(a, b):
    return np.arccos(np.clip(np.dot(a, b) / np.linalg.norm(a) / np.linalg.norm(b), -1, 1))


# ---------------------------------------------------------------- time


def test_julian_date_vallado_example_3_4():
    # Vallado Example 3-4: 1996 October 26, 14:20:00 UT -> JD 2450383.09722222.
    # The book prints 8 decimals (1e-8 day = 0.9 ms).
    assert julian_date(1996, 10, 26, 14, 20, 0.0) == pytest.approx(2450383.09722222, abs=1e-8)


def test_julian_date_from_iso_converts_to_utc():
    # Same instant as Example 3-4, written with a zone; a double holds a JD
    # to ~5e-10 day, hence 1e-9 day.
    jd = julian_date(1996, 10, 26, 14, 20, 0.0)
    assert julian_date_from_iso("1996-10-26T14:20:00Z") == pytest.approx(jd, abs=1e-9)
    assert julian_date_from_iso("1996-10-26T16:20:00+02:00") == pytest.approx(jd, abs=1e-9)
    assert julian_date_from_iso("2027-01-01T12:00:00Z") == 2461407.0  # J2000 + 9862 days
    with pytest.raises(ValueError, match="zone"):
        julian_date_from_iso("2027-01-01T12:00:00")


def test_gmst_vallado_example_3_5():
    # Vallado Example 3-5: 1992 August 20, 12:14 UT1 -> GMST 152.578787810 deg.
    # The book prints 9 decimals of a degree; a JD held in a double (5e-10 day)
    # limits the result to ~2e-7 deg, so 1e-6 deg (0.0036 arcsec).
    jd_ut1 = julian_date(1992, 8, 20, 12, 14, 0.0)
    assert np.rad2deg(gmst_rad(jd_ut1)) == pytest.approx(152.578787810, abs=1e-6)


# ---------------------------------------------------------------- Earth rotation and field


def test_rot_ecef_to_eci_is_a_turn_about_z():
    rot = rot_ecef_to_eci(np.pi / 2)
    np.testing.assert_allclose(rot @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(rot @ [0.0, 0.0, 1.0], [0.0, 0.0, 1.0], atol=1e-15)
    thetas = np.array([0.3, 2.0])
    np.testing.assert_allclose(rot_ecef_to_eci(thetas)[1], rot_ecef_to_eci(2.0), atol=0)


def test_field_at_the_magnetic_equator_points_north_with_b0():
    # Closed form: r_hat perpendicular to m gives B = -B0 (a/r)^3 m, magnitude
    # B0 (a/r)^3, pointing geographic north (+z). Rounding only: 1e-12 relative.
    m = dipole_moment_unit_ecef(YEAR)
    r_hat = np.cross(m, [0.0, 0.0, 1.0])
    r_hat /= np.linalg.norm(r_hat)
    b = magnetic_field_ecef_t(R_400_KM * r_hat, YEAR)
    expected = -dipole_b0_t(YEAR) * (IGRF_REFERENCE_RADIUS_M / R_400_KM) ** 3 * m
    np.testing.assert_allclose(b, expected, rtol=0, atol=1e-12 * np.linalg.norm(expected))
    assert b[2] > np.cos(np.deg2rad(10)) * np.linalg.norm(b)  # the dipole tilts 9.2 deg


@pytest.mark.parametrize("pole_sign, into_earth", [(-1.0, True), (+1.0, False)])
def test_field_at_the_geomagnetic_poles_is_radial_with_2_b0(pole_sign, into_earth):
    # Closed form: r_hat = -+m gives B = 2 B0 (a/r)^3 m. At -m (the northern
    # geomagnetic pole, since g10 < 0) that points into the Earth; at +m, out.
    m = dipole_moment_unit_ecef(YEAR)
    r_hat = pole_sign * m
    b = magnetic_field_ecef_t(R_400_KM * r_hat, YEAR)
    magnitude = 2 * dipole_b0_t(YEAR) * (IGRF_REFERENCE_RADIUS_M / R_400_KM) ** 3
    np.testing.assert_allclose(b, (-magnitude if into_earth else magnitude) * r_hat,
                               rtol=0, atol=1e-12 * magnitude)
    if into_earth:
        assert r_hat[2] > 0.98  # the northern one


def test_geomagnetic_north_pole_is_in_the_canadian_arctic():
    # Orientation check of the coefficients (signs, g11/h11 order): the
    # IGRF-13 dipole pole was near 80.6 N, 72.7-73.2 W in 2020 and moves
    # by about 0.06 deg/yr; 0.5 deg covers the published spread and drift.
    pole = -dipole_moment_unit_ecef(2025.0)
    assert np.rad2deg(np.arcsin(pole[2])) == pytest.approx(80.8, abs=0.5)
    assert np.rad2deg(np.arctan2(pole[1], pole[0])) == pytest.approx(-72.8, abs=0.5)


def test_secular_variation_is_applied_and_bounded():
    # B0 in 2030 from g + 5 yr * SV, docs/physics.md section 4; rounding only.
    g10, g11, h11 = -29350.0 + 5 * 12.6, -1410.3 + 5 * 10.0, 4545.5 - 5 * 21.5
    assert dipole_b0_t(2030.0) == pytest.approx(1e-9 * np.sqrt(g10**2 + g11**2 + h11**2),
                                                rel=1e-14)
    with pytest.raises(ValueError, match="decimal_year"):
        dipole_b0_t(2031.0)


def test_field_magnitude_at_400_km_is_22_to_50_microtesla():
    # docs/physics.md section 4: "Expect 22-50 uT at 400 km"; the dipole gives
    # B0 (a/r)^3 sqrt(1 + 3 sin^2(magnetic latitude)), 24.7 to 49.3 uT.
    lat, lon = np.meshgrid(np.deg2rad(np.linspace(-90, 90, 37)),
                           np.deg2rad(np.linspace(-180, 180, 73)))
    r = R_400_KM * np.stack([np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon),
                             np.sin(lat)], axis=-1).reshape(-1, 3)
    magnitude = np.linalg.norm(magnetic_field_ecef_t(r, YEAR), axis=1)
    assert magnitude.min() > 22e-6 and magnitude.max() < 50e-6


def test_field_in_eci_at_the_rotated_geomagnetic_pole_and_equator():
    # The ECI field at GMST theta, against the dipole's closed form: the geomagnetic north
    # pole, at ECEF longitude lon, is at ECI right ascension lon + theta (GMST measures
    # Greenwich from the equinox, Vallado section 3.5). There the field points straight
    # down with 2 B0 (a/r)^3; on the geomagnetic equator it points along the pole's axis
    # (north) with B0 (a/r)^3. The pole from the published IGRF-14 coefficients at 2027.0
    # (g + 2 yr SV), a = 6371.2 km. Rounding only: 1e-12 of the field.
    g10, g11, h11 = -29350.0 + 2 * 12.6, -1410.3 + 2 * 10.0, 4545.5 - 2 * 21.5  # [nT]
    b0 = 1e-9 * np.sqrt(g10**2 + g11**2 + h11**2)  # [T]
    pole_ecef = -np.array([g11, h11, g10]) * 1e-9 / b0  # north geomagnetic pole, unit
    scale = (6371.2e3 / R_400_KM) ** 3
    for theta in (0.0, 1.234, 4.0):
        c, s = np.cos(theta), np.sin(theta)
        pole_eci = np.array([c * pole_ecef[0] - s * pole_ecef[1],
                             s * pole_ecef[0] + c * pole_ecef[1], pole_ecef[2]])
        equator_eci = np.cross(pole_eci, [0.0, 0.0, 1.0])
        equator_eci /= np.linalg.norm(equator_eci)
        b_pole = magnetic_field_eci_t(R_400_KM * pole_eci, theta, YEAR)
        b_equator = magnetic_field_eci_t(R_400_KM * equator_eci, theta, YEAR)
        np.testing.assert_allclose(b_pole, -2 * b0 * scale * pole_eci, rtol=0, atol=1e-12 * b0)
        np.testing.assert_allclose(b_equator, b0 * scale * pole_eci, rtol=0, atol=1e-12 * b0)
    # Vectorised: rows are points, the same fields.
    both = magnetic_field_eci_t(R_400_KM * np.stack([pole_eci, equator_eci]), theta, YEAR)
    np.testing.assert_allclose(both, [b_pole, b_equator], rtol=0, atol=1e-15 * b0)


# ---------------------------------------------------------------- Sun and shadow


def test_sun_vallado_example_5_1():
    # Vallado Example 5-1: 2006 April 2, 00:00 UT1, JD 2453827.5;
    # r_sun = 0.9771945 I + 0.1924424 J + 0.0834308 K AU
    #       = (146186212, 28788976, 12481064) km, mean-of-date equator.
    # The algorithm recomputed in double precision differs from the printed
    # result by 0.23 arcsec in direction and 4e-7 in distance (the book's
    # rounding of intermediate values), so 1 arcsec (well inside the model's
    # 0.01 deg) and 1e-6.
    published_km = np.array([146186212.0, 28788976.0, 12481064.0])
    r_m = sun_position_eci_m(2453827.5)
    assert angle_between(r_m, published_km) < ONE_ARCSEC
    assert np.linalg.norm(r_m) == pytest.approx(1e3 * np.linalg.norm(published_km), rel=1e-6)
    s_hat = sun_direction_eci(np.array([2453827.5, 2453828.5]))
    assert s_hat.shape == (2, 3)
    np.testing.assert_allclose(np.linalg.norm(s_hat, axis=1), 1.0, atol=1e-15)


def test_cylindrical_eclipse():
    s_hat = np.array([1.0, 0.0, 0.0])
    assert in_eclipse_cylindrical([-R_400_KM, 0.0, 0.0], s_hat)  # right behind the Earth
    assert not in_eclipse_cylindrical([R_400_KM, 0.0, 0.0], s_hat)  # on the Sun side
    assert not in_eclipse_cylindrical([-1e6, 1.1 * R_EARTH_EQ_M, 0.0], s_hat)  # behind, off-axis
    assert not in_eclipse_cylindrical([0.0, R_400_KM, 0.0], s_hat)  # at the terminator
    r = np.array([[-R_400_KM, 0.0, 0.0], [R_400_KM, 0.0, 0.0]])
    np.testing.assert_array_equal(in_eclipse_cylindrical(r, s_hat), [True, False])


# ---------------------------------------------------------------- atmosphere


@pytest.mark.parametrize("base_km, rho0", [
    (0.0, 1.225), (100.0, 5.297e-7), (350.0, 9.518e-12), (400.0, 3.725e-12),
    (450.0, 1.585e-12), (1000.0, 3.019e-15),
])
def test_density_at_band_bases_is_the_table_value(base_km, rho0):
    # Vallado Table 8-4: exp(0) = 1 at a base, so exact up to 1 ulp.
    assert atmosphere_density_kg_m3(base_km * 1e3) == pytest.approx(rho0, rel=1e-15)


def test_density_inside_a_band_decays_with_its_scale_height():
    # Vallado Table 8-4, 400-450 km band: rho0 = 3.725e-12, H = 58.515 km;
    # 350-400 km band: rho0 = 9.518e-12, H = 53.298 km. Rounding only.
    assert atmosphere_density_kg_m3(425e3) == pytest.approx(3.725e-12 * np.exp(-25 / 58.515),
                                                            rel=1e-14)
    rho = atmosphere_density_kg_m3(np.array([375e3, 1500e3]))
    np.testing.assert_allclose(rho, [9.518e-12 * np.exp(-25 / 53.298),
                                     3.019e-15 * np.exp(-500 / 268.0)], rtol=1e-14)


def test_negative_altitude_is_refused():
    with pytest.raises(ValueError, match="altitude_m"):
        atmosphere_density_kg_m3(-1.0)


def test_corotating_air_at_the_equator():
    # The air moves east at omega_E (R_E + 400 km) = 494.3 m/s (about
    # 495 m/s), so a body at rest in ECI moves west (-y) through it.
    # Rounding only: 1e-12 relative.
    r = np.array([R_400_KM, 0.0, 0.0])
    v_rel = air_velocity_relative_eci_m_s(r, np.zeros(3))
    speed = OMEGA_EARTH_RAD_S * R_400_KM
    np.testing.assert_allclose(v_rel, [0.0, -speed, 0.0], rtol=0, atol=1e-12 * speed)
    assert speed == pytest.approx(495.0, abs=1.0)
    # Over the pole the air is at rest.
    np.testing.assert_array_equal(air_velocity_relative_eci_m_s([0, 0, R_400_KM], [1.0, 2, 3]),
                                  [1.0, 2, 3])
