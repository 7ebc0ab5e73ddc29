"""The astrodynamics both the flight software and the simulation's truth compute alike.

One implementation of each, for the onboard ephemeris (``controllers.ephemeris``)
and the truth models (``aosat_mj.truth.environment``, ``aosat_mj.truth.orbit``): the IAU-82
Greenwich mean sidereal time, the cylindrical shadow, the orbit frame O and its
rate, Kepler's equation and the rotation matrix's quaternion. What differs between
the two sides by design (the truth's Sun against the onboard low-precision Sun,
the truth's field against the onboard table) stays on its side.

Frames: ECI is the mean equator and equinox of date; the orbit frame O has
o3 = -r/|r| (nadir), o2 = -(r x v)/|r x v| (negative orbit normal) and
o1 = o2 x o3 (along-track).

Sources: Vallado, *Fundamentals of Astrodynamics and Applications*, 4th ed. (2013)
(IAU-82 GMST, Eq. 3-47; the cylindrical shadow, section 5.3; Kepler's equation,
Algorithm 2); Shepperd, "Quaternion from rotation matrix", J. Guidance and Control
1(3), 1978.
"""

from __future__ import annotations

import math

import numpy as np

from controllers import elementwise

MU_EARTH_M3_S2 = 3.986004418e14  # [m^3/s^2] Earth GM, WGS 84
R_EARTH_EQ_M = 6378.137e3  # [m] equatorial radius, WGS 84
OMEGA_EARTH_RAD_S = 7.2921158553e-5  # [rad/s] Earth rotation rate, Vallado (2013)
JD_J2000 = 2451545.0  # [day] Julian date of J2000.0
SECONDS_PER_DAY = 86400.0  # [s]

_TWO_PI = 2.0 * math.pi


def gmst_rad(jd_ut1):
    """Greenwich mean sidereal time [rad] in [0, 2 pi), float or ndarray like ``jd_ut1``.

    IAU-82 formula in seconds of time (Vallado 2013, Eq. 3-47):
    67310.54841 + (876600 h + 8640184.812866) T + 0.093104 T^2 - 6.2e-6 T^3,
    T in Julian centuries of UT1 since J2000.0. ``jd_ut1``: Julian date, UT1
    (UTC, within 0.9 s of it, turns the Earth by under 0.004 deg) [day].
    """
    t = (np.asarray(jd_ut1, dtype=float) - JD_J2000) / 36525.0
    seconds = (67310.54841 + (876600.0 * 3600.0 + 8640184.812866) * t
               + 0.093104 * t * t - 6.2e-6 * elementwise.cube(t))
    return (np.mod(seconds, SECONDS_PER_DAY) * (_TWO_PI / SECONDS_PER_DAY))[()]


def in_eclipse_cylindrical(r_eci_m, s_hat_eci):
    """Whether a point is in the Earth's cylindrical shadow (no penumbra).

    In shadow when r.s < 0 (behind the Earth) and |r - (r.s) s| < R_E, inside the
    cylinder of radius R_E along the Sun line (Vallado 2013, section 5.3).

    Parameters
    ----------
    r_eci_m : array-like of shape (3,) or (N, 3)
        Position in ECI [m].
    s_hat_eci : array-like of shape (3,) or (N, 3)
        Unit vector toward the Sun, ECI.

    Returns
    -------
    bool, or ndarray of bool of shape (N,)
    """
    r = np.asarray(r_eci_m, dtype=float)
    s = np.asarray(s_hat_eci, dtype=float)
    along = np.sum(r * s, axis=-1)
    off_axis = np.linalg.norm(r - along[..., None] * s, axis=-1)
    shadow = (along < 0.0) & (off_axis < R_EARTH_EQ_M)
    return bool(shadow) if shadow.ndim == 0 else shadow


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product over the last axis, by components (np.cross costs more on many rows)."""
    ax, ay, az = a[..., 0], a[..., 1], a[..., 2]
    bx, by, bz = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx], axis=-1)


def rot_orbit_to_eci(r_eci_m, v_eci_m_s):
    """Rotation matrices (..., 3, 3) from the orbit frame O to ECI; columns o1, o2, o3.

    o3 = -r/|r|, o2 = -(r x v)/|r x v|, o1 = o2 x o3, so ``v_eci = R @ v_orbit``.
    ``r_eci_m`` [m] and ``v_eci_m_s`` [m/s] of shape (3,) or (N, 3).
    """
    r = np.asarray(r_eci_m, dtype=float)
    h = _cross(r, np.asarray(v_eci_m_s, dtype=float))
    o3 = -r / np.sqrt(np.sum(r * r, axis=-1, keepdims=True))
    o2 = -h / np.sqrt(np.sum(h * h, axis=-1, keepdims=True))
    return np.stack([_cross(o2, o3), o2, o3], axis=-1)


def omega_orbit_eci_rad_s(r_eci_m, v_eci_m_s):
    """Angular velocity of O relative to ECI, in ECI [rad/s]: (r x v) / |r|^2.

    The rate of the radius direction about the fixed orbit normal; -n o2 on a
    circular orbit and exact on any Kepler orbit. Shape (3,) or (N, 3).
    """
    r = np.asarray(r_eci_m, dtype=float)
    return _cross(r, np.asarray(v_eci_m_s, dtype=float)) / np.sum(r * r, axis=-1, keepdims=True)


# Shepperd's method (1978). The ten terms of a rotation matrix R: the four 4 q_i^2
# (1 + trace and 1 + 2 R_ii - trace), then R21 - R12, R02 - R20, R10 - R01 and
# R01 + R10, R02 + R20, R12 + R21. Case k, where 4 q_k^2 is the largest, finds
# 4 q_k q from the terms _SHEPPERD_CASES[k] (w, x, y, z), so no division is by a
# small number; normalising it gives q.
_SHEPPERD_CASES = ((0, 4, 5, 6), (4, 1, 7, 8), (5, 7, 2, 9), (6, 8, 9, 3))


def _shepperd_terms(m00, m01, m02, m10, m11, m12, m20, m21, m22) -> tuple:
    """The ten terms of Shepperd's method, from floats or from arrays alike."""
    return (1.0 + m00 + m11 + m22, 1.0 + m00 - m11 - m22, 1.0 - m00 + m11 - m22, 1.0 - m00 - m11 + m22,
            m21 - m12, m02 - m20, m10 - m01, m01 + m10, m02 + m20, m12 + m21)


