"""The flight software's own ephemeris: where it believes it is, as a function of onboard time.

Everything here is what a flight computer carries, independent of the
simulation's truth models: a two-body Kepler orbit propagated from a state
vector uploaded by the ground at the epoch, the IAU-82 Greenwich mean
sidereal time, a low-precision Sun, a cylindrical-shadow eclipse prediction,
the orbit frame O and its rate, and the geomagnetic field from a table of
Gauss coefficients handed to the software at build time.

Frames and conventions (the simulation's, matched exactly):

- ECI is the mean equator and equinox of date; ECEF is a spherical Earth-fixed
  frame turned from ECI by the Greenwich angle theta = GMST(epoch) +
  omega_E t about z (precession, nutation and polar motion left out).
- The orbit frame O has o3 = -r/|r| (nadir), o2 = -(r x v)/|r x v| (negative
  orbit normal) and o1 = o2 x o3 (along-track); ``rot_oi`` maps O vectors to
  ECI (its columns are o1, o2, o3) and ``q_oi_wxyz`` is the same rotation as a
  scalar-first, scalar-positive quaternion.
- Time ``t_s`` is seconds of the onboard clock since the epoch; UTC is used for
  UT1 and for TT (a 69 s offset moves the Sun by under 0.001 deg).

Optionally (``OnboardEphemeris.from_tle``) the orbit comes from a two-line
element set by SGP4, with the ``sgp4`` package.

Sources: Vallado, *Fundamentals of Astrodynamics and Applications*, 4th ed.
(2013) (Kepler's equation, the f and g functions, IAU-82 GMST, the shadow);
the Astronomical Almanac's low-precision formulas for the Sun (section C);
Shepperd, "Quaternion from rotation matrix", J. Guidance and Control 1(3), 1978.
"""

from __future__ import annotations

import math

import numpy as np

from controllers.astrodynamics import (  # noqa: F401 (importable from here as before)
    JD_J2000, MU_EARTH_M3_S2, OMEGA_EARTH_RAD_S, R_EARTH_EQ_M, SECONDS_PER_DAY, gmst_rad,
    in_eclipse_cylindrical, matrix_to_quat_wxyz, omega_orbit_eci_rad_s, rot_orbit_to_eci, solve_kepler,
)
from controllers.checks import is_real, reject
from controllers.smallmat import dot3, norm3
from controllers.spherical_harmonics import field_ecef_t

# [day] 1950-01-01 and 2050-01-01: where the Almanac's low-precision Sun holds 0.01 deg.
JD_SUN_VALID = (2433282.5, 2469807.5)
# [deg] Accuracy of ``sun_direction_eci``: the Almanac's statement for 1950 to 2050.
SUN_ACCURACY_DEG = 0.01
# [s] A time within this of a row's time is that row's (8 mm of orbit at 7.7 km/s).
TIME_TOLERANCE_S = 1e-6

_TWO_PI = 2.0 * math.pi
_SECTION = "ephemeris"


# ---------------------------------------------------------------- the Sun


def sun_direction_eci(jd):
    """Unit vector from the Earth to the Sun, mean equator and equinox of date.

    The Astronomical Almanac's low-precision formulas for the Sun (section C),
    in days n = JD - 2451545.0: mean longitude L = 280.460 + 0.9856474 n deg,
    mean anomaly g = 357.528 + 0.9856003 n deg, ecliptic longitude
    L + 1.915 sin g + 0.020 sin 2g deg, latitude 0, obliquity
    23.439 - 0.0000004 n deg. Accuracy 0.01 deg from 1950 to 2050
    (``SUN_ACCURACY_DEG``). From a low orbit the parallax is under 0.003 deg,
    so it is the spacecraft-to-Sun direction too.

    Parameters
    ----------
    jd : float or ndarray of shape (N,)
        Julian date [day] (TT; UTC is used for it).

    Returns
    -------
    ndarray of shape (3,) or (N, 3)
    """
    n = np.asarray(jd, dtype=float) - JD_J2000
    g = np.deg2rad(357.528 + 0.9856003 * n)
    lam = np.deg2rad(280.460 + 0.9856474 * n + 1.915 * np.sin(g) + 0.020 * np.sin(2.0 * g))
    eps = np.deg2rad(23.439 - 0.0000004 * n)
    sin_lam = np.sin(lam)
    return np.stack([np.cos(lam), np.cos(eps) * sin_lam, np.sin(eps) * sin_lam], axis=-1)


