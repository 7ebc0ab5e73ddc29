"""The MEKF's correlated field-direction error (controllers/estimation/correlated.py).

A field reference whose error lasts minutes is not white noise: a filter told it is
averages it away and claims more than it knows. Carried as three Gauss-Markov states,
the same error leaves the filter consistent (Bar-Shalom, Li and Kirubarajan, 2001,
section 5.4: over M runs drawn from the filter's own prior, the average NEES at each
time is chi-square with n M degrees of freedom over M).
"""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from scipy.stats import chi2

from controllers.estimation import EstimatorParams, MultiplicativeEKF
from controllers.estimation.correlated import gauss_markov_decay
from estimation_truth import (FIELD_T, NOMINAL_RATE_RAD_S, SPIN_RATE_RAD_S, attitude_error_body,
                              drawn_start, fly_vectors, kinematic_truth)

WHITE_RAD = math.radians(1.0)  # the field's white error
CORRELATED_RAD, TAU_S = math.radians(3.0), 300.0  # its correlated error: 1 sigma per axis, time
SUN_RAD = math.radians(0.5)
PARAMS = EstimatorParams(gyro_scale_sigma=0.0, sun_sensor_sigma_rad=SUN_RAD, magnetometer_sigma_rad=WHITE_RAD)
ATTITUDE_SIGMA0_RAD = math.radians(2.0)


