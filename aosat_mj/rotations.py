"""Quaternions (scalar first, as MuJoCo's) and rotation matrices, vectorised over leading axes.

A unit quaternion q maps body vectors to the reference frame: v_ref = R(q) v_body,
and R(p q) = R(p) R(q) (MuJoCo's ``mju_mulQuat``). Rerun wants scalar-last
quaternions; ``aosat_mj.outputs.rerun_writer`` converts where a recording is written.
"""

from __future__ import annotations

import math

import numpy as np

from controllers.ephemeris import matrix_to_quat_wxyz as shepperd_quat_wxyz
from controllers.smallmat import mat_mat3
from controllers import elementwise


def quat_mul_wxyz(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Hamilton product p q of scalar-first quaternions, shape (..., 4)."""
    pw, px, py, pz = np.moveaxis(p, -1, 0)
    qw, qx, qy, qz = np.moveaxis(q, -1, 0)
    return np.stack([pw * qw - px * qx - py * qy - pz * qz,
                     pw * qx + px * qw + py * qz - pz * qy,
                     pw * qy - px * qz + py * qw + pz * qx,
                     pw * qz + px * qy - py * qx + pz * qw], axis=-1)


def quat_conj_wxyz(q: np.ndarray) -> np.ndarray:
    """Conjugate (the inverse of a unit quaternion), shape (..., 4)."""
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def quat_to_matrix_wxyz(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of unit quaternions (..., 4), mapping body to reference."""
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


def matrix_to_quat_wxyz(rot: np.ndarray) -> np.ndarray:
    """Scalar-first, scalar-positive unit quaternions of rotation matrices (..., 3, 3).

    Shepperd's method, as the flight software's ephemeris computes it (one implementation).
    """
    rot = np.asarray(rot, dtype=float)
    return shepperd_quat_wxyz(rot.reshape(-1, 3, 3)).reshape(*rot.shape[:-2], 4)


def euler321_from_matrix(rot_bo: np.ndarray) -> np.ndarray:
    """Yaw, pitch, roll [rad] (..., 3) with R_BO = Rz(yaw) Ry(pitch) Rx(roll)."""
    yaw = elementwise.arctan2(rot_bo[..., 1, 0], rot_bo[..., 0, 0])
    pitch = -elementwise.arcsin(np.clip(rot_bo[..., 2, 0], -1.0, 1.0))
    roll = elementwise.arctan2(rot_bo[..., 2, 1], rot_bo[..., 2, 2])
    return np.stack([yaw, pitch, roll], axis=-1)


def matrix_from_euler321(yaw: float, pitch: float, roll: float) -> np.ndarray:
    cy, sy, cp, sp, cr, sr = (math.cos(yaw), math.sin(yaw), math.cos(pitch), math.sin(pitch),
                              math.cos(roll), math.sin(roll))
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    return mat_mat3(mat_mat3(rz, ry), rx)


def cross3(a, b) -> np.ndarray:
    """a x b for two 3-vectors, on Python floats: np.cross costs ~20 us a call here."""
    ax, ay, az = a.tolist() if type(a) is np.ndarray else a
    bx, by, bz = b.tolist() if type(b) is np.ndarray else b
    return np.array((ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx))


def cross_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross products over the last axis of (..., 3) arrays, without np.cross's overhead
    (several times its cost on large stacks)."""
    ax, ay, az = a[..., 0], a[..., 1], a[..., 2]
    bx, by, bz = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx], axis=-1)


def quat_conj_mul_wxyz(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """conj(p) q for two quaternions (4,), scalar first, sign fixed so w >= 0.

    On Python floats: called every control step, where NumPy on 4-vectors costs more.
    """
    pw, px, py, pz = p.tolist()
    qw, qx, qy, qz = q.tolist()
    w = pw * qw + px * qx + py * qy + pz * qz
    out = [w, pw * qx - px * qw - py * qz + pz * qy, pw * qy + px * qz - py * qw - pz * qx,
           pw * qz - px * qy + py * qx - pz * qw]
    return np.array(out) if w >= 0 else -np.array(out)
