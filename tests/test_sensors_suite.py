"""The suite: one stream per sensor, bit-for-bit determinism, and the coils' field in the magnetometer."""

import dataclasses
import math
from types import SimpleNamespace

import numpy as np
import pytest

from aosat_mj.errors import ConfigError
from aosat_mj.sensors import (
    COIL_COUPLING_DEFAULT, Gyro, GyroParams, Magnetometer, MagnetometerParams, SecondStarTrackerParams,
    SensorSuite, StarTracker, StarTrackerParams, SunSensorParams, ThirdStarTrackerParams, dipole_coupling_t_per_am2,
    sensor_suite,
)
from controllers.base import SensorReadings

B_BODY_T = np.array([2e-5, -3e-5, 1e-5])
DIPOLE = np.array([0.1, -0.2, 0.05])  # [A m^2]


def scenario(**sections):
    base = dict(gyro=GyroParams(), magnetometer=MagnetometerParams(), sun_sensor=SunSensorParams(),
                star_tracker=StarTrackerParams(), star_tracker_2=SecondStarTrackerParams(),
                star_tracker_3=ThirdStarTrackerParams())
    return SimpleNamespace(**{**base, **sections})


def run(suite, steps=30):
    rng = np.random.default_rng(99)  # the same truth for every suite
    out = []
    for k in range(steps):
        out.append(suite.read(
            t_s=0.1 * k, omega_body_rad_s=1e-3 * rng.standard_normal(3), b_body_t=B_BODY_T,
            sun_body=np.array([0.0, 0.8, -0.6]), eclipse=k % 7 == 6, wheel_speed_rad_s=1.0, dt_s=0.1,
            rot_bi=np.eye(3), nadir_body=np.array([0.0, 0.0, 1.0]), earth_angular_radius_rad=1.2,
            dipole_body_am2=DIPOLE * (k % 3)))
    return out


def same(a, b):
    for x, y in zip(a, b):
        if isinstance(x, tuple) or isinstance(y, tuple):  # the star solutions
            if not (isinstance(x, tuple) and isinstance(y, tuple) and len(x) == len(y)
                    and all(u.head == v.head and np.array_equal(u.q_bi_wxyz, v.q_bi_wxyz) for u, v in zip(x, y))):
                return False
        elif isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
            if not (isinstance(x, np.ndarray) and isinstance(y, np.ndarray) and np.array_equal(x, y, equal_nan=True)):
                return False
        elif x != y:
            return False
    return True


def test_same_seed_same_readings_bit_for_bit():
    sc = scenario(star_tracker=StarTrackerParams(enabled=True, update_period_s=0.2))
    a, b, c = run(sensor_suite(sc, 5)), run(sensor_suite(sc, 5)), run(sensor_suite(sc, 6))
    assert all(isinstance(r, SensorReadings) for r in a)
    assert all(same(x, y) for x, y in zip(a, b))
    assert not same(a[0], c[0])
    assert sum(len(r.star_solutions) for r in a) == 15  # every other step at 0.2 s


def test_one_sensors_settings_do_not_shift_anothers_stream():
    base = run(sensor_suite(scenario(), 5))
    changed = run(sensor_suite(scenario(
        sun_sensor=SunSensorParams(kind="coarse", noise_sigma_rad=0.1, misalignment_sigma_rad=0.0),
        star_tracker=StarTrackerParams(enabled=True)), 5))
    for x, y in zip(base, changed):
        assert np.array_equal(x.omega_body_rad_s, y.omega_body_rad_s)
        assert np.array_equal(x.b_body_t, y.b_body_t)
    assert not all(np.array_equal(x.sun_body, y.sun_body, equal_nan=True) for x, y in zip(base, changed))


def test_streams_are_spawned_in_the_stated_order():
    # Gyro, magnetometer, Sun sensor: the children 0, 1, 2 of SeedSequence(seed), as before
    # the star tracker (child 3) was added.
    suite = sensor_suite(scenario(), 11)
    seeds = np.random.SeedSequence(11).spawn(3)
    gyro = Gyro(GyroParams(), np.random.default_rng(seeds[0]))
    mag = Magnetometer(MagnetometerParams(), np.random.default_rng(seeds[1]))
    assert np.array_equal(suite.gyro.read(np.ones(3), 0.1), gyro.read(np.ones(3), 0.1))
    assert np.array_equal(suite.magnetometer.read(B_BODY_T), mag.read(B_BODY_T))
    assert suite.star_trackers == ()


