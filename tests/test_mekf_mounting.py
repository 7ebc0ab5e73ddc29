"""A sensor's mounting carried in the MEKF as a turn of its axes (``mounting_sigmas``).

A magnetometer mounted a little turned reads R(mu) b: its direction error is mu x h, one
fixed turn whatever the field's direction h in body axes. Carried as that turn, the error
leaves the filter consistent while the body spins and h sweeps round; carried as a fixed
displacement of h (the correlated error's states, held constant), the same truth cannot be
described, and the filter claims more than it knows (Bar-Shalom, Li and Kirubarajan, 2001, section 5.4: over M runs
the average NEES at each time is chi-square with n M degrees of freedom over M).
"""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from scipy.stats import chi2

from controllers.estimation import EstimatorParams, MultiplicativeEKF
from controllers.estimation.measurements import measurement_model
from estimation_truth import SPIN_RATE_RAD_S, attitude_error_body, drawn_start, fly_vectors, kinematic_truth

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
    rows, y, _ = measurement_model(q, [(b.tolist(), r_ref.tolist(), 0.01, False, None, "field")], (), 9, None,
                                   (0.0, 0.0, 0.0), None, 0.0, mountings={"field": (6, tuple(mu))})
    np.testing.assert_array_equal(rows[:, 6:9], -rows[:, :3])
    assert np.max(np.abs(y)) < mu @ mu  # second order in the turn (|mu| ~ 2e-3)
    _, y_shift, _ = measurement_model(q, [(b.tolist(), r_ref.tolist(), 0.01, True)], (), 9, 6, tuple(mu),
                                      None, 0.0)
    assert np.max(np.abs(y_shift)) > 0.1 * math.sqrt(mu @ mu)  # first order: a displacement is not a turn


def _run(seed: int, as_turn: bool):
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
                          **({"mounting_sigmas": {"field": MOUNTING_RAD}} if as_turn
                             else {"correlated_error": (MOUNTING_RAD, LASTING_S, 0.0)}))
    bref = truth.b_ref_eci_t.tolist()
    q_est, b_est, mu_est, cov = fly_vectors(
        f, truth, SUN_RAD, lambda k: (mag[k], bref[k], WHITE_RAD, not as_turn, None, "field"),
        lambda f: f.mountings["field"] if as_turn else f.direction_error)
    d_att = attitude_error_body(q_est, truth.q_bi)
    bias_true = np.vstack([truth.bias_rad_s[:1], truth.bias_rad_s[:-1]])  # the sample propagated last
    e = np.concatenate([d_att, bias_true - b_est, mu[None, :] - mu_est], axis=1)
    att = np.einsum("ni,ni->n", d_att, np.linalg.solve(cov[:, :3, :3], d_att[..., None])[..., 0])
    return att, np.einsum("ni,ni->n", e, np.linalg.solve(cov, e[..., None])[..., 0])


_CACHE = {}


def runs(as_turn: bool):
    if as_turn not in _CACHE:
        _CACHE[as_turn] = [_run(seed, as_turn) for seed in range(M)]
    return _CACHE[as_turn]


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


def test_the_mountings_are_settings_of_the_estimator():
    p = EstimatorParams(magnetometer_mounting_sigma_rad=0.0087, sun_sensor_mounting_sigma_rad=0.00175)
    assert (p.magnetometer_mounting_sigma_rad, p.sun_sensor_mounting_sigma_rad) == (0.0087, 0.00175)


@pytest.mark.parametrize("key", ["magnetometer_mounting_sigma_rad", "sun_sensor_mounting_sigma_rad"])
@pytest.mark.parametrize("value", [-0.001, 0.2, float("nan"), "0.01"])
def test_a_mounting_sigma_out_of_its_bounds_is_refused_naming_the_key(key, value):
    with pytest.raises(ValueError, match=key):
        EstimatorParams(**{key: value})


def test_the_filter_starts_with_each_state_at_its_own_prior():
    # Gyro (15), the field's correlated error (3), the coils' calibration (1), then the
    # magnetometer's and the Sun sensors' mountings (3 each): every prior on its own diagonal.
    from controllers.estimation import AttitudeDetermination

    p = EstimatorParams(magnetometer_mounting_sigma_rad=0.0087, sun_sensor_mounting_sigma_rad=0.00175)
    ad = AttitudeDetermination(p, 0.1, coil_compensated=True)
    ad._start((1.0, 0.0, 0.0, 0.0), 1e-4 * np.eye(3))
    d = np.diag(ad.filter.P)
    assert len(d) == 15 + 3 + 1 + 6
    np.testing.assert_array_equal(d[15:18], p.magnetometer_correlated_sigma_rad ** 2)
    assert d[18] == p.coil_calibration_sigma ** 2
    np.testing.assert_array_equal(d[19:22], 0.0087 ** 2)
    np.testing.assert_array_equal(d[22:25], 0.00175 ** 2)
    assert ad.filter.mountings == {"field": (0.0, 0.0, 0.0), "sun": (0.0, 0.0, 0.0)}
