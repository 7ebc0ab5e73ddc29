"""Spherical-harmonic synthesis of an internal geomagnetic field, vectorised over points.

The potential of a field of internal origin, in Schmidt semi-normalised
Gauss coefficients g_n^m, h_n^m [nT] (the IGRF's form, Alken et al.,
"International Geomagnetic Reference Field: the thirteenth generation",
Earth Planets Space 73:49, 2021, Eq. 1; the same form carries IGRF-14):

    V = a sum_{n>=1} (a/r)^(n+1) sum_{m=0}^{n} (g_n^m cos m phi + h_n^m sin m phi) P_n^m(cos theta)

with a = 6371.2 km, theta the geocentric colatitude, phi the east longitude
and P_n^m the Schmidt semi-normalised associated Legendre functions (no
Condon-Shortley phase). B = -grad V, in spherical components

    B_r     =  sum (n+1) (a/r)^(n+2) sum (g cos + h sin) P_n^m
    B_theta = -sum (a/r)^(n+2) sum (g cos + h sin) dP_n^m/dtheta
    B_phi   =  sum (a/r)^(n+2) sum m (g sin - h cos) P_n^m / sin(theta)

(north X = -B_theta, east Y = B_phi, down Z = -B_r), then turned into
Earth-fixed Cartesian axes (z the rotation axis, x through Greenwich).

Free of the poles' 1/sin(theta): for m >= 1 the recursion runs on
Q_n^m = P_n^m / sin(theta), which is a polynomial in cos(theta) and
sin(theta) (P_n^m carries the factor sin^m), and the derivatives come from
sin(theta) dP_n^m/dtheta = n cos(theta) P_n^m - sqrt(n^2 - m^2) P_{n-1}^m,
which for m >= 1 reads dP_n^m/dtheta = n cos(theta) Q_n^m - sqrt(n^2 - m^2) Q_{n-1}^m
and for m = 0 is dP_n^0/dtheta = -sqrt(n (n+1) / 2) P_n^1. On the axis the
longitude is taken as 0, and the same longitude builds the basis vectors, so
the Cartesian field is the continuous limit there. The recursions are those
of the IGRF's reference synthesis (Macmillan's igrf13syn; Winch et al.,
"Geomagnetism and Schmidt quasi-normalization", Geophys. J. Int. 160, 2005).

Flight software and the truth both use this synthesis, with their own tables.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from controllers.smallmat import matmul

REFERENCE_RADIUS_M = 6371.2e3  # [m] IGRF reference sphere (not the mean radius, 6371.0 km)

# Rows of the contraction (see _weights): radial m = 0 terms; radial m >= 1 terms (times
# sin theta); theta terms n cos(theta) Q_n (times -cos theta); theta terms of Q_{n-1} (times
# a/r); phi terms; theta m = 0 terms (Q_n^1, times sin theta), split into its cos and sin halves.
_R_ONE, _R_SIN, _T_COS, _T_RATIO, _PHI, _T_M0_COS, _T_M0_SIN = range(7)
# Points per pass: the work arrays stay in cache and small enough for the allocator to
# reuse them (fresh pages cost more than the arithmetic).
_BLOCK = 384


@functools.lru_cache(maxsize=16)
def _tables(n_max: int):
    """Constants of the recursion to degree ``n_max``, on rows k(n, m) = n (n+1)/2 + m.

    The recursion runs on F_n^m = Q_n^m / c_n^m, scaled so that the Schmidt
    step Q_n^m = alpha (a/r) cos Q_{n-1}^m - beta (a/r)^2 Q_{n-2}^m, alpha =
    (2n-1)/sqrt(n^2 - m^2), beta = sqrt((n-1)^2 - m^2)/sqrt(n^2 - m^2), loses its
    first factor: c_n^m = alpha c_{n-1}^m, c_m^m = 1, and
    F_n^m = (a/r) cos F_{n-1}^m - b_n^m (a/r)^2 F_{n-2}^m, b = beta / (alpha_n alpha_{n-1}).
    Returns (n_of_k, m_of_k, c_k, [b column (n-1, 1) of degree n], sectoral
    factors sqrt(1 - 1/(2m)) for m = 0..n_max).
    """
    n_of_k = np.concatenate([np.full(n + 1, n) for n in range(n_max + 1)])
    m_of_k = np.concatenate([np.arange(n + 1) for n in range(n_max + 1)])
    c = np.ones(n_of_k.size)
    b = np.zeros(n_of_k.size)
    alpha = np.ones(n_of_k.size)
    for k, (n, m) in enumerate(zip(n_of_k, m_of_k)):
        if m < n:
            alpha[k] = (2 * n - 1) / math.sqrt(n * n - m * m)
            c[k] = alpha[k] * c[k - n]
        if m < n - 1:
            beta = math.sqrt((n - 1) ** 2 - m * m) / math.sqrt(n * n - m * m)
            b[k] = beta / (alpha[k] * alpha[k - n])
    b_columns = [b[n * (n + 1) // 2:n * (n + 1) // 2 + n - 1, None] for n in range(n_max + 1)]
    sectoral = [1.0, 1.0] + [math.sqrt(1.0 - 0.5 / m) for m in range(2, n_max + 1)]
    return n_of_k, m_of_k, c, b_columns, sectoral


@functools.lru_cache(maxsize=8)
def _weights(n_max: int, g_bytes: bytes, h_bytes: bytes) -> list[np.ndarray]:
    """Per degree n, the (7, 2 (n+1)) matrix against the rows [cos m phi F_n^m; sin m phi F_n^m].

    The tables come as bytes so that a run's one table is turned into weights once.
    Each column carries c_k (Q = c F).
    """
    size = n_max + 1
    g_nt = np.frombuffer(g_bytes).reshape(size, size)
    h_nt = np.frombuffer(h_bytes).reshape(size, size)
    n, m, c, _, _ = _tables(n_max)
    g, h, g0 = g_nt[n, m], h_nt[n, m], g_nt[n, 0]
    pad = np.zeros((1, size))
    g_up, h_up = np.vstack([g_nt, pad])[n + 1, m], np.vstack([h_nt, pad])[n + 1, m]
    tesseral = m >= 1
    root_up = np.sqrt(np.maximum((n + 1) ** 2 - m ** 2, 0)) * (tesseral & (m <= n))
    w_c = np.zeros((7, n.size))
    w_s = np.zeros((7, n.size))
    w_c[_R_ONE] = (n + 1) * g0 * (m == 0)
    w_c[_T_M0_COS] = w_s[_T_M0_SIN] = np.sqrt(0.5 * n * (n + 1)) * g0 * (m == 1)
    w_c[_R_SIN], w_s[_R_SIN] = (n + 1) * g * tesseral, (n + 1) * h * tesseral
    w_c[_T_COS], w_s[_T_COS] = n * g * tesseral, n * h * tesseral
    w_c[_PHI], w_s[_PHI] = -m * h, m * g
    w_c[_T_RATIO], w_s[_T_RATIO] = root_up * g_up, root_up * h_up
    w_c, w_s = w_c * c, w_s * c
    return [np.hstack([w_c[:, k:k + d + 1], w_s[:, k:k + d + 1]])
            for d, k in ((d, d * (d + 1) // 2) for d in range(size))]


def _block_ecef_nt(r: np.ndarray, n_max: int, weights: list[np.ndarray]) -> np.ndarray:
    """Field [nT] at the points r (B, 3) [m], ECEF."""
    _, _, _, b_columns, sectoral = _tables(n_max)
    x, y, z = r.T
    rho = np.hypot(x, y)
    radius = np.hypot(rho, z)
    ct, st, ratio = z / radius, rho / radius, REFERENCE_RADIUS_M / radius
    # On the axis the longitude is 0 (cos 1, sin 0), for the components and the basis alike.
    e_phi = np.divide(x + 1j * y, rho, out=np.ones(len(r), dtype=complex), where=rho > 0.0)
    cp, sp = e_phi.real, e_phi.imag
    # cos m phi and sin m phi, m = 0..n_max: powers of e^(i phi).
    powers = np.empty((n_max + 1, len(r)), dtype=complex)
    powers[0] = 1.0
    powers[1:] = e_phi
    np.cumprod(powers, axis=0, out=powers)
    cs = np.stack([powers.real, powers.imag])  # (2, n_max + 1, B)
    u, w, v = ct * ratio, ratio * ratio, st * ratio
    # Degree by degree: F_n (rows m = 0..n) from F_{n-1} and F_{n-2}, then its share of the sums.
    f_prev2 = None
    f_prev = w[None, :]  # (a/r)^2 P_0^0
    out = np.zeros((7, len(r)))
    for n in range(1, n_max + 1):
        f_n = np.empty((n + 1, len(r)))
        np.multiply(f_prev, u, out=f_n[:n])
        if n >= 2:
            f_n[:n - 1] -= b_columns[n] * (w * f_prev2)
        # Sectoral term, divided by sin(theta): Q_1^1 = (a/r)^3.
        np.multiply(v if n > 1 else ratio, f_prev[n - 1], out=f_n[n])
        if n > 1:
            f_n[n] *= sectoral[n]
        out += matmul(weights[n], (cs[:, :n + 1] * f_n).reshape(2 * n + 2, -1))
        f_prev2, f_prev = f_prev[:n], f_n
    b_r = out[_R_ONE] + st * out[_R_SIN]
    b_theta = (ratio * out[_T_RATIO] - ct * out[_T_COS]
               + st * (cp * out[_T_M0_COS] + sp * out[_T_M0_SIN]))
    b_phi = out[_PHI]
    # e_r = (st cp, st sp, ct), e_theta = (ct cp, ct sp, -st), e_phi = (-sp, cp, 0).
    horizontal = st * b_r + ct * b_theta
    return np.stack([cp * horizontal - sp * b_phi, sp * horizontal + cp * b_phi,
                     ct * b_r - st * b_theta], axis=-1)


def field_ecef_t(r_ecef_m, g_nt, h_nt) -> np.ndarray:
    """Internal geomagnetic field B = -grad V [T] in Earth-fixed Cartesian axes.

    Parameters
    ----------
    r_ecef_m : ndarray of shape (3,) or (N, 3)
        Geocentric position, Earth-fixed axes (z the rotation axis, x through
        Greenwich) [m]; not the origin.
    g_nt, h_nt : ndarray of shape (n_max + 1, n_max + 1)
        Schmidt semi-normalised Gauss coefficients [nT], indexed [n, m]; the
        degree is ``shape[0] - 1`` >= 1. Row 0, the upper triangle (m > n)
        and h[n, 0] are not read.

    Returns
    -------
    ndarray, shape of ``r_ecef_m``
        Field in the same axes [T].

    Cost at degree 13: about 1.3 us a point for N in the thousands (5.4 ms
    for 4096), about 0.23 ms for one point (some 200 NumPy calls a pass of
    up to 384 points); at degree 1 about 0.3 us a point.
    """
    g = np.ascontiguousarray(g_nt, dtype=float)
    h = np.ascontiguousarray(h_nt, dtype=float)
    n_max = g.shape[0] - 1
    if g.ndim != 2 or g.shape != (n_max + 1, n_max + 1) or h.shape != g.shape or n_max < 1:
        raise ValueError(f"g_nt, h_nt of shapes {g.shape}, {h.shape} are not allowed: "
                         "expected two equal square tables (n_max + 1, n_max + 1), n_max >= 1")
    weights = _weights(n_max, g.tobytes(), h.tobytes())
    r = np.asarray(r_ecef_m, dtype=float)
    points = r.reshape(-1, 3)
    b_nt = np.empty_like(points)
    for start in range(0, len(points), _BLOCK):
        b_nt[start:start + _BLOCK] = _block_ecef_nt(points[start:start + _BLOCK], n_max, weights)
    return (1e-9 * b_nt).reshape(r.shape)