def test_each_head_has_its_own_stream_and_a_second_does_not_shift_the_first():
    # Head 1 is child 3 of SeedSequence(seed) whether head 2 (child 4) flies or not.
    one = run(sensor_suite(scenario(star_tracker=StarTrackerParams(enabled=True)), 7))
    two = run(sensor_suite(scenario(star_tracker=StarTrackerParams(enabled=True),
                                   star_tracker_2=SecondStarTrackerParams(enabled=True)), 7))
    first = [s for r in two for s in r.star_solutions if s.head == 0]
    assert [s.q_bi_wxyz.tolist() for r in one for s in r.star_solutions] == [s.q_bi_wxyz.tolist() for s in first]
    second = [s for r in two for s in r.star_solutions if s.head == 1]
    assert len(second) == len(first) == 3  # 1 Hz over 3 s
    alone = StarTracker(SecondStarTrackerParams(enabled=True),
                        np.random.default_rng(np.random.SeedSequence(7).spawn(6)[4]), head=1)
    assert second[0].q_bi_wxyz.tolist() == alone.read(
        0.0, np.eye(3), np.zeros(3), np.array([0.0, 0.8, -0.6]), False, np.array([0.0, 0.0, 1.0]),
        1.2).q_bi_wxyz.tolist()
    assert second[0].boresight_body == (1.0, 0.0, 0.0) and first[0].boresight_body == (0.0, 0.0, -1.0)


def test_perfect_suite_reads_the_truth():
    sc = scenario(gyro=GyroParams(perfect=True), magnetometer=MagnetometerParams(perfect=True),
                  sun_sensor=SunSensorParams(perfect=True),
                  star_tracker=StarTrackerParams(enabled=True, perfect=True))
    r = sensor_suite(sc, 0).read(
        t_s=0.0, omega_body_rad_s=np.array([1e-3, 0, 0]), b_body_t=B_BODY_T, sun_body=np.array([0.0, 0.8, -0.6]),
        eclipse=False, wheel_speed_rad_s=2.0, dt_s=0.1, rot_bi=np.eye(3), nadir_body=np.array([0.0, 0.0, 1.0]),
        earth_angular_radius_rad=1.2, dipole_body_am2=DIPOLE)
    assert np.array_equal(r.omega_body_rad_s, [1e-3, 0, 0]) and np.array_equal(r.b_body_t, B_BODY_T)
    assert r.sun_valid and np.array_equal(r.sun_body, [0.0, 0.8, -0.6])
    (solution,) = r.star_solutions
    assert np.array_equal(solution.q_bi_wxyz, [1.0, 0.0, 0.0, 0.0]) and r.wheel_speed_rad_s == 2.0


# ---------------------------------------------------------------- the coils' field


def test_reading_moves_by_exactly_c_m():
    # Same seed with and without the dipole: the difference is C m, to the rounding of
    # sums of ~30 uT (a few ulp, 1e-20 T), with the noise, bias and mounting all on.
    params = MagnetometerParams(bias_t=(1e-7, -2e-7, 3e-7), misalignment_sigma_rad=0.01)
    with_coils = Magnetometer(params, np.random.default_rng(4)).read(B_BODY_T, DIPOLE)
    without = Magnetometer(params, np.random.default_rng(4)).read(B_BODY_T, None)
    c = params.coil_coupling_matrix
    np.testing.assert_allclose(with_coils - without, c @ DIPOLE, rtol=0, atol=1e-20)


def test_default_coupling_is_the_point_dipole_at_0p15_m():
    # mu0/(4 pi r^3) (3 r^ r^T - I) for r = 0.15 m along z: 2.963e-5 T/(A m^2) diag(-1, -1, 2).
    k = 1e-7 / 0.15**3
    np.testing.assert_allclose(np.reshape(COIL_COUPLING_DEFAULT, (3, 3)), k * np.diag([-1.0, -1.0, 2.0]),
                               rtol=1e-15, atol=0)
    field = np.reshape(COIL_COUPLING_DEFAULT, (3, 3)) @ np.full(3, 0.2)
    np.testing.assert_allclose(field, [-5.926e-6, -5.926e-6, 11.852e-6], rtol=1e-3)
    assert np.linalg.norm(field) == pytest.approx(14.5e-6, rel=2e-3)  # 30-70 % of the geomagnetic field


