"""Three-axis rate gyro: mounting error, white noise and a random-walk bias.

Sources: IEEE Std 952-1997 (gyro noise terms: angle random walk, rate
random walk, bias instability); Crassidis and Junkins, *Optimal Estimation
of Dynamic Systems* (2nd ed., 2012), chapter 7, for the discrete simulation
of the random-walk gyro model (after Farrenkopf, 1978); Analog Devices
ADIS16460 data sheet for the defaults.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from aosat_mj import limits
from aosat_mj.keys import check_fields
from aosat_mj.sensors.mounting import (
    IDENTITY9, as_floats9, check_dt, check_mounting, check_perfect, draw_mounting, vector3,
)

# ADIS16460-class MEMS IMU (Analog Devices ADIS16460 data sheet): angle random
# walk 0.12 deg/sqrt(h), in-run bias stability 8 deg/h.
_ARW_DEG_SQRT_H = 0.12  # [deg/sqrt(h)]
_BIAS_STABILITY_DEG_H = 8.0  # [deg/h]
# ARW [deg/sqrt(h)] / 60 = noise density [deg/s/sqrt(Hz)] (1 sqrt(h) = 60 sqrt(s)).
GYRO_NOISE_DENSITY_DEFAULT = math.radians(_ARW_DEG_SQRT_H / 60.0)  # 3.49e-5 rad/s/sqrt(Hz)
_BIAS_STABILITY_RAD_S = math.radians(_BIAS_STABILITY_DEG_H / 3600.0)  # 3.88e-5 rad/s
# The data sheet gives no rate random walk. Bias instability is a 1/f
# process; the usual stand-in is a random walk, scaled here (an assumption)
# so that the bias wanders by one in-run bias stability (1 sigma) in one
# hour: K = B / sqrt(3600 s) = 6.5e-7 rad/s^2/sqrt(Hz), i.e. ~1.5 B per orbit.
_BIAS_WALK_TIME_S = 3600.0
GYRO_RATE_RANDOM_WALK_DEFAULT = _BIAS_STABILITY_RAD_S / math.sqrt(_BIAS_WALK_TIME_S)
# ADIS16460 data sheet: axis-to-frame (package) misalignment +-1 deg and
# sensitivity tolerance +-1 %. Taken as 3-sigma bounds (an assumption: the data
# sheet gives limits, not a distribution), and as the error of the IMU's axes
# relative to the bus (the mounting adds its own, and a ground alignment
# measurement would remove much of both: set the sigmas lower to study that).
GYRO_MISALIGNMENT_SIGMA_DEFAULT = math.radians(1.0 / 3.0)  # [rad] 5.8e-3 rad per axis
GYRO_SCALE_FACTOR_SIGMA_DEFAULT = 0.01 / 3.0  # [-] per axis


@dataclass(frozen=True)
class GyroParams:
    """Three-axis rate gyro: mounting error, white noise plus a random-walk bias.

    Defaults are ADIS16460-class (see the module constants). The bias at
    switch-on is ``initial_bias_rad_s + initial_bias_sigma_rad_s * N(0, 1)``
    per axis; the default sigma equals the in-run bias stability, 8 deg/h,
    which assumes the turn-on bias has been calibrated out to that level (a
    raw MEMS turn-on bias is of order 0.1-0.5 deg/s: set it here to study it).
    The mounting matrix (``aosat_mj.sensors.mounting``) is drawn once, at
    construction, from the misalignment and scale-factor fields.
    """

    # [rad/s/sqrt(Hz)] angle random walk N; white-noise std is N / sqrt(dt)
    noise_density_rad_s_rthz: float = GYRO_NOISE_DENSITY_DEFAULT
    # [rad/s^2/sqrt(Hz)] rate random walk K; bias step std is K sqrt(dt)
    rate_random_walk_rad_s2_rthz: float = GYRO_RATE_RANDOM_WALK_DEFAULT
    initial_bias_rad_s: tuple[float, float, float] = (0.0, 0.0, 0.0)  # [rad/s] body axes
    initial_bias_sigma_rad_s: float = _BIAS_STABILITY_RAD_S  # [rad/s] 1 sigma per axis
    misalignment_rad: tuple[float, float, float] = (0.0, 0.0, 0.0)  # [rad] fixed rotation vector, B
    misalignment_sigma_rad: float = GYRO_MISALIGNMENT_SIGMA_DEFAULT  # [rad] 1 sigma per axis
    scale_factor_error: tuple[float, float, float] = (0.0, 0.0, 0.0)  # [-] fixed, per body axis
    scale_factor_error_sigma: float = GYRO_SCALE_FACTOR_SIGMA_DEFAULT  # [-] 1 sigma per axis
    perfect: bool = False

    def __post_init__(self):
        allowed = f"three rates in [-{limits.MAX_GYRO_BIAS_RAD_S:g}, {limits.MAX_GYRO_BIAS_RAD_S:g}] rad/s"
        object.__setattr__(self, "initial_bias_rad_s", vector3(self.initial_bias_rad_s, "gyro.initial_bias_rad_s",
                                                               allowed))
        check_mounting("gyro", self)
        check_fields("gyro", self)
        check_perfect("gyro", self.perfect)


class Gyro:
    """A seeded rate gyro.

    Each ``read`` first walks the bias, b += K sqrt(dt) N(0, 1), then returns
    M omega + b + (N / sqrt(dt)) N(0, 1) per axis, M the mounting matrix: the
    discrete form of the continuous ARW + RRW model sampled every dt, with
    the white noise taken as the average over the sample period (Crassidis
    and Junkins 2012, chapter 7, simplified: the bias is not averaged over
    the period and their small K^2 dt / 12 term is left out).

    Parameters
    ----------
    params : GyroParams
    rng : numpy.random.Generator
        Used by this gyro alone: 3 normals (the initial bias) then 6 (the
        mounting) at construction, 6 per ``read``; none when perfect.

    Attributes
    ----------
    mounting : ndarray of shape (3, 3)
        The mounting matrix M drawn at construction (I when perfect).
    """

    def __init__(self, params: GyroParams, rng: np.random.Generator):
        self.params = params
        self._rng = rng
        if params.perfect:
            self._bias = (0.0, 0.0, 0.0)
        else:
            z = rng.standard_normal(3).tolist()
            sigma = params.initial_bias_sigma_rad_s
            self._bias = tuple(b + sigma * zi for b, zi in zip(params.initial_bias_rad_s, z))
        self.mounting = draw_mounting(params, rng)
        self._m = as_floats9(self.mounting)
        self._identity = self._m == IDENTITY9

    @property
    def bias_rad_s(self) -> np.ndarray:
        """Current bias [rad/s], body axes (zero when perfect); a new array at each call."""
        return np.array(self._bias)

    def read(self, omega_body_rad_s, dt_s: float) -> np.ndarray:
        """One reading of the body rate.

        Parameters
        ----------
        omega_body_rad_s : array_like of shape (3,)
            True angular velocity of the body, body axes [rad/s].
        dt_s : float
            Time since the previous reading (the sample period) [s], > 0.

        Returns
        -------
        ndarray of shape (3,)
            Measured rate, body axes [rad/s]; the truth (a copy) when perfect.
        """
        p = self.params
        if p.perfect:
            return np.array(omega_body_rad_s, dtype=float)
        dt = check_dt(dt_s)
        wx, wy, wz = (omega_body_rad_s.tolist() if type(omega_body_rad_s) is np.ndarray
                      else (float(v) for v in omega_body_rad_s))
        if not self._identity:
            m = self._m
            wx, wy, wz = (m[0] * wx + m[1] * wy + m[2] * wz, m[3] * wx + m[4] * wy + m[5] * wz,
                          m[6] * wx + m[7] * wy + m[8] * wz)
        z0, z1, z2, z3, z4, z5 = self._rng.standard_normal(6).tolist()
        walk = p.rate_random_walk_rad_s2_rthz * math.sqrt(dt)
        bx, by, bz = self._bias
        bx, by, bz = bx + walk * z0, by + walk * z1, bz + walk * z2
        self._bias = (bx, by, bz)
        white = p.noise_density_rad_s_rthz / math.sqrt(dt)
        return np.array((wx + bx + white * z3, wy + by + white * z4, wz + bz + white * z5))
