"""Quaternion arithmetic on Python floats, for the estimators (scalar first, w x y z).

A unit quaternion q maps body vectors to the reference frame, v_ref = R(q) v_body,
and R(p q) = R(p) R(q) (Hamilton product, as MuJoCo's ``mju_mulQuat``). These
run every control step, where NumPy on 3- and 4-vectors costs more than the
arithmetic, so they take and return tuples of floats.
"""

from __future__ import annotations

import math

import numpy as np

from controllers.astrodynamics import quat_from_matrix  # noqa: F401  (re-exported: Shepperd's method, once)


def qmul(p, q) -> tuple[float, float, float, float]:
    """Hamilton product p q."""
    pw, px, py, pz = p
    qw, qx, qy, qz = q
    return (pw * qw - px * qx - py * qy - pz * qz,
            pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx,
            pw * qz + px * qy - py * qx + pz * qw)


def qconj(q) -> tuple[float, float, float, float]:
    """Conjugate: the inverse of a unit quaternion."""
    w, x, y, z = q
    return (w, -x, -y, -z)


def qnormalize(q) -> tuple[float, float, float, float]:
    """q / |q|, with the sign chosen so that w >= 0 (q and -q are one attitude)."""
    w, x, y, z = q
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if w < 0.0:
        n = -n
    return (w / n, x / n, y / n, z / n)


def rotate(q, v) -> tuple[float, float, float]:
    """R(q) v: a body vector in the reference frame."""
    w, x, y, z = q
    vx, vy, vz = v
    # v + 2 w (u x v) + 2 u x (u x v), u the vector part.
    tx = 2.0 * (y * vz - z * vy)
    ty = 2.0 * (z * vx - x * vz)
    tz = 2.0 * (x * vy - y * vx)
    return (vx + w * tx + y * tz - z * ty,
            vy + w * ty + z * tx - x * tz,
            vz + w * tz + x * ty - y * tx)


def rotate_inverse(q, v) -> tuple[float, float, float]:
    """R(q)^T v: a reference-frame vector in body axes."""
    w, x, y, z = q
    return rotate((w, -x, -y, -z), v)


def quat_from_rotvec(phi) -> tuple[float, float, float, float]:
    """exp(phi / 2): the rotation by |phi| [rad] about phi / |phi|, exact at any angle."""
    px, py, pz = phi
    angle = math.sqrt(px * px + py * py + pz * pz)
    if angle < 1e-8:  # sin(a/2)/a = 1/2 - a^2/48: the a^2 term is below rounding here
        return qnormalize((1.0, 0.5 * px, 0.5 * py, 0.5 * pz))
    s = math.sin(0.5 * angle) / angle
    return (math.cos(0.5 * angle), s * px, s * py, s * pz)


def rotvec_from_quat(q) -> tuple[float, float, float]:
    """The rotation vector [rad] of q (angle in [0, pi]), the inverse of ``quat_from_rotvec``."""
    w, x, y, z = qnormalize(q)
    s = math.sqrt(x * x + y * y + z * z)
    if s < 1e-12:
        return (2.0 * x, 2.0 * y, 2.0 * z)
    k = 2.0 * math.atan2(s, w) / s
    return (k * x, k * y, k * z)


def matrix_from_quat(q) -> np.ndarray:
    """R(q), shape (3, 3), mapping body to reference."""
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


