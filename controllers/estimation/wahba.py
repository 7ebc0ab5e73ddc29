"""Static attitude from vector pairs: TRIAD and Wahba's problem (q-method, SVD, QUEST).

Conventions: ``b`` are unit vectors measured in body axes, ``r`` the same
directions in the reference frame (ECI), ``w`` >= 0 their weights. Every
solver returns q_bi, scalar first with w >= 0, mapping body to reference:
r = R(q_bi) b for noise-free data. Wahba's loss (Wahba, SIAM Review 7, 1965) is

    L(R) = 1/2 sum_i w_i |r_i - R b_i|^2 = lambda_0 - q^T K q,   lambda_0 = sum_i w_i,

with Davenport's matrix, in (w, x, y, z) order,

    K = [[sigma, z^T], [z, S - sigma I]],   B = sum_i w_i r_i b_i^T,
    sigma = tr B,   S = B + B^T,   z = sum_i w_i b_i x r_i,

so the optimal quaternion is the eigenvector of K's largest eigenvalue
(Davenport's q-method; Markley and Crassidis, *Fundamentals of Spacecraft
Attitude Determination and Control*, 2014, section 5.5). K has the same
entries as Markley and Crassidis's for their passive quaternion of the
inverse rotation, so their formulas carry over unchanged.
"""

from __future__ import annotations

import math

import numpy as np

from controllers.astrodynamics import quat_from_matrix
from controllers.estimation.quaternion import matrix_from_quat, qmul, qnormalize
from controllers.smallmat import det3, dot3, inv3, mat_mat3, mat_vec3, norm3

#: [rad] TRIAD's smallest angle between the two vectors (in body and in the reference
#: frame). TRIAD's error about the first vector is the second vector's error divided
#: by sin(angle): at 1 deg a 0.5 deg Sun error becomes ~30 deg, below it the solution
#: says nothing useful, and near 0 the cross product is rounding noise.
TRIAD_MIN_ANGLE_RAD = math.radians(1.0)


class DegenerateGeometryError(ValueError):
    """The vectors are too nearly parallel for the attitude to be determined."""


def _unit(v, name: str) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    n = norm3(v) if v.shape == (3,) else math.nan
    if v.shape != (3,) or not (n > 0.0 and math.isfinite(n)):
        raise ValueError(f"{name} = {v!r} is not allowed: expected a finite nonzero 3-vector")
    return v / n


def triad(b1_body, b2_body, r1_ref, r2_ref, min_angle_rad: float = TRIAD_MIN_ANGLE_RAD):
    """TRIAD (Black 1964; Shuster and Oh 1981): the attitude from two vector pairs.

    The first pair is kept exactly (r1 = R b1); the second only fixes the rotation
    about it, so pass the more accurate pair first (the Sun before the field).

    Parameters
    ----------
    b1_body, b2_body : array_like (3,)
        Directions in body axes (normalised here).
    r1_ref, r2_ref : array_like (3,)
        The same directions in the reference frame.
    min_angle_rad : float
        Raise when the two vectors are closer than this, in either frame.

    Returns
    -------
    tuple of 4 floats
        q_bi (w, x, y, z), w >= 0.

    Raises
    ------
    DegenerateGeometryError
        When the vectors are nearly parallel (or antiparallel).
    """
    b1, b2 = _unit(b1_body, "b1_body"), _unit(b2_body, "b2_body")
    r1, r2 = _unit(r1_ref, "r1_ref"), _unit(r2_ref, "r2_ref")
    frames = []
    for name, v1, v2 in (("body", b1, b2), ("reference", r1, r2)):
        c = np.cross(v1, v2)
        sin_angle = norm3(c)
        if sin_angle < math.sin(min_angle_rad):
            angle = math.degrees(math.asin(min(sin_angle, 1.0)))
            raise DegenerateGeometryError(
                f"TRIAD: the two {name} vectors are {angle:.3g} deg from parallel, below "
                f"{math.degrees(min_angle_rad):.3g} deg: the rotation about the first is undetermined")
        t2 = c / sin_angle
        frames.append(np.column_stack((v1, t2, np.cross(v1, t2))))
    rot_bi = mat_mat3(frames[1], frames[0].T)  # maps the body triad onto the reference triad
    return quat_from_matrix(rot_bi)


