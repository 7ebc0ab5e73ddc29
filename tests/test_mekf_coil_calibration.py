"""The MEKF's state for the coils' calibration error (controllers/estimation/mekf.py).

The flight software subtracts C_cal m from the magnetometer, m the dipole it commanded; what
is left is delta C_cal m, delta the calibration's relative error (and the coils' gain where
they saturate). The direction of that residual is known at every step, so one state says how
much of it there is. Drawn from the filter's own model (a Gauss-Markov delta of the filter's
sigma and correlation time), the runs must be consistent (Bar-Shalom, Li and Kirubarajan,
2001, section 5.4: the average NEES over M runs is chi-square with n M degrees of freedom
over M), and the estimate must follow the drawn truth within its 3-sigma.
"""

import math

import numpy as np
from scipy.stats import chi2

from controllers.estimation import EstimatorParams, MultiplicativeEKF
from estimation_truth import (FIELD_T, NOMINAL_RATE_RAD_S, attitude_error_body, drawn_start, fly_vectors,
                              kinematic_truth)

WHITE_RAD, SUN_RAD = math.radians(1.0), math.radians(0.5)
SIGMA, TAU_S = 0.15, 600.0  # delta: 1 sigma [-], correlation time [s] (the shipped defaults)
PARAMS = EstimatorParams(gyro_scale_sigma=0.0, sun_sensor_sigma_rad=SUN_RAD, magnetometer_sigma_rad=WHITE_RAD)
ATTITUDE_SIGMA0_RAD = math.radians(2.0)
M, DURATION_S = 40, 1800.0


def _coil_field_t(t_s: np.ndarray) -> np.ndarray:
    """(N, 3) [T] body axes: what C_cal m might be while a momentum law drives the coils,
    up to half the Earth's field, turning over minutes and off for a while each cycle."""
    on = (t_s % 400.0) < 300.0
    c = np.stack([np.sin(2 * np.pi * t_s / 300.0), np.cos(2 * np.pi * t_s / 470.0),
                  np.sin(2 * np.pi * t_s / 210.0 + 1.0)], axis=1)
    return 0.3 * FIELD_T * c * on[:, None]


def _delta(rng, n: int) -> np.ndarray:
    """(n,) delta as a Gauss-Markov sequence at steady state, 1 s apart."""
    phi = math.exp(-1.0 / TAU_S)
    d = np.empty(n)
    d[0] = SIGMA * rng.standard_normal()
    w = SIGMA * math.sqrt(1.0 - phi * phi) * rng.standard_normal(n)
    for k in range(1, n):
        d[k] = phi * d[k - 1] + w[k]
    return d


def _run(seed: int):
    """(full-state NEES (N,), delta's error (N,), delta's sigma (N,)) of one run."""
    rng = np.random.default_rng(seed)
    truth = kinematic_truth(rng, DURATION_S, 1.0, NOMINAL_RATE_RAD_S,
                            noise_density=PARAMS.gyro_noise_density_rad_s_rthz,
                            rate_random_walk=PARAMS.gyro_rate_random_walk_rad_s2_rthz,
                            bias_sigma_rad_s=PARAMS.initial_bias_sigma_rad_s, mag_sigma_rad=WHITE_RAD,
                            sun_sigma_rad=SUN_RAD)
    n = len(truth.t_s)
    coil = _coil_field_t(truth.t_s)
    delta = _delta(rng, n)
    mag = truth.mag_body_t + delta[:, None] * coil
    p0 = np.diag([ATTITUDE_SIGMA0_RAD ** 2] * 3 + [PARAMS.initial_bias_sigma_rad_s ** 2] * 3 + [SIGMA ** 2])
    f = MultiplicativeEKF(drawn_start(rng, truth, ATTITUDE_SIGMA0_RAD), (0.0, 0.0, 0.0), p0,
                          PARAMS.gyro_noise_density_rad_s_rthz, PARAMS.gyro_rate_random_walk_rad_s2_rthz,
                          coil_calibration=(SIGMA, TAU_S))
    bref = truth.b_ref_eci_t.tolist()

    def field(k):
        c = coil[k].tolist()
        return (mag[k].tolist(), bref[k], WHITE_RAD, False, c if any(c) else None)

    q_est, b_est, d_est, cov = fly_vectors(f, truth, SUN_RAD, field, lambda f: f.coil_calibration)
    bias_true = np.vstack([truth.bias_rad_s[:1], truth.bias_rad_s[:-1]])
    e = np.concatenate([attitude_error_body(q_est, truth.q_bi), bias_true - b_est, (delta - d_est)[:, None]], axis=1)
    nees = np.einsum("ni,ni->n", e, np.linalg.solve(cov, e[..., None])[..., 0])
    return nees, delta - d_est, np.sqrt(cov[:, 6, 6])


RUNS = []


def runs():
    if not RUNS:
        RUNS.extend(_run(seed) for seed in range(M))
    return RUNS


def test_carried_the_coils_calibration_leaves_the_filter_consistent():
    # 40 runs of 30 minutes: the average NEES of all seven states lies in its 95 % band at
    # least 90 % of the time (95 % expected; neighbouring seconds are correlated).
    mean = np.mean([r[0] for r in runs()], axis=0)[1:]
    lo, hi = chi2.ppf(0.025, 7 * M) / M, chi2.ppf(0.975, 7 * M) / M
    assert np.mean((mean > lo) & (mean < hi)) >= 0.90, mean.mean()


def test_the_calibration_is_learned_and_follows_the_truth_within_its_sigma():
    # While the coils drive, delta is seen: its sigma falls well below the prior's (to under
    # a third), and the error lies within 3 sigma in at least 99 % of the samples after the
    # first minute (99.7 % expected of a consistent estimate).
    err = np.array([r[1] for r in runs()])[:, 60:]
    sig = np.array([r[2] for r in runs()])[:, 60:]
    assert np.median(sig) < SIGMA / 3.0, np.median(sig)
    assert np.mean(np.abs(err) <= 3.0 * sig) >= 0.99, np.mean(np.abs(err) <= 3.0 * sig)
