"""The MEKF's correlated field error as a turn of the magnetometer's axes (``magnetometer_correlated_form``).

A magnetometer mounted a little turned reads R(mu) b: its direction error is mu x h, one
fixed turn whatever the field's direction h in body axes. Carried as that turn, the error
leaves the filter consistent while the body spins and h sweeps round; carried as a fixed
displacement of h (the other form), the same truth cannot be described, and the filter
claims more than it knows (Bar-Shalom, Li and Kirubarajan, 2001, section 5.4: over M runs
the average NEES at each time is chi-square with n M degrees of freedom over M).
"""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from scipy.stats import chi2

from controllers.estimation import EstimatorParams, MultiplicativeEKF
from controllers.estimation.measurements import measurement_model
from estimation_truth import SPIN_RATE_RAD_S, attitude_error_body, drawn_start, kinematic_truth

WHITE_RAD = math.radians(0.3)  # the field's white error
MOUNTING_RAD = math.radians(1.0)  # the magnetometer's turn: 1 sigma per axis
LASTING_S = 1e9  # [s] the filter's correlation time: a constant, in effect
SUN_RAD = math.radians(3.0)
PARAMS = EstimatorParams()
ATTITUDE_SIGMA0_RAD = math.radians(2.0)
M = 40  # runs
N_S = 1200  # [s] each, at 1 Hz


def test_a_turn_of_the_sensor_enters_as_the_opposite_turn_of_the_attitude():
    # y = (e1, e2) . (b - mu_hat x h): the turn's columns of H are the attitude's with their sign
    # turned, and a reading turned by exactly the estimated mu leaves a residual of second order.
    rng = np.random.default_rng(2)
    q = tuple(Rotation.random(random_state=rng).as_quat()[[3, 0, 1, 2]])
    r_ref = rng.standard_normal(3)
    h = Rotation.from_quat(np.r_[q[1:], q[:1]]).inv().apply(r_ref / np.linalg.norm(r_ref))
    mu = 1e-3 * rng.standard_normal(3)
    b = Rotation.from_rotvec(mu).apply(h)
    rows, y, _ = measurement_model(q, [(b.tolist(), r_ref.tolist(), 0.01, True)], (), 9, 6, tuple(mu), None,
                                   0.0, rotation=True)
    np.testing.assert_array_equal(rows[:, 6:9], -rows[:, :3])
    assert np.max(np.abs(y)) < mu @ mu  # second order in the turn (|mu| ~ 2e-3)
    _, y_shift, _ = measurement_model(q, [(b.tolist(), r_ref.tolist(), 0.01, True)], (), 9, 6, tuple(mu),
                                      None, 0.0, rotation=False)
    assert np.max(np.abs(y_shift)) > 0.1 * math.sqrt(mu @ mu)  # first order: a displacement is not a turn


def _run(seed: int, rotation: bool):
    """The attitude NEES (N,) and that of all nine states (N,) over a spin, the magnetometer turned."""
    rng = np.random.default_rng(seed)
    truth = kinematic_truth(rng, N_S, 1.0, SPIN_RATE_RAD_S, noise_density=PARAMS.gyro_noise_density_rad_s_rthz,
                            rate_random_walk=PARAMS.gyro_rate_random_walk_rad_s2_rthz,
                            bias_sigma_rad_s=PARAMS.initial_bias_sigma_rad_s, mag_sigma_rad=WHITE_RAD,
                            sun_sigma_rad=SUN_RAD)
    mu = MOUNTING_RAD * rng.standard_normal(3)
    mag = Rotation.from_rotvec(mu).apply(truth.mag_body_t).tolist()
    p0 = np.diag([ATTITUDE_SIGMA0_RAD ** 2] * 3 + [PARAMS.initial_bias_sigma_rad_s ** 2] * 3
                 + [MOUNTING_RAD ** 2] * 3)
    f = MultiplicativeEKF(drawn_start(rng, truth, ATTITUDE_SIGMA0_RAD), (0.0, 0.0, 0.0), p0,
                          PARAMS.gyro_noise_density_rad_s_rthz, PARAMS.gyro_rate_random_walk_rad_s2_rthz,
                          correlated_error=(MOUNTING_RAD, LASTING_S, 0.0), correlated_rotation=rotation)
    n = len(truth.t_s)
    q_est, b_est, mu_est = np.empty((n, 4)), np.empty((n, 3)), np.empty((n, 3))
    cov = np.empty((n, 9, 9))
    gyro, sun, sref, bref = (truth.gyro_rad_s.tolist(), truth.sun_body.tolist(), truth.sun_ref_eci.tolist(),
                             truth.b_ref_eci_t.tolist())
    for k in range(n):
        if k:
            f.propagate(gyro[k - 1], 1.0)
            f.propagate_covariance()
            f.update([(sun[k], sref[k], SUN_RAD), (mag[k], bref[k], WHITE_RAD, True)])
        q_est[k], b_est[k], mu_est[k], cov[k] = f.q_bi, f.bias, f.direction_error, f.P
    d_att = attitude_error_body(q_est, truth.q_bi)
    bias_true = np.vstack([truth.bias_rad_s[:1], truth.bias_rad_s[:-1]])  # the sample propagated last
    e = np.concatenate([d_att, bias_true - b_est, mu[None, :] - mu_est], axis=1)
    att = np.einsum("ni,ni->n", d_att, np.linalg.solve(cov[:, :3, :3], d_att[..., None])[..., 0])
    return att, np.einsum("ni,ni->n", e, np.linalg.solve(cov, e[..., None])[..., 0])


_CACHE = {}


def runs(rotation: bool):
    if rotation not in _CACHE:
        _CACHE[rotation] = [_run(seed, rotation) for seed in range(M)]
    return _CACHE[rotation]


def test_carried_as_a_turn_the_mounting_leaves_the_filter_consistent_in_a_spin():
    # 40 runs of 20 minutes at 1 rpm, a 1 deg turn of the magnetometer per axis: the average
    # NEES of the attitude, and of all nine states, lies in its 95 % band at least 90 % of the
    # time after the first minute (95 % expected; neighbouring seconds are correlated).
    done = runs(True)
    for which, dof in ((0, 3), (1, 9)):
        mean = np.mean([r[which] for r in done], axis=0)[60:]
        lo, hi = chi2.ppf(0.025, dof * M) / M, chi2.ppf(0.975, dof * M) / M
        assert np.mean((mean > lo) & (mean < hi)) >= 0.90, (dof, mean.mean())


def test_carried_as_a_displacement_the_same_mounting_makes_the_filter_claim_more_than_it_knows():
    # The control: the same truth, the turn carried as a fixed displacement of the measured
    # direction. Its attitude NEES stands above the band's top most of the time.
    att = np.mean([r[0] for r in runs(False)], axis=0)[60:]
    hi = chi2.ppf(0.975, 3 * M) / M
    assert np.mean(att > hi) > 0.5, att.mean()


@pytest.mark.parametrize("form", ["displacement", "rotation"])
def test_the_form_is_a_setting_of_the_estimator(form):
    assert EstimatorParams(magnetometer_correlated_form=form).magnetometer_correlated_form == form


def test_another_form_is_refused_naming_the_key():
    with pytest.raises(ValueError, match="magnetometer_correlated_form"):
        EstimatorParams(magnetometer_correlated_form="shift")
