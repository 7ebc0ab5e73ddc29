"""The two measured models over a leading world axis, as JAX ``jit`` of ``vmap``.

One world's equations written on small jnp arrays (the shipped per-world code's:
controllers/estimation/mekf.py, six states; controllers/momentum.py), mapped over
worlds with ``vmap`` and compiled with ``jit``, in float64. The persistent
compilation cache is on where ``JAX_COMPILATION_CACHE_DIR`` is set. Functions
return new arrays (JAX arrays are immutable). Shapes as in ``numpy_form``.
"""

from __future__ import annotations

import os

import jax
import jax.numpy as jnp

jax.config.update("jax_enable_x64", True)
if os.environ.get("JAX_COMPILATION_CACHE_DIR"):
    jax.config.update("jax_compilation_cache_dir", os.environ["JAX_COMPILATION_CACHE_DIR"])
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)


def _qmul(p, q):
    pw, px, py, pz = p
    qw, qx, qy, qz = q
    return jnp.stack((pw * qw - px * qx - py * qy - pz * qz, pw * qx + px * qw + py * qz - pz * qy,
                      pw * qy - px * qz + py * qw + pz * qx, pw * qz + px * qy - py * qx + pz * qw))


def _qnormalize(q):
    n = jnp.sqrt(jnp.sum(q * q))
    return q / jnp.where(q[0] < 0.0, -n, n)


def _quat_from_rotvec(phi):
    angle = jnp.sqrt(jnp.sum(phi * phi))
    small = angle < 1e-8
    safe = jnp.where(small, 1.0, angle)
    exact = jnp.concatenate((jnp.cos(0.5 * safe)[None], jnp.sin(0.5 * safe) / safe * phi))
    series = _qnormalize(jnp.concatenate((jnp.ones(1), 0.5 * phi)))
    return jnp.where(small, series, exact)


def _propagate(q, bias, angle, interval, omega_meas, dt):
    step = (omega_meas - bias) * dt
    return _qnormalize(_qmul(q, _quat_from_rotvec(step))), angle + step, interval + dt


def _phi12(omega, t):
    w2 = jnp.sum(omega * omega)
    wt = jnp.sqrt(w2) * t
    small = wt < 1e-3
    sw2 = jnp.where(small, 1.0, w2)
    c1 = jnp.where(small, 0.5 * t * t, (1.0 - jnp.cos(wt)) / sw2)
    c2 = jnp.where(small, t ** 3 / 6.0, (wt - jnp.sin(wt)) / (sw2 * jnp.sqrt(sw2)))
    x, y, z = omega
    return jnp.array([[-t - c2 * (x * x - w2), -c1 * z - c2 * x * y, c1 * y - c2 * x * z],
                      [c1 * z - c2 * x * y, -t - c2 * (y * y - w2), -c1 * x - c2 * y * z],
                      [-c1 * y - c2 * x * z, c1 * x - c2 * y * z, -t - c2 * (z * z - w2)]])


def _propagate_covariance(q_start, q, angle, t, P, sv2, su2, scale):
    w, x, y, z = _qmul(q_start * jnp.array([1.0, -1.0, -1.0, -1.0]), q)
    mean_rate = angle / t
    r = jnp.array([[1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)],
                   [2 * (x * y - w * z), 1 - 2 * (x * x + z * z), 2 * (y * z + w * x)],
                   [2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)]])
    a = jnp.concatenate((r, _phi12(mean_rate, t)), axis=1)
    ap = a @ P
    q11 = sv2 * t + su2 * t ** 3 / 3.0 + scale ** 2 * jnp.sum(mean_rate * mean_rate) * t * t
    eye = jnp.eye(3)
    top = jnp.concatenate((ap @ a.T + q11 * eye, ap[:, 3:] - 0.5 * su2 * t * t * eye), axis=1)
    bottom = jnp.concatenate((top[:, 3:].T, P[3:, 3:] + su2 * t * eye), axis=1)
    return jnp.concatenate((top, bottom), axis=0)


def _tangent_rows(h):
    hx, hy, hz = h
    ax, ay, az = jnp.abs(hx), jnp.abs(hy), jnp.abs(hz)
    pick_x = (ax <= ay) & (ax <= az)
    pick_y = ~pick_x & (ay <= az)
    zero = jnp.zeros(())
    e1 = jnp.where(pick_x, jnp.stack((zero, hz, -hy)),
                   jnp.where(pick_y, jnp.stack((-hz, zero, hx)), jnp.stack((hy, -hx, zero))))
    e1 = e1 / jnp.sqrt(jnp.sum(e1 * e1))
    return e1, jnp.cross(h, e1)


def _rotate_inverse(q, v):
    u = -q[1:]
    t = 2.0 * jnp.cross(u, v)
    return v + q[0] * t + jnp.cross(u, t)


def _update(q, bias, P, b_meas, r_ref, sigma):
    def one(b, r, s):
        h = _rotate_inverse(q, r / jnp.sqrt(jnp.sum(r * r)))
        e1, e2 = _tangent_rows(h)
        nb = jnp.sqrt(jnp.sum(b * b))
        y1, y2 = jnp.dot(e1, b) / nb, jnp.dot(e2, b) / nb
        wt = 1.0 / (s * s)
        return wt * (y1 * y1 + y2 * y2), wt * (y2 * e1 - y1 * e2), wt * (jnp.eye(3) - jnp.outer(h, h))

    yry, g, j = jax.vmap(one)(b_meas, r_ref, sigma)
    yry, g, j = jnp.sum(yry), jnp.sum(g, axis=0), jnp.sum(j, axis=0)
    m = jnp.linalg.inv(jnp.eye(3) + j @ P[:3, :3])
    left = P[:, :3]
    dx = left @ (m @ g)
    nis = yry - jnp.dot(dx[:3], g)
    p = P - left @ (m @ j) @ left.T
    return _qnormalize(_qmul(q, _quat_from_rotvec(dx[:3]))), bias + dx[3:6], 0.5 * (p + p.T), nis


def _momentum_damping(b, omega, inertia, k, m_max, b2_min):
    b2 = jnp.sum(b * b)
    weak = (b2 < b2_min) | (b2 == 0.0)
    g = k / jnp.where(weak, 1.0, b2)
    return jnp.where(weak, jnp.zeros(3), jnp.clip(g * jnp.cross(inertia * omega, b), -m_max, m_max))


propagate = jax.jit(jax.vmap(_propagate, in_axes=(0, 0, 0, 0, 0, None)))
propagate_covariance = jax.jit(jax.vmap(_propagate_covariance, in_axes=(0, 0, 0, 0, 0, None, None, None)))
update = jax.jit(jax.vmap(_update, in_axes=(0, 0, 0, 0, 0, None)))
momentum_damping = jax.jit(jax.vmap(_momentum_damping, in_axes=(0, 0, None, None, None, None)))
