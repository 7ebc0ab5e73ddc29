"""The MEKF with the gyro's sensitivity error in its state (fifteen states), on the kinematic truth.

The truth gyro reads (I + K) omega + bias + noise, K drawn with the 1 sigmas the filter
starts from: 3.3e-3 on the diagonal (scale factors, a +-1 % sensitivity read as 3 sigma)
and 5.8e-3 off it (misalignments, +-1 deg as 3 sigma). Checks:

- the transition block of K against the matrix exponential;
- with a zero prior on K the fifteen-state filter is the six-state one, to rounding;
- consistency: the run-averaged NEES (15 dof) of 50 runs in its 95 % band at nominal and
  1 rpm rates;
- observability: the spin axis's scale factor converges to the drawn truth, inside its
  3-sigma, which falls below a fifth of the prior within 10 minutes; the columns of the
  axes the body hardly turns about stay near their prior, as the theory says they must;
- what it buys: on a gyro with a scale-factor error alone, the six-state filter's bias
  error along the spin axis against the fifteen-state one's.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.linalg import expm
from scipy.stats import chi2

from controllers.estimation import EstimatorParams, MultiplicativeEKF
from controllers.estimation.mekf import transition_bias_block
from estimation_truth import NOMINAL_RATE_RAD_S, SPIN_RATE_RAD_S, run_mekf

SCALE_SIGMA, MISALIGNMENT_SIGMA = 3.3e-3, 5.8e-3
PARAMS = EstimatorParams(gyro_scale_sigma=0.0, sun_sensor_sigma_rad=math.radians(0.5),
                         magnetometer_sigma_rad=math.radians(5.0))
ATTITUDE_SIGMA0_RAD = math.radians(2.0)
M, DURATION_S = 50, 600.0


def _skew(w):
    x, y, z = w
    return np.array([[0, -z, y], [z, 0, -x], [-y, x, 0]])


def _w(w) -> np.ndarray:
    """W(w) (3, 9): K w = W(w) vec(K), K row by row."""
    out = np.zeros((3, 9))
    for i in range(3):
        out[i, 3 * i:3 * i + 3] = w
    return out


def test_the_sensitivity_block_is_the_bias_block_times_w():
    """Phi13 of the continuous error dynamics d(dtheta)/dt = -[w x] dtheta - dbeta - W(w) dk,
    from the exponential of the 15x15 generator, equals Phi12 W(w); and the filter's own
    block is that one (its covariance step from a prior on k alone)."""
    w = np.array(SPIN_RATE_RAD_S)
    f = np.zeros((15, 15))
    f[:3, :3] = -_skew(w)
    f[:3, 3:6] = -np.eye(3)
    f[:3, 6:] = -_w(w)
    t = 1.0
    phi13 = expm(f * t)[:3, 6:]
    np.testing.assert_allclose(phi13, np.array(transition_bias_block(w, t)) @ _w(w), rtol=1e-9, atol=1e-15)
    p0 = np.zeros((15, 15))
    p0[6:, 6:] = np.eye(9)
    ekf = MultiplicativeEKF((1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), p0, 0.0, 0.0, 0.0, (0.0,) * 9)
    for _ in range(10):
        ekf.propagate(tuple(w), 0.1)
    ekf.propagate_covariance()
    np.testing.assert_allclose(ekf.P[:3, 6:], phi13, rtol=1e-6, atol=1e-12)  # Phi13 P33 with P33 = I


def test_without_the_option_the_six_state_filter_is_unchanged():
    p = np.diag([1e-4] * 3 + [1e-10] * 3)
    six = MultiplicativeEKF((1.0, 0.0, 0.0, 0.0), (1e-5, 0.0, -2e-5), p, 3e-5, 6e-7, 7e-3)
    fifteen = MultiplicativeEKF((1.0, 0.0, 0.0, 0.0), (1e-5, 0.0, -2e-5),
                             np.diag([1e-4] * 3 + [1e-10] * 3 + [0.0] * 9), 3e-5, 6e-7, 7e-3, (0.0,) * 9)
    for k in range(10):
        for f in (six, fifteen):
            f.propagate((0.1, 2e-3, -1e-3), 0.1)
        if k % 5 == 4:
            for f in (six, fifteen):
                f.propagate_covariance()
                f.update((((0.0, 0.6, 0.8), (0.0, 0.6, 0.8), 0.01),))
    # With K's prior at zero the fifteen-state filter is the six-state one (its Phi13
    # multiplies zeros): to rounding, since the longer sums are added in another order.
    np.testing.assert_allclose(fifteen.q_bi, six.q_bi, rtol=0, atol=1e-15)
    np.testing.assert_allclose(fifteen.bias, six.bias, rtol=1e-13, atol=1e-20)
    np.testing.assert_allclose(fifteen.P[:6, :6], six.P, rtol=1e-13, atol=1e-25)
    assert fifteen.sensitivity == (0.0,) * 9


_RUNS: dict = {}


def _runs(omega, scale_sigma=SCALE_SIGMA, misalignment_sigma=MISALIGNMENT_SIGMA):
    key = (omega, scale_sigma, misalignment_sigma)
    if key not in _RUNS:
        _RUNS[key] = [run_mekf(seed, omega, PARAMS, duration_s=DURATION_S, attitude_sigma0_rad=ATTITUDE_SIGMA0_RAD,
                               scale_sigma=scale_sigma, misalignment_sigma_rad=misalignment_sigma)
                      for seed in range(M)]
    return _RUNS[key]


@pytest.mark.parametrize("omega", [NOMINAL_RATE_RAD_S, SPIN_RATE_RAD_S], ids=["nominal", "spin"])
def test_fifteen_state_nees_lies_in_the_95_percent_band(omega):
    # As the six-state test: the average at each second in the band 90 % of the time
    # (95 % expected; the times are correlated), and its mean over the run in the band.
    runs = _runs(omega)
    a = np.mean([r.nees() for r in runs], axis=0)[1:]
    lo, hi = chi2.ppf(0.025, 15 * M) / M, chi2.ppf(0.975, 15 * M) / M
    assert np.mean((a > lo) & (a < hi)) >= 0.90
    assert lo < a.mean() < hi


def test_the_spin_axis_scale_factor_converges_to_the_truth():
    """10 minutes at 1 rpm about x (the filter starts from zero with the prior's sigma)."""
    runs = _runs(SPIN_RATE_RAD_S)
    final = np.array([r.sensitivity_true - r.sensitivity[-1] for r in runs])[:, [0, 4, 8]]  # (M, 3)
    sigma3 = np.array([3.0 * np.sqrt(np.diag(r.covariance[-1])[6:]) for r in runs])[:, [0, 4, 8]]
    # Inside its 3-sigma in (nearly) every run: 99.7 % each, so at most 2 of 50 outside
    # is chance at 1e-3; and the spin axis's 3-sigma below a fifth of the prior's (measured:
    # 1.2e-3 against 9.9e-3 after 10 minutes at 1 rpm).
    assert np.sum(np.abs(final[:, 0]) > sigma3[:, 0]) <= 2
    assert np.all(sigma3[:, 0] < 0.2 * 3.0 * SCALE_SIGMA)
    # Across the spin axis the body turns at 5e-4 rad/s: 10 minutes teach the filter little.
    assert np.all(sigma3[:, 1:] > 0.8 * 3.0 * SCALE_SIGMA)


def test_carrying_the_scale_factor_removes_the_spin_bias_error():
    """The same truth (the scale factor drawn for each seed), flown by the six-state filter,
    which inflates its attitude noise for the scale factor it does not carry, and by the
    fifteen-state one: the bias error along the spin axis at the end, RMS over 10 runs.
    Measured over 20 with the nine-state form (the diagonal alone): 2.7e-4 rad/s six-state
    (s omega is 3.5e-4), 5.1e-5 carried; the six-state filter's NEES averages 114 against 6."""
    carried = _runs(SPIN_RATE_RAD_S, SCALE_SIGMA, 0.0)[:10]
    six_params = dataclasses.replace(PARAMS, gyro_scale_sigma=SCALE_SIGMA)
    six = [run_mekf(seed, SPIN_RATE_RAD_S, six_params, duration_s=DURATION_S, attitude_sigma0_rad=ATTITUDE_SIGMA0_RAD,
                    scale_sigma=SCALE_SIGMA, carry_sensitivity=False) for seed in range(10)]

    def bias_x_rms(runs):
        return math.sqrt(np.mean([(r.truth.bias_rad_s[-1, 0] - r.bias_rad_s[-1, 0]) ** 2 for r in runs]))

    assert bias_x_rms(six) > 0.3 * SCALE_SIGMA * SPIN_RATE_RAD_S[0]  # the scale factor, taken for a bias
    assert bias_x_rms(carried) < 0.5 * bias_x_rms(six)
    assert np.mean([r.nees()[-1] for r in six]) > 3 * 6.0  # and the six-state filter knows it not
