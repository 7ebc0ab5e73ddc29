"""The wheel-pitch pointing law (controllers/pointing.py) against hand-computed cases.

The target T is O turned +90 deg about o3, so q_BO = (cos 45, 0, 0, sin 45) is
on target. Small rotations of B about its own axes from there are pitch (x,
the wheel) and roll or yaw (y, z, the magnetorquers). Tolerances: the error
quaternion is four products and sums of values near sqrt(1/2), correct to a
few ulp (1e-16); the commands are gains times it, compared at 1e-12 relative
to the gain times the angle (rounding of q at 1e-16 over a 1e-4 angle is 1e-12).
"""

import math

import numpy as np
import pytest

from controllers.base import AD_NONE
from controllers.pointing import PointingGains, WheelPitchPointing
from law_inputs import readings

GAINS = PointingGains(wheel_inertia_kgm2=2.39e-5)
C = math.sqrt(0.5)
ON_TARGET = (C, 0.0, 0.0, C)


def _quat_mul(a, b):
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw)


def _turned(axis, angle_rad):
    """q_BO for B turned by angle about its own axis from the target (q_BO = q_TO q_BT)."""
    h = 0.5 * angle_rad
    q_bt = (math.cos(h), *(math.sin(h) * np.asarray(axis, float)))
    return _quat_mul(ON_TARGET, q_bt)


def test_on_target_at_rest_asks_nothing():
    cmd = WheelPitchPointing(GAINS)(readings(q=ON_TARGET))
    assert cmd.wheel_torque_bus_nm == 0.0 or abs(cmd.wheel_torque_bus_nm) < 1e-20
    np.testing.assert_allclose(cmd.torque_body_nm, 0.0, atol=1e-20)


def test_pitch_error_goes_to_the_wheel_only():
    # 1e-4 rad about body x: wheel torque -kp_w theta, magnetorquers nothing about y, z.
    theta = 1e-4
    cmd = WheelPitchPointing(GAINS)(readings(q=_turned((1, 0, 0), theta)))
    expected = -GAINS.wheel_kp * 2.0 * math.sin(theta / 2)
    assert cmd.wheel_torque_bus_nm == pytest.approx(expected, rel=1e-12)
    np.testing.assert_allclose(cmd.torque_body_nm[1:], 0.0, atol=1e-12 * GAINS.kp * theta)


@pytest.mark.parametrize("axis", [1, 2])
def test_roll_and_yaw_errors_go_to_the_magnetorquers(axis):
    theta = -2e-4
    unit = np.eye(3)[axis]
    cmd = WheelPitchPointing(GAINS)(readings(q=_turned(unit, theta)))
    assert abs(cmd.wheel_torque_bus_nm) <= 1e-12 * GAINS.wheel_kp * abs(theta)
    want = -GAINS.kp * 2.0 * math.sin(theta / 2) * unit
    np.testing.assert_allclose(cmd.torque_body_nm[1:], want[1:], rtol=1e-12, atol=1e-12 * GAINS.kp * abs(theta))


def test_rates_relative_to_the_orbit_frame_are_damped():
    # omega_BO = omega_BI - omega_OI: an inertial rate equal to the orbit rate asks nothing.
    law = WheelPitchPointing(GAINS)
    n = 1.13e-3
    still = law(readings(q=ON_TARGET, omega=(-n, 0, 0), omega_oi=(-n, 0, 0)))
    assert still.wheel_torque_bus_nm == 0.0
    moving = law(readings(q=ON_TARGET, omega=(1e-3, 2e-3, -3e-3)))
    assert moving.wheel_torque_bus_nm == pytest.approx(-GAINS.wheel_kd * 1e-3, rel=1e-15)
    np.testing.assert_allclose(moving.torque_body_nm[1:], [-GAINS.kd * 2e-3, GAINS.kd * 3e-3], rtol=1e-15)


def test_wheel_momentum_is_managed_about_x():
    # -k_h J_w Omega about x: 100 rad/s of wheel asks -2e-3 * 2.39e-5 * 100 = -4.78e-6 N m.
    cmd = WheelPitchPointing(GAINS)(readings(q=ON_TARGET)._replace(wheel_speed_rad_s=100.0))
    assert cmd.torque_body_nm[0] == pytest.approx(-GAINS.momentum_gain_per_s * 2.39e-5 * 100.0, rel=1e-15)


def test_q_and_minus_q_give_the_same_command():
    q = _turned((0.3, -0.5, 0.8) / np.linalg.norm((0.3, -0.5, 0.8)), 2.5)
    law = WheelPitchPointing(GAINS)
    a, b = law(readings(q=q)), law(readings(q=tuple(-x for x in q)))
    assert a.wheel_torque_bus_nm == pytest.approx(b.wheel_torque_bus_nm, rel=1e-14)
    np.testing.assert_allclose(a.torque_body_nm, b.torque_body_nm, rtol=1e-14)


def test_without_an_estimate_only_the_rates_are_damped():
    law = WheelPitchPointing(GAINS)
    cmd = law(readings(q=_turned((1, 1, 0) / np.sqrt(2), 1.0), omega=(1e-3, 0, 0))._replace(status=AD_NONE))
    assert cmd.wheel_torque_bus_nm == pytest.approx(-GAINS.wheel_kd * 1e-3, rel=1e-15)
    np.testing.assert_allclose(cmd.torque_body_nm[1:], 0.0, atol=0)


