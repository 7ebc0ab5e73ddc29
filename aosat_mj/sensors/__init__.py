"""Seeded sensor models as flown: rate gyro, magnetometer, Sun sensor and an optional star tracker.

Each sensor is a frozen parameter dataclass (a scenario section: ``[gyro]``,
``[magnetometer]``, ``[sun_sensor]``, and ``[star_tracker]``, ``[star_tracker_2]`` and
``[star_tracker_3]``, the star tracker's three heads) and a small object
that owns its random state (the gyro's bias too). ``perfect=True`` returns
the truth exactly and draws no random numbers.

Determinism: a sensor draws only from the ``numpy.random.Generator`` it is
given: a fixed number of normals at construction (its mounting error, and
the gyro's initial bias), before any read, then a fixed number per read
whatever its parameters, the eclipse or the field of view. The same seed
gives the same readings bit for bit, and changing one noise level does not
shift the stream. ``SensorSuite`` gives each sensor its own generator, so
that one sensor's settings cannot shift another's noise.

Frames: ``body`` is the bus frame B. The vector sensors read through a
mounting matrix M = (I + diag(s)) R_mis (``mounting``), drawn once.

Modules: ``mounting`` (what they share), ``gyro``, ``magnetometer``,
``sun_sensor``, ``star_tracker``, ``suite``.
"""

from aosat_mj.sensors.gyro import (
    GYRO_MISALIGNMENT_SIGMA_DEFAULT, GYRO_NOISE_DENSITY_DEFAULT, GYRO_RATE_RANDOM_WALK_DEFAULT,
    GYRO_SCALE_FACTOR_SIGMA_DEFAULT, Gyro, GyroParams,
)
from aosat_mj.sensors.magnetometer import (
    COIL_COUPLING_DEFAULT, MAGNETOMETER_FROM_COILS_M, Magnetometer, MagnetometerParams,
)
from aosat_mj.sensors.mounting import dipole_coupling_t_per_am2, mounting_matrix, rotation_matrix
from aosat_mj.sensors.star_tracker import (
    ARCSEC_RAD, STAR_TRACKER_SECTIONS, SecondStarTrackerParams, StarSolution, StarTracker, StarTrackerParams,
    ThirdStarTrackerParams,
)
from aosat_mj.sensors.suite import SensorSuite, sensor_suite
from aosat_mj.sensors.sun_sensor import SUN_SENSOR_KINDS, SunSensor, SunSensorParams

__all__ = [
    "ARCSEC_RAD", "COIL_COUPLING_DEFAULT", "GYRO_MISALIGNMENT_SIGMA_DEFAULT", "GYRO_NOISE_DENSITY_DEFAULT",
    "GYRO_RATE_RANDOM_WALK_DEFAULT", "GYRO_SCALE_FACTOR_SIGMA_DEFAULT", "MAGNETOMETER_FROM_COILS_M",
    "STAR_TRACKER_SECTIONS", "SUN_SENSOR_KINDS", "Gyro", "GyroParams", "Magnetometer", "MagnetometerParams",
    "SecondStarTrackerParams", "SensorSuite", "StarSolution", "StarTracker", "StarTrackerParams", "SunSensor",
    "SunSensorParams", "ThirdStarTrackerParams", "dipole_coupling_t_per_am2", "mounting_matrix", "rotation_matrix",
    "sensor_suite",
]
