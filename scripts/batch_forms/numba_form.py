"""The two measured models over a leading world axis, as numba loops over worlds.

Scalar arithmetic per world, as the shipped per-world code writes it
(controllers/estimation/mekf.py, six states; controllers/momentum.py), inside
``for n in range(N)``; compiled with ``cache=True`` (no jitclass: it cannot be
cached). Arrays are updated in place. Shapes as in ``numpy_form``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

JIT = dict(cache=True, nogil=True, fastmath=False, error_model="numpy")


@njit(**JIT)
def _qmul(pw, px, py, pz, qw, qx, qy, qz):
    return (pw * qw - px * qx - py * qy - pz * qz, pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx, pw * qz + px * qy - py * qx + pz * qw)


@njit(**JIT)
def _qnormalize(w, x, y, z):
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if w < 0.0:
        n = -n
    return w / n, x / n, y / n, z / n


@njit(**JIT)
def _quat_from_rotvec(px, py, pz):
    angle = math.sqrt(px * px + py * py + pz * pz)
    if angle < 1e-8:
        return _qnormalize(1.0, 0.5 * px, 0.5 * py, 0.5 * pz)
    s = math.sin(0.5 * angle) / angle
    return math.cos(0.5 * angle), s * px, s * py, s * pz


@njit(**JIT)
def _turn(q, n, px, py, pz):
    """q[n] <- normalize(q[n] (x) exp(p / 2))."""
    dw, dx, dy, dz = _quat_from_rotvec(px, py, pz)
    w, x, y, z = _qmul(q[n, 0], q[n, 1], q[n, 2], q[n, 3], dw, dx, dy, dz)
    q[n, 0], q[n, 1], q[n, 2], q[n, 3] = _qnormalize(w, x, y, z)


@njit(**JIT)
def propagate(q, bias, angle, interval, omega_meas, dt):
    for n in range(q.shape[0]):
        px = (omega_meas[n, 0] - bias[n, 0]) * dt
        py = (omega_meas[n, 1] - bias[n, 1]) * dt
        pz = (omega_meas[n, 2] - bias[n, 2]) * dt
        angle[n, 0] += px
        angle[n, 1] += py
        angle[n, 2] += pz
        interval[n] += dt
        _turn(q, n, px, py, pz)


@njit(**JIT)
def propagate_covariance(q_start, q, angle, interval, P, sv2, su2, scale):
    a = np.empty((3, 6))
    ap = np.empty((3, 6))
    for n in range(q.shape[0]):
        t = interval[n]
        w, x, y, z = _qmul(q_start[n, 0], -q_start[n, 1], -q_start[n, 2], -q_start[n, 3],
                           q[n, 0], q[n, 1], q[n, 2], q[n, 3])
        mx, my, mz = angle[n, 0] / t, angle[n, 1] / t, angle[n, 2] / t
        w2 = mx * mx + my * my + mz * mz
        wt = math.sqrt(w2) * t
        if wt < 1e-3:
            c1, c2 = 0.5 * t * t, t ** 3 / 6.0
        else:
            wr = math.sqrt(w2)
            c1, c2 = (1.0 - math.cos(wt)) / w2, (wt - math.sin(wt)) / (w2 * wr)
        a[0, 0], a[0, 1], a[0, 2] = 1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)
        a[1, 0], a[1, 1], a[1, 2] = 2 * (x * y - w * z), 1 - 2 * (x * x + z * z), 2 * (y * z + w * x)
        a[2, 0], a[2, 1], a[2, 2] = 2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)
        a[0, 3], a[0, 4], a[0, 5] = -t - c2 * (mx * mx - w2), -c1 * mz - c2 * mx * my, c1 * my - c2 * mx * mz
        a[1, 3], a[1, 4], a[1, 5] = c1 * mz - c2 * mx * my, -t - c2 * (my * my - w2), -c1 * mx - c2 * my * mz
        a[2, 3], a[2, 4], a[2, 5] = -c1 * my - c2 * mx * mz, c1 * mx - c2 * my * mz, -t - c2 * (mz * mz - w2)
        p = P[n]
        for i in range(3):
            for k in range(6):
                s = 0.0
                for m in range(6):
                    s += a[i, m] * p[m, k]
                ap[i, k] = s
        q11 = sv2 * t + su2 * t ** 3 / 3.0 + scale * scale * w2 * t * t
        q12, q22 = -0.5 * su2 * t * t, su2 * t
        for i in range(3):
            for k in range(3):
                s = 0.0
                for m in range(6):
                    s += ap[i, m] * a[k, m]
                p[i, k] = s + (q11 if i == k else 0.0)
            for k in range(3):
                p[i, 3 + k] = ap[i, 3 + k] + (q12 if i == k else 0.0)
            p[3 + i, 3 + i] += q22
        for i in range(3):
            for k in range(3):
                p[3 + k, i] = p[i, 3 + k]


@njit(**JIT)
def _tangent_rows(hx, hy, hz):
    ax, ay, az = abs(hx), abs(hy), abs(hz)
    if ax <= ay and ax <= az:
        ex, ey, ez = 0.0, hz, -hy
    elif ay <= az:
        ex, ey, ez = -hz, 0.0, hx
    else:
        ex, ey, ez = hy, -hx, 0.0
    n1 = math.sqrt(ex * ex + ey * ey + ez * ez)
    ex, ey, ez = ex / n1, ey / n1, ez / n1
    return ex, ey, ez, hy * ez - hz * ey, hz * ex - hx * ez, hx * ey - hy * ex


@njit(**JIT)
def update(q, bias, P, b_meas, r_ref, sigma, nis):
    j = np.empty((3, 3))
    g = np.empty(3)
    mat = np.empty((3, 3))
    mj = np.empty((3, 3))
    dx = np.empty(6)
    pn = np.empty((6, 6))
    for n in range(q.shape[0]):
        j[:] = 0.0
        g[:] = 0.0
        yry = 0.0
        w, x, y, z = q[n, 0], q[n, 1], q[n, 2], q[n, 3]
        for v in range(b_meas.shape[1]):
            bx, by, bz = b_meas[n, v, 0], b_meas[n, v, 1], b_meas[n, v, 2]
            nb = math.sqrt(bx * bx + by * by + bz * bz)
            rx, ry, rz = r_ref[n, v, 0], r_ref[n, v, 1], r_ref[n, v, 2]
            nr = math.sqrt(rx * rx + ry * ry + rz * rz)
            rx, ry, rz = rx / nr, ry / nr, rz / nr
            # R(q)^T r: v + 2 w (u x v) + 2 u x (u x v) with u = -vec(q)
            ux, uy, uz = -x, -y, -z
            tx, ty, tz = 2.0 * (uy * rz - uz * ry), 2.0 * (uz * rx - ux * rz), 2.0 * (ux * ry - uy * rx)
            hx = rx + w * tx + (uy * tz - uz * ty)
            hy = ry + w * ty + (uz * tx - ux * tz)
            hz = rz + w * tz + (ux * ty - uy * tx)
            e1x, e1y, e1z, e2x, e2y, e2z = _tangent_rows(hx, hy, hz)
            y1 = (e1x * bx + e1y * by + e1z * bz) / nb
            y2 = (e2x * bx + e2y * by + e2z * bz) / nb
            wt = 1.0 / (sigma[v] * sigma[v])
            yry += wt * (y1 * y1 + y2 * y2)
            g[0] += wt * (y2 * e1x - y1 * e2x)
            g[1] += wt * (y2 * e1y - y1 * e2y)
            g[2] += wt * (y2 * e1z - y1 * e2z)
            h = (hx, hy, hz)
            for i in range(3):
                for k in range(3):
                    j[i, k] += wt * ((1.0 if i == k else 0.0) - h[i] * h[k])
        p = P[n]
        for i in range(3):
            for k in range(3):
                mat[i, k] = (1.0 if i == k else 0.0) + j[i, 0] * p[0, k] + j[i, 1] * p[1, k] + j[i, 2] * p[2, k]
        a, b, c = mat[0, 0], mat[0, 1], mat[0, 2]
        d, e, f = mat[1, 0], mat[1, 1], mat[1, 2]
        gg, hh, ii = mat[2, 0], mat[2, 1], mat[2, 2]
        co0, co1, co2 = e * ii - f * hh, f * gg - d * ii, d * hh - e * gg
        r = 1.0 / (a * co0 + b * co1 + c * co2)
        mat[0, 0], mat[0, 1], mat[0, 2] = co0 * r, (c * hh - b * ii) * r, (b * f - c * e) * r
        mat[1, 0], mat[1, 1], mat[1, 2] = co1 * r, (a * ii - c * gg) * r, (c * d - a * f) * r
        mat[2, 0], mat[2, 1], mat[2, 2] = co2 * r, (b * gg - a * hh) * r, (a * e - b * d) * r
        mg0 = mat[0, 0] * g[0] + mat[0, 1] * g[1] + mat[0, 2] * g[2]
        mg1 = mat[1, 0] * g[0] + mat[1, 1] * g[1] + mat[1, 2] * g[2]
        mg2 = mat[2, 0] * g[0] + mat[2, 1] * g[1] + mat[2, 2] * g[2]
        for i in range(6):
            dx[i] = p[i, 0] * mg0 + p[i, 1] * mg1 + p[i, 2] * mg2
        nis[n] = yry - (dx[0] * g[0] + dx[1] * g[1] + dx[2] * g[2])
        for i in range(3):
            for k in range(3):
                mj[i, k] = mat[i, 0] * j[0, k] + mat[i, 1] * j[1, k] + mat[i, 2] * j[2, k]
        for i in range(6):  # P - P[:, :3] MJ P[:3, :] into scratch, then symmetrised
            l0, l1, l2 = p[i, 0], p[i, 1], p[i, 2]
            t0 = l0 * mj[0, 0] + l1 * mj[1, 0] + l2 * mj[2, 0]
            t1 = l0 * mj[0, 1] + l1 * mj[1, 1] + l2 * mj[2, 1]
            t2 = l0 * mj[0, 2] + l1 * mj[1, 2] + l2 * mj[2, 2]
            for k in range(6):
                pn[i, k] = p[i, k] - (t0 * p[k, 0] + t1 * p[k, 1] + t2 * p[k, 2])
        for i in range(6):
            for k in range(6):
                p[i, k] = 0.5 * (pn[i, k] + pn[k, i])
        _turn(q, n, dx[0], dx[1], dx[2])
        bias[n, 0] += dx[3]
        bias[n, 1] += dx[4]
        bias[n, 2] += dx[5]


@njit(**JIT)
def momentum_damping(b_body_t, omega_body_rad_s, inertia_kgm2, k_per_s, max_dipole_am2, b2_min, out):
    jx, jy, jz = inertia_kgm2[0], inertia_kgm2[1], inertia_kgm2[2]
    m = max_dipole_am2
    for n in range(b_body_t.shape[0]):
        bx, by, bz = b_body_t[n, 0], b_body_t[n, 1], b_body_t[n, 2]
        b2 = bx * bx + by * by + bz * bz
        if b2 < b2_min or b2 == 0.0:
            out[n, 0] = out[n, 1] = out[n, 2] = 0.0
            continue
        hx, hy, hz = jx * omega_body_rad_s[n, 0], jy * omega_body_rad_s[n, 1], jz * omega_body_rad_s[n, 2]
        g = k_per_s / b2
        out[n, 0] = min(max(g * (hy * bz - hz * by), -m), m)
        out[n, 1] = min(max(g * (hz * bx - hx * bz), -m), m)
        out[n, 2] = min(max(g * (hx * by - hy * bx), -m), m)
