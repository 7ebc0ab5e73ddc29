"""A time-correlated error of a measured direction, carried in the MEKF as three more states.

The field the magnetometer measures departs from the onboard model by errors that
last: the onboard table's truncation and the orbit's drift (both functions of the
position), the magnetometer's bias and misalignment, the coils' residual field.
Updated once a second as white noise, they are averaged as if independent, and the
filter reports an attitude many times better than it is. The textbook remedy for
coloured measurement noise is to carry it as states (Brown and Hwang, *Introduction
to Random Signals and Applied Kalman Filtering*, 4th ed., 2012, state augmentation
for a Gauss-Markov measurement error; Bryson and Henrikson, "Estimation using sampled
data containing sequentially correlated noise", Journal of Spacecraft and Rockets,
1968).

Model: the measured unit vector is b = h + e_perp + v, with h = A r the predicted
direction, v white (sigma_w per axis across the line of sight) and e (3, body axes,
[rad] as a small turn of the direction) a first-order Gauss-Markov process of
steady-state sigma s and correlation time tau:

    e(t + T) = phi e(t) + w,  phi = exp(-T / tau - |omega| T / theta),  Cov(w) = s^2 (1 - phi^2) I,

decorrelated by time and, with a correlation turn theta > 0, by the body's turn |omega| T:
the part of the error fixed in inertial space (the model's) turns in body axes as the
body does, so in a 1 rpm spin it changes within seconds, while in nominal pointing it
lasts.

Only e's components across h are seen: in the tangent basis (e1, e2, h) the residual
rows are y = (e1 . b, e2 . b) less (e1 . e_hat, e2 . e_hat), with H = [[-e2^T, 0, e1^T],
[e1^T, 0, e2^T]] over (dtheta, ..., de). Here e moves h by itself, as a bias over the
field's strength does. A sensor's mounting is another kind: a constant turn m of its axes,
b = h + m x h + v, whose residual is (e1 . b, e2 . b) less (m_hat . e2, -m_hat . e1) and
whose columns of H are the attitude's with their sign turned, (e2^T, -e1^T)
(``measurements.measurement_model``, the MEKF's ``mounting_sigmas``). The two agree for
one h; they part as h moves in body axes, where a mounting stays one turn and no one
displacement describes it. Body axes suit the errors fixed to the bus
(the magnetometer's bias and mounting, the coils); the model's errors move with the
position, at the orbit's pace, which tau describes, and turn in body axes with the body,
which theta describes.
"""

from __future__ import annotations

import math

import numpy as np

from controllers.smallmat import matmul, weighted_sum


def gauss_markov_decay(p: np.ndarray, estimate, first: int, sigma: float, lag: float) -> tuple:
    """Propagate the error states at ``first`` of covariance ``p`` (n, n, in place), as many as
    ``estimate`` has, by ``lag`` correlation lengths (T / tau for a time T), phi = exp(-lag).

    Returns the decayed estimate (a tuple of floats). The states are measurement errors: nothing else
    in the transition couples to them, so their rows and columns scale by phi alone.
    """
    phi = math.exp(-lag)
    s = slice(first, first + len(estimate))
    p[s, :] *= phi
    p[:, s] *= phi
    q = sigma * sigma * (1.0 - phi * phi)
    for i in range(first, first + len(estimate)):
        p[i, i] += q
    return tuple(phi * v for v in estimate)


def kalman_update(p: np.ndarray, h: np.ndarray, y: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """The textbook update: (dx (n,), P+ (n, n), NIS) for residual y (m,), H (m, n) and R (m, m).

    K = P H^T S^-1 with S = H P H^T + R; P+ = P - K S K^T = P - (P H^T) S^-1 (P H^T)^T,
    symmetrised; NIS = y^T S^-1 y. S^-1 by its Cholesky factor, written out (no LAPACK or
    BLAS call: the same bits on every CPU, as ``controllers.smallmat``'s). An S that is not
    positive definite (a reading that is not finite) gives NaN throughout, as the
    three-dimensional update does, for the filter's health check to call a divergence.
    """
    ph = matmul(p, np.ascontiguousarray(h.T))  # (n, m)
    s = (matmul(h, ph) + r).tolist()
    m = len(s)
    low = [[0.0] * m for _ in range(m)]  # S = L L^T
    for j in range(m):
        row = low[j]
        for i in range(j, m):
            acc = s[i][j]
            for k in range(j):
                acc -= low[i][k] * row[k]
            if i == j:
                if not acc > 0.0:  # not finite, or not positive definite: the health check's to flag
                    n = p.shape[0]
                    return np.full(n, math.nan), np.full((n, n), math.nan), math.nan
                row[j] = math.sqrt(acc)
            else:
                low[i][j] = acc / row[j]
    y = np.array(y, dtype=float)
    # [(P H^T)^T | y] (m, n + 1), solved in place into [K^T | S^-1 y] by L w = b, then L^T x = w.
    b = np.column_stack((ph.T, y))
    for i in range(m):
        for k in range(i):
            b[i] -= low[i][k] * b[k]
        b[i] /= low[i][i]
    for i in reversed(range(m)):
        for k in range(i + 1, m):
            b[i] -= low[k][i] * b[k]
        b[i] /= low[i][i]
    kt, z = b[:, :-1], b[:, -1].tolist()
    dx = weighted_sum(y, kt)
    out = p - matmul(ph, kt)
    nis = 0.0
    for a, c in zip(y.tolist(), z):
        nis += a * c
    return dx, 0.5 * (out + out.T), nis
