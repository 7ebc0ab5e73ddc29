"""Small-matrix arithmetic written out, with no BLAS or LAPACK call: the same bits on every CPU.

NumPy hands ``@``, ``np.dot``, a 1-D ``np.linalg.norm`` and every ``np.linalg``
solver to BLAS and LAPACK, and OpenBLAS picks its kernels by CPU at run time: a
3x3 product is a chain of fused multiply-adds on one machine and of separate
multiplies and adds on another, so the last bit of a run would depend on the
machine that flies it. Everything here is IEEE arithmetic in an order fixed by
the code:

- one vector or matrix on Python floats (also cheaper than a BLAS call at 3x3);
- stacks over leading axes with ``np.einsum``, whose loops are NumPy's own,
  compiled for the baseline instruction set and never dispatched to BLAS.

Shapes are given per function; matrices are row-major, ``m[i][j]`` row i, column j.
"""

from __future__ import annotations

import math

import numpy as np

# Cyclic Jacobi converges quadratically: from random 3x3 starts 4 sweeps reach the
# rounding floor and later ones rotate by exactly zero; 6 leave a margin.
_JACOBI_SWEEPS = 6
_JACOBI_PLANES = ((0, 1, 2), (0, 2, 1), (1, 2, 0))  # (p, q, the third axis)


def dot3(a, b) -> float:
    """a . b for two 3-vectors."""
    ax, ay, az = a.tolist() if type(a) is np.ndarray else a
    bx, by, bz = b.tolist() if type(b) is np.ndarray else b
    return ax * bx + ay * by + az * bz


def norm3(v) -> float:
    """|v| for a 3-vector."""
    x, y, z = v.tolist() if type(v) is np.ndarray else v
    return math.sqrt(x * x + y * y + z * z)


def mat_vec3(m: np.ndarray, v) -> np.ndarray:
    """m v for m (3, 3) and v (3,); ``m`` may be a transposed view (``mat_vec3(r.T, v)`` is r^T v)."""
    (a, b, c), (d, e, f), (g, h, i) = m.tolist()
    x, y, z = v.tolist() if type(v) is np.ndarray else v
    return np.array((a * x + b * y + c * z, d * x + e * y + f * z, g * x + h * y + i * z))


