"""Misalignment and scale factor: M = (I + diag(s)) exp([r]x) applied as written, drawn as stated.

The exact checks compare with SciPy's ``Rotation.from_rotvec`` (an
independent rotation code), so the tolerance is rounding: 1e-15 relative,
a few ulp of the products and sums in the two codes.
"""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from aosat_mj.errors import ConfigError
from aosat_mj.sensors import (
    Gyro, GyroParams, Magnetometer, MagnetometerParams, SunSensor, SunSensorParams, mounting_matrix,
    rotation_matrix,
)

R_FIXED = (0.01, -0.02, 0.03)  # [rad]
S_FIXED = (1e-3, -2e-3, 3e-3)  # [-]
FIXED = dict(misalignment_rad=R_FIXED, misalignment_sigma_rad=0.0, scale_factor_error=S_FIXED,
             scale_factor_error_sigma=0.0)
OMEGA = np.array([0.1, -0.02, 0.005])  # [rad/s]
B = np.array([2e-5, -3e-5, 1e-5])  # [T]


def expected_matrix(r, s):
    return np.diag(1.0 + np.asarray(s)) @ Rotation.from_rotvec(r).as_matrix()


def test_rotation_matrix_is_rodrigues_and_identity_at_zero():
    for r in ([0.0, 0.0, 0.0], R_FIXED, [1.0, -2.0, 0.5]):
        np.testing.assert_allclose(rotation_matrix(r), Rotation.from_rotvec(r).as_matrix(), rtol=0, atol=1e-15)
    assert np.array_equal(rotation_matrix([0.0, 0.0, 0.0]), np.eye(3))
    np.testing.assert_allclose(mounting_matrix(R_FIXED, S_FIXED), expected_matrix(R_FIXED, S_FIXED),
                               rtol=0, atol=1e-15)


def test_gyro_reads_through_the_mounting_matrix_exactly():
    params = GyroParams(noise_density_rad_s_rthz=0.0, rate_random_walk_rad_s2_rthz=0.0,
                        initial_bias_sigma_rad_s=0.0, **FIXED)
    gyro = Gyro(params, np.random.default_rng(1))
    np.testing.assert_allclose(gyro.read(OMEGA, 0.1), expected_matrix(R_FIXED, S_FIXED) @ OMEGA,
                               rtol=1e-15, atol=1e-18)


def test_magnetometer_reads_through_the_mounting_matrix_exactly():
    params = MagnetometerParams(noise_sigma_t=0.0, **FIXED)
    mag = Magnetometer(params, np.random.default_rng(2))
    np.testing.assert_allclose(mag.read(B), expected_matrix(R_FIXED, S_FIXED) @ B, rtol=1e-15, atol=1e-21)


def test_sun_sensor_reads_through_the_mounting_matrix_then_normalises():
    sun_body = np.array([0.36, 0.48, -0.8])  # 37 deg from the -z boresight: in the field of view
    params = SunSensorParams(noise_sigma_rad=0.0, **FIXED)
    direction, valid = SunSensor(params, np.random.default_rng(3)).read(sun_body, False)
    expected = expected_matrix(R_FIXED, S_FIXED) @ sun_body
    assert valid
    np.testing.assert_allclose(direction, expected / np.linalg.norm(expected), rtol=0, atol=2e-16)


def _decompose(m):
    """(r, s) of M = (I + diag(s)) R: each row of R is a unit vector."""
    s = np.linalg.norm(m, axis=1) - 1.0
    return Rotation.from_matrix(m / (1.0 + s)[:, None]).as_rotvec(), s


