"""The MEKF's measurement geometry: a direction's residual across its line of sight, a head's
covariance, and the m-dimensional model with the measurement errors' states.

A unit vector b measured in body axes of a reference r is predicted as h = A_hat r; only its
two components across h carry information, so its residual is taken in a tangent basis
(e1, e2, h), y = (e1 . b, e2 . b), with the attitude rows H = [[-e2^T], [e1^T]] (Markley and
Crassidis, *Fundamentals of Spacecraft Attitude Determination and Control*, 2014, section
6.2). A star-tracker head's attitude has R = s_c^2 (I - z z^T) + s_r^2 z z^T, z its boresight.

With the measurement errors carried as states (``mekf.py``), a direction flagged correlated
reads b = h + e + ... with e the three Gauss-Markov states (``correlated.py``), and a field
from which the flight software subtracted the coils' calibrated field c reads
b = b_true + delta c: its direction turns by delta c / |b| across the line of sight.
"""

from __future__ import annotations

import math

import numpy as np

from controllers.estimation.quaternion import qconj, qmul, rotate_inverse, rotvec_from_quat


def head_covariance(boresight_body, sigma_cross_rad: float, sigma_roll_rad: float) -> np.ndarray:
    """A star-tracker head's attitude covariance (3, 3) in body axes [rad^2]:
    R = s_c^2 (I - z z^T) + s_r^2 z z^T for a unit boresight z."""
    zz = np.outer(boresight_body, boresight_body)
    return sigma_cross_rad ** 2 * (np.eye(3) - zz) + sigma_roll_rad ** 2 * zz


def line_of_sight(q, b_meas, r_ref):
    """A measured vector's (bx, by, bz, |b|), its predicted unit direction h = A_hat r / |r| in body
    axes for the attitude q (q_bi, 4 floats), and the tangent basis e1, e2 across it
    (``tangent_rows``)."""
    bx, by, bz = b_meas
    nb = math.sqrt(bx * bx + by * by + bz * bz)
    rx, ry, rz = r_ref
    nr = math.sqrt(rx * rx + ry * ry + rz * rz)
    h = rotate_inverse(q, (rx / nr, ry / nr, rz / nr))
    e1, e2 = tangent_rows(h)
    return bx, by, bz, nb, h, e1, e2


def tangent_rows(h):
    """Unit e1, e2 across a unit predicted vector h, (e1, e2, h) right-handed: H's rows are -e2, e1."""
    hx, hy, hz = h
    ax, ay, az = abs(hx), abs(hy), abs(hz)
    # e1 = h x a / |h x a|, a the body axis least aligned with h
    if ax <= ay and ax <= az:
        e1 = (0.0, hz, -hy)
    elif ay <= az:
        e1 = (-hz, 0.0, hx)
    else:
        e1 = (hy, -hx, 0.0)
    n1 = math.sqrt(e1[0] ** 2 + e1[1] ** 2 + e1[2] ** 2)
    e1 = (e1[0] / n1, e1[1] / n1, e1[2] / n1)
    e2 = (hy * e1[2] - hz * e1[1], hz * e1[0] - hx * e1[2], hx * e1[1] - hy * e1[0])
    return e1, e2


def measurement_model(q, vectors, attitudes, n: int, correlated_at, direction_error, coil_at, coil_calibration,
                      mountings=None):
    """(H (m, n), y (m,), R (m, m)) of one time's measurements over an n-state error vector.

    Parameters
    ----------
    q : 4 floats
        The attitude estimate q_bi.
    vectors, attitudes
        As ``MultiplicativeEKF.update`` takes them.
    n : int
        The error state's size: attitude (0:3), bias (3:6), then the others.
    correlated_at : int or None
        Where the correlated direction error's three states begin; None: not carried.
    direction_error : 3 floats
        [rad] its estimate, body axes.
    coil_at : int or None
        The coils' calibration error's state; None: not carried.
    coil_calibration : float
        [-] its estimate.
    mountings : dict or None
        The sensors' mounting turns carried: ``{sensor: (first state, estimate (3 floats,
        [rad], body axes))}``. A vector whose sixth item names a sensor there takes its turn.
    """
    rows, ys, blocks = [], [], []
    ex, ey, ez = direction_error
    for b_meas, r_ref, sigma, *extra in vectors:
        bx, by, bz, nb, _, e1, e2 = line_of_sight(q, b_meas, r_ref)
        correlated = correlated_at is not None and bool(extra and extra[0])
        coil = extra[1] if coil_at is not None and len(extra) > 1 else None
        ux, uy, uz = (bx / nb - ex, by / nb - ey, bz / nb - ez) if correlated else (bx / nb, by / nb, bz / nb)
        r1, r2 = np.zeros(n), np.zeros(n)
        r1[:3], r2[:3] = (-e2[0], -e2[1], -e2[2]), e1
        if correlated:
            r1[correlated_at:correlated_at + 3], r2[correlated_at:correlated_at + 3] = e1, e2
        if coil is not None:
            cx, cy, cz = coil[0] / nb, coil[1] / nb, coil[2] / nb
            ux, uy, uz = ux - coil_calibration * cx, uy - coil_calibration * cy, uz - coil_calibration * cz
            r1[coil_at], r2[coil_at] = e1[0] * cx + e1[1] * cy + e1[2] * cz, e2[0] * cx + e2[1] * cy + e2[2] * cz
        y1, y2 = e1[0] * ux + e1[1] * uy + e1[2] * uz, e2[0] * ux + e2[1] * uy + e2[2] * uz
        mounting = mountings.get(extra[2]) if mountings and len(extra) > 2 else None
        if mounting is not None:
            # A turn m of the sensor moves h by m x h: (e1, e2) . (m x h) = (m . e2, -m . e1),
            # the attitude error's rows with their sign turned.
            at, (mx, my, mz) = mounting
            r1[at:at + 3], r2[at:at + 3] = e2, (-e1[0], -e1[1], -e1[2])
            y1, y2 = y1 - (mx * e2[0] + my * e2[1] + mz * e2[2]), y2 + (mx * e1[0] + my * e1[1] + mz * e1[2])
        ys += [y1, y2]
        rows += [r1, r2]
        blocks.append((sigma * sigma, sigma * sigma))
    for q_meas, z, sigma_cross, sigma_roll in attitudes:
        ys += list(rotvec_from_quat(qmul(qconj(q), tuple(q_meas))))
        rows += [np.eye(1, n, i)[0] for i in range(3)]
        blocks.append(head_covariance(z, sigma_cross, sigma_roll))
    m = len(ys)
    r = np.zeros((m, m))
    at = 0
    for blk in blocks:
        if isinstance(blk, tuple):  # a direction's: diagonal
            r[at, at], r[at + 1, at + 1] = blk
            at += 2
        else:
            r[at:at + 3, at:at + 3] = blk
            at += 3
    return np.array(rows), np.array(ys), r