def mat_mat3(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """p q for two (3, 3) matrices."""
    rows = p.tolist()
    (q00, q01, q02), (q10, q11, q12), (q20, q21, q22) = q.tolist()
    return np.array([(a * q00 + b * q10 + c * q20, a * q01 + b * q11 + c * q21, a * q02 + b * q12 + c * q22)
                     for a, b, c in rows])


def det3(m: np.ndarray) -> float:
    """det m for m (3, 3), by cofactors of the first row."""
    (a, b, c), (d, e, f), (g, h, i) = m.tolist()
    return a * (e * i - f * h) + b * (f * g - d * i) + c * (d * h - e * g)


def inv3(m: np.ndarray) -> np.ndarray:
    """m^-1 for m (3, 3), the adjugate over the determinant; ValueError if m is singular."""
    (a, b, c), (d, e, f), (g, h, i) = m.tolist()
    co0, co1, co2 = e * i - f * h, f * g - d * i, d * h - e * g
    det = a * co0 + b * co1 + c * co2
    if det == 0.0 or not math.isfinite(det):
        raise ValueError(f"inv3: the matrix is singular (det = {det!r})")
    r = 1.0 / det
    return np.array([(co0 * r, (c * h - b * i) * r, (b * f - c * e) * r),
                     (co1 * r, (a * i - c * g) * r, (c * d - a * f) * r),
                     (co2 * r, (b * g - a * h) * r, (a * e - b * d) * r)])


def solve3(m: np.ndarray, v) -> np.ndarray:
    """x with m x = v for m (3, 3) and v (3,)."""
    return mat_vec3(inv3(m), v)


def matmul(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """p q for small matrices, (k, l) (l, n) -> (k, n), or stacks of them (..., k, l) (..., l, n)."""
    return np.einsum("...ij,...jk->...ik", p, q)


def mat_vec_rows(m: np.ndarray, v: np.ndarray) -> np.ndarray:
    """m_n v_n over leading axes: m (..., k, l), v (..., l) -> (..., k)."""
    return np.einsum("...ij,...j->...i", m, v)


def mat_t_vec_rows(m: np.ndarray, v: np.ndarray) -> np.ndarray:
    """m_n^T v_n over leading axes: m (..., l, k), v (..., l) -> (..., k)."""
    return np.einsum("...ji,...j->...i", m, v)


def sum_of_outer(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """sum_k a_k b_k^T over the second-to-last axis: a, b (..., K, 3) -> (..., 3, 3).

    As ``np.einsum("...ki,...kj->...ij", a, b)``, bit for bit, in nine contractions
    over k, which NumPy's einsum runs several times faster than the one of nine outputs.
    """
    out = np.empty((*a.shape[:-2], 3, 3))
    for i in range(3):
        for j in range(3):
            out[..., i, j] = np.einsum("...k,...k->...", a[..., i], b[..., j])
    return out


def weighted_sum(w: np.ndarray, x: np.ndarray) -> np.ndarray:
    """sum_k w_k x_k: w (K,), x (K, ...) -> (...), as ``w @ x`` without BLAS."""
    return np.einsum("k,k...->...", w, x)


def sym_eig3(s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues (ascending) and eigenvectors (as columns) of symmetric 3x3 matrices.

    ``s`` (..., 3, 3) -> values (..., 3), vectors (..., 3, 3) with
    s = V diag(values) V^T, as ``np.linalg.eigh``. The cyclic Jacobi method
    (Golub and Van Loan, Matrix Computations, 4th ed., section 8.5) with a fixed
    number of sweeps, so that each matrix of a stack is treated the same whatever
    the others are. Each eigenvector's sign is arbitrary, as LAPACK's.
    """
    a = np.array(s, dtype=float)  # a copy, rotated in place
    v = np.broadcast_to(np.eye(3), a.shape).copy()
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        for _ in range(_JACOBI_SWEEPS):
            for p, q, r in _JACOBI_PLANES:
                _jacobi_rotate(a, v, p, q, r)
    values = np.diagonal(a, axis1=-2, axis2=-1)
    order = np.argsort(values, axis=-1, kind="stable")
    values = np.take_along_axis(values, order, axis=-1)
    vectors = np.take_along_axis(v, order[..., None, :], axis=-1)
    return values, vectors


def _jacobi_rotate(a: np.ndarray, v: np.ndarray, p: int, q: int, r: int) -> None:
    """Zero a[..., p, q] by a plane rotation, a <- J^T a J and v <- v J, in place.

    Numerical Recipes (Press et al., 3rd ed., section 11.1): theta = (a_qq - a_pp) / 2 a_pq,
    t = tan of the rotation, the smaller root of t^2 + 2 theta t - 1 = 0.
    """
    apq, app, aqq = a[..., p, q], a[..., p, p], a[..., q, q]
    theta = (aqq - app) / (2.0 * apq)
    big = ~(np.abs(theta) <= 1e150)  # also where a_pq = 0 (theta inf or nan)
    th = np.where(big, 1.0, theta)
    t = np.where(big, 0.0, np.copysign(1.0, th) / (np.abs(th) + np.sqrt(th * th + 1.0)))
    # Past 1e150 the root is 1 / (2 theta) to rounding; it is 0 where a_pq is.
    t = np.where(big & (apq != 0.0), 0.5 / np.where(big, theta, 1.0), t)
    c = 1.0 / np.sqrt(t * t + 1.0)
    s = t * c
    arp, arq = a[..., r, p].copy(), a[..., r, q].copy()
    a[..., p, p] = app - t * apq
    a[..., q, q] = aqq + t * apq
    a[..., p, q] = a[..., q, p] = 0.0
    a[..., r, p] = a[..., p, r] = c * arp - s * arq
    a[..., r, q] = a[..., q, r] = s * arp + c * arq
    for k in range(3):
        vkp, vkq = v[..., k, p].copy(), v[..., k, q].copy()
        v[..., k, p] = c * vkp - s * vkq
        v[..., k, q] = s * vkp + c * vkq
