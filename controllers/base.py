"""The interface between the flight software and the simulated spacecraft.

A controller maps what the sensors read, the time and the mode to actuator
commands, and nothing else: it never sees the simulator, MuJoCo or the truth.
Vectors are NumPy arrays of shape (3,) in body axes B; quaternions are
scalar-first (w, x, y, z).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple, Protocol

import numpy as np

# [rad/s] per rpm: 2 pi rad per 60 s. Defined here, with the flight software, which
# imports nothing of aosat_mj; aosat_mj.constants re-exports it.
RAD_S_PER_RPM = math.pi / 30.0

#: Attitude-determination status codes (``Navigation.status``).
AD_NONE = 0  # no estimate yet: the laws that need the attitude must not fly
AD_COARSE = 1  # an estimate with a large covariance (one vector, or converging)
AD_FINE = 2  # converged: the covariance within its fine bound and consistent
AD_DIVERGED = 3  # the health check failed: the estimate is not to be trusted
AD_STATUS_NAMES = ("none", "coarse", "fine", "diverged")


class SensorReadings(NamedTuple):
    """One control step's measurements, and nothing else (immutable).

    A NamedTuple because one is made every control step and a frozen
    dataclass costs five times as much to build. What the flight software
    knows beyond these (its attitude, the orbit frame) is its own estimate:
    see ``Navigation``.
    """

    t_s: float  # [s] since the epoch (the onboard clock)
    omega_body_rad_s: np.ndarray  # [rad/s] gyro: omega_BI in B, bias and noise included
    b_body_t: np.ndarray  # [T] magnetometer in B (the coils' own field included)
    sun_body: np.ndarray  # unit Sun direction in B; NaN when not valid
    sun_valid: bool  # False in eclipse or outside the field of view
    wheel_speed_rad_s: float  # [rad/s] tachometer: rotor relative to the bus, about +x
    # Star-tracker solutions this step, one per head that gave one: each has .head (int),
    # .q_bi_wxyz (B relative to ECI, (4,)) and .boresight_body (unit, B). Empty: none.
    star_solutions: tuple = ()
    # [T] the coils' field the flight software subtracted from b_body_t (its calibration C_cal
    # times the dipole held), B; None: nothing subtracted. Set by the flight software.
    coil_field_body_t: np.ndarray | None = None


class Navigation(NamedTuple):
    """What the laws and the mode manager act on: the readings and the attitude estimate.

    The first six fields are the sensors' (``SensorReadings``), except that
    ``omega_body_rad_s`` is the gyro corrected by the estimate (its bias, and its
    sensitivity when the filter carries it). The attitude is
    the attitude determination's estimate, and the orbit frame O and its rate
    are the flight software's own ephemeris: nothing here is the truth.
    Vectors are (3,) arrays in body axes B; quaternions scalar-first.
    """

    t_s: float  # [s]
    omega_body_rad_s: np.ndarray  # [rad/s] omega_BI in B: the gyro corrected by the estimate
    b_body_t: np.ndarray  # [T] the magnetometer, cleaned of the coils' field where the software does so
    sun_body: np.ndarray  # unit Sun direction in B; NaN when not valid
    sun_valid: bool
    wheel_speed_rad_s: float  # [rad/s]
    q_bo_wxyz: np.ndarray  # estimated attitude of B relative to the onboard orbit frame O
    omega_oi_body_rad_s: np.ndarray  # [rad/s] onboard rate of O relative to ECI, in B
    q_bi_wxyz: np.ndarray  # estimated attitude of B relative to ECI
    bias_rad_s: np.ndarray  # [rad/s] estimated gyro bias, B
    attitude_sigma3_rad: np.ndarray  # [rad] 3-sigma attitude error about body x, y, z
    bias_sigma3_rad_s: np.ndarray  # [rad/s] 3-sigma of the bias estimate
    status: int = AD_FINE  # AD_NONE, AD_COARSE, AD_FINE or AD_DIVERGED
    rate_sigma3_rad_s: np.ndarray | None = None  # [rad/s] 3-sigma of omega_body_rad_s; None: not given
    # [-] estimated gyro sensitivity error K (3, 3), omega_meas = (I + K) omega + bias: its
    # diagonal the scale factors, the rest the misalignments; None when the filter does not carry it
    gyro_sensitivity: np.ndarray | None = None

    @property
    def omega_bo_body_rad_s(self) -> np.ndarray:
        """Body rate relative to the orbit frame, in B [rad/s] (what the paper's laws act on)."""
        return self.omega_body_rad_s - self.omega_oi_body_rad_s


@dataclass(frozen=True, slots=True)
class ActuatorCommand:
    """What the controller asks of the actuators for one control period.

    Give the magnetorquers either a dipole or a desired torque (realised as
    m = B x tau / |B|^2, saturated: only the part across B survives).
    ``wheel_torque_bus_nm`` is the paper's tau_rw (Eq. 17): the torque the
    wheel exerts on the bus about +x; the motor drives the rotor with minus it.
    """

    dipole_body_am2: np.ndarray | None = None  # [A m^2]
    torque_body_nm: np.ndarray | None = None  # [N m] desired magnetorquer torque
    wheel_torque_bus_nm: float = 0.0  # [N m]

    def __post_init__(self):
        if self.dipole_body_am2 is not None and self.torque_body_nm is not None:
            raise ValueError("give the magnetorquers a dipole or a torque, not both")
        for name in ("dipole_body_am2", "torque_body_nm"):
            value = getattr(self, name)
            if value is not None and not (type(value) is np.ndarray and value.shape == (3,)
                                          and value.dtype == np.float64):
                try:
                    array = np.asarray(value, dtype=float)
                except (TypeError, ValueError):
                    array = None
                if array is None or array.shape != (3,):
                    raise ValueError(f"ActuatorCommand.{name} = {value!r} is not allowed: expected None "
                                     "or three numbers, body axes")
                object.__setattr__(self, name, array)
        torque = self.wheel_torque_bus_nm
        if type(torque) is not float:
            if isinstance(torque, bool) or not isinstance(torque, (int, float, np.floating, np.integer)):
                raise ValueError(f"ActuatorCommand.wheel_torque_bus_nm = {torque!r} is not allowed: "
                                 "expected a number [N m]")
            object.__setattr__(self, "wheel_torque_bus_nm", float(torque))


class Controller(Protocol):
    """Anything callable as ``controller(navigation, mode) -> ActuatorCommand``."""

    def __call__(self, readings: Navigation, mode: str) -> ActuatorCommand: ...


#: The zero 3-vector, read-only and shared: ``v is ZERO3`` tells "nothing to do" without arithmetic.
ZERO3 = np.zeros(3)
ZERO3.flags.writeable = False
#: Zero dipole, zero wheel torque: the command of the actuators off.
OFF_COMMAND = ActuatorCommand(dipole_body_am2=ZERO3, wheel_torque_bus_nm=0.0)


class OffController:
    """Actuators off, whatever the readings (also the safe mode's law)."""

    def __call__(self, readings: SensorReadings, mode: str) -> ActuatorCommand:
        return OFF_COMMAND


class ConstantController:
    """Fixed commands: a dipole [A m^2, B] and a wheel torque on the bus [N m]."""

    def __init__(self, dipole_body_am2=(0.0, 0.0, 0.0), wheel_torque_bus_nm: float = 0.0):
        dipole = np.array(dipole_body_am2, float)
        dipole.flags.writeable = False
        self._command = ActuatorCommand(dipole_body_am2=dipole,
                                        wheel_torque_bus_nm=float(wheel_torque_bus_nm))

    def __call__(self, readings: SensorReadings, mode: str) -> ActuatorCommand:
        return self._command
