"""What the sensors share: validation, the mounting error (misalignment and scale factor), the coils' field.

A sensor that reads a vector v (the gyro, the magnetometer, the Sun sensor)
reads it through its mounting matrix

    M = (I + diag(s)) R_mis,    R_mis = exp([r]x)  (Rodrigues' formula),

with r the misalignment rotation vector [rad] and s the scale-factor error
per axis [-], both in body axes B. Each is a fixed value (a known
calibration residual, say) plus a 1-sigma per axis drawn once, at
construction, from the sensor's own generator: six normals (three for r,
then three for s) whatever the sigmas, none when the sensor is perfect.
The matrix is kept as nine Python floats and applied on floats: a 3x3 NumPy
product costs about 1 us, the arithmetic a fifth of that.

Sources: the misalignment and scale-factor model is the usual one of
Markley and Crassidis, *Fundamentals of Spacecraft Attitude Determination
and Control* (2014), section 4.7 (gyro "misalignment and scale factor"),
applied here to every vector sensor; the field of a point dipole is
Jackson, *Classical Electrodynamics* (3rd ed., 1999), Eq. 5.56.
"""

from __future__ import annotations

import math

import numpy as np

from aosat_mj.errors import require
from aosat_mj.limits import MAX_MISALIGNMENT_RAD, MAX_SCALE_FACTOR_ERROR
from controllers.smallmat import mat_mat3, norm3

MU0_OVER_4PI = 1e-7  # [T m / A] mu_0 / (4 pi), SI (exact before 2019; 1e-10 relative since)


IDENTITY9 = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)


def vector3(value, field_name: str, allowed: str) -> tuple[float, float, float]:
    """``value`` as three finite floats, or a ConfigError naming ``field_name``."""
    arr = np.asarray(value, dtype=float) if _is_numeric_sequence(value) else np.zeros(0)
    shown = value.tolist() if isinstance(value, np.ndarray) else value  # one line
    require(arr.shape == (3,) and bool(np.all(np.isfinite(arr))), field_name, shown, allowed)
    return tuple(arr.tolist())


def unit3(value, field_name: str) -> tuple[float, float, float]:
    """A direction given as three finite numbers, normalised; zero length is refused."""
    v = vector3(value, field_name, "a direction: three finite numbers, not all zero")
    norm = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    require(norm > 1e-12, field_name, value.tolist() if isinstance(value, np.ndarray) else value,
            "a direction: three finite numbers, not all zero")
    return (v[0] / norm, v[1] / norm, v[2] / norm)


def _is_numeric_sequence(value) -> bool:
    if isinstance(value, np.ndarray):
        return value.dtype.kind in "iuf"
    return isinstance(value, (list, tuple)) and all(
        isinstance(x, (int, float)) and not isinstance(x, bool) for x in value)


def check_real(field_name: str, value, low: float, high: float, allowed: str) -> None:
    """A finite number (not a bool) in [low, high], or a ConfigError."""
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    require(ok and low <= value <= high, field_name, value, allowed)


def check_perfect(section: str, value) -> None:
    require(isinstance(value, bool), f"{section}.perfect", value, "true or false")


def check_dt(dt_s) -> float:
    dt = float(dt_s)
    require(dt > 0.0 and math.isfinite(dt), "dt_s", dt_s, "a sample period > 0 s")
    return dt


def check_mounting(section: str, params) -> None:
    """Validate and normalise the four mounting fields of a sensor's frozen params."""
    object.__setattr__(params, "misalignment_rad", vector3(
        params.misalignment_rad, f"{section}.misalignment_rad",
        f"a rotation vector: three finite angles in [-{MAX_MISALIGNMENT_RAD:g}, {MAX_MISALIGNMENT_RAD:g}] rad"))
    object.__setattr__(params, "scale_factor_error", vector3(
        params.scale_factor_error, f"{section}.scale_factor_error",
        f"three finite scale-factor errors in (-{MAX_SCALE_FACTOR_ERROR:g}, {MAX_SCALE_FACTOR_ERROR:g})"))
    # The ranges of these and of the sigmas: aosat_mj.keys, checked with the sensor's other fields.


def rotation_matrix(rotation_vector_rad) -> np.ndarray:
    """R = exp([r]x) of a rotation vector r [rad], shape (3,) -> (3, 3) (Rodrigues' formula).

    R v turns v by |r| about r / |r| (right hand); R = I exactly for r = 0.
    """
    r = np.asarray(rotation_vector_rad, dtype=float)
    angle = norm3(r)
    if angle == 0.0:
        return np.eye(3)
    k = r / angle
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(angle) * kx + (1.0 - math.cos(angle)) * mat_mat3(kx, kx)


def mounting_matrix(misalignment_rad, scale_factor_error) -> np.ndarray:
    """M = (I + diag(s)) exp([r]x), shape (3, 3): what the sensor reads of a unit of each body axis."""
    return (1.0 + np.asarray(scale_factor_error, dtype=float))[:, None] * rotation_matrix(misalignment_rad)


def draw_mounting(params, rng: np.random.Generator) -> np.ndarray:
    """The mounting matrix of one sensor: the fixed values plus six drawn normals (none when perfect).

    Returns I exactly when perfect, or when the fixed values and the sigmas
    are all zero (the six normals are drawn all the same, so that the
    sigmas do not shift the stream of the reads that follow).
    """
    if params.perfect:
        return np.eye(3)
    z = rng.standard_normal(6)
    r = np.asarray(params.misalignment_rad) + params.misalignment_sigma_rad * z[:3]
    s = np.asarray(params.scale_factor_error) + params.scale_factor_error_sigma * z[3:]
    return mounting_matrix(r, s)


def as_floats9(matrix) -> tuple[float, ...]:
    """A (3, 3) matrix as nine Python floats, row-major (``IDENTITY9`` is the identity)."""
    return tuple(x + 0.0 for x in np.asarray(matrix, dtype=float).reshape(9).tolist())  # no -0.0


def dipole_coupling_t_per_am2(r_m) -> tuple[float, ...]:
    """Field at r of a unit point dipole at the origin, per A m^2: C = mu0/(4 pi r^3) (3 r^ r^T - I).

    Parameters
    ----------
    r_m : array_like of shape (3,)
        Position of the field point (the magnetometer) relative to the
        dipole (the coils' centre), body axes [m], not zero.

    Returns
    -------
    tuple of 9 floats
        C, row-major [T / (A m^2)]: the field is C @ m for a dipole m [A m^2]
        (Jackson 1999, Eq. 5.56). Valid where |r| is large beside the
        coils' size; nearer, it is an order of magnitude only.
    """
    r = np.asarray(r_m, dtype=float)
    dist = norm3(r) if r.shape == (3,) else math.nan
    require(r.shape == (3,) and math.isfinite(dist) and dist > 0.0, "dipole_coupling.r_m",
            r_m.tolist() if isinstance(r_m, np.ndarray) else r_m,
            "a position: three finite numbers, not all zero [m]")
    u = r / dist
    c = MU0_OVER_4PI / dist**3 * (3.0 * np.outer(u, u) - np.eye(3))
    return as_floats9(c)
