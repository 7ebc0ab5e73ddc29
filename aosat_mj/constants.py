"""Physical constants and AOSAT-1 design values, each once, with its source.

Physical constants come from the standards named beside them. The design
values are those of the paper (Nallapu, Shah, Asphaug and Thangavelautham,
"Attitude Control of the Asteroid Origins Satellite 1 (AOSAT 1)"), of the
component classes named, or of the project's model (docs/physics.md, whose
section numbers are cited). The truth model (``aosat_mj``) and the default
``[flight]`` configuration both start from these numbers; the flight
software (``controllers``) never imports this module, it is handed what it
knows.
"""

from __future__ import annotations

import math

# [rad/s] per rpm, pi / 30: defined with the flight software (which imports no aosat_mj).
from controllers.base import RAD_S_PER_RPM  # noqa: F401 (re-exported)

# ---------------------------------------------------------------- units and time

SECONDS_PER_DAY = 86400.0  # [s] a day of UT1 (IAU)
JD_J2000 = 2451545.0  # [day] Julian date of J2000.0, 2000-01-01 12:00 TT

# ---------------------------------------------------------------- physical constants

SPEED_OF_LIGHT_M_S = 299_792_458.0  # [m/s] exact, SI definition of the metre
STANDARD_GRAVITY_M_S2 = 9.80665  # [m/s^2] g0, exact, 3rd CGPM (1901): to quote accelerations in g
AU_M = 149_597_870_700.0  # [m] astronomical unit, exact, IAU 2012 Resolution B2
# [W/m^2] nominal total solar irradiance at 1 AU, IAU 2015 Resolution B3
# (from Kopp and Lean 2011, 1360.8 +- 0.5 W/m^2).
SOLAR_IRRADIANCE_W_M2 = 1361.0

# ---------------------------------------------------------------- the Earth

MU_EARTH_M3_S2 = 3.986004418e14  # [m^3/s^2] Earth GM, WGS 84
R_EARTH_EQ_M = 6378.137e3  # [m] equatorial radius, WGS 84
# [rad/s] Earth rotation rate, Vallado, Fundamentals of Astrodynamics and
# Applications, 4th ed. (2013).
OMEGA_EARTH_RAD_S = 7.2921158553e-5

# IGRF-14 degree-1 Gauss coefficients at 2025.0 and their secular variation
# (IAGA Working Group V-MOD, December 2024; docs/physics.md section 4).
IGRF14_EPOCH_YEAR = 2025.0
IGRF14_VALID_UNTIL_YEAR = 2030.0
IGRF14_G10_NT = -29350.0  # [nT]
IGRF14_G11_NT = -1410.3  # [nT]
IGRF14_H11_NT = 4545.5  # [nT]
IGRF14_SV_G10_NT_YR = 12.6  # [nT/yr]
IGRF14_SV_G11_NT_YR = 10.0  # [nT/yr]
IGRF14_SV_H11_NT_YR = -21.5  # [nT/yr]
IGRF_REFERENCE_RADIUS_M = 6371.2e3  # [m] IGRF reference sphere
# [rad] tilt of the 2025.0 dipole from the rotation axis,
# atan(sqrt(g11^2 + h11^2) / |g10|) = 9.21 deg.
GEOMAGNETIC_DIPOLE_TILT_2025_RAD = math.atan2(math.hypot(IGRF14_G11_NT, IGRF14_H11_NT),
                                              -IGRF14_G10_NT)

# ---------------------------------------------------------------- the orbit

ISS_ALTITUDE_KM = 400.0  # [km] circular, ISS deployment (range 370-440 km), docs/physics.md section 3
ISS_INCLINATION_DEG = 51.6  # [deg] ISS orbit, docs/physics.md section 3

# ---------------------------------------------------------------- AOSAT-1 design values

# Minimum principal moment, about body z, regolith stowed: 6.37237e-3 kg m^2
# from the MJCF model (`aosat-mj info`), rounded; the paper's point masses give 0.
AOSAT1_J_MIN_KGM2 = 6.37e-3  # [kg m^2]
# J_xx about the spin axis, regolith stowed: 3.50601e-2 kg m^2 from the MJCF
# model (`aosat-mj info`), rounded.
AOSAT1_J_XX_KGM2 = 0.0351  # [kg m^2]
# J_yy, regolith stowed: 3.49906e-2 kg m^2 from the MJCF model, rounded.
AOSAT1_J_YY_KGM2 = 0.0350  # [kg m^2]
# Coil dipole limit per axis: a typical 3U value, the paper gives none
# (docs/physics.md section 6).
MAX_DIPOLE_AM2 = 0.2  # [A m^2]
# Reaction wheel on body x, Blue Canyon RWP015 class (docs/physics.md section 6):
# 0.015 N m s at 6000 rpm, 4 mN m.
WHEEL_MAX_TORQUE_NM = 0.004  # [N m]
WHEEL_MAX_SPEED_RPM = 6000.0  # [rpm]
# Rotor inertia: 0.015 N m s at 6000 rpm (RWP015 data sheet), 2.387e-5 kg m^2; the MJCF
# model's rotor has 2.390e-5 (`aosat-mj info`).
WHEEL_INERTIA_KGM2 = 2.39e-5  # [kg m^2]