def _inputs(b, r, w):
    b = np.asarray(b, dtype=float)
    r = np.asarray(r, dtype=float)
    w = np.asarray(w, dtype=float)
    n = b.shape[0] if b.ndim == 2 else 0
    if b.ndim != 2 or b.shape[1] != 3 or r.shape != b.shape or w.shape != (n,) or n < 2:
        raise ValueError(f"Wahba: b {b.shape}, r {r.shape}, w {w.shape} are not allowed: "
                         "expected b and r of shape (N, 3), w of shape (N,), N >= 2")
    if not (np.all(np.isfinite(b)) and np.all(np.isfinite(r)) and np.all(np.isfinite(w))):
        raise ValueError("Wahba: non-finite vectors or weights are not allowed")
    if np.any(w < 0.0) or not w.sum() > 0.0:
        raise ValueError(f"Wahba: w = {w!r} is not allowed: expected weights >= 0, not all 0")
    b = b / np.linalg.norm(b, axis=1, keepdims=True)
    r = r / np.linalg.norm(r, axis=1, keepdims=True)
    w = w / w.sum()  # lambda_0 = 1: the eigenvalue search starts at 1
    big = w > 0.0
    # Weighted vectors all (anti)parallel: the rotation about them is free.
    cross = np.cross(b[big][:, None, :], b[big][None, :, :])
    if not np.max(np.linalg.norm(cross, axis=-1), initial=0.0) > 1e-12:
        raise DegenerateGeometryError("Wahba: all weighted vectors are parallel: "
                                      "the rotation about them is undetermined")
    return b, r, w


def davenport_matrix(b, r, w) -> np.ndarray:
    """Davenport's K (4, 4) in (w, x, y, z) order (module docstring), with the weights as given."""
    b = np.asarray(b, float)
    r = np.asarray(r, float)
    w = np.asarray(w, float)
    bmat = _attitude_profile(b, r, w)
    sigma = float(np.trace(bmat))
    z = (w[:, None] * np.cross(b, r)).sum(axis=0)
    k = np.empty((4, 4))
    k[0, 0] = sigma
    k[0, 1:] = z
    k[1:, 0] = z
    k[1:, 1:] = bmat + bmat.T - sigma * np.eye(3)
    return k


def wahba_loss(q_bi_wxyz, b, r, w) -> float:
    """Wahba's loss 1/2 sum_i w_i |r_i - R(q) b_i|^2 (weights as given, vectors as given)."""
    q = np.asarray(q_bi_wxyz, float)
    rot = matrix_from_quat(tuple((q / np.linalg.norm(q)).tolist()))
    resid = np.asarray(r, float) - np.asarray(b, float) @ rot.T
    return 0.5 * float(np.sum(np.asarray(w, float) * np.sum(resid * resid, axis=1)))


def q_method(b, r, w):
    """Davenport's q-method: the eigenvector of K's largest eigenvalue (exact).

    Returns q_bi (w, x, y, z), w >= 0, as a tuple of floats.
    """
    b, r, w = _inputs(b, r, w)
    _, vecs = np.linalg.eigh(davenport_matrix(b, r, w))
    return qnormalize(tuple(vecs[:, -1].tolist()))


def svd_method(b, r, w):
    """Markley's SVD solution (J. Astronautical Sci. 36, 1988): R = U diag(1, 1, det U det V) V^T.

    With B = sum w_i r_i b_i^T = U S V^T, R maximises tr(R B^T), i.e. minimises
    Wahba's loss (exact). Returns q_bi (w, x, y, z), w >= 0.
    """
    b, r, w = _inputs(b, r, w)
    u, _, vt = np.linalg.svd((w[:, None] * r).T @ b)
    d = np.linalg.det(u) * np.linalg.det(vt)
    return quat_from_matrix(u @ np.diag((1.0, 1.0, d)) @ vt)


# The reference frame turned by pi about x, y, z: rotation k maps r to R_k r with
# R_k = 2 e_k e_k^T - I, quaternion (0, e_k).
_FLIPS = (None, (0.0, 1.0, 0.0, 0.0), (0.0, 0.0, 1.0, 0.0), (0.0, 0.0, 0.0, 1.0))


