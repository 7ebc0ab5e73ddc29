"""Three-axis magnetometer: mounting error, the magnetorquers' own field, bias and white noise.

The coils' field at the sensor is linear in the dipole they carry: C m,
with C the coupling matrix [T / (A m^2)]. Its default is the field of a
point dipole at the coils' centre seen from the magnetometer (Jackson,
*Classical Electrodynamics*, 3rd ed., 1999, Eq. 5.56), for a stated
geometry (``MAGNETOMETER_FROM_COILS_M``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from aosat_mj import limits
from aosat_mj.errors import require
from aosat_mj.keys import check_fields
from aosat_mj.sensors.mounting import (
    IDENTITY9, as_floats9, check_mounting, check_perfect, dipole_coupling_t_per_am2, draw_mounting,
    vector3,
)

# Assumed 3U layout: the three coils' dipole at the bus centre (the x and y
# coils are wound in the long side panels, the z coil in the end plates, all
# centred on the bus) and the magnetometer 0.15 m from it along the long axis,
# at the -z end, as far from the coils as a 34 cm bus allows. (Nearer, e.g.
# on the daughter board 7 cm from the centre, the point dipole fails: the
# coils are as long as the bus.) This gives C = 2.96e-5 T/(A m^2) diag(-1, -1, 2):
# at 0.2 A m^2 per axis, -5.9 uT on x and y and +11.9 uT on z, 14.5 uT in all:
# 30 to 70 % of the 20-50 uT geomagnetic field at 400 km.
MAGNETOMETER_FROM_COILS_M = (0.0, 0.0, -0.15)  # [m] body axes
COIL_COUPLING_DEFAULT = dipole_coupling_t_per_am2(MAGNETOMETER_FROM_COILS_M)  # [T/(A m^2)] row-major

# PNI RM3100 data sheet: noise 15 nT at cycle count 200. The data sheet gives
# no alignment or gain tolerance for the assembled three-sensor board: the
# mounting defaults are assumptions, 0.5 deg per axis (placement of three
# discrete sensors and of the board in the bus) and 0.5 % (of the order of the
# data sheet's 0.5 % linearity over +-200 uT).
MAGNETOMETER_MISALIGNMENT_SIGMA_DEFAULT = math.radians(0.5)  # [rad]
MAGNETOMETER_SCALE_FACTOR_SIGMA_DEFAULT = 0.005  # [-]


@dataclass(frozen=True)
class MagnetometerParams:
    """Three-axis magnetometer: mounting error, the coils' field, a constant bias, white noise.

    Default noise: PNI RM3100-class (data sheet: 15 nT at cycle count 200).
    The default bias is zero; a real bus adds fields of its own (harness
    currents), of order 0.1-1 uT after calibration, which belong here when
    studied. ``coil_coupling_t_per_am2`` is the 3x3 matrix C, row-major,
    of the coils' field *as the magnetometer reads it* (what a ground test
    measures by driving each coil in turn): the reading is
    M b + C m + bias + noise, M the mounting matrix, m the dipole the coils
    carried over the sample [A m^2, B]. Set it to nine zeros for coils that
    do not disturb the sensor.
    """

    noise_sigma_t: float = 15e-9  # [T] 1 sigma per axis
    bias_t: tuple[float, float, float] = (0.0, 0.0, 0.0)  # [T] body axes
    # [T/(A m^2)] C, row-major: reading += C @ dipole (body axes)
    coil_coupling_t_per_am2: tuple[float, ...] = COIL_COUPLING_DEFAULT
    misalignment_rad: tuple[float, float, float] = (0.0, 0.0, 0.0)  # [rad] fixed rotation vector, B
    misalignment_sigma_rad: float = MAGNETOMETER_MISALIGNMENT_SIGMA_DEFAULT  # [rad] 1 sigma per axis
    scale_factor_error: tuple[float, float, float] = (0.0, 0.0, 0.0)  # [-] fixed, per body axis
    scale_factor_error_sigma: float = MAGNETOMETER_SCALE_FACTOR_SIGMA_DEFAULT  # [-] 1 sigma per axis
    perfect: bool = False

    def __post_init__(self):
        high = limits.MAX_FIELD_ERROR_T
        object.__setattr__(self, "bias_t", vector3(self.bias_t, "magnetometer.bias_t",
                                                   f"three fields in [-{high:g}, {high:g}] T"))
        coupling = self.coil_coupling_t_per_am2
        ok = (isinstance(coupling, (list, tuple)) and len(coupling) == 9
              and all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in coupling))
        require(ok, "magnetometer.coil_coupling_t_per_am2", list(coupling) if isinstance(coupling, tuple) else coupling,
                "9 finite numbers, a 3x3 matrix row-major")
        object.__setattr__(self, "coil_coupling_t_per_am2", tuple(float(x) for x in coupling))
        check_mounting("magnetometer", self)
        check_fields("magnetometer", self)
        check_perfect("magnetometer", self.perfect)

    @property
    def coil_coupling_matrix(self) -> np.ndarray:
        """C as a (3, 3) array [T/(A m^2)], body axes."""
        return np.array(self.coil_coupling_t_per_am2).reshape(3, 3)


class Magnetometer:
    """A seeded magnetometer: M b + C m + bias + sigma N(0, 1) per axis.

    Parameters
    ----------
    params : MagnetometerParams
    rng : numpy.random.Generator
        6 normals at construction (the mounting), 3 per ``read``; none
        when perfect.

    Attributes
    ----------
    mounting : ndarray of shape (3, 3)
        The mounting matrix M drawn at construction (I when perfect).
    """

    def __init__(self, params: MagnetometerParams, rng: np.random.Generator):
        self.params = params
        self._rng = rng
        self._bias = params.bias_t
        self._c = params.coil_coupling_t_per_am2
        self._coupled = any(self._c)
        self.mounting = draw_mounting(params, rng)
        self._m = as_floats9(self.mounting)
        self._identity = self._m == IDENTITY9

    def read(self, b_body_t, dipole_body_am2=None) -> np.ndarray:
        """One reading of the field.

        Parameters
        ----------
        b_body_t : array_like of shape (3,)
            True geomagnetic field, body axes [T].
        dipole_body_am2 : array_like of shape (3,), optional
            Dipole the coils carried over the sample [A m^2], body axes;
            None: the coils are off.

        Returns
        -------
        ndarray of shape (3,)
            Measured field, body axes [T]. When perfect, the geomagnetic
            field exactly (a copy): no sensor error and no coil field.
        """
        p = self.params
        if p.perfect:
            return np.array(b_body_t, dtype=float)
        x, y, z = (b_body_t.tolist() if type(b_body_t) is np.ndarray
                   else (float(v) for v in b_body_t))
        if not self._identity:
            m = self._m
            x, y, z = (m[0] * x + m[1] * y + m[2] * z, m[3] * x + m[4] * y + m[5] * z,
                       m[6] * x + m[7] * y + m[8] * z)
        if self._coupled and dipole_body_am2 is not None:
            mx, my, mz = (dipole_body_am2.tolist() if type(dipole_body_am2) is np.ndarray
                          else (float(v) for v in dipole_body_am2))
            c = self._c
            x, y, z = (x + (c[0] * mx + c[1] * my + c[2] * mz), y + (c[3] * mx + c[4] * my + c[5] * mz),
                       z + (c[6] * mx + c[7] * my + c[8] * mz))
        n0, n1, n2 = self._rng.standard_normal(3).tolist()
        sigma = p.noise_sigma_t
        bx, by, bz = self._bias
        return np.array((x + bx + sigma * n0, y + by + sigma * n1, z + bz + sigma * n2))