# ---------------------------------------------------------------- the Kepler orbit


class KeplerOrbit:
    """A two-body elliptic orbit from a state vector, sampled at any times.

    The state at time t is r = f r0 + g v0, v = f' r0 + g' v0, with the
    Lagrange coefficients written in the change of eccentric anomaly dE
    (Vallado 2013, section 2.3; Battin, *An Introduction to the Mathematics and
    Methods of Astrodynamics*, 1999, section 4.3). Written so, nothing is
    singular for a circular or an equatorial orbit (no node or perigee is
    needed), and the whole turns of dE drop out.

    Parameters
    ----------
    r0_eci_m, v0_eci_m_s : array-like (3,)
        Position [m] and velocity [m/s] in ECI at t = 0; an elliptic orbit
        (checked by ``OnboardEphemeris``).
    mu_m3_s2 : float
        Gravitational parameter [m^3/s^2].
    """

    def __init__(self, r0_eci_m, v0_eci_m_s, mu_m3_s2: float = MU_EARTH_M3_S2):
        self.r0_eci_m = np.array(r0_eci_m, dtype=float)
        self.v0_eci_m_s = np.array(v0_eci_m_s, dtype=float)
        self.mu_m3_s2 = mu = float(mu_m3_s2)
        r0 = norm3(self.r0_eci_m)
        energy = 0.5 * dot3(self.v0_eci_m_s, self.v0_eci_m_s) - mu / r0  # [J/kg] vis-viva
        self.r0_m = r0
        self.specific_energy_j_kg = energy
        self.semi_major_axis_m = a = -mu / (2.0 * energy)
        self.mean_motion_rad_s = n = math.sqrt(mu / a**3)
        self.period_s = _TWO_PI / n
        # e cos E0 = 1 - r0/a and e sin E0 = r0.v0 / sqrt(mu a), E0 the eccentric anomaly at t = 0.
        self._ec = 1.0 - r0 / a
        self._es = dot3(self.r0_eci_m, self.v0_eci_m_s) / math.sqrt(mu * a)
        self.eccentricity = math.hypot(self._ec, self._es)
        self._ecc_anom0 = math.atan2(self._es, self._ec)
        self._mean_anom0 = self._ecc_anom0 - self._es  # Kepler's equation at t = 0

    def state_eci(self, t_s):
        """Position [m] and velocity [m/s] in ECI at ``t_s`` (N,) seconds: (N, 3) each."""
        a, n, r0 = self.semi_major_axis_m, self.mean_motion_rad_s, self.r0_m
        ecc_anom = solve_kepler(self._mean_anom0 + n * np.asarray(t_s, dtype=float),
                                self.eccentricity)
        d_e = ecc_anom - self._ecc_anom0
        c, s = np.cos(d_e), np.sin(d_e)
        one_minus_c = 1.0 - c
        r_over_a = 1.0 - self._ec * c + self._es * s  # |r| / a
        f = 1.0 - (a / r0) * one_minus_c
        g = ((r0 / a) * s + self._es * one_minus_c) / n
        f_dot = -(n * a / r0) * s / r_over_a  # -sqrt(mu a) sin dE / (r r0)
        g_dot = 1.0 - one_minus_c / r_over_a
        r = np.multiply.outer(f, self.r0_eci_m) + np.multiply.outer(g, self.v0_eci_m_s)
        v = np.multiply.outer(f_dot, self.r0_eci_m) + np.multiply.outer(g_dot, self.v0_eci_m_s)
        return r, v