def test_the_m_dimensional_update_is_the_three_dimensional_one_without_a_correlated_vector():
    # With no vector flagged correlated, the correlated states are only carried: the
    # textbook update must give the push-through form's attitude and bias to 1e-9.
    rng = np.random.default_rng(3)
    a = rng.standard_normal((6, 6))
    p6 = a @ a.T * 1e-4 + np.eye(6) * 1e-6
    p9 = np.zeros((9, 9))
    p9[:6, :6], p9[6:, 6:] = p6, 1e-3 * np.eye(3)
    q = tuple(Rotation.random(random_state=rng).as_quat()[[3, 0, 1, 2]])
    vecs = [(rng.standard_normal(3).tolist(), rng.standard_normal(3).tolist(), s) for s in (0.01, 0.08)]
    plain = MultiplicativeEKF(q, (0, 0, 0), p6, 0.0, 0.0)
    carried = MultiplicativeEKF(q, (0, 0, 0), p9, 0.0, 0.0, correlated_error=(0.03, 100.0))
    assert plain.update(vecs)[0] == pytest.approx(carried.update(vecs)[0], rel=1e-10)
    np.testing.assert_allclose(carried.P[:6, :6], plain.P, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(carried.q_bi, plain.q_bi, rtol=0, atol=1e-14)
    np.testing.assert_allclose(carried.bias, plain.bias, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(carried.P[6:, 6:], 1e-3 * np.eye(3))  # untouched: not seen


def test_gauss_markov_decay_keeps_the_steady_state_and_decays_cross_terms():
    # P_ee <- phi^2 P_ee + s^2 (1 - phi^2) I, P_xe <- phi P_xe: at P_ee = s^2 I it stays there.
    p = np.eye(5) * 4.0
    p[0, 2] = p[2, 0] = 1.0
    est = gauss_markov_decay(p, (1.0, -2.0, 0.5), 2, 2.0, 50.0 / 100.0)
    phi = math.exp(-0.5)
    np.testing.assert_allclose(np.diag(p)[2:], [4.0, 4.0, 4.0], rtol=1e-15)
    assert p[0, 2] == pytest.approx(phi) and p[2, 0] == pytest.approx(phi)
    np.testing.assert_allclose(est, [phi, -2 * phi, 0.5 * phi], rtol=1e-15)


def test_the_error_decorrelates_by_time_and_by_the_body_turn():
    # phi = exp(-T / tau - |omega| T / theta) over a covariance step of T = 2 s at 0.3 rad/s.
    p0 = np.diag([1e-4] * 3 + [1e-8] * 3 + [0.5e-3] * 3)
    f = MultiplicativeEKF((1.0, 0.0, 0.0, 0.0), (0, 0, 0), p0, 0.0, 0.0, correlated_error=(0.03, 100.0, 0.5))
    f.direction_error = (0.01, 0.0, -0.02)
    for _ in range(20):
        f.propagate((0.3, 0.0, 0.0), 0.1)
    f.propagate_covariance()
    phi = math.exp(-2.0 / 100.0 - 0.3 * 2.0 / 0.5)
    np.testing.assert_allclose(np.diag(f.P)[6:], phi ** 2 * 0.5e-3 + 0.03 ** 2 * (1 - phi ** 2), rtol=1e-12)
    np.testing.assert_allclose(f.direction_error, [0.01 * phi, 0.0, -0.02 * phi], rtol=1e-12)


def _correlated_error(rng, n: int, dt_s: float) -> np.ndarray:
    """(n, 3) a first-order Gauss-Markov sequence at steady state, body axes [rad]."""
    phi = math.exp(-dt_s / TAU_S)
    e = np.empty((n, 3))
    e[0] = CORRELATED_RAD * rng.standard_normal(3)
    w = CORRELATED_RAD * math.sqrt(1.0 - phi * phi) * rng.standard_normal((n, 3))
    for k in range(1, n):
        e[k] = phi * e[k - 1] + w[k]
    return e


def _run(seed: int, omega, carried: bool, duration_s: float = 1200.0):
    """(attitude NEES (N,), full-state NEES (N,) or None): the filter told the truth either way:
    carried, as states; not, as white noise of the same variance."""
    rng = np.random.default_rng(seed)
    truth = kinematic_truth(rng, duration_s, 1.0, omega, noise_density=PARAMS.gyro_noise_density_rad_s_rthz,
                            rate_random_walk=PARAMS.gyro_rate_random_walk_rad_s2_rthz,
                            bias_sigma_rad_s=PARAMS.initial_bias_sigma_rad_s, mag_sigma_rad=WHITE_RAD,
                            sun_sigma_rad=SUN_RAD)
    n = len(truth.t_s)
    err = _correlated_error(rng, n, 1.0)
    mag = truth.mag_body_t / FIELD_T + err
    mag *= FIELD_T / np.linalg.norm(mag, axis=1, keepdims=True)
    sigma_mag = WHITE_RAD if carried else math.hypot(WHITE_RAD, CORRELATED_RAD)
    p0 = np.diag([ATTITUDE_SIGMA0_RAD ** 2] * 3 + [PARAMS.initial_bias_sigma_rad_s ** 2] * 3
                 + ([CORRELATED_RAD ** 2] * 3 if carried else []))
    f = MultiplicativeEKF(drawn_start(rng, truth, ATTITUDE_SIGMA0_RAD), (0.0, 0.0, 0.0), p0,
                          PARAMS.gyro_noise_density_rad_s_rthz, PARAMS.gyro_rate_random_walk_rad_s2_rthz,
                          correlated_error=(CORRELATED_RAD, TAU_S) if carried else None)
    bref = truth.b_ref_eci_t.tolist()
    q_est, b_est, e_est, cov = fly_vectors(
        f, truth, SUN_RAD, lambda k: (mag[k].tolist(), bref[k], sigma_mag) + ((True,) if carried else ()),
        lambda f: f.direction_error)
    d_att = attitude_error_body(q_est, truth.q_bi)
    att = np.einsum("ni,ni->n", d_att, np.linalg.solve(cov[:, :3, :3], d_att[..., None])[..., 0])
    if not carried:
        return att, None
    # The filter's bias at step k is that of the sample it propagated last.
    bias_true = np.vstack([truth.bias_rad_s[:1], truth.bias_rad_s[:-1]])
    e = np.concatenate([d_att, bias_true - b_est, err - e_est], axis=1)
    return att, np.einsum("ni,ni->n", e, np.linalg.solve(cov, e[..., None])[..., 0])


M = 40
_CACHE = {}


def runs(omega, carried: bool):
    key = (omega, carried)
    if key not in _CACHE:
        _CACHE[key] = [_run(seed, omega, carried) for seed in range(M)]
    return _CACHE[key]


@pytest.mark.parametrize("omega", [NOMINAL_RATE_RAD_S, SPIN_RATE_RAD_S], ids=["nominal", "spin"])
def test_carried_the_correlated_error_leaves_the_filter_consistent(omega):
    # 40 runs of 20 minutes, a 3 deg field error correlated over 5 minutes beside 1 deg of white:
    # the average NEES of all nine states, and of the attitude alone, lies in its 95 % band at
    # least 90 % of the time (95 % expected; neighbouring seconds are correlated).
    done = runs(omega, True)
    full = np.mean([r[1] for r in done], axis=0)[1:]
    att = np.mean([r[0] for r in done], axis=0)[1:]
    for mean, dof in ((full, 9), (att, 3)):
        lo, hi = chi2.ppf(0.025, dof * M) / M, chi2.ppf(0.975, dof * M) / M
        assert np.mean((mean > lo) & (mean < hi)) >= 0.90, (dof, mean.mean())


def test_told_it_is_white_the_same_error_makes_the_filter_claim_more_than_it_knows():
    # The control: the same truth, the filter told the correlated error is white noise of the
    # same variance. Its attitude NEES stands above the band's top most of the time.
    att = np.mean([r[0] for r in runs(NOMINAL_RATE_RAD_S, False)], axis=0)[300:]
    hi = chi2.ppf(0.975, 3 * M) / M
    assert np.mean(att > hi) > 0.5, att.mean()


def test_kalman_update_is_the_textbook_one():
    # Against the Joseph form with LAPACK's inverse (an independent route), to 1e-10 relative.
    from controllers.estimation.correlated import kalman_update
    rng = np.random.default_rng(8)
    a = rng.standard_normal((9, 9))
    p = a @ a.T * 1e-3 + np.eye(9) * 1e-6
    h = rng.standard_normal((5, 9))
    b = rng.standard_normal((5, 5))
    r = b @ b.T * 1e-3 + np.eye(5) * 1e-4
    y = rng.standard_normal(5) * 0.01
    dx, p_new, nis = kalman_update(p, h, y, r)
    s = h @ p @ h.T + r
    k = p @ h.T @ np.linalg.inv(s)
    ikh = np.eye(9) - k @ h
    np.testing.assert_allclose(p_new, ikh @ p @ ikh.T + k @ r @ k.T, rtol=1e-9, atol=1e-12 * abs(p).max())
    np.testing.assert_allclose(dx, k @ y, rtol=1e-10, atol=1e-15)
    assert nis == pytest.approx(y @ np.linalg.solve(s, y), rel=1e-10)
