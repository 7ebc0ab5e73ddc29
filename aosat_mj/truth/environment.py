"""The Earth environment: time and Earth rotation, field, Sun, shadow and air.

Conventions
-----------
- Time scales: UTC is used for UT1 (|UT1 - UTC| < 0.9 s, an Earth rotation
  below 0.004 deg) and for TT/TDB in the Sun's ephemeris (TT - UTC is about
  69 s, in which the Sun moves about 0.0008 deg).
- ECI is the mean equator and equinox of date, the frame in which the IAU-82
  GMST measures Greenwich and in which the low-precision Sun is given; the
  two agree to nutation (below 0.005 deg). It is not J2000/GCRF, which
  differs from it by precession (about 0.36 deg in longitude by 2027).
- ECEF here is a spherical, Earth-fixed frame: z along the rotation axis,
  x through Greenwich. Polar motion is neglected.

Main source: Vallado, *Fundamentals of Astrodynamics and Applications*,
4th ed. (2013), cited below as "Vallado".
"""

from __future__ import annotations

import numpy as np

from aosat_mj.constants import (  # noqa: F401 (the field's constants, importable from here as before)
    AU_M, IGRF14_EPOCH_YEAR, IGRF14_G10_NT, IGRF14_G11_NT, IGRF14_H11_NT, IGRF14_SV_G10_NT_YR,
    IGRF14_SV_G11_NT_YR, IGRF14_SV_H11_NT_YR, IGRF14_VALID_UNTIL_YEAR, IGRF_REFERENCE_RADIUS_M,
    JD_J2000, OMEGA_EARTH_RAD_S, R_EARTH_EQ_M, SECONDS_PER_DAY,
)
# The field models live in aosat_mj.truth.geomagnetic; the dipole's names stay importable from here.
from aosat_mj.truth.geomagnetic import (  # noqa: F401
    IGRF14_G10_G11_H11_NT, IGRF14_SV_G10_G11_H11_NT_YR, GeomagneticField, _dipole_vector_t,
    dipole_b0_t, dipole_moment_unit_ecef, magnetic_field_ecef_t,
)
from aosat_mj.timescales import decimal_year_from_jd, julian_date, julian_date_from_iso  # noqa: F401
from controllers import elementwise
# One implementation for the truth and the flight software (the sidereal angle, the shadow).
from controllers.astrodynamics import gmst_rad, in_eclipse_cylindrical  # noqa: F401

# ---------------------------------------------------------------- Earth rotation


def rot_ecef_to_eci(theta_rad):
    """Rotation matrix from ECEF to ECI: a turn by ``theta_rad`` about z.

    ``theta_rad`` is the Greenwich sidereal angle, gmst_rad(jd0) +
    OMEGA_EARTH_RAD_S (t - t0). ``r_eci = R @ r_ecef``. Shape (3, 3), or
    (N, 3, 3) for ``theta_rad`` of shape (N,). Precession, nutation and
    polar motion are left out (see the module notes).
    """
    c, s = np.cos(theta_rad), np.sin(theta_rad)
    zero, one = np.zeros_like(c), np.ones_like(c)
    rows = np.stack([c, -s, zero, s, c, zero, zero, zero, one], axis=-1)
    return rows.reshape(np.shape(c) + (3, 3))


# ---------------------------------------------------------------- geomagnetic field

def magnetic_field_eci_t(r_eci_m, theta_gmst_rad, decimal_year, field: GeomagneticField | None = None):
    """Geomagnetic field [T] in ECI: the tilted dipole, or ``field``'s model.

    Rotates the position to ECEF, evaluates ``field.ecef_t`` (by default the
    tilted dipole, ``magnetic_field_ecef_t``) and rotates the field back with
    ``rot_ecef_to_eci(theta_gmst_rad)``.

    Parameters
    ----------
    r_eci_m : ndarray of shape (3,) or (N, 3)
        Position in ECI [m].
    theta_gmst_rad : float or ndarray of shape (N,)
        Greenwich sidereal angle [rad]: one for all positions, or one per row.
    decimal_year : float
        Time for the secular variation, 2025.0 to 2030.0.
    field : aosat_mj.truth.geomagnetic.GeomagneticField, optional
        The model (``[geomagnetic]``); None is the tilted dipole.

    Returns
    -------
    ndarray, shape of ``r_eci_m``
        Field in ECI [T].
    """
    rot = rot_ecef_to_eci(theta_gmst_rad)  # (3, 3) or (N, 3, 3)
    # r_ecef = R^T r_eci and b_eci = R b_ecef, row by row.
    r_ecef_m = np.einsum("...ji,...j->...i", rot, np.asarray(r_eci_m, dtype=float))
    b_ecef_t = (magnetic_field_ecef_t(r_ecef_m, decimal_year) if field is None
                else field.ecef_t(r_ecef_m, decimal_year))
    return np.einsum("...ij,...j->...i", rot, b_ecef_t)


# ---------------------------------------------------------------- Sun and shadow