def test_bad_gains_name_the_field():
    with pytest.raises(ValueError, match=r"pointing\.kp"):
        PointingGains(kp=-1.0)
    with pytest.raises(ValueError, match=r"pointing\.wheel_inertia_kgm2"):
        WheelPitchPointing(PointingGains())


def test_a_large_error_is_slewed_at_the_rate_limit():
    # 1 rad of pitch: the rate reference -(kp_w / kd_w) 2 sin(1/2) = -0.018 rad/s is clipped to
    # -4e-3 rad/s, so at rest the wheel asks -kd_w (0 + 4e-3); moving at that rate, nothing.
    law = WheelPitchPointing(GAINS)
    q = _turned((1, 0, 0), 1.0)
    slew = GAINS.max_slew_rate_rad_s
    assert law(readings(q=q)).wheel_torque_bus_nm == pytest.approx(-GAINS.wheel_kd * slew, rel=1e-15)
    assert abs(law(readings(q=q, omega=(-slew, 0, 0))).wheel_torque_bus_nm) < 1e-18
    # The same on roll: the magnetorquers' reference is clipped alike.
    cmd = law(readings(q=_turned((0, 1, 0), 1.0)))
    assert cmd.torque_body_nm[1] == pytest.approx(-GAINS.kd * slew, rel=1e-15)


RPM = math.pi / 30.0


def _at_wheel(nav, rpm):
    return nav._replace(wheel_speed_rad_s=rpm * RPM)


def test_above_the_release_speed_yaw_is_let_go_and_z_alone_is_pointed():
    # A yaw error of 0.3 rad at rest: held below 1000 rpm (a yaw torque), let go above it:
    # body z is on nadir, so the only command is the momentum management about x.
    law = WheelPitchPointing(GAINS)
    yawed = readings(q=_turned((0, 0, 1), 0.3))
    assert abs(law(_at_wheel(yawed, 900.0)).torque_body_nm[2]) > 1e-6 and not law.yaw_free
    cmd = law(_at_wheel(yawed, 1100.0))
    assert law.yaw_free
    k_h = GAINS.momentum_gain_per_s * GAINS.wheel_inertia_kgm2
    np.testing.assert_allclose(cmd.torque_body_nm, (-k_h * 1100.0 * RPM, 0.0, 0.0), rtol=1e-12, atol=1e-20)
    assert abs(cmd.wheel_torque_bus_nm) < 1e-18


def test_the_reduced_error_by_hand():
    # q_BO = rotation by theta about x: nadir in B is (0, sin theta, cos theta), the error
    # theta about x, all on the wheel: -kp_w theta at rest (inside the slew clip).
    law = WheelPitchPointing(GAINS)
    law.yaw_free = True
    theta = 0.05
    nav = _at_wheel(readings(q=(math.cos(theta / 2), math.sin(theta / 2), 0.0, 0.0)), 500.0)
    cmd = law(nav)
    assert cmd.wheel_torque_bus_nm == pytest.approx(-GAINS.wheel_kp * theta, rel=1e-12)
    assert abs(cmd.torque_body_nm[1]) < 1e-18 and abs(cmd.torque_body_nm[2]) < 1e-18
    # About y instead: nadir (-sin theta, 0, cos theta), the error on the magnetorquers.
    law.yaw_free = True
    nav = _at_wheel(readings(q=(math.cos(theta / 2), 0.0, math.sin(theta / 2), 0.0)), 500.0)
    cmd = law(nav)
    assert cmd.torque_body_nm[1] == pytest.approx(-GAINS.kp * theta, rel=1e-12)
    assert abs(cmd.wheel_torque_bus_nm) < 1e-18
    # A yaw rate is damped, not steered: -kd (omega_z - omega_OI,z).
    law.yaw_free = True
    cmd = law(_at_wheel(readings(q=(1.0, 0.0, 0.0, 0.0), omega=(0.0, 0.0, 2e-3)), 500.0))
    assert cmd.torque_body_nm[2] == pytest.approx(-GAINS.kd * 2e-3, rel=1e-12)


def test_yaw_is_held_again_below_the_hold_speed():
    law = WheelPitchPointing(GAINS)
    nav = readings(q=ON_TARGET)
    for rpm, free in ((900.0, False), (1001.0, True), (500.0, True), (301.0, True), (299.0, False),
                      (900.0, False), (-1001.0, True)):
        law(_at_wheel(nav, rpm))
        assert law.yaw_free is free, rpm


@pytest.mark.parametrize("kwargs, says", [
    ({"yaw_release_speed_rpm": 0.0}, "yaw_release_speed_rpm"),
    ({"yaw_hold_speed_rpm": 1200.0}, "yaw_hold_speed_rpm = 1200.0 is not allowed"),
    ({"yaw_hold_speed_rpm": -1.0}, "yaw_hold_speed_rpm"),
])
def test_bad_yaw_thresholds_are_refused(kwargs, says):
    with pytest.raises(ValueError, match=says):
        PointingGains(**kwargs)
