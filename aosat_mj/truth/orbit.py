"""Keplerian two-body orbit and the orbit frame O.

Frames (docs/physics.md section 2): ECI is the inertial equator-and-equinox frame
(taken as mean-of-date, see ``environment``); the orbit frame O has
o3 = -r/|r| (nadir), o2 = -(r x v)/|r x v| (negative orbit normal) and
o1 = o2 x o3 (along-track). Time ``t_s`` is seconds since the orbit epoch.

Source of the formulas: Vallado, *Fundamentals of Astrodynamics and
Applications*, 4th ed. (2013), chapter 2 (Kepler's equation, Algorithm 2;
the perifocal frame and its rotation to ECI, Algorithm 10).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from aosat_mj.constants import (  # noqa: F401 (OMEGA_EARTH_RAD_S re-exported)
    ISS_ALTITUDE_KM, ISS_INCLINATION_DEG, MU_EARTH_M3_S2, OMEGA_EARTH_RAD_S, R_EARTH_EQ_M,
)
from controllers.astrodynamics import omega_orbit_eci_rad_s, rot_orbit_to_eci  # noqa: F401 (one implementation)
from controllers.astrodynamics import solve_kepler as eccentric_anomaly
from controllers.smallmat import mat_mat3
from controllers import elementwise

_TWO_PI = 2.0 * math.pi


@dataclasses.dataclass(frozen=True)
class OrbitElements:
    """Classical orbital elements at the epoch (t = 0), angles in ECI."""

    semi_major_axis_m: float  # [m]
    eccentricity: float  # [-], 0 <= e < 1
    inclination_rad: float  # [rad]
    raan_rad: float  # [rad] right ascension of the ascending node
    arg_perigee_rad: float  # [rad]
    mean_anomaly_rad: float  # [rad] at the epoch

    def __post_init__(self):
        # Written as "not ..." so that NaN fails too.
        if not self.semi_major_axis_m > 0.0:
            raise ValueError(
                f"semi_major_axis_m = {self.semi_major_axis_m!r} m: must be > 0"
            )
        if not 0.0 <= self.eccentricity < 1.0:
            raise ValueError(
                f"eccentricity = {self.eccentricity!r}: must be in [0, 1) "
                "(closed orbits only)"
            )

    @classmethod
    def circular(
        cls,
        altitude_m: float = ISS_ALTITUDE_KM * 1e3,
        inclination_rad: float = math.radians(ISS_INCLINATION_DEG),
        raan_rad: float = 0.0,
        arg_latitude_rad: float = 0.0,
    ) -> OrbitElements:
        """Circular orbit at ``altitude_m`` above the equatorial radius.

        With e = 0 the perigee is placed at the ascending node, so the
        argument of latitude at the epoch is the mean anomaly.
        Defaults: ISS deployment, 400 km, 51.6 deg (docs/physics.md section 3).
        """
        return cls(R_EARTH_EQ_M + altitude_m, 0.0, inclination_rad, raan_rad,
                   0.0, arg_latitude_rad)


def mean_motion_rad_s(a_m):
    """Mean motion n = sqrt(mu / a^3) [rad/s] for semi-major axis ``a_m`` [m].

    Scalar or array. Source: Kepler's third law.
    """
    return np.sqrt(MU_EARTH_M3_S2 / elementwise.cube(a_m))


def orbital_period_s(a_m):
    """Orbital period 2 pi sqrt(a^3 / mu) [s] for semi-major axis ``a_m`` [m].

    Scalar or array. Source: Kepler's third law.
    """
    return _TWO_PI / mean_motion_rad_s(a_m)


def solve_kepler(mean_anomaly_rad, eccentricity, tol_rad=1e-14, max_iter=50):
    """Eccentric anomaly E [rad] from Kepler's equation E - e sin E = M.

    Newton's method (Vallado 2013, Algorithm 2), vectorised: ``mean_anomaly_rad``
    and ``eccentricity`` broadcast together. M is reduced to [0, 2 pi) for
    the iteration and the whole turns are added back, so the returned E
    satisfies E - e sin E = M for the M given.

    Parameters
    ----------
    mean_anomaly_rad : float or ndarray
        Mean anomaly M [rad], any range.
    eccentricity : float or ndarray
        Eccentricity e, 0 <= e < 1.
    tol_rad : float
        Stop when every Newton step is below this [rad].
    max_iter : int
        Iteration limit; exceeding it raises RuntimeError.

    Returns
    -------
    float or ndarray
        E [rad], shape of the broadcast inputs.
    """
    m = np.asarray(mean_anomaly_rad, dtype=float)
    e = np.asarray(eccentricity, dtype=float)
    if np.any(~((e >= 0.0) & (e < 1.0))):
        raise ValueError(f"eccentricity = {eccentricity!r}: must be in [0, 1)")
    m_reduced = np.mod(m, _TWO_PI)
    return (eccentric_anomaly(m_reduced, e, tol_rad, max_iter) + (m - m_reduced))[()]


def _rot_z(angle_rad: float) -> np.ndarray:
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _rot_x(angle_rad: float) -> np.ndarray:
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


class TwoBodyOrbit:
    """A Keplerian orbit, ready to be sampled fast at any time.

    The perifocal-to-ECI rotation and the mean motion are computed once here,
    so that ``state_eci`` can be called at the control rate for hours.

    Parameters
    ----------
    elements : OrbitElements
        Elements at the epoch, t = 0.
    """

    def __init__(self, elements: OrbitElements):
        self.elements = elements
        a, e = elements.semi_major_axis_m, elements.eccentricity
        self.mean_motion_rad_s = float(mean_motion_rad_s(a))  # [rad/s]
        self.period_s = float(orbital_period_s(a))  # [s]
        # Perifocal (P, Q, W) to ECI: ROT3(-raan) ROT1(-i) ROT3(-argp), Vallado Alg. 10.
        rot_pqw_to_eci = mat_mat3(mat_mat3(_rot_z(elements.raan_rad), _rot_x(elements.inclination_rad)),
                                  _rot_z(elements.arg_perigee_rad))
        self._p_eci, self._q_eci = rot_pqw_to_eci[:, 0], rot_pqw_to_eci[:, 1]
        self._b_m = a * math.sqrt(1.0 - e * e)  # [m] semi-minor axis

    def state_eci(self, t_s):
        """Position and velocity in ECI at ``t_s`` seconds after the epoch.

        Parameters
        ----------
        t_s : float or ndarray of shape (N,)
            Time since the epoch [s].

        Returns
        -------
        r_eci_m, v_eci_m_s : ndarray
            Position [m] and velocity [m/s] in ECI, shape (3,) or (N, 3).

        Notes
        -----
        Perifocal position a (cos E - e, sqrt(1 - e^2) sin E) and its time
        derivative, with dE/dt = n / (1 - e cos E) (Vallado 2013, chapter 2).
        """
        el = self.elements
        a, e, n = el.semi_major_axis_m, el.eccentricity, self.mean_motion_rad_s
        ecc_anom = solve_kepler(el.mean_anomaly_rad + n * np.asarray(t_s, dtype=float), e)
        cos_e, sin_e = np.cos(ecc_anom), np.sin(ecc_anom)
        e_dot = n / (1.0 - e * cos_e)
        r_eci_m = (np.multiply.outer(a * (cos_e - e), self._p_eci)
                   + np.multiply.outer(self._b_m * sin_e, self._q_eci))
        v_eci_m_s = (np.multiply.outer(-a * sin_e * e_dot, self._p_eci)
                     + np.multiply.outer(self._b_m * cos_e * e_dot, self._q_eci))
        return r_eci_m, v_eci_m_s