class Sgp4Orbit:
    """The orbit of a two-line element set, propagated by SGP4 (optional: the ``sgp4`` package).

    SGP4 as revised by Vallado, Crawford, Hujsak and Kelso, "Revisiting
    Spacetrack Report #3", AIAA 2006-6753, in Brandon Rhodes's ``sgp4``
    package, with the WGS 72 constants the element sets are fitted with. Its
    output frame, TEME, is taken as this project's ECI (mean equator and
    equinox of date): the two differ by the nutation, under 0.005 deg (about
    0.6 km along a low orbit).

    Parameters
    ----------
    line1, line2 : str
        The two lines of the element set.
    epoch_jd : float
        Julian date (UTC) of the onboard t = 0 (need not be the set's epoch).
    """

    def __init__(self, line1: str, line2: str, epoch_jd: float):
        try:
            from sgp4.api import SGP4_ERRORS, Satrec
        except ImportError as err:
            raise ImportError("an orbit from a TLE needs the optional sgp4 package "
                              "(pip install sgp4)") from err
        self._errors = SGP4_ERRORS
        try:
            self._sat = Satrec.twoline2rv(line1, line2)
        except (TypeError, ValueError) as err:
            reject(_SECTION, "tle", (line1, line2), f"a two-line element set ({err})")
        if self._sat.error:
            reject(_SECTION, "tle", (line1, line2),
                   f"a two-line element set SGP4 can start ({SGP4_ERRORS[self._sat.error]})")
        self._jd_whole = float(math.floor(epoch_jd))
        self._jd_fraction = float(epoch_jd) - self._jd_whole

    def state_eci(self, t_s):
        """Position [m] and velocity [m/s] (TEME, as ECI) at ``t_s`` (N,) seconds: (N, 3) each."""
        t = np.asarray(t_s, dtype=float)
        err, r_km, v_km_s = self._sat.sgp4_array(np.full(t.shape, self._jd_whole),
                                                 self._jd_fraction + t / SECONDS_PER_DAY)
        if np.any(err):
            bad = int(np.flatnonzero(err)[0])
            raise RuntimeError(f"SGP4 failed at t = {t[bad]!r} s: {self._errors[int(err[bad])]}")
        return 1e3 * r_km, 1e3 * v_km_s


# ---------------------------------------------------------------- the onboard ephemeris


def _shown(value):
    """An array as a list, so that the error message stays on one line."""
    return value.tolist() if isinstance(value, np.ndarray) else value


def _as_floats(value) -> np.ndarray | None:
    """``value`` as a float array, or None when it is not numbers."""
    try:
        return np.array(value, dtype=float)
    except (TypeError, ValueError):
        return None


def _check_vector(name: str, value, expected: str) -> np.ndarray:
    v = _as_floats(value)
    if v is None or v.shape != (3,) or not np.all(np.isfinite(v)):
        reject(_SECTION, name, _shown(value), expected)
    return v


def _check_table(g_nt, h_nt) -> tuple[np.ndarray, np.ndarray]:
    tables = []
    for name, value in (("g_nt", g_nt), ("h_nt", h_nt)):
        t = _as_floats(value)
        if (t is None or t.ndim != 2 or t.shape[0] != t.shape[1] or t.shape[0] < 2
                or not np.all(np.isfinite(t))):
            reject(_SECTION, name, _shown(value), "a finite square (n+1, n+1) table of Gauss "
                   "coefficients [nT], degree n >= 1")
        tables.append(t)
    if tables[0].shape != tables[1].shape:
        reject(_SECTION, "h_nt", _shown(h_nt), f"the shape of g_nt, {tables[0].shape}")
    return tables[0], tables[1]