def test_point_dipole_matches_a_small_current_loop():
    # Outside authority: the exact field of a circular loop of radius a, current I, on
    # its axis, B = mu0 I a^2 / (2 (a^2 + z^2)^1.5) (Jackson 1999, section 5.5). With
    # a = 1 mm at 0.15 m it differs from the dipole's by (3/2)(a/z)^2 = 7e-5: tolerance
    # 2e-4. Off the axis, a static field in free space is curl- and divergence-free, so
    # the coupling of any dipole is symmetric and traceless, at every position.
    a, current, z = 1e-3, 1.0, 0.15
    m = current * math.pi * a**2  # [A m^2] along +z
    on_axis = 4e-7 * math.pi * current * a**2 / (2 * (a**2 + z**2) ** 1.5)
    c = np.reshape(dipole_coupling_t_per_am2([0.0, 0.0, z]), (3, 3))
    assert c[2, 2] * m == pytest.approx(on_axis, rel=2e-4)
    for r in ([z, 0.0, 0.0], [0.05, -0.1, 0.12], [-0.2, 0.03, 0.0]):
        c_r = np.reshape(dipole_coupling_t_per_am2(r), (3, 3))
        np.testing.assert_allclose(c_r, c_r.T, rtol=0, atol=1e-21)
        assert abs(np.trace(c_r)) < 1e-15 * np.abs(c_r).max()


def test_bad_coupling_is_a_one_line_config_error():
    with pytest.raises(ConfigError, match=r"magnetometer\.coil_coupling_t_per_am2 = \[0\.0, 0\.0\] is not allowed: "
                                          r"expected 9 finite numbers"):
        MagnetometerParams(coil_coupling_t_per_am2=(0.0, 0.0))
    with pytest.raises(ConfigError, match=r"magnetometer\.coil_coupling_t_per_am2 = "):
        MagnetometerParams(coil_coupling_t_per_am2=(float("nan"),) * 9)
    with pytest.raises(ConfigError, match=r"dipole_coupling\.r_m = "):
        dipole_coupling_t_per_am2([0.0, 0.0, 0.0])


def test_params_round_trip_through_the_scenario_loader():
    # Every field is a type the loader takes: bool, float, None-or-float, str, tuples of floats.
    from aosat_mj.config import _coerce

    for params in (GyroParams(), MagnetometerParams(), SunSensorParams(), StarTrackerParams()):
        for f in dataclasses.fields(params):
            value = getattr(params, f.name)
            given = list(value) if isinstance(value, tuple) else value
            assert _coerce(f"x.{f.name}", given, f.default) == value
    assert math.isclose(MagnetometerParams().coil_coupling_t_per_am2[8], 2e-7 / 0.15**3, rel_tol=1e-15)


def test_a_third_head_has_its_own_stream_and_shifts_neither_of_the_others():
    # Head 3 is child 5 of SeedSequence(seed): heads 1 and 2 read the same with it fitted or not.
    two = run(sensor_suite(scenario(star_tracker=StarTrackerParams(enabled=True),
                                   star_tracker_2=SecondStarTrackerParams(enabled=True)), 7))
    three = run(sensor_suite(scenario(star_tracker=StarTrackerParams(enabled=True),
                                     star_tracker_2=SecondStarTrackerParams(enabled=True),
                                     star_tracker_3=ThirdStarTrackerParams(enabled=True)), 7))
    for head in (0, 1):
        assert ([s.q_bi_wxyz.tolist() for r in two for s in r.star_solutions if s.head == head]
                == [s.q_bi_wxyz.tolist() for r in three for s in r.star_solutions if s.head == head])
    third = [s for r in three for s in r.star_solutions if s.head == 2]
    assert len(third) == 3 and third[0].boresight_body == (-1.0, 0.0, 0.0)
    alone = StarTracker(ThirdStarTrackerParams(enabled=True),
                        np.random.default_rng(np.random.SeedSequence(7).spawn(6)[5]), head=2)
    assert third[0].q_bi_wxyz.tolist() == alone.read(
        0.0, np.eye(3), np.zeros(3), np.array([0.0, 0.8, -0.6]), False, np.array([0.0, 0.0, 1.0]),
        1.2).q_bi_wxyz.tolist()


def test_the_suite_is_built_from_its_own_sections():
    # The component takes its sections, not the scenario: one section for each head, fitted or not.
    sc = scenario(star_tracker=StarTrackerParams(enabled=True))
    heads = (sc.star_tracker, sc.star_tracker_2, sc.star_tracker_3)
    direct = run(SensorSuite(sc.gyro, sc.magnetometer, sc.sun_sensor, heads, 5))
    assert all(same(a, b) for a, b in zip(direct, run(sensor_suite(sc, 5))))
    with pytest.raises(ValueError, match="heads: 2 sections is not allowed"):
        SensorSuite(sc.gyro, sc.magnetometer, sc.sun_sensor, heads[:2], 5)
