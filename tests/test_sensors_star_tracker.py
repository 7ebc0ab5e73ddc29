"""Star-tracker head: when it gives a solution (update period, rate across the boresight, Sun and Earth
exclusions), and its error.

Availability is tested with the error off (``perfect``) 1e-9 rad or 1e-9 rad/s
either side of each limit: far above the rounding of the cosine tests and
far below anything physical. Statistics: 4 standard errors (a 4-sigma band,
left by chance with probability 6e-5; the seeds are fixed).
"""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from aosat_mj.errors import ConfigError
from aosat_mj.rotations import matrix_to_quat_wxyz
from aosat_mj.sensors import ARCSEC_RAD, SecondStarTrackerParams, StarTracker, StarTrackerParams
from aosat_mj.sensors.star_tracker import tracker_axes

ROT_BI = Rotation.from_rotvec([0.3, -1.1, 2.0]).as_matrix()
BORESIGHT = np.array([0.0, 0.0, -1.0])
EARTH_RADIUS_RAD = math.asin(6378.137 / 6778.137)  # [rad] seen from 400 km
CALM = dict(omega_body_rad_s=np.zeros(3), sun_body=np.array([1.0, 0.0, 0.0]), eclipse=False,
            nadir_body=np.array([0.0, 0.0, 1.0]), earth_angular_radius_rad=EARTH_RADIUS_RAD)


def tilted(angle_rad, azimuth_rad=0.7):
    """A unit vector at angle_rad from the boresight."""
    across = np.array([math.cos(azimuth_rad), math.sin(azimuth_rad), 0.0])
    return math.cos(angle_rad) * BORESIGHT + math.sin(angle_rad) * across


def solution(tracker, t_s=0.0, **overrides):
    """The head's q_bi for a due solution, or None."""
    tracker.reset_schedule()  # each probe a due solution
    out = tracker.read(t_s, ROT_BI, **{**CALM, **overrides})
    return None if out is None else out.q_bi_wxyz


def test_perfect_solution_is_the_true_attitude():
    q = solution(StarTracker(StarTrackerParams(enabled=True, perfect=True), np.random.default_rng(0)))
    np.testing.assert_allclose(q, matrix_to_quat_wxyz(ROT_BI), rtol=0, atol=1e-15)
    assert q[0] >= 0.0 and abs(np.linalg.norm(q) - 1.0) < 1e-15


def test_rate_limit_is_on_the_rate_across_the_boresight():
    # The limit applies to |omega - (omega . z) z|: a turn about the boresight only rolls
    # the star field, so a head on the spin axis keeps its solution at any spin rate.
    params = StarTrackerParams(enabled=True, perfect=True)
    tracker = StarTracker(params, np.random.default_rng(0))
    across = np.array([0.6, 0.8, 0.0])  # unit, normal to the boresight -z
    spin = 0.5 * BORESIGHT  # [rad/s] 29 times the limit, about the boresight
    assert solution(tracker, omega_body_rad_s=(params.max_rate_rad_s - 1e-9) * across + spin) is not None
    assert solution(tracker, omega_body_rad_s=(params.max_rate_rad_s + 1e-9) * across + spin) is None
    assert solution(tracker, omega_body_rad_s=spin) is not None


def test_sun_exclusion_in_sunlight_only():
    params = StarTrackerParams(enabled=True, perfect=True)
    tracker = StarTracker(params, np.random.default_rng(0))
    edge = params.sun_exclusion_rad
    assert solution(tracker, sun_body=tilted(edge + 1e-9)) is not None
    assert solution(tracker, sun_body=tilted(edge - 1e-9)) is None
    assert solution(tracker, sun_body=BORESIGHT) is None
    assert solution(tracker, sun_body=BORESIGHT, eclipse=True) is not None  # no Sun in the shadow


def test_earth_exclusion_is_the_disc_plus_the_limb_margin():
    params = StarTrackerParams(enabled=True, perfect=True)
    tracker = StarTracker(params, np.random.default_rng(0))
    edge = EARTH_RADIUS_RAD + params.earth_limb_exclusion_rad  # 90.3 deg at 400 km with 20 deg
    assert solution(tracker, nadir_body=tilted(edge + 1e-9)) is not None
    assert solution(tracker, nadir_body=tilted(edge - 1e-9)) is None
    assert solution(tracker, nadir_body=-BORESIGHT) is not None  # nominal: boresight at the zenith