def test_drawn_misalignment_and_scale_have_their_mean_and_sigma():
    # 2000 gyros x 3 axes = 6000 draws of each. The rotation vector recovered from M
    # is r0 + sigma z exactly (to rounding), so its sample statistics test the draw:
    # mean within 4 SE (sigma / sqrt(n)), std within 4 SE (sigma / sqrt(2 (n - 1)), 3.7 %).
    sigma_r, sigma_s, n = 0.01, 0.005, 2000
    params = GyroParams(misalignment_rad=R_FIXED, misalignment_sigma_rad=sigma_r,
                        scale_factor_error=S_FIXED, scale_factor_error_sigma=sigma_s)
    draws = [_decompose(Gyro(params, np.random.default_rng(seed)).mounting) for seed in range(n)]
    r = np.array([d[0] for d in draws])
    s = np.array([d[1] for d in draws])
    for samples, fixed, sigma in ((r, R_FIXED, sigma_r), (s, S_FIXED, sigma_s)):
        np.testing.assert_allclose(samples.mean(axis=0), fixed, rtol=0, atol=4 * sigma / math.sqrt(n))
        np.testing.assert_allclose((samples - fixed).std(ddof=1), sigma, rtol=4 / math.sqrt(2 * (3 * n - 1)))
        # The three axes are independent: cross-correlations within 4 / sqrt(n) = 0.09.
        corr = np.corrcoef((samples - fixed).T)
        assert np.all(np.abs(corr[np.triu_indices(3, 1)]) < 4 / math.sqrt(n))


def test_the_mounting_draw_does_not_shift_the_noise_stream():
    # Six normals at construction whatever the sigmas: the bias walk and the noise that
    # follow are the same draws, so the bias is the same bit for bit after many reads.
    aligned = Gyro(GyroParams(misalignment_sigma_rad=0.0, scale_factor_error_sigma=0.0),
                   np.random.default_rng(9))
    mounted = Gyro(GyroParams(misalignment_sigma_rad=0.02, scale_factor_error_sigma=0.01),
                   np.random.default_rng(9))
    for _ in range(50):
        a, b = aligned.read(OMEGA, 0.1), mounted.read(OMEGA, 0.1)
    assert np.array_equal(aligned.bias_rad_s, mounted.bias_rad_s)
    np.testing.assert_allclose(b - mounted.mounting @ OMEGA, a - OMEGA, rtol=0, atol=1e-17)
    assert not np.array_equal(mounted.mounting, np.eye(3))


def test_default_mounting_sigmas_are_the_stated_ones():
    # ADIS16460: +-1 deg axis-to-frame and +-1 % sensitivity, as 3 sigma.
    assert GyroParams().misalignment_sigma_rad == pytest.approx(math.radians(1 / 3), rel=1e-15)
    assert GyroParams().scale_factor_error_sigma == pytest.approx(0.01 / 3, rel=1e-15)
    assert MagnetometerParams().misalignment_sigma_rad == pytest.approx(math.radians(0.5), rel=1e-15)
    assert SunSensorParams().scale_factor_error_sigma == 0.0


@pytest.mark.parametrize("cls, section", [(GyroParams, "gyro"), (MagnetometerParams, "magnetometer"),
                                          (SunSensorParams, "sun_sensor")])
def test_bad_mounting_values_are_one_line_config_errors(cls, section):
    cases = [
        (dict(misalignment_rad=(0.0, 0.0)), rf"{section}\.misalignment_rad = \[0\.0, 0\.0\] is not allowed"),
        (dict(misalignment_rad=(0.0, 0.2, 0.0)), rf"{section}\.misalignment_rad = \[0\.0, 0\.2, 0\.0\] is not allowed"),
        (dict(misalignment_sigma_rad=-1e-3), rf"{section}\.misalignment_sigma_rad = -0\.001 is not allowed"),
        (dict(scale_factor_error=(0.5, 0.0, 0.0)), rf"{section}\.scale_factor_error = \[0\.5, 0\.0, 0\.0\]"),
        (dict(scale_factor_error_sigma=float("nan")), rf"{section}\.scale_factor_error_sigma = nan"),
        (dict(perfect=1), rf"{section}\.perfect = 1 is not allowed: expected true or false"),
    ]
    for kwargs, pattern in cases:
        with pytest.raises(ConfigError, match=pattern) as info:
            cls(**kwargs)
        assert "\n" not in str(info.value) and "expected" in str(info.value)
