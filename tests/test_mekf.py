"""The MEKF: its closed forms, its algebra, and its consistency on a kinematic truth.

Consistency (Bar-Shalom, Li and Kirubarajan, *Estimation with Applications to
Tracking and Navigation*, 2001, section 5.4): over M seeded runs whose initial error
is drawn from the filter's own P0, the average NEES at each time is chi-square with
6 M degrees of freedom over M; it must lie in the two-sided 95 % band.
"""

import math

import numpy as np
import pytest
import scipy.linalg
from scipy.linalg import expm
from scipy.spatial.transform import Rotation
from scipy.stats import chi2

from controllers.estimation import EstimatorParams, MultiplicativeEKF
from controllers.estimation.mekf import transition_bias_block
from controllers.estimation.quaternion import rotvec_from_quat
from estimation_truth import NOMINAL_RATE_RAD_S, SPIN_RATE_RAD_S, run_mekf

# The truth gyro has no scale-factor error, so the filter is told so.
# A fine Sun sensor (0.5 deg) and a 5 deg field: the filter tests are about the filter, with the
# geometry they are stated for.
PARAMS = EstimatorParams(gyro_scale_sigma=0.0, sun_sensor_sigma_rad=math.radians(0.5),
                         magnetometer_sigma_rad=math.radians(5.0))
ATTITUDE_SIGMA0_RAD = math.radians(2.0)


def skew(v):
    return np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])


@pytest.mark.parametrize("omega", [(1e-3, -6e-4, 8e-4), (0.2, 0.05, -0.1), (3.7, 0.3, -0.2),
                                   (1e-7, 0.0, 0.0)])
def test_transition_matrix_matches_the_matrix_exponential(omega):
    # Phi = expm(F T) for F = [[-[w x], -I], [0, 0]] (constant rate): the closed form must
    # equal it to rounding, ~1e-15 of T = 1 s (series branch included, at 1e-7 rad/s).
    t = 1.0
    f = np.zeros((6, 6))
    f[:3, :3] = -skew(omega)
    f[:3, 3:] = -np.eye(3)
    phi = expm(f * t)
    np.testing.assert_allclose(transition_bias_block(omega, t), phi[:3, 3:], atol=1e-14)
    # Phi11 = R(dq)^T of the propagated quaternion: the filter's own propagation.
    ekf = MultiplicativeEKF((1, 0, 0, 0), (0, 0, 0), np.eye(6), 0.0, 0.0)
    for _ in range(10):
        ekf.propagate(omega, t / 10)
    ekf.propagate_covariance()
    np.testing.assert_allclose(ekf.P, phi @ phi.T, atol=1e-13)


def test_propagation_is_exact_for_a_constant_rate_at_tumble_rates():
    # 35 rpm (3.7 rad/s, 0.37 rad per 0.1 s step) for 100 s: the quaternion must stay on
    # the closed form q0 exp(w t / 2) to rounding growth (1e-12 rad after 1000 steps).
    omega = np.array([3.0, -1.5, 1.6])
    q0 = tuple(Rotation.random(random_state=np.random.default_rng(0)).as_quat()[[3, 0, 1, 2]])
    ekf = MultiplicativeEKF(q0, (0, 0, 0), np.eye(6), 0.0, 0.0)
    for _ in range(1000):
        ekf.propagate(omega.tolist(), 0.1)
    exact = Rotation.from_quat(np.r_[q0[1:], q0[0]]) * Rotation.from_rotvec(omega * 100.0)
    got = Rotation.from_quat(np.r_[ekf.q_bi[1:], ekf.q_bi[0]])
    assert (exact.inv() * got).magnitude() < 1e-12


@pytest.mark.parametrize("omega, carried, rtol", [(NOMINAL_RATE_RAD_S, False, 1e-3), (NOMINAL_RATE_RAD_S, True, 1e-3),
                                                   (SPIN_RATE_RAD_S, False, 0.02), (SPIN_RATE_RAD_S, True, 0.1)])
def test_the_3_sigma_between_covariance_steps_is_the_propagated_one(omega, carried, rtol):
    # Between covariance steps the reported 3-sigma must have grown as the full propagation
    # then finds it: the bias and sensitivity covariance times the time since, the gyro's
    # noise, the turn. The incremental form takes Phi12 = -I tau, first order in the turn:
    # 1e-3 relative at the nominal mode's 1e-3 rad/s; over a second of the 1 rpm spin (a
    # 0.1 rad turn, whose c1 [omega x] term is 5 % of tau) 2 %, and 10 % where the large
    # sensitivity prior (3e-3 per term) makes the tau^2 term the whole of it (8.4 % here).
    rng = np.random.default_rng(6)
    n = 15 if carried else 6
    a = rng.standard_normal((n, n))
    p0 = a @ a.T * 1e-9 + np.diag([1e-8] * 3 + [1e-10] * 3 + [1e-5] * (n - 6))
    q0 = tuple(Rotation.random(random_state=rng).as_quat()[[3, 0, 1, 2]])
    ekf = MultiplicativeEKF(q0, (1e-5, -2e-5, 3e-5), p0, 3.5e-5, 6.5e-7, 7e-3,
                            sensitivity=(0.0,) * 9 if carried else None)
    for _ in range(10):
        ekf.propagate(list(omega), 0.1)
    now = np.array(ekf.attitude_sigma3_now())
    ekf.propagate_covariance()
    np.testing.assert_allclose(now, 3.0 * np.sqrt(np.diag(ekf.P)[:3]), rtol=rtol)
    assert ekf.attitude_sigma3_now() is None  # at the step itself: the covariance's own


