"""Seeded sensor models: rate gyro, magnetometer and Sun sensor.

Each sensor is a frozen parameter dataclass and a small object that owns its
random state (the gyro's bias too). ``perfect=True`` returns the truth
exactly and draws no random numbers.

Determinism: a sensor draws only from the
``numpy.random.Generator`` it is given, a fixed number of normals per call
whatever its parameters or the eclipse state, so the same seed gives the
same readings bit for bit, and changing one noise level does not shift the
stream. Give each sensor its own generator (e.g. from
``np.random.SeedSequence(seed).spawn(3)``) so that one sensor's settings
(``perfect`` draws nothing) cannot shift another's noise.

Frames: ``body`` is the bus frame B; the sensors are taken as aligned with
it (no misalignment or scale-factor error is modelled).

Sources: IEEE Std 952-1997 (gyro noise terms: angle random walk, rate
random walk, bias instability); Crassidis and Junkins, *Optimal Estimation
of Dynamic Systems* (2nd ed., 2012), chapter 7, for the discrete simulation
of the random-walk gyro model (after Farrenkopf, 1978).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from aosat_mj.errors import require as _require
from controllers.base import SensorReadings




def _vector3(value, field_name: str, allowed: str) -> tuple[float, float, float]:
    arr = np.asarray(value, dtype=float)
    _require(arr.shape == (3,) and bool(np.all(np.isfinite(arr))), field_name, value, allowed)
    return tuple(arr.tolist())


def _check_dt(dt_s) -> float:
    dt = float(dt_s)
    _require(dt > 0.0 and math.isfinite(dt), "dt_s", dt_s, "a sample period > 0 s")
    return dt


# ---------------------------------------------------------------- gyro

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


@dataclass(frozen=True)
class GyroParams:
    """Three-axis rate gyro: white noise plus a random-walk bias.

    Defaults are ADIS16460-class (see the module constants). The bias at
    switch-on is ``initial_bias_rad_s + initial_bias_sigma_rad_s * N(0, 1)``
    per axis; the default sigma equals the in-run bias stability, 8 deg/h,
    which assumes the turn-on bias has been calibrated out to that level (a
    raw MEMS turn-on bias is of order 0.1-0.5 deg/s: set it here to study it).
    """

    # [rad/s/sqrt(Hz)] angle random walk N; white-noise std is N / sqrt(dt)
    noise_density_rad_s_rthz: float = GYRO_NOISE_DENSITY_DEFAULT
    # [rad/s^2/sqrt(Hz)] rate random walk K; bias step std is K sqrt(dt)
    rate_random_walk_rad_s2_rthz: float = GYRO_RATE_RANDOM_WALK_DEFAULT
    initial_bias_rad_s: tuple[float, float, float] = (0.0, 0.0, 0.0)  # [rad/s] body axes
    initial_bias_sigma_rad_s: float = _BIAS_STABILITY_RAD_S  # [rad/s] 1 sigma per axis
    perfect: bool = False

    def __post_init__(self):
        for name in ("noise_density_rad_s_rthz", "rate_random_walk_rad_s2_rthz",
                     "initial_bias_sigma_rad_s"):
            value = getattr(self, name)
            _require(value >= 0.0 and math.isfinite(value), f"gyro.{name}", value,
                     "a value >= 0 (finite)")
        object.__setattr__(self, "initial_bias_rad_s", _vector3(
            self.initial_bias_rad_s, "gyro.initial_bias_rad_s",
            "three finite rates in rad/s"))
        _require(isinstance(self.perfect, bool), "gyro.perfect", self.perfect, "true or false")


class Gyro:
    """A seeded rate gyro.

    Each ``read`` first walks the bias, b += K sqrt(dt) N(0, 1), then returns
    omega + b + (N / sqrt(dt)) N(0, 1) per axis: the discrete form of the
    continuous ARW + RRW model sampled every dt, with the white noise taken
    as the average over the sample period (Crassidis and Junkins 2012,
    chapter 7, simplified: the bias is not averaged over the period and
    their small K^2 dt / 12 term is left out).

    Parameters
    ----------
    params : GyroParams
    rng : numpy.random.Generator
        Used by this gyro alone: 3 normals at construction, 6 per ``read``
        (none when perfect).

    Attributes
    ----------
    bias_rad_s : ndarray of shape (3,)
        Current bias [rad/s], body axes (zero when perfect). Replaced, not
        mutated, at each read, so an old reference keeps its value.
    """

    def __init__(self, params: GyroParams, rng: np.random.Generator):
        self.params = params
        self._rng = rng
        if params.perfect:
            self.bias_rad_s = np.zeros(3)
        else:
            self.bias_rad_s = (np.array(params.initial_bias_rad_s)
                               + params.initial_bias_sigma_rad_s * rng.standard_normal(3))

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
        omega = np.array(omega_body_rad_s, dtype=float)
        p = self.params
        if p.perfect:
            return omega
        dt = _check_dt(dt_s)
        z = self._rng.standard_normal(6)
        self.bias_rad_s = self.bias_rad_s + (p.rate_random_walk_rad_s2_rthz * math.sqrt(dt)) * z[:3]
        return omega + self.bias_rad_s + (p.noise_density_rad_s_rthz / math.sqrt(dt)) * z[3:]


# ---------------------------------------------------------------- magnetometer


@dataclass(frozen=True)
class MagnetometerParams:
    """Three-axis magnetometer: white noise plus a constant bias.

    Default noise: PNI RM3100-class (data sheet: 15 nT noise at cycle count
    200). The default bias is zero; a real bus adds fields of its own
    (harness currents, the coils), of order 0.1-1 uT after calibration, which
    belong here when studied.
    """

    noise_sigma_t: float = 15e-9  # [T] 1 sigma per axis
    bias_t: tuple[float, float, float] = (0.0, 0.0, 0.0)  # [T] body axes
    perfect: bool = False

    def __post_init__(self):
        _require(self.noise_sigma_t >= 0.0 and math.isfinite(self.noise_sigma_t),
                 "magnetometer.noise_sigma_t", self.noise_sigma_t, "a noise >= 0 T (finite)")
        object.__setattr__(self, "bias_t", _vector3(
            self.bias_t, "magnetometer.bias_t", "three finite fields in T"))
        _require(isinstance(self.perfect, bool), "magnetometer.perfect", self.perfect,
                 "true or false")


class Magnetometer:
    """A seeded magnetometer: b + bias + sigma N(0, 1) per axis.

    Parameters
    ----------
    params : MagnetometerParams
    rng : numpy.random.Generator
        3 normals per ``read`` (none when perfect).
    """

    def __init__(self, params: MagnetometerParams, rng: np.random.Generator):
        self.params = params
        self._rng = rng
        self._bias_t = np.array(params.bias_t)

    def read(self, b_body_t) -> np.ndarray:
        """One reading of the field.

        Parameters
        ----------
        b_body_t : array_like of shape (3,)
            True geomagnetic field, body axes [T].

        Returns
        -------
        ndarray of shape (3,)
            Measured field, body axes [T]; the truth (a copy) when perfect.
        """
        b = np.array(b_body_t, dtype=float)
        if self.params.perfect:
            return b
        return b + self._bias_t + self.params.noise_sigma_t * self._rng.standard_normal(3)


# ---------------------------------------------------------------- sun sensor


@dataclass(frozen=True)
class SunSensorParams:
    """Sun sensor giving a unit direction with an angular error.

    Default 0.5 deg (1 sigma about each of the two axes across the line of
    sight): an assumption of the order of a CubeSat fine Sun sensor
    (nanoSSOC-A60 class, accuracy below 0.5 deg) and better than coarse
    sensors read from panel currents (several degrees). Full-sky coverage
    is assumed: no field of view is modelled.
    """

    noise_sigma_rad: float = math.radians(0.5)  # [rad] per transverse axis
    perfect: bool = False

    def __post_init__(self):
        # At most pi: with a 1 sigma of half a turn the reading is already anywhere on the sky.
        _require(0.0 <= self.noise_sigma_rad <= math.pi, "sun_sensor.noise_sigma_rad", self.noise_sigma_rad,
                 "an angle in [0, pi] rad")
        _require(isinstance(self.perfect, bool), "sun_sensor.perfect", self.perfect,
                 "true or false")


class SunSensor:
    """A seeded Sun sensor.

    The measured direction is the true one turned by a small rotation whose
    rotation vector is sigma N(0, I3) (Rodrigues' formula), then normalised.
    The part of the rotation along the line of sight does not move it, so
    the error has sigma about each transverse axis and its size is, to
    first order in sigma, Rayleigh-distributed (mean sigma sqrt(pi / 2)).

    Parameters
    ----------
    params : SunSensorParams
    rng : numpy.random.Generator
        3 normals per ``read``, in eclipse too (none when perfect).
    """

    def __init__(self, params: SunSensorParams, rng: np.random.Generator):
        self.params = params
        self._rng = rng

    def read(self, sun_dir_body, in_eclipse: bool):
        """One reading of the Sun direction.

        Parameters
        ----------
        sun_dir_body : array_like of shape (3,)
            True direction to the Sun, body axes (normalised here).
        in_eclipse : bool
            True in the Earth's shadow: there is no reading.

        Returns
        -------
        direction_body : ndarray of shape (3,)
            Measured unit direction, body axes; all NaN when not valid.
            When perfect, the truth exactly as given (a copy).
        valid : bool
            False in eclipse.
        """
        perfect = self.params.perfect
        z = None if perfect else self._rng.standard_normal(3)
        if in_eclipse:
            return np.full(3, np.nan), False
        if perfect:
            return np.array(sun_dir_body, dtype=float), True
        # On Python floats: np.cross and friends cost more than the arithmetic here.
        sx, sy, sz = (sun_dir_body.tolist() if type(sun_dir_body) is np.ndarray
                      else (float(v) for v in sun_dir_body))
        norm = math.sqrt(sx * sx + sy * sy + sz * sz)
        if not norm > 0.0:
            raise ValueError(f"sun sensor: sun_dir_body = {sun_dir_body!r} has no direction")
        sx, sy, sz = sx / norm, sy / norm, sz / norm
        sigma = self.params.noise_sigma_rad
        zx, zy, zz = z.tolist()
        px, py, pz = sigma * zx, sigma * zy, sigma * zz  # [rad] rotation vector
        angle = math.sqrt(px * px + py * py + pz * pz)
        if angle > 0.0:
            # Rodrigues: s' = s cos a + (k x s) sin a + k (k . s)(1 - cos a).
            kx, ky, kz = px / angle, py / angle, pz / angle
            c, sn = math.cos(angle), math.sin(angle)
            k_dot_s = (kx * sx + ky * sy + kz * sz) * (1.0 - c)
            sx, sy, sz = (sx * c + (ky * sz - kz * sy) * sn + kx * k_dot_s,
                          sy * c + (kz * sx - kx * sz) * sn + ky * k_dot_s,
                          sz * c + (kx * sy - ky * sx) * sn + kz * k_dot_s)
            # A rotation keeps the norm; renormalise only the rounding away.
            norm = math.sqrt(sx * sx + sy * sy + sz * sz)
            sx, sy, sz = sx / norm, sy / norm, sz / norm
        s = np.array((sx, sy, sz))
        return s, True


class SensorSuite:
    """The gyro, magnetometer and Sun sensor of a scenario, each with its own seeded stream.

    The streams are spawned from the scenario's seed in a fixed order (gyro,
    magnetometer, Sun sensor), so a run is a pure function of its seed.
    """

    def __init__(self, scenario, seed: int):
        seeds = np.random.SeedSequence(seed).spawn(3)
        self.gyro = Gyro(scenario.gyro, np.random.default_rng(seeds[0]))
        self.magnetometer = Magnetometer(scenario.magnetometer, np.random.default_rng(seeds[1]))
        self.sun_sensor = SunSensor(scenario.sun_sensor, np.random.default_rng(seeds[2]))

    def read(self, *, t_s: float, omega_body_rad_s, b_body_t, sun_body, eclipse: bool,
             wheel_speed_rad_s: float, dt_s: float, q_bo_wxyz, omega_oi_body_rad_s) -> SensorReadings:
        """One control step's readings from the true body rate [rad/s], field [T] and Sun
        direction (body axes); the attitude and orbit rate are passed through as given."""
        sun_meas, sun_valid = self.sun_sensor.read(sun_body, eclipse)
        return SensorReadings(
            t_s=t_s,
            omega_body_rad_s=self.gyro.read(omega_body_rad_s, dt_s),
            b_body_t=self.magnetometer.read(b_body_t),
            sun_body=sun_meas, sun_valid=sun_valid,
            wheel_speed_rad_s=wheel_speed_rad_s,
            q_bo_wxyz=q_bo_wxyz,
            omega_oi_body_rad_s=omega_oi_body_rad_s,
        )