class OnboardEphemeris:
    """The flight software's orbit, field, Sun, eclipse and orbit frame at onboard times.

    Parameters
    ----------
    epoch_jd : float
        Julian date (UTC) of t = 0 and of the uploaded state, 1950 to 2050.
    r0_eci_m, v0_eci_m_s : array-like (3,)
        The uploaded state vector in ECI at the epoch [m], [m/s]: above the
        Earth's surface and bound (elliptic).
    g_nt, h_nt : array-like (n+1, n+1)
        The onboard field's Schmidt semi-normalised Gauss coefficients [nT]
        (``g_nt[n, m]``), reference radius 6371.2 km, fixed for the run.
    control_period_s : float
        The control grid: step k is at t = k ``control_period_s`` [s], > 0.
    chunk : int
        Control steps computed at a time by ``row``.

    ``rows`` holds the current chunk, keyed as ``at_times`` returns it, plus
    ``t_s``; ``row(t)`` gives time t's row in it.
    """

    def __init__(self, epoch_jd: float, r0_eci_m, v0_eci_m_s, g_nt, h_nt,
                 control_period_s: float, chunk: int = 4096):
        if not (is_real(epoch_jd) and JD_SUN_VALID[0] <= epoch_jd <= JD_SUN_VALID[1]):
            reject(_SECTION, "epoch_jd", epoch_jd, "a Julian date from 2433282.5 to 2469807.5 "
                   "(1950 to 2050, where the low-precision Sun holds)")
        r0 = _check_vector("r0_eci_m", r0_eci_m, "a finite ECI position (3,) [m]")
        v0 = _check_vector("v0_eci_m_s", v0_eci_m_s, "a finite ECI velocity (3,) [m/s]")
        if not norm3(r0) > R_EARTH_EQ_M:
            reject(_SECTION, "r0_eci_m", _shown(r0_eci_m),
                   f"a position above the Earth's surface, |r| > {R_EARTH_EQ_M:.0f} m")
        v_escape = math.sqrt(2.0 * MU_EARTH_M3_S2 / norm3(r0))
        if not norm3(v0) < v_escape:
            reject(_SECTION, "v0_eci_m_s", _shown(v0_eci_m_s),
                   f"a bound (elliptic) orbit, |v| < escape speed {v_escape:.1f} m/s")
        if not norm3(np.cross(r0, v0)) > 1e-9 * norm3(r0) * norm3(v0):
            reject(_SECTION, "v0_eci_m_s", _shown(v0_eci_m_s), "a velocity not along r0 (the orbit "
                   "frame needs an orbit normal)")
        if not (is_real(control_period_s) and control_period_s > 0.0):
            reject(_SECTION, "control_period_s", control_period_s, "a finite period > 0 s")
        if not (isinstance(chunk, int) and not isinstance(chunk, bool) and chunk >= 1):
            reject(_SECTION, "chunk", chunk, "an integer >= 1")
        self.g_nt, self.h_nt = _check_table(g_nt, h_nt)
        self.epoch_jd = float(epoch_jd)
        self.orbit = KeplerOrbit(r0, v0)
        self.gmst0_rad = float(gmst_rad(self.epoch_jd))
        self.control_period_s = float(control_period_s)
        self.chunk = chunk
        self.rows: dict[str, np.ndarray] = {}
        self._start_s = 0.0  # time of row 0 of the current chunk [s]
        self._n_rows = 0

    @classmethod
    def from_tle(cls, epoch_jd: float, line1: str, line2: str, g_nt, h_nt,
                 control_period_s: float, chunk: int = 4096) -> OnboardEphemeris:
        """The ephemeris with its orbit from a two-line element set by SGP4 (``Sgp4Orbit``).

        Needs the optional ``sgp4`` package. The other arguments are as for the
        constructor; the uploaded state is SGP4's at the epoch.
        """
        if not is_real(epoch_jd):
            reject(_SECTION, "epoch_jd", epoch_jd, "a finite Julian date")
        orbit = Sgp4Orbit(line1, line2, epoch_jd)
        r0, v0 = orbit.state_eci(np.zeros(1))
        eph = cls(epoch_jd, r0[0], v0[0], g_nt, h_nt, control_period_s, chunk)
        eph.orbit = orbit
        return eph

    def field_eci_t(self, r_eci_m: np.ndarray, t_s: np.ndarray) -> np.ndarray:
        """The onboard field [T] in ECI at positions (N, 3) [m] and onboard times (N,) [s].

        The position is turned to ECEF by theta = GMST(epoch) + omega_E t, the
        coefficient table synthesised there, and the field turned back.
        """
        theta = self.gmst0_rad + OMEGA_EARTH_RAD_S * np.asarray(t_s, dtype=float)
        c, s = np.cos(theta), np.sin(theta)
        x, y = r_eci_m[:, 0], r_eci_m[:, 1]
        r_ecef = np.stack([c * x + s * y, c * y - s * x, r_eci_m[:, 2]], axis=1)
        b = field_ecef_t(r_ecef, self.g_nt, self.h_nt)
        return np.stack([c * b[:, 0] - s * b[:, 1], s * b[:, 0] + c * b[:, 1], b[:, 2]], axis=1)

    def at_times(self, t_s: np.ndarray) -> dict[str, np.ndarray]:
        """The onboard models at onboard times ``t_s`` (N,) [s], arrays with leading axis N.

        Keys: ``r_eci_m`` [m], ``v_eci_m_s`` [m/s], ``b_eci_t`` [T], ``sun_eci``
        (unit), ``eclipse`` (bool), ``rot_oi`` (O to ECI, (N, 3, 3)),
        ``q_oi_wxyz`` and ``omega_oi_eci_rad_s`` [rad/s, ECI].
        """
        t = np.asarray(t_s, dtype=float)
        if t.ndim != 1 or not np.all(np.isfinite(t)):
            reject(_SECTION, "t_s", _shown(t_s), "a finite 1-D array of onboard times [s]")
        r, v = self.orbit.state_eci(t)
        sun = sun_direction_eci(self.epoch_jd + t / SECONDS_PER_DAY)
        rot_oi = rot_orbit_to_eci(r, v)
        return {
            "r_eci_m": r, "v_eci_m_s": v, "b_eci_t": self.field_eci_t(r, t), "sun_eci": sun,
            "eclipse": in_eclipse_cylindrical(r, sun), "rot_oi": rot_oi,
            "q_oi_wxyz": matrix_to_quat_wxyz(rot_oi),
            "omega_oi_eci_rad_s": omega_orbit_eci_rad_s(r, v),
        }

    def row(self, t_s: float) -> int:
        """Row of onboard time ``t_s`` [s] in ``rows``, computing a new chunk when due.

        On the control grid (t = k T) the chunk holds steps k - k mod chunk
        onward, as the truth's environment does; any other time gets a chunk
        of its own starting at t. A row is returned only if its time is within
        ``TIME_TOLERANCE_S`` of ``t_s``.
        """
        x = (t_s - self._start_s) / self.control_period_s + 0.5  # NaN fails both tests below
        if 0.0 <= x < self._n_rows:
            i = int(x)
            if abs(t_s - self._start_s - i * self.control_period_s) <= TIME_TOLERANCE_S:
                return i
        return self._compute_chunk(t_s)

    def _compute_chunk(self, t_s: float) -> int:
        """Fill ``rows`` with the chunk that holds ``t_s`` and return its row."""
        if not is_real(t_s):
            reject(_SECTION, "t_s", t_s, "a finite onboard time [s]")
        period = self.control_period_s
        k = round(t_s / period)
        if abs(t_s - k * period) <= TIME_TOLERANCE_S:  # on the grid
            start = k - k % self.chunk
            times = period * np.arange(start, start + self.chunk, dtype=float)
        else:
            times = t_s + period * np.arange(self.chunk, dtype=float)
        self.rows = self.at_times(times)
        self.rows["t_s"] = times
        self._start_s, self._n_rows = float(times[0]), self.chunk
        return round((t_s - self._start_s) / period)