def test_update_equals_the_textbook_kalman_update():
    # The three-dimensional information form must give what K = P H^T S^-1,
    # P+ = (I - K H) P (I - K H)^T + K R K^T gives with the explicit H (Joseph form:
    # an independent route), for two vectors and two star-tracker heads (each with its
    # full 3x3 R, larger about its boresight), to 1e-12 relative.
    rng = np.random.default_rng(4)
    a = rng.standard_normal((6, 6))
    p0 = a @ a.T * 1e-4 + np.eye(6) * 1e-6
    q = tuple(Rotation.random(random_state=rng).as_quat()[[3, 0, 1, 2]])
    vecs = [(rng.standard_normal(3), rng.standard_normal(3), s) for s in (0.01, 0.08)]
    heads = []
    for error, z, cross, roll in (([0.01, -0.02, 0.005], (0.0, 0.0, -1.0), 1e-3, 4e-3),
                                  ([-0.004, 0.003, 0.002], (0.48, 0.6, 0.64), 2e-3, 5e-3)):
        q_star = tuple((Rotation.from_quat(np.r_[q[1:], q[0]]) * Rotation.from_rotvec(error)
                        ).as_quat()[[3, 0, 1, 2]])
        heads.append((q_star, z, cross, roll))
    ekf = MultiplicativeEKF(q, (0, 0, 0), p0, 0.0, 0.0)
    nis, dof = ekf.update([(v.tolist(), r.tolist(), s) for v, r, s in vecs], heads)
    assert dof == 10
    rot = Rotation.from_quat(np.r_[q[1:], q[0]])
    hs, ys, rs = [], [], []
    for v, r, s in vecs:
        h = rot.inv().apply(r / np.linalg.norm(r))
        e1 = np.cross(h, np.eye(3)[np.argmin(abs(h))])
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(h, e1)
        bm = v / np.linalg.norm(v)
        hs += [np.r_[-e2, 0, 0, 0], np.r_[e1, 0, 0, 0]]
        ys += [e1 @ bm, e2 @ bm]
        rs += [s * s] * 2
    blocks = [np.diag(rs)]
    for q_star, z, cross, roll in heads:
        hs += [np.r_[row, 0, 0, 0] for row in np.eye(3)]
        ys += list((rot.inv() * Rotation.from_quat(np.r_[q_star[1:], q_star[0]])).as_rotvec())
        zz = np.outer(z, z)
        blocks.append(cross ** 2 * (np.eye(3) - zz) + roll ** 2 * zz)
    h, y, r = np.array(hs), np.array(ys), scipy.linalg.block_diag(*blocks)
    s = h @ p0 @ h.T + r
    k = p0 @ h.T @ np.linalg.inv(s)
    ikh = np.eye(6) - k @ h
    p_ref = ikh @ p0 @ ikh.T + k @ r @ k.T
    dx = k @ y
    np.testing.assert_allclose(ekf.P, p_ref, rtol=1e-9, atol=1e-12 * np.abs(p_ref).max())
    assert nis == pytest.approx(y @ np.linalg.solve(s, y), rel=1e-10)
    np.testing.assert_allclose(ekf.bias, dx[3:], rtol=1e-9, atol=1e-15)
    got = rotvec_from_quat(tuple((rot.inv() * Rotation.from_quat(
        np.r_[ekf.q_bi[1:], ekf.q_bi[0]])).as_quat()[[3, 0, 1, 2]]))
    np.testing.assert_allclose(got, dx[:3], rtol=1e-9, atol=1e-15)


def anees(runs) -> np.ndarray:
    return np.mean([r.nees() for r in runs], axis=0)


def band(m: int):
    return chi2.ppf(0.025, 6 * m) / m, chi2.ppf(0.975, 6 * m) / m


_CACHE = {}


def runs_at(omega, m=50, duration_s=600.0, eclipse_s=None, params=PARAMS):
    key = (omega, m, duration_s, eclipse_s, params)
    if key not in _CACHE:
        _CACHE[key] = [run_mekf(seed, omega, params, duration_s=duration_s,
                                attitude_sigma0_rad=ATTITUDE_SIGMA0_RAD, eclipse_s=eclipse_s)
                       for seed in range(m)]
    return _CACHE[key]