def matrix_to_quat_wxyz(rot: np.ndarray) -> np.ndarray:
    """Scalar-first, scalar-positive unit quaternions (N, 4) of rotation matrices (N, 3, 3).

    Shepperd's method (1978): the largest of 1 + trace and 1 + 2 R_ii - trace
    fixes which component is found from a square root, so no division is by a
    small number. The quaternion maps the frame's vectors to the reference
    frame, as ``rot`` does. ``quat_from_matrix`` is the same arithmetic on one
    matrix of floats, bit for bit.
    """
    terms = np.stack(_shepperd_terms(*(rot[:, i, j] for i in range(3) for j in range(3))), axis=1)
    which = np.argmax(terms[:, :4], axis=1)
    q = np.take_along_axis(terms, np.asarray(_SHEPPERD_CASES)[which], axis=1)
    q /= np.sqrt(np.sum(q * q, axis=1, keepdims=True))
    return q * np.where(q[:, :1] < 0.0, -1.0, 1.0)


def quat_from_matrix(rot) -> tuple[float, float, float, float]:
    """The unit quaternion (w >= 0) of one rotation matrix (3, 3: an ndarray or nested
    sequences), on Python floats: ``matrix_to_quat_wxyz``'s arithmetic without NumPy's
    cost per call (about 1 us against 37 us)."""
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = rot.tolist() if type(rot) is np.ndarray else rot
    terms = _shepperd_terms(m00, m01, m02, m10, m11, m12, m20, m21, m22)
    largest = max(terms[:4])
    i, j, k, l = _SHEPPERD_CASES[terms.index(largest)]  # the first of equal largest, as np.argmax
    w, x, y, z = terms[i], terms[j], terms[k], terms[l]
    n = math.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / n, x / n, y / n, z / n
    return (-w, -x, -y, -z) if w < 0.0 else (w, x, y, z)


def solve_kepler(mean_anomaly_rad, eccentricity, tol_rad=1e-14, max_iter=50):
    """Eccentric anomaly E [rad] in about [0, 2 pi) with E - e sin E = M mod 2 pi.

    Newton's method from Vallado's starting guess (Vallado 2013, Algorithm 2):
    M + e on the way out to apoapsis, M - e after. Vectorised: ``mean_anomaly_rad``
    (any range; reduced mod 2 pi) and ``eccentricity`` (in [0, 1), not checked
    here) broadcast together. RuntimeError when every step is not below
    ``tol_rad`` [rad] within ``max_iter`` iterations.
    """
    m = np.mod(np.asarray(mean_anomaly_rad, dtype=float), _TWO_PI)
    e = eccentricity
    ecc_anom = np.where(m < math.pi, m + e, m - e)
    for _ in range(max_iter):
        step = (ecc_anom - e * np.sin(ecc_anom) - m) / (1.0 - e * np.cos(ecc_anom))
        ecc_anom = ecc_anom - step
        if np.all(np.abs(step) < tol_rad):
            return ecc_anom
    raise RuntimeError(f"solve_kepler: no convergence to {tol_rad} rad in {max_iter} iterations")
