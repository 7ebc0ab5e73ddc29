"""AttitudeDetermination: initialisation, fallback, health, Navigation, parameters."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from controllers.base import (AD_COARSE, AD_DIVERGED, AD_FINE, AD_NONE, Navigation,
                              SensorReadings)
from controllers.estimation import (AttitudeDetermination, EstimatorParams, quest,
                                    quest_covariance)
from estimation_truth import (FIELD_T, NOMINAL_RATE_RAD_S, SUN_ECI, attitude_error_body,
                              fly_determination, kinematic_truth, readings_at)

# A fine Sun sensor (0.5 deg) and a 5 deg field, as the status thresholds below are stated for.
# The white-noise filter of six states: these tests are about the determination's start,
# status and health on a kinematic truth whose errors are white and whose gyro is exact.
PARAMS = EstimatorParams(sun_sensor_sigma_rad=math.radians(0.5), magnetometer_sigma_rad=math.radians(5.0),
                         magnetometer_correlated_sigma_rad=0.0, gyro_scale_factor_sigma=0.0,
                         gyro_misalignment_sigma_rad=0.0, gyro_scale_sigma=7e-3)
DT = 0.1  # [s] the control period


def truth_for(params, duration_s, omega=NOMINAL_RATE_RAD_S, seed=0, dt=DT, **kw):
    return kinematic_truth(
        np.random.default_rng(seed), duration_s, dt, omega,
        noise_density=params.gyro_noise_density_rad_s_rthz,
        rate_random_walk=params.gyro_rate_random_walk_rad_s2_rthz,
        bias_sigma_rad_s=params.initial_bias_sigma_rad_s,
        mag_sigma_rad=params.magnetometer_sigma_rad, sun_sigma_rad=params.sun_sensor_sigma_rad, **kw)


def reading(t, gyro=(0.0, 0.0, 0.0), mag=(2e-5, 0.0, 0.0), sun=(0.0, 1.0, 0.0), valid=True):
    sun = np.array(sun, float) if valid else np.full(3, np.nan)
    return SensorReadings(t, np.array(gyro, float), np.array(mag, float), sun, valid, 0.0)


Q_ID = np.array([1.0, 0.0, 0.0, 0.0])
W0 = np.zeros(3)


def test_initialises_from_the_static_solution():
    # The first step with a valid Sun and enough angle: q_bi is QUEST's solution of those
    # two vectors (weights 1/sigma^2) and the attitude covariance Shuster's, exactly.
    ad = AttitudeDetermination(PARAMS, DT)
    mag, sun = np.array([1.0, 0.2, 0.1]) * 3e-5, np.array([0.1, 0.9, -0.3])
    mag_ref, sun_ref = np.array([0.3, -0.9, 0.2]) * 3e-5, np.array([0.8, 0.1, 0.5])
    nav = ad.update(reading(0.0, mag=mag, sun=sun), mag_ref, sun_ref, Q_ID, W0)
    sig = (PARAMS.sun_sensor_sigma_rad, PARAMS.magnetometer_sigma_rad)
    expected_q = quest(np.array([sun, mag]), np.array([sun_ref, mag_ref]),
                       (sig[0] ** -2, sig[1] ** -2))
    np.testing.assert_array_equal(nav.q_bi_wxyz, expected_q)
    cov = quest_covariance(np.array([sun, mag]), sig)
    np.testing.assert_allclose(nav.attitude_sigma3_rad, 3 * np.sqrt(np.diag(cov)), rtol=1e-12)
    np.testing.assert_allclose(nav.bias_sigma3_rad_s, 3 * PARAMS.initial_bias_sigma_rad_s)
    assert nav.status == AD_COARSE  # a 5 deg field leaves ~15 deg 3-sigma about the Sun


def test_waits_with_no_estimate_in_eclipse_and_with_nearly_parallel_vectors():
    # The fallback: no Sun, or Sun and field less than min_vector_angle_deg (20) apart,
    # in body axes or in the references: AD_NONE, the identity, 3-sigma pi, the gyro rate.
    ad = AttitudeDetermination(PARAMS, DT)
    ref_b, ref_s = np.array([3e-5, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
    nav = ad.update(reading(0.0, gyro=(0.01, 0.0, 0.0), valid=False), ref_b, ref_s, Q_ID, W0)
    assert nav.status == AD_NONE and ad.filter is None
    np.testing.assert_array_equal(nav.q_bi_wxyz, Q_ID)
    np.testing.assert_array_equal(nav.attitude_sigma3_rad, [math.pi] * 3)
    np.testing.assert_array_equal(nav.omega_body_rad_s, [0.01, 0.0, 0.0])
    near = (math.cos(math.radians(19.0)), math.sin(math.radians(19.0)), 0.0)
    nav = ad.update(reading(0.1, sun=near), ref_b, ref_s, Q_ID, W0)  # body pair 19 deg apart
    assert nav.status == AD_NONE
    nav = ad.update(reading(0.2), ref_b, 3e-5 * np.array(near), Q_ID, W0)  # reference pair
    assert nav.status == AD_NONE
    nav = ad.update(reading(0.3, mag=(2e-5, 0, 0)), ref_b, ref_s, Q_ID, W0, mag_valid=False)
    assert nav.status == AD_NONE  # coils on: no field reading to start from
    far = (math.cos(math.radians(21.0)), math.sin(math.radians(21.0)), 0.0)
    nav = ad.update(reading(0.4, sun=far), ref_b, np.array(far), Q_ID, W0)
    assert nav.status == AD_COARSE


def test_status_through_start_sunlight_and_eclipse():
    # Start in eclipse, Sun from 300 s, eclipse again from 900 s to 2000 s. Expected:
    # AD_NONE until the Sun is back *and* Sun and field are 20 deg apart (here they are
    # 18 deg apart at 300 s and open out: the measured field has 5 deg of noise, so the
    # start falls between 300 s and the time the true angle reaches 20 + 3 x 5 deg);
    # then coarse; fine (3-sigma < 1 deg) within 8 min; coarse again late in the
    # eclipse as the covariance about the body z axis grows past 1 deg; fine again
    # within 100 s of sunlight; never diverged. Throughout, the attitude error lies
    # inside 3-sigma on 99 % of the steps (correlated steps: 1 %, not 0.27 %).
    truth = truth_for(PARAMS, 2100.0, eclipse_s=(-1.0, 300.0), seed=3)
    truth.sun_valid[9000:20000] = False
    truth.sun_body[9000:20000] = np.nan
    navs = fly_determination(AttitudeDetermination(PARAMS, DT), truth)
    status = np.array([n.status for n in navs])
    angle = np.degrees(np.arccos(truth.b_ref_eci_t @ SUN_ECI / FIELD_T))
    latest = int(np.argmax((truth.t_s >= 300.0) & (angle >= 35.0)))
    start = int(np.argmax(status != AD_NONE))
    assert 3000 <= start <= latest and status[start] == AD_COARSE
    assert np.all(status[:start] == AD_NONE) and np.all(status[start:] != AD_NONE)
    assert status[start + 4800] == AD_FINE
    assert AD_COARSE in status[13000:20000] and status[-1] == AD_FINE
    assert AD_DIVERGED not in status
    q = np.array([n.q_bi_wxyz for n in navs[start:]])
    err = attitude_error_body(q, truth.q_bi[start:])
    sig = np.array([n.attitude_sigma3_rad for n in navs[start:]])
    assert np.mean(np.abs(err) > sig) < 0.01


def test_flags_divergence_on_a_wrong_reference_and_not_on_good_data():
    # Good data for 20 min at the nominal rate: never diverged. Then the onboard field
    # reference turns 60 deg away from the truth (a wrong field model or an ephemeris
    # blunder) while the Sun stays right: flagged within 120 s (the 60-update window
    # fills in 60 s; the sum crosses the bound within a minute more), and it stays so.
    truth = truth_for(PARAMS, 1500.0, seed=5)
    b_ref = truth.b_ref_eci_t.copy()
    bad = Rotation.from_rotvec([0.0, 0.0, math.radians(60.0)])
    b_ref[12000:] = bad.apply(b_ref[12000:])
    navs = fly_determination(AttitudeDetermination(PARAMS, DT), truth, b_ref_eci_t=b_ref)
    status = np.array([n.status for n in navs])
    assert AD_DIVERGED not in status[:12000]
    first = int(np.argmax(status == AD_DIVERGED))
    assert 12000 < first <= 12000 + 1200
    assert np.all(status[first:] == AD_DIVERGED)


def test_does_not_diverge_at_tumble_rates():
    # A 35 rpm tumble (3.7 rad/s, 0.37 rad per step) for 10 min, with the default 0.1 %
    # scale-factor allowance: the propagation is exact for the constant rate, so the
    # filter stays consistent: never diverged, the error inside 3-sigma on 99 % of steps.
    omega = (3.2, 1.5, -1.0)
    truth = truth_for(PARAMS, 600.0, omega=omega, seed=7)
    navs = fly_determination(AttitudeDetermination(PARAMS, DT), truth)
    assert AD_DIVERGED not in {n.status for n in navs}
    q = np.array([n.q_bi_wxyz for n in navs])
    err = attitude_error_body(q, truth.q_bi)
    sig = np.array([n.attitude_sigma3_rad for n in navs])
    assert np.mean(np.abs(err) > sig) < 0.01


def test_reset_forgets_a_diverged_estimate():
    ad = AttitudeDetermination(PARAMS, DT)
    ref_b, ref_s = np.array([3e-5, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
    ad.update(reading(0.0), ref_b, ref_s, Q_ID, W0)
    ad.filter.P[0, 0] = math.nan  # a non-finite covariance
    nav = None
    for k in range(1, 11):
        nav = ad.update(reading(0.1 * k), ref_b, ref_s, Q_ID, W0)
    assert nav.status == AD_DIVERGED
    assert np.all(np.isfinite(nav.q_bi_wxyz)) and np.all(np.isfinite(nav.attitude_sigma3_rad))
    ad.reset()
    nav = ad.update(reading(1.1), ref_b, ref_s, Q_ID, W0)
    assert nav.status == AD_COARSE


def test_navigation_composes_the_orbit_frame_by_hand():
    # q_bi = 90 deg about z (body x -> ECI y), from noise-free vectors; q_oi = 90 deg about
    # x. By hand: q_bo = conj(q_oi) q_bi = (1/2)(1, -1, 1, 1); omega_oi_eci = (0, n, 0)
    # is body x in body axes: (n, 0, 0). omega_body = gyro - bias, the bias 0 at start.
    # Tolerances: QUEST gives q_bi to ~1e-15 rad (test_wahba), so 1e-15 and n x 1e-14.
    c = math.sqrt(0.5)
    ad = AttitudeDetermination(PARAMS, DT)
    mag_ref, sun_ref = np.array([3e-5, 0.0, 0.0]), np.array([0.0, 0.0, 1.0])
    # R(q_bi) maps body to ECI: ECI x is body -y, ECI z is body z.
    r = reading(5.0, gyro=(0.01, -0.02, 0.03), mag=(0.0, -3e-5, 0.0), sun=(0.0, 0.0, 1.0))
    n = 1.13e-3
    nav = ad.update(r, mag_ref, sun_ref, np.array([c, c, 0.0, 0.0]), np.array([0.0, n, 0.0]))
    assert isinstance(nav, Navigation)
    np.testing.assert_allclose(nav.q_bi_wxyz, [c, 0.0, 0.0, c], atol=1e-15)
    np.testing.assert_allclose(nav.q_bo_wxyz, [0.5, -0.5, 0.5, 0.5], atol=1e-15)
    np.testing.assert_allclose(nav.omega_oi_body_rad_s, [n, 0.0, 0.0], atol=1e-14 * n)
    np.testing.assert_array_equal(nav.omega_body_rad_s, [0.01, -0.02, 0.03])
    np.testing.assert_allclose(nav.omega_bo_body_rad_s, [0.01 - n, -0.02, 0.03], atol=1e-14 * n)
    assert nav.t_s == 5.0 and nav.b_body_t is r.b_body_t and nav.sun_valid


def test_time_must_advance():
    ad = AttitudeDetermination(PARAMS, DT)
    ref_b, ref_s = np.array([3e-5, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
    ad.update(reading(1.0), ref_b, ref_s, Q_ID, W0)
    with pytest.raises(ValueError, match="expected a time after"):
        ad.update(reading(1.0), ref_b, ref_s, Q_ID, W0)


@pytest.mark.parametrize("field, value, expected", [
    ("type", "ukf", "one of 'mekf', 'truth'"),
    ("gyro_noise_density_rad_s_rthz", -1.0, r"a number in \[0, 0.1\] rad/s/sqrt\(Hz\)"),
    ("gyro_rate_random_walk_rad_s2_rthz", 1e300, r"a number in \[0, 0.1\] rad/s\^2/sqrt\(Hz\)"),
    ("gyro_scale_sigma", math.nan, r"a number in \[0, 0.1\]"),
    ("initial_attitude_sigma_rad", 1e300, r"a number in \[0, 3.14159\] rad"),
    ("magnetometer_sigma_rad", 0.0, r"a number in \[1e-09, 3.14159\] rad: 1 sigma"),
    ("magnetometer_sigma_rad", 1e-300, r"a number in \[1e-09, 3.14159\] rad"),
    ("sun_sensor_sigma_rad", 4.0, r"a number in \[1e-09, 3.14159\] rad"),
    ("initial_bias_sigma_rad_s", 0.0, r"a number in \(0, 1\] rad/s"),
    ("initial_bias_sigma_rad_s", 1e300, r"a number in \(0, 1\] rad/s"),
    ("period_s", 0.0, "a number > 0 s"),
    ("min_vector_angle_deg", 0.5, r"a number in \[1, 90\] deg: TRIAD needs 1 deg at least"),
    ("divergence_window", 2.5, "an integer >= 1: updates"),
    ("divergence_window", True, "an integer >= 1"),
    ("divergence_nis_per_dof", 0.9, "a number > 1: a consistent filter's mean is 1"),
    ("diverged_sigma3_rad", 0.01, r"fine_sigma3_rad < diverged_sigma3_rad \(fine_sigma3_rad = "),
])
def test_bad_parameters_are_rejected_in_one_line(field, value, expected):
    with pytest.raises(ValueError, match=rf"^estimator\.{field} = .* is not allowed: expected {expected}"):
        EstimatorParams(**{field: value})


def test_parameters_accept_the_truth_oracle_and_store_floats():
    p = EstimatorParams(type="truth", period_s=2, divergence_window=30)
    assert p.type == "truth" and isinstance(p.period_s, float) and p.divergence_window == 30
    with pytest.raises(ValueError, match=r"^control\.period_s = 0 is not allowed"):
        AttitudeDetermination(PARAMS, 0)


def _star(q_true_wxyz, head=0, boresight=(0.0, 0.0, -1.0)):
    from aosat_mj.sensors import StarSolution

    return StarSolution(head, np.array(q_true_wxyz, float), boresight)


def test_starts_from_a_star_solution_with_the_heads_covariance():
    # The first reading with a solution starts the filter there, whatever the Sun and field:
    # its attitude covariance is the head's, 6 arcsec across the boresight (-z) and 40 about it.
    ad = AttitudeDetermination(EstimatorParams(), DT)
    q = Rotation.from_rotvec([0.3, -0.2, 1.0])
    q_wxyz = np.r_[q.as_quat()[3], q.as_quat()[:3]]
    nav = ad.update(reading(0.0, valid=False)._replace(star_solutions=(_star(q_wxyz),)),
                    np.array([2e-5, 0.0, 0.0]), np.array([0.0, 1.0, 0.0]), np.array([1.0, 0, 0, 0]), np.zeros(3))
    assert nav.status == AD_FINE
    np.testing.assert_allclose(ad.filter.q_bi, q_wxyz, rtol=0, atol=1e-15)
    arcsec = math.pi / 648000.0
    np.testing.assert_allclose(np.sqrt(np.diag(ad.filter.P)[:3]), [6 * arcsec, 6 * arcsec, 40 * arcsec], rtol=1e-12)


def test_a_star_solution_between_scheduled_updates_is_used_when_it_comes():
    # The filter starts on the Sun and field at t = 0 and updates them at 1, 2, ... s; the
    # head's 1 Hz solutions come at 0.5, 1.5, ... s, off that schedule. Each is taken at its
    # step: after 60 s the error is the head's (tens of microradians), not the field's
    # (1e-2 rad, which it would stay at if the solutions waited for the schedule).
    params = EstimatorParams(sun_sensor_sigma_rad=math.radians(0.5), magnetometer_sigma_rad=math.radians(5.0))
    truth = truth_for(params, 60.0, seed=4)
    ad = AttitudeDetermination(params, DT)
    rng = np.random.default_rng(5)
    for k, t in enumerate(truth.t_s):
        readings = readings_at(truth, k)
        if k % 10 == 5:
            noisy = Rotation.from_quat(np.r_[truth.q_bi[k, 1:], truth.q_bi[k, 0]]) * Rotation.from_rotvec(
                2e-5 * rng.standard_normal(3))
            readings = readings._replace(star_solutions=(_star(np.r_[noisy.as_quat()[3], noisy.as_quat()[:3]]),))
        nav = ad.update(readings, truth.b_ref_eci_t[k], truth.sun_ref_eci[k], np.array([1.0, 0, 0, 0]),
                        np.zeros(3))
    error = np.linalg.norm(attitude_error_body(nav.q_bi_wxyz[None, :], truth.q_bi[-1:]))
    assert error < 2e-4