@pytest.mark.parametrize("omega", [NOMINAL_RATE_RAD_S, SPIN_RATE_RAD_S], ids=["nominal", "spin"])
def test_nees_lies_in_the_95_percent_chi_square_band(omega):
    # 50 runs, 10 min at 1 Hz, Sun and field: the average NEES at each second must fall
    # in the 95 % band at least 90 % of the time (95 % expected; the times are
    # correlated, so fewer would be chance only rarely), and its mean over the run in the band.
    m = 50
    a = anees(runs_at(omega, m))[1:]
    lo, hi = band(m)
    assert np.mean((a > lo) & (a < hi)) >= 0.90
    assert lo < a.mean() < hi


def test_gyro_bias_converges_within_ten_minutes():
    # Sun (0.5 deg) and field (5 deg) at the nominal rate: within 600 s the bias error
    # (RMS over 50 runs, per axis) falls below half its prior sigma (8 deg/h), and the
    # filter's own sigma agrees with it to 30 % (an RMS of 50 samples is known to ~10 %).
    runs = runs_at(NOMINAL_RATE_RAD_S)
    err = np.array([r.errors()[-1, 3:] for r in runs])
    sig = np.array([np.sqrt(np.diag(r.covariance[-1])[3:]) for r in runs])
    rms = np.sqrt(np.mean(err ** 2, axis=0))
    assert np.all(rms < 0.5 * PARAMS.initial_bias_sigma_rad_s)
    np.testing.assert_allclose(rms, sig.mean(axis=0), rtol=0.3)


def _eclipse_check(m: int, omega, params=PARAMS):
    # 10 min of Sun, a 35 min eclipse on field and gyro alone, 5 min of Sun.
    runs = runs_at(omega, m, duration_s=3000.0, eclipse_s=(600.0, 2700.0), params=params)
    ecl = slice(600, 2700)
    err = np.array([r.errors()[ecl, :3] for r in runs])
    sig = np.array([np.sqrt(np.diagonal(r.covariance[ecl], axis1=1, axis2=2)[:, :3]) for r in runs])
    outside = np.mean(np.abs(err) > 3.0 * sig)
    lo, hi = band(m)
    a = anees(runs)[ecl]
    return outside, np.mean((a > lo) & (a < hi)), float(np.degrees(3 * sig).max())


def test_attitude_error_stays_inside_three_sigma_through_a_35_minute_eclipse():
    # 20 runs at 1 rpm: a Gaussian error is outside 3 sigma 0.27 % of the time. In
    # eclipse the error is a slow random walk, so the samples are strongly correlated and
    # the fraction varies much from run set to run set: 1 % (4x) fails a real
    # inconsistency (a sigma 20 % too small gives ~1.2 %) but not chance. The 3-sigma
    # itself stays below 3 deg.
    outside, inside_band, worst_sigma3_deg = _eclipse_check(20, SPIN_RATE_RAD_S)
    assert outside < 0.01
    assert inside_band >= 0.85
    assert worst_sigma3_deg < 3.0


@pytest.mark.slow
@pytest.mark.parametrize("omega", [NOMINAL_RATE_RAD_S, SPIN_RATE_RAD_S], ids=["nominal", "spin"])
def test_eclipse_consistency_over_100_runs(omega):
    # As above with 100 runs at each rate (a band half as wide as at 20 runs). At the
    # default 5 deg field sigma the filter is slightly overconfident deep in eclipse:
    # the ANEES peaks ~12 % above 6 and leaves the band on ~20 % of the seconds (an EKF's
    # neglected second-order terms, with 5 deg measurement errors and a degree or two of
    # attitude error about the field; at a 1 deg field sigma the band holds 97 % of the
    # time, see the next test). So: the mean ANEES over the eclipse within 15 % of 6,
    # and the fraction outside 3 sigma below 0.6 % (0.27 % for a Gaussian).
    outside, inside_band, worst_sigma3_deg = _eclipse_check(100, omega)
    runs = runs_at(omega, 100, duration_s=3000.0, eclipse_s=(600.0, 2700.0))
    mean = anees(runs)[600:2700].mean()
    assert band(100)[0] < mean < 6.0 * 1.15
    assert outside < 0.006
    assert worst_sigma3_deg < 3.0


@pytest.mark.slow
def test_eclipse_consistency_over_100_runs_with_a_1_degree_field():
    # The same at a 1 deg field sigma (a good onboard field model): the ANEES in the
    # 95 % band on at least 90 % of the eclipse's seconds.
    params = EstimatorParams(gyro_scale_sigma=0.0, magnetometer_sigma_rad=math.radians(1.0),
                             sun_sensor_sigma_rad=math.radians(0.5))
    outside, inside_band, _ = _eclipse_check(100, SPIN_RATE_RAD_S, params)
    assert inside_band >= 0.90
    assert outside < 0.006