def test_update_period_on_the_control_clock():
    # 1 s period, 0.1 s control steps: t = k * 0.1 summed as the simulator's clock
    # is (rounding ~1e-16), solutions at t = 0, 1, 2, ... s only.
    tracker = StarTracker(StarTrackerParams(enabled=True), np.random.default_rng(1))
    t, due = 0.0, []
    for k in range(35):
        if tracker.read(t, ROT_BI, **CALM) is not None:
            due.append(k)
        t += 0.1
    assert due == [0, 10, 20, 30]


def test_error_statistics_in_the_tracker_frame():
    # 4000 solutions; the error rotation, R_true^T R_measured as a rotation vector in
    # body axes, projected on the tracker axes: std within 4 SE (4 / sqrt(2 (n - 1)) =
    # 4.5 %) of 6 arcsec across and 40 arcsec about the boresight; mean within 4 SE.
    params = StarTrackerParams(enabled=True, update_period_s=1e-3)
    tracker = StarTracker(params, np.random.default_rng(2))
    n = 4000
    q = np.array([tracker.read(float(k), ROT_BI, **CALM).q_bi_wxyz for k in range(n)])
    measured = Rotation.from_quat(q[:, [1, 2, 3, 0]]).as_matrix()
    error_body = Rotation.from_matrix(ROT_BI.T @ measured).as_rotvec()
    error_tracker = error_body @ np.array(tracker_axes(params.boresight_body)).T
    sigma = np.array([params.cross_boresight_sigma_rad] * 2 + [params.roll_sigma_rad])
    np.testing.assert_allclose(sigma, [6 * ARCSEC_RAD, 6 * ARCSEC_RAD, 40 * ARCSEC_RAD], rtol=1e-15)
    np.testing.assert_allclose(error_tracker.std(axis=0, ddof=1), sigma, rtol=4 / math.sqrt(2 * (n - 1)))
    np.testing.assert_allclose(error_tracker.mean(axis=0), 0.0, atol=4 * sigma.max() / math.sqrt(n))
    # The roll error is about the boresight itself (z_T): the large error lies along it.
    assert abs(np.corrcoef(error_body[:, 2], error_tracker[:, 2])[0, 1]) > 0.99


def test_three_normals_per_read_whatever_the_outcome():
    a = StarTracker(StarTrackerParams(enabled=True, update_period_s=1e-3), np.random.default_rng(3))
    b = StarTracker(StarTrackerParams(enabled=True, update_period_s=1e-3), np.random.default_rng(3))
    a.read(0.0, ROT_BI, **CALM)
    assert b.read(0.0, ROT_BI, **{**CALM, "sun_body": BORESIGHT}) is None  # blinded
    assert np.array_equal(a.read(1.0, ROT_BI, **CALM).q_bi_wxyz, b.read(1.0, ROT_BI, **CALM).q_bi_wxyz)


@pytest.mark.parametrize("kwargs, pattern", [
    (dict(cross_boresight_sigma_rad=-1e-5), r"star_tracker\.cross_boresight_sigma_rad = -1e-05 is not allowed: "
                                            r"expected a number in \[0, 0\.1\] rad: 1 sigma"),
    (dict(roll_sigma_rad=float("inf")), r"star_tracker\.roll_sigma_rad = inf is not allowed"),
    (dict(boresight_body=(0.0, 0.0, 0.0)), r"star_tracker\.boresight_body = \[0\.0, 0\.0, 0\.0\] is not allowed"),
    (dict(update_period_s=0.0), r"star_tracker\.update_period_s = 0\.0 is not allowed"),
    (dict(sun_exclusion_rad=4.0), r"star_tracker\.sun_exclusion_rad = 4\.0 is not allowed"),
    (dict(enabled="yes"), r"star_tracker\.enabled = 'yes' is not allowed: expected true or false"),
])
@pytest.mark.parametrize("params", [StarTrackerParams, SecondStarTrackerParams])
def test_bad_star_tracker_values_are_one_line_config_errors(kwargs, pattern, params):
    # Each head's message names its own section.
    pattern = pattern.replace("star_tracker", params.SECTION)
    with pytest.raises(ConfigError, match=pattern) as info:
        params(**kwargs)
    assert "\n" not in str(info.value)
