"""The Sun sensor's classes: the fine sensor's field of view, the coarse class's accuracy.

Statistical bounds use fixed seeds and a stated false-alarm rate (the
probability that a correct model fails the bound by chance): 1e-3.
"""

import math

import numpy as np
import pytest
from scipy import stats

from aosat_mj.errors import ConfigError
from aosat_mj.sensors import SunSensor, SunSensorParams
from aosat_mj.sensors.sun_sensor import FACES_BODY

ALIGNED = dict(misalignment_sigma_rad=0.0, scale_factor_error_sigma=0.0)
FALSE_ALARM = 1e-3


def direction_at(boresight, angle_rad, azimuth_rad=0.3):
    """A unit vector at angle_rad from the unit boresight, at some azimuth about it."""
    b = np.asarray(boresight, float)
    u = np.cross(b, [1.0, 0.0, 0.0] if abs(b[0]) < 0.9 else [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    w = np.cross(b, u)
    across = math.cos(azimuth_rad) * u + math.sin(azimuth_rad) * w
    return math.cos(angle_rad) * b + math.sin(angle_rad) * across


def test_class_defaults_are_the_stated_ones():
    fine, coarse, ideal = (SunSensorParams(kind=k) for k in ("fine", "coarse", "ideal_full_sky"))
    assert coarse.kind == SunSensorParams().kind == "coarse"  # the default class: the whole sky
    assert fine.fov_half_angle == pytest.approx(math.radians(70.0), rel=1e-15)  # NFSS-411: 140 deg cone
    assert fine.sigma_rad == pytest.approx(math.radians(0.1), rel=1e-15)
    assert coarse.sigma_rad == pytest.approx(math.radians(3.0), rel=1e-15)
    assert ideal.sigma_rad == pytest.approx(math.radians(0.5), rel=1e-15)  # the former model
    assert coarse.fov_half_angle == ideal.fov_half_angle == math.pi
    assert fine.boresight_body == (0.0, 0.0, -1.0)  # the model's sun_sensor site


@pytest.mark.parametrize("boresight, half_angle", [((0.0, 0.0, -1.0), None), ((1.0, 1.0, 0.0), 0.5)])
def test_fine_sensor_field_of_view_edge(boresight, half_angle):
    # 1e-9 rad either side of the edge: far above the rounding of the cosine test
    # (1e-16) and far below anything physical. Noise on: validity is decided on the
    # true direction, so the noise cannot move the edge.
    params = SunSensorParams(kind="fine", boresight_body=boresight, fov_half_angle_rad=half_angle)
    sensor = SunSensor(params, np.random.default_rng(4))
    edge = params.fov_half_angle
    unit = np.asarray(boresight) / np.linalg.norm(boresight)
    for azimuth in (0.0, 1.0, 2.5, 4.0):
        inside, valid_in = sensor.read(direction_at(unit, edge - 1e-9, azimuth), False)
        outside, valid_out = sensor.read(direction_at(unit, edge + 1e-9, azimuth), False)
        assert valid_in and np.all(np.isfinite(inside))
        assert not valid_out and np.all(np.isnan(outside))
    assert not sensor.read(-unit, False)[1]  # behind the sensor


def test_out_of_view_reads_keep_the_stream():
    # 3 normals per read whatever the geometry: after reads out of view, the stream is
    # where it would be after reads in view.
    inside = direction_at((0, 0, -1), 0.2)
    a = SunSensor(SunSensorParams(), np.random.default_rng(5))
    b = SunSensor(SunSensorParams(), np.random.default_rng(5))
    for _ in range(4):
        a.read(inside, False)
        b.read(-inside, False)  # out of view
    assert np.array_equal(a.read(inside, False)[0], b.read(inside, False)[0])


@pytest.mark.parametrize("kind", ["coarse", "ideal_full_sky"])
def test_full_sky_classes_see_every_direction(kind):
    sensor = SunSensor(SunSensorParams(kind=kind), np.random.default_rng(6))
    rng = np.random.default_rng(7)
    directions = np.vstack([np.eye(3), -np.eye(3), rng.standard_normal((200, 3))])
    assert all(sensor.read(d, False)[1] for d in directions)
    assert not sensor.read(directions[0], True)[1]  # but not in eclipse


def test_fine_faces_see_every_direction_through_the_unit_nearest_the_sun():
    # Six NFSS-411 units: the Sun is at most 54.7 deg (the cube's corner) from the nearest
    # face normal, inside each unit's 70 deg, so every direction has a reading; with the
    # noise off it is that unit's mounting applied to the truth, normalised.
    params = SunSensorParams(kind="fine_faces", noise_sigma_rad=0.0, misalignment_sigma_rad=0.01)
    sensor = SunSensor(params, np.random.default_rng(11))
    assert len(sensor.mountings) == 6 and len({m.tobytes() for m in sensor.mountings}) == 6
    rng = np.random.default_rng(12)
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) / math.sqrt(3.0)
    for d in np.vstack([np.eye(3), -np.eye(3), corners, rng.standard_normal((200, 3))]):
        d = d / np.linalg.norm(d)
        reading, valid = sensor.read(d, False)
        assert valid
        unit = int(np.argmax(np.array(FACES_BODY) @ d))
        expected = sensor.mountings[unit] @ d
        np.testing.assert_allclose(reading, expected / np.linalg.norm(expected), rtol=0, atol=1e-15)
    assert not sensor.read(np.array([1.0, 0.0, 0.0]), True)[1]  # not in eclipse
    default = SunSensorParams(kind="fine_faces")
    assert default.sigma_rad == pytest.approx(math.radians(0.1), rel=1e-15)  # the NFSS-411's
    assert default.fov_half_angle == pytest.approx(math.radians(70.0), rel=1e-15)


def test_coarse_error_distribution_matches_its_sigma():
    # The two components of the error across the line of sight are N(0, sigma^2) each
    # (to first order: at 3 deg the second-order terms are ~sigma^2 / 6 = 5e-4 relative,
    # 0.2 % of the chi-square band below). Sum of squares / sigma^2 over n reads ~
    # chi-square(2n): two-sided band at a false-alarm rate of 1e-3. The angle itself is
    # Rayleigh(sigma): Kolmogorov-Smirnov p-value above 1e-3.
    params = SunSensorParams(kind="coarse", **ALIGNED)
    sigma, n = params.sigma_rad, 4000
    sensor = SunSensor(params, np.random.default_rng(8))
    truth = np.array([0.6, -0.48, 0.64])
    truth /= np.linalg.norm(truth)
    readings = np.array([sensor.read(truth, False)[0] for _ in range(n)])
    u = np.cross(truth, [0.0, 0.0, 1.0])
    u /= np.linalg.norm(u)
    w = np.cross(truth, u)
    statistic = float(np.sum((readings @ u) ** 2 + (readings @ w) ** 2)) / sigma**2
    low, high = stats.chi2.ppf([FALSE_ALARM / 2, 1 - FALSE_ALARM / 2], 2 * n)
    assert low < statistic < high
    angles = np.arccos(np.clip(readings @ truth, -1.0, 1.0))
    assert stats.kstest(angles / sigma, "rayleigh").pvalue > FALSE_ALARM
    # The same test rejects a sensor 20 % worse than stated: the bound has teeth.
    assert stats.kstest(angles / (0.8 * sigma), "rayleigh").pvalue < FALSE_ALARM


def test_fine_noise_is_its_stated_sigma():
    # Std of each transverse component within 4 SE (sigma / sqrt(2 (n - 1)), 4 % at n = 5000).
    params = SunSensorParams(**ALIGNED)
    sensor = SunSensor(params, np.random.default_rng(10))
    truth = direction_at((0, 0, -1), 0.5)
    readings = np.array([sensor.read(truth, False)[0] for _ in range(5000)])
    u = np.cross(truth, [1.0, 0.0, 0.0])
    u /= np.linalg.norm(u)
    w = np.cross(truth, u)
    np.testing.assert_allclose(np.column_stack([readings @ u, readings @ w]).std(axis=0, ddof=1),
                               params.sigma_rad, rtol=4 / math.sqrt(2 * 4999))


@pytest.mark.parametrize("kwargs, pattern", [
    (dict(kind="medium"), r"sun_sensor\.kind = 'medium' is not allowed: expected 'fine' or 'fine_faces' or "
                          r"'coarse' or 'ideal_full_sky'"),
    (dict(boresight_body=(0.0, 0.0, 0.0)), r"sun_sensor\.boresight_body = \[0\.0, 0\.0, 0\.0\] is not allowed: "
                                           r"expected a direction"),
    (dict(boresight_body=(1.0, 0.0)), r"sun_sensor\.boresight_body = \[1\.0, 0\.0\] is not allowed"),
    (dict(fov_half_angle_rad=-0.1), r"sun_sensor\.fov_half_angle_rad = -0\.1 is not allowed"),
    (dict(kind="coarse", fov_half_angle_rad=1.0), r"sun_sensor\.fov_half_angle_rad = 1\.0 is not allowed: "
                                                  r"expected none for sun_sensor\.kind = 'coarse'"),
    (dict(noise_sigma_rad=-0.01), r"sun_sensor\.noise_sigma_rad = -0\.01 is not allowed"),
])
def test_bad_sun_sensor_values_are_one_line_config_errors(kwargs, pattern):
    with pytest.raises(ConfigError, match=pattern) as info:
        SunSensorParams(**kwargs)
    assert "\n" not in str(info.value)
