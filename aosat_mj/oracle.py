"""The perfect attitude determination: the flight software flies on the truth.

``estimator.type = "truth"`` replaces the onboard navigation (the MEKF with
its onboard ephemeris) by this oracle. The simulator hands it the true
attitude and orbit frame before each control step; the gyro, magnetometer
and Sun sensor still read as modelled. It is what every result of this
project was before the flight software estimated its own attitude, and the
yardstick against which the estimate's cost is measured.
"""

from __future__ import annotations

import numpy as np

from controllers.base import AD_FINE, ZERO3, Navigation, SensorReadings



class TruthNavigator:
    """``update(readings) -> Navigation`` with the true attitude, zero bias and zero uncertainty.

    ``omega_body_rad_s`` is the gyro's reading as it is (noise and bias
    included, no bias estimate to subtract); ``q_bo_wxyz``, ``q_bi_wxyz`` and
    ``omega_oi_body_rad_s`` are the truth given to ``set_truth``.
    """

    def __init__(self):
        self._q_bo = self._q_bi = self._omega_oi_body = None

    def set_truth(self, q_bo_wxyz: np.ndarray, q_bi_wxyz: np.ndarray, omega_oi_body_rad_s: np.ndarray) -> None:
        """The true attitude relative to O and to ECI, and the true orbit rate in body axes [rad/s]."""
        self._q_bo, self._q_bi, self._omega_oi_body = q_bo_wxyz, q_bi_wxyz, omega_oi_body_rad_s

    def update(self, readings: SensorReadings, magnetometer_fresh: bool = True) -> Navigation:
        return Navigation(readings.t_s, readings.omega_body_rad_s, readings.b_body_t, readings.sun_body,
                          readings.sun_valid, readings.wheel_speed_rad_s, self._q_bo,
                          self._omega_oi_body, self._q_bi, ZERO3, ZERO3, ZERO3, AD_FINE)

    def reset(self) -> None:
        """Nothing to forget: the truth needs no start."""
