"""The two measured models over a leading world axis, as NumPy array code.

Same equations and the same order of operations as the shipped per-world code
(controllers/estimation/mekf.py, six states; controllers/momentum.py, the damping
law), each array carrying N worlds first. Shapes: q (N, 4) scalar first, vectors
(N, 3), P (N, 6, 6), measured directions (N, k, 3).
"""

from __future__ import annotations

import numpy as np


def qmul(p, q):
    pw, px, py, pz = np.moveaxis(p, -1, 0)
    qw, qx, qy, qz = np.moveaxis(q, -1, 0)
    return np.stack((pw * qw - px * qx - py * qy - pz * qz, pw * qx + px * qw + py * qz - pz * qy,
                     pw * qy - px * qz + py * qw + pz * qx, pw * qz + px * qy - py * qx + pz * qw), axis=-1)


def qconj(q):
    return q * np.array((1.0, -1.0, -1.0, -1.0))


def qnormalize(q):
    n = np.sqrt(np.sum(q * q, axis=-1, keepdims=True))
    return q / np.where(q[..., :1] < 0.0, -n, n)


def quat_from_rotvec(phi):
    angle = np.sqrt(np.sum(phi * phi, axis=-1, keepdims=True))
    small = angle < 1e-8
    safe = np.where(small, 1.0, angle)
    exact = np.concatenate((np.cos(0.5 * safe), np.sin(0.5 * safe) / safe * phi), axis=-1)
    series = qnormalize(np.concatenate((np.ones_like(angle), 0.5 * phi), axis=-1))
    return np.where(small, series, exact)


def rotate_inverse(q, v):
    """R(q)^T v for q (N, 4) and v (N, k, 3)."""
    w = q[:, None, :1]
    u = -q[:, None, 1:]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def tangent_rows(h):
    """e1, e2 (N, k, 3) across unit h (N, k, 3): e1 = h x a / |h x a|, a the least aligned axis."""
    hx, hy, hz = np.moveaxis(h, -1, 0)
    ax, ay, az = np.abs(hx), np.abs(hy), np.abs(hz)
    zero = np.zeros_like(hx)
    pick_x = (ax <= ay) & (ax <= az)
    pick_y = ~pick_x & (ay <= az)
    e1 = np.where(pick_x[..., None], np.stack((zero, hz, -hy), -1),
                  np.where(pick_y[..., None], np.stack((-hz, zero, hx), -1), np.stack((hy, -hx, zero), -1)))
    e1 = e1 / np.sqrt(np.sum(e1 * e1, axis=-1, keepdims=True))
    return e1, np.cross(h, e1)


def propagate(q, bias, angle, interval, omega_meas, dt):
    """One gyro sample: returns (q, angle, interval) advanced by omega_hat dt."""
    step = (omega_meas - bias) * dt
    return qnormalize(qmul(q, quat_from_rotvec(step))), angle + step, interval + dt


def transition_bias_block(omega, t):
    """Phi12 (N, 3, 3) for the mean rate omega (N, 3) over t (N,)."""
    w2 = np.sum(omega * omega, axis=-1)
    w = np.sqrt(w2)
    wt = w * t
    small = wt < 1e-3
    sw2 = np.where(small, 1.0, w2)
    sw = np.where(small, 1.0, w)
    c1 = np.where(small, 0.5 * t * t, (1.0 - np.cos(wt)) / sw2)
    c2 = np.where(small, t ** 3 / 6.0, (wt - np.sin(wt)) / (sw2 * sw))
    x, y, z = np.moveaxis(omega, -1, 0)
    return np.stack((np.stack((-t - c2 * (x * x - w2), -c1 * z - c2 * x * y, c1 * y - c2 * x * z), -1),
                     np.stack((c1 * z - c2 * x * y, -t - c2 * (y * y - w2), -c1 * x - c2 * y * z), -1),
                     np.stack((-c1 * y - c2 * x * z, c1 * x - c2 * y * z, -t - c2 * (z * z - w2)), -1)), -2)


def propagate_covariance(q_start, q, angle, t, P, sv2, su2, scale):
    """P <- Phi P Phi^T + Q_k over the interval t (N,); returns the new P (N, 6, 6)."""
    w, x, y, z = np.moveaxis(qmul(qconj(q_start), q), -1, 0)
    mean_rate = angle / t[:, None]
    r = np.stack((np.stack((1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)), -1),
                  np.stack((2 * (x * y - w * z), 1 - 2 * (x * x + z * z), 2 * (y * z + w * x)), -1),
                  np.stack((2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)), -1)), -2)
    a = np.concatenate((r, transition_bias_block(mean_rate, t)), axis=-1)
    ap = a @ P
    rate2 = np.sum(mean_rate * mean_rate, axis=-1)
    q11 = sv2 * t + su2 * t ** 3 / 3.0 + scale ** 2 * rate2 * t * t
    out = P.copy()
    eye = np.eye(3)
    out[:, :3, :3] = ap @ np.swapaxes(a, -1, -2) + q11[:, None, None] * eye
    out[:, :3, 3:] = ap[:, :, 3:] - (0.5 * su2 * t * t)[:, None, None] * eye
    out[:, 3:, 3:] += (su2 * t)[:, None, None] * eye
    out[:, 3:, :3] = np.swapaxes(out[:, :3, 3:], -1, -2)
    return out


def update(q, bias, P, b_meas, r_ref, sigma):
    """The vectors' update, k per world (b_meas, r_ref (N, k, 3), sigma (k,)); returns (q, bias, P, nis)."""
    nb = np.sqrt(np.sum(b_meas * b_meas, axis=-1))
    h = rotate_inverse(q, r_ref / np.sqrt(np.sum(r_ref * r_ref, axis=-1, keepdims=True)))
    e1, e2 = tangent_rows(h)
    y1 = np.sum(e1 * b_meas, axis=-1) / nb
    y2 = np.sum(e2 * b_meas, axis=-1) / nb
    wt = 1.0 / (sigma * sigma)
    yry = np.sum(wt * (y1 * y1 + y2 * y2), axis=-1)
    g = np.sum(wt[:, None] * (y2[..., None] * e1 - y1[..., None] * e2), axis=-2)
    j = np.sum(wt[:, None, None] * (np.eye(3) - h[..., :, None] * h[..., None, :]), axis=-3)
    m = np.linalg.inv(np.eye(3) + j @ P[:, :3, :3])
    mg = np.einsum("nik,nk->ni", m, g)
    left = P[:, :, :3]
    dx = np.einsum("nik,nk->ni", left, mg)
    nis = yry - np.sum(dx[:, :3] * g, axis=-1)
    p = P - left @ (m @ j) @ np.swapaxes(left, -1, -2)
    p = 0.5 * (p + np.swapaxes(p, -1, -2))
    return qnormalize(qmul(q, quat_from_rotvec(dx[:, :3]))), bias + dx[:, 3:6], p, nis


def momentum_damping(b_body_t, omega_body_rad_s, inertia_kgm2, k_per_s, max_dipole_am2, b2_min):
    """m = clip((k / |B|^2) (H x B), +-m_max) (N, 3); zero where the field is too weak."""
    b2 = np.sum(b_body_t * b_body_t, axis=-1)
    cross = np.cross(inertia_kgm2 * omega_body_rad_s, b_body_t)
    weak = (b2 < b2_min) | (b2 == 0.0)
    g = k_per_s / np.where(weak, 1.0, b2)
    return np.where(weak[:, None], 0.0, np.clip(g[:, None] * cross, -max_dipole_am2, max_dipole_am2))
