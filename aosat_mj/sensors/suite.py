"""The sensors of a scenario, each with its own seeded stream, read once per control step."""

from __future__ import annotations

import numpy as np

from aosat_mj.sensors.gyro import Gyro
from aosat_mj.sensors.magnetometer import Magnetometer
from aosat_mj.limits import STAR_TRACKER_SECTIONS, star_tracker_heads
from aosat_mj.sensors.star_tracker import StarTracker
from aosat_mj.sensors.sun_sensor import SunSensor
from controllers.base import SensorReadings


def sensor_suite(scenario, seed: int) -> "SensorSuite":
    """A scenario's sensors: its ``[gyro]``, ``[magnetometer]``, ``[sun_sensor]`` and star-tracker
    head sections, seeded from ``seed``."""
    return SensorSuite(scenario.gyro, scenario.magnetometer, scenario.sun_sensor, star_tracker_heads(scenario), seed)


class SensorSuite:
    """The gyro, magnetometer, Sun sensor and (optional) star-tracker heads, from their sections.

    ``heads``: every head's section, fitted or not, in ``STAR_TRACKER_SECTIONS`` order.
    One stream per sensor is spawned from ``np.random.SeedSequence(seed)`` in a
    fixed order (gyro, magnetometer, Sun sensor, then the heads in
    ``STAR_TRACKER_SECTIONS`` order). A child of ``spawn(n)`` depends only on its
    index, so a run is a pure function of its seed, the suite's first streams
    are those it had before a head was added, and one sensor's settings cannot
    shift another's noise. A head is built only when enabled.
    """

    def __init__(self, gyro, magnetometer, sun_sensor, heads, seed: int):
        if len(heads) != len(STAR_TRACKER_SECTIONS):
            raise ValueError(f"heads: {len(heads)} sections is not allowed: expected one for each of "
                             + ", ".join(STAR_TRACKER_SECTIONS))
        seeds = np.random.SeedSequence(seed).spawn(3 + len(STAR_TRACKER_SECTIONS))
        self.gyro = Gyro(gyro, np.random.default_rng(seeds[0]))
        self.magnetometer = Magnetometer(magnetometer, np.random.default_rng(seeds[1]))
        self.sun_sensor = SunSensor(sun_sensor, np.random.default_rng(seeds[2]))
        self.star_trackers = tuple(StarTracker(p, np.random.default_rng(seeds[3 + i]), head=i)
                                   for i, p in enumerate(heads) if p.enabled)

    def read(self, *, t_s: float, omega_body_rad_s, b_body_t, sun_body, eclipse: bool,
             wheel_speed_rad_s: float, dt_s: float, rot_bi, nadir_body,
             earth_angular_radius_rad: float, dipole_body_am2) -> SensorReadings:
        """One control step's readings, from the truth.

        Parameters
        ----------
        t_s : float
            Time [s] since the epoch (passed through as the onboard clock).
        omega_body_rad_s : ndarray (3,)
            True omega_BI, body axes [rad/s].
        b_body_t : ndarray (3,)
            True geomagnetic field, body axes [T].
        sun_body : ndarray (3,)
            True unit direction to the Sun, body axes.
        eclipse : bool
            In the Earth's shadow.
        wheel_speed_rad_s : float
            Wheel speed relative to the bus [rad/s] (the tachometer, passed through).
        dt_s : float
            The control period [s] (the gyro's sample period).
        rot_bi : ndarray (3, 3)
            True rotation body to ECI (the star trackers' truth).
        nadir_body : ndarray (3,)
            True unit direction to the Earth's centre, body axes.
        earth_angular_radius_rad : float
            Angular radius of the Earth seen from the spacecraft [rad].
        dipole_body_am2 : ndarray (3,) or None
            Dipole the coils carried over the last control period [A m^2], body axes.
        """
        sun_meas, sun_valid = self.sun_sensor.read(sun_body, eclipse)
        solutions = ()
        for head in self.star_trackers:
            solution = head.read(t_s, rot_bi, omega_body_rad_s, sun_body, eclipse, nadir_body,
                                 earth_angular_radius_rad)
            if solution is not None:
                solutions += (solution,)
        return SensorReadings(t_s, self.gyro.read(omega_body_rad_s, dt_s),
                              self.magnetometer.read(b_body_t, dipole_body_am2),
                              sun_meas, sun_valid, wheel_speed_rad_s, solutions)