def _quest_unnormalised(b, r, w, max_iterations: int):
    """(gamma, x) of Shuster and Oh's QUEST, unnormalised: q ∝ (gamma, x)."""
    bmat = _attitude_profile(b, r, w)
    s = bmat + bmat.T
    sigma = float(np.trace(bmat))
    z = (w[:, None] * np.cross(b, r)).sum(axis=0)
    kappa = _trace_adj(s)
    delta = det3(s)
    sz = mat_vec3(s, z)
    a = sigma * sigma - kappa
    bb = sigma * sigma + dot3(z, z)
    c = delta + dot3(z, sz)
    d = dot3(sz, sz)
    lam = 1.0  # lambda_0 = sum w = 1: the largest eigenvalue is close below it
    for _ in range(max_iterations):
        f = ((lam * lam - (a + bb)) * lam - c) * lam + (a * bb + c * sigma - d)
        fp = (4.0 * lam * lam - 2.0 * (a + bb)) * lam - c
        step = f / fp if fp != 0.0 else 0.0
        lam -= step
        if abs(step) < 1e-15:
            break
    alpha = lam * lam - sigma * sigma + kappa
    beta = lam - sigma
    gamma = (lam + sigma) * alpha - delta
    x = alpha * z + beta * sz + mat_vec3(s, sz)
    return gamma, x


def _attitude_profile(b: np.ndarray, r: np.ndarray, w: np.ndarray) -> np.ndarray:
    """B = sum_i w_i r_i b_i^T (3, 3)."""
    return np.einsum("k,ki,kj->ij", w, r, b)


def _trace_adj(s: np.ndarray) -> float:
    """tr adj(S): the sum of the principal 2x2 minors (also for a singular S)."""
    return float(s[1, 1] * s[2, 2] - s[1, 2] * s[2, 1] + s[0, 0] * s[2, 2] - s[0, 2] * s[2, 0]
                 + s[0, 0] * s[1, 1] - s[0, 1] * s[1, 0])


def _flipped(r: np.ndarray, axis: int) -> np.ndarray:
    """R_k r = 2 e_k (e_k . r) - r for each row of r (N, 3): the half turn about axis k."""
    out = -r
    out[:, axis] = r[:, axis]
    return out


def quest(b, r, w, max_iterations: int = 20):
    """QUEST (Shuster and Oh, J. Guidance and Control 4, 1981), with sequential rotations.

    The largest eigenvalue of K by Newton-Raphson on its characteristic polynomial

        lambda^4 - (a + b) lambda^2 - c lambda + (a b + c sigma - d) = 0,
        a = sigma^2 - kappa, b = sigma^2 + z^T z, c = Delta + z^T S z, d = z^T S^2 z,
        kappa = tr adj S, Delta = det S,

    from lambda_0 = sum w, then q ∝ (gamma, x), gamma = (lambda + sigma) alpha - Delta,
    x = (alpha I + beta S + S^2) z, alpha = lambda^2 - sigma^2 + kappa, beta = lambda - sigma.
    (gamma, x) vanishes for a rotation by pi; Shuster's method of sequential rotations
    solves in the reference frame turned by pi about x, y and z as well and keeps the
    best-conditioned: |(gamma, x)| is prod_j (lambda_max - lambda_j) |q_k| in the frame
    whose turn exposes the quaternion component q_k, so the largest is the best.
    Returns q_bi (w, x, y, z), w >= 0.
    """
    b, r, w = _inputs(b, r, w)
    best = None
    for flip in _FLIPS:
        r_k = r if flip is None else _flipped(r, flip[1:].index(1.0))
        gamma, x = _quest_unnormalised(b, r_k, w, max_iterations)
        size = math.sqrt(gamma * gamma + dot3(x, x))
        if best is None or size > best[0]:
            best = (size, flip, (gamma, *x.tolist()))
    size, flip, q_k = best
    q_k = tuple(v / size for v in q_k)
    # Solved r_k = R(q_k) b with r_k = R(flip) r, so R(q) = R(flip)^T R(q_k).
    return qnormalize(q_k if flip is None else qmul((0.0, -flip[1], -flip[2], -flip[3]), q_k))


def quest_covariance(b_body, sigma_rad) -> np.ndarray:
    """Attitude-error covariance (3, 3) [rad^2], body axes, of the optimal static solution.

    Shuster's QUEST measurement model (Shuster and Oh 1981; Markley and Crassidis
    2014, section 5.5): each unit vector has an error of sigma_i [rad] about each
    axis across it, and P = [sum_i sigma_i^-2 (I - b_i b_i^T)]^-1, the inverse of
    the Fisher information, exact to first order in sigma.
    """
    b = np.asarray(b_body, float)
    b = b / np.linalg.norm(b, axis=1, keepdims=True)
    wts = 1.0 / np.asarray(sigma_rad, float) ** 2
    info = wts.sum() * np.eye(3) - np.einsum("k,ki,kj->ij", wts, b, b)
    return inv3(info)
