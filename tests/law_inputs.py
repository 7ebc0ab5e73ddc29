"""Inputs of the control-law tests: sensor readings and the numbers they are built from."""

import math

import numpy as np

from controllers.base import AD_FINE, Navigation, SensorReadings
from controllers.bdot import BangBangBdotGains, BdotGains

RPM = math.pi / 30.0  # [rad/s] per rpm
N_ORBIT_RAD_S = 1.1313666536110223e-3  # [rad/s] 400 km circular (test_flight_software checks it)
OMEGA_OI_BODY = np.array([0.0, -N_ORBIT_RAD_S, 0.0])  # O turns at -n o2; B = O here
B_BODY_T = np.array([2e-5, -3e-5, 1e-5])  # [T] 37 uT, a typical 400 km field
# Gains the laws are given when a test does not care which: about AOSAT-1's
# (2.7e-5 N m s, 0.2 A m^2 per coil), round numbers.
BDOT_GAINS = BdotGains(k=2.7e-5)
BANG_BANG_GAINS = BangBangBdotGains(max_dipole_am2=0.2)
J_XX = 0.0351  # [kg m^2] the nominal J_xx given to the ramp's feed-forward


def readings(omega=(0.0, 0.0, 0.0), b=B_BODY_T, q=(1.0, 0.0, 0.0, 0.0), t=0.0,
             omega_oi=(0.0, 0.0, 0.0)) -> Navigation:
    """One control step's navigation: rate ``omega`` [rad/s], field ``b`` [T], q_BO, time [s]."""
    return Navigation(
        t_s=t, omega_body_rad_s=np.array(omega, float), b_body_t=np.array(b, float),
        sun_body=np.array([np.nan] * 3), sun_valid=False, wheel_speed_rad_s=0.0,
        q_bo_wxyz=np.array(q, float), omega_oi_body_rad_s=np.array(omega_oi, float),
        q_bi_wxyz=np.array(q, float), bias_rad_s=np.zeros(3), attitude_sigma3_rad=np.zeros(3),
        bias_sigma3_rad_s=np.zeros(3), status=AD_FINE)


def sensor_readings(omega=(0.0, 0.0, 0.0), b=B_BODY_T, t=0.0, wheel=0.0) -> SensorReadings:
    """One control step's sensor readings: gyro ``omega`` [rad/s], field ``b`` [T], time [s]."""
    return SensorReadings(t_s=t, omega_body_rad_s=np.array(omega, float), b_body_t=np.array(b, float),
                          sun_body=np.array([np.nan] * 3), sun_valid=False, wheel_speed_rad_s=wheel)


class AlignedNavigator:
    """A navigator for tests of the flight software: the body aligned with O, which is at rest.

    It passes the readings on with q_BO = identity and omega_OI = 0, as
    ``readings()`` builds them.
    """

    def update(self, r: SensorReadings, magnetometer_fresh: bool = True) -> Navigation:
        return readings(omega=r.omega_body_rad_s, b=r.b_body_t, t=r.t_s)._replace(
            wheel_speed_rad_s=r.wheel_speed_rad_s)

    def reset(self) -> None:
        """Nothing to forget."""