def sun_position_eci_m(jd):
    """Geocentric position of the Sun [m], mean equator and equinox of date.

    Low-precision solar ephemeris of the Astronomical Almanac as given in
    Vallado Algorithm 29 (about 0.01 deg, 1950 to 2050). TDB is taken equal
    to the input time scale.

    Parameters
    ----------
    jd : float or ndarray of shape (N,)
        Julian date (TT/TDB; UT1 or UTC changes the answer by under 0.001 deg) [day].

    Returns
    -------
    ndarray of shape (3,) or (N, 3)
    """
    t = (np.asarray(jd, dtype=float) - JD_J2000) / 36525.0
    mean_longitude_deg = 280.460 + 36000.771 * t
    mean_anomaly = np.deg2rad(357.5291092 + 35999.05034 * t)
    longitude = np.deg2rad(mean_longitude_deg + 1.914666471 * np.sin(mean_anomaly)
                           + 0.019994643 * np.sin(2.0 * mean_anomaly))
    distance_au = (1.000140612 - 0.016708617 * np.cos(mean_anomaly)
                   - 0.000139589 * np.cos(2.0 * mean_anomaly))
    obliquity = np.deg2rad(23.439291 - 0.0130042 * t)
    # The ecliptic latitude of the Sun is taken as zero.
    direction = np.stack([np.cos(longitude),
                          np.cos(obliquity) * np.sin(longitude),
                          np.sin(obliquity) * np.sin(longitude)], axis=-1)
    return AU_M * distance_au[..., None] * direction


def sun_direction_eci(jd):
    """Unit vector from the Earth to the Sun, mean-of-date ECI, shape (3,) or (N, 3).

    ``sun_position_eci_m`` normalised. From a low orbit the parallax is below
    0.003 deg, so it also serves as the spacecraft-to-Sun direction.
    """
    r = sun_position_eci_m(jd)
    return r / np.linalg.norm(r, axis=-1, keepdims=True)


# ---------------------------------------------------------------- atmosphere

# Vallado Table 8-4, exponential atmosphere (from the US Standard Atmosphere
# 1976 and CIRA-72): band base [km], density at the base [kg/m^3], scale
# height [km]. Each band runs up to the next base; the last has no top.
_EXPONENTIAL_ATMOSPHERE = np.array([
    (0.0, 1.225, 7.249),
    (25.0, 3.899e-2, 6.349),
    (30.0, 1.774e-2, 6.682),
    (40.0, 3.972e-3, 7.554),
    (50.0, 1.057e-3, 8.382),
    (60.0, 3.206e-4, 7.714),
    (70.0, 8.770e-5, 6.549),
    (80.0, 1.905e-5, 5.799),
    (90.0, 3.396e-6, 5.382),
    (100.0, 5.297e-7, 5.877),
    (110.0, 9.661e-8, 7.263),
    (120.0, 2.438e-8, 9.473),
    (130.0, 8.484e-9, 12.636),
    (140.0, 3.845e-9, 16.149),
    (150.0, 2.070e-9, 22.523),
    (180.0, 5.464e-10, 29.740),
    (200.0, 2.789e-10, 37.105),
    (250.0, 7.248e-11, 45.546),
    (300.0, 2.418e-11, 53.628),
    (350.0, 9.518e-12, 53.298),
    (400.0, 3.725e-12, 58.515),
    (450.0, 1.585e-12, 60.828),
    (500.0, 6.967e-13, 63.822),
    (600.0, 1.454e-13, 71.835),
    (700.0, 3.614e-14, 88.667),
    (800.0, 1.170e-14, 124.64),
    (900.0, 5.245e-15, 181.05),
    (1000.0, 3.019e-15, 268.00),
])
_BASE_KM, _RHO0_KG_M3, _SCALE_HEIGHT_KM = _EXPONENTIAL_ATMOSPHERE.T


def atmosphere_density_kg_m3(altitude_m):
    """Atmospheric density [kg/m^3], piecewise-exponential model.

    rho = rho0 exp(-(h - h0) / H) with the band (h0, rho0, H) whose base is
    the highest one not above h (Vallado, Table 8-4). Above
    1000 km the last band continues. The table is discontinuous at the band
    bases, by design of the source.

    Parameters
    ----------
    altitude_m : float or ndarray
        Altitude above the Earth [m], >= 0 (for a spherical Earth,
        |r| - R_EARTH_EQ_M).

    Returns
    -------
    float or ndarray, shape of ``altitude_m``
    """
    h_km = np.asarray(altitude_m, dtype=float) / 1e3
    if np.any(~(h_km >= 0.0)):
        raise ValueError(
            f"altitude_m = {altitude_m!r}: the exponential atmosphere "
            "(Vallado Table 8-4) starts at 0 m"
        )
    band = np.searchsorted(_BASE_KM, h_km, side="right") - 1
    return (_RHO0_KG_M3[band] * elementwise.exp(-(h_km - _BASE_KM[band]) / _SCALE_HEIGHT_KM[band]))[()]


def air_velocity_relative_eci_m_s(r_eci_m, v_eci_m_s):
    """Velocity relative to the co-rotating atmosphere, in ECI [m/s].

    v - omega_E x r with omega_E = OMEGA_EARTH_RAD_S along ECI z (the air
    turns with the Earth; winds are neglected). As in Vallado's drag
    acceleration (chapter 8).
    Shapes (3,) or (N, 3).
    """
    omega_earth = np.array([0.0, 0.0, OMEGA_EARTH_RAD_S])
    return np.asarray(v_eci_m_s, dtype=float) - np.cross(omega_earth, r_eci_m)
