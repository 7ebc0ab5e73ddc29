"""Sun sensor: field of view and accuracy class, mounting error, angular noise.

Three classes (``SunSensorParams.kind``):

- ``"fine"`` (the default): one digital fine Sun sensor on one face, after
  the NewSpace Systems NFSS-411 (data sheet: 140 deg full-cone field of
  view, < 0.1 deg RMS error over the field of view, 5 Hz). Valid only
  within ``fov_half_angle_rad`` (70 deg) of ``boresight_body``. The 0.1 deg
  is taken as the 1 sigma about each axis across the line of sight (the
  data sheet does not say whether its RMS is per axis or in total: per axis
  is the cautious reading).
- ``"coarse"``: cosine-law photodiodes on the six faces (Bradford
  Engineering's Cosine Sun Sensor class: 160 deg full cone each, the Sun
  vector rebuilt from the lit units; Post, Li and Lee, "A low-cost
  photodiode Sun sensor for CubeSat and planetary microrover",
  International Journal of Aerospace Engineering, 2013). Six faces see the
  whole sky. Accuracy 3 deg per transverse axis (1 sigma): an assumption of
  the class, whose error is dominated by the Earth's albedo and the
  departure of each cell from the cosine law (several degrees).
- ``"fine_faces"``: six fine sensors of that class, one on each face, each with
  its own mounting error and 70 deg half-cone about its face's outward normal.
  The Sun is always within 54.7 deg of some face's normal, so in sunlight there
  is always a reading: the unit nearest the Sun gives it.
- ``"ideal_full_sky"``: the model this project flew before the classes: the
  whole sky, 0.5 deg per transverse axis (of the order of a nanoSSOC-A60
  class fine sensor, but without its field of view).

Whatever the class, the reading is invalid (NaN, False) in eclipse.
The field of view is tested on the true direction against the nominal
boresight: the misalignment (0.1 deg by default) shifts the edge by as
much, which is below what this model resolves.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from aosat_mj.sensors.mounting import (
    IDENTITY9, as_floats9, check_mounting, check_perfect, draw_mounting, unit3,
)
from aosat_mj.errors import require
from aosat_mj.keys import check_fields
from aosat_mj.limits import SUN_SENSOR_KINDS

_WITH_FOV = ("fine", "fine_faces")  # the kinds with a field of view

# [rad] 1 sigma per transverse axis, by class (see the module docstring)
SUN_SENSOR_SIGMA_DEFAULT_RAD = {"fine": math.radians(0.1), "fine_faces": math.radians(0.1),
                                "coarse": math.radians(3.0), "ideal_full_sky": math.radians(0.5)}
# The outward normals of the six faces, the "fine_faces" units' boresights, in this order.
FACES_BODY = ((1.0, 0.0, 0.0), (-1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, -1.0, 0.0), (0.0, 0.0, 1.0),
              (0.0, 0.0, -1.0))
FINE_FOV_HALF_ANGLE_DEFAULT_RAD = math.radians(70.0)  # NFSS-411: 140 deg full cone
# The models/aosat1.xml site sun_sensor: the -z end face, boresight -z.
SUN_SENSOR_BORESIGHT_DEFAULT = (0.0, 0.0, -1.0)
# Mounting: the NFSS-411's calibration is embedded (its accuracy figure covers
# its scale factor); its alignment to the bus is an assumption, 0.1 deg per axis.
SUN_SENSOR_MISALIGNMENT_SIGMA_DEFAULT = math.radians(0.1)  # [rad]


@dataclass(frozen=True)
class SunSensorParams:
    """Sun sensor giving a unit direction with an angular error, within its field of view.

    ``noise_sigma_rad`` and ``fov_half_angle_rad`` left at None take the
    class's values (``SUN_SENSOR_SIGMA_DEFAULT_RAD``, 70 deg for the fine
    sensor); ``sigma_rad`` and ``fov_half_angle`` give what is used. A field
    of view applies to the fine sensor only; ``boresight_body`` is its axis.
    The measured direction is normalise(M s) turned by the noise, M the
    mounting matrix (scale factor and misalignment, ``aosat_mj.sensors.mounting``).

    The default is the coarse class, cosine sensors on every face: a single
    fine sensor on the -z face, looking at the zenith in nominal pointing,
    sees the Sun only when it is within 70 deg of the zenith, which on many
    orbits (a beta angle above about 20 deg at 400 km) it never is: the
    attitude determination would then have no second vector in sunlight.
    """

    kind: str = "coarse"  # "fine", "coarse" or "ideal_full_sky"
    noise_sigma_rad: float | None = None  # [rad] per transverse axis; None: the class's
    fov_half_angle_rad: float | None = None  # [rad] fine only; None: 70 deg
    boresight_body: tuple[float, float, float] = SUN_SENSOR_BORESIGHT_DEFAULT  # unit, B (fine only)
    misalignment_rad: tuple[float, float, float] = (0.0, 0.0, 0.0)  # [rad] fixed rotation vector, B
    misalignment_sigma_rad: float = SUN_SENSOR_MISALIGNMENT_SIGMA_DEFAULT  # [rad] 1 sigma per axis
    scale_factor_error: tuple[float, float, float] = (0.0, 0.0, 0.0)  # [-] fixed, per body axis
    scale_factor_error_sigma: float = 0.0  # [-] 1 sigma per axis
    perfect: bool = False

    def __post_init__(self):
        require(self.kind in SUN_SENSOR_KINDS, "sun_sensor.kind", self.kind,
                " or ".join(map(repr, SUN_SENSOR_KINDS)))  # first: the field of view's rule reads it
        object.__setattr__(self, "boresight_body", unit3(self.boresight_body, "sun_sensor.boresight_body"))
        check_mounting("sun_sensor", self)
        check_fields("sun_sensor", self)
        if self.fov_half_angle_rad is not None:
            require(self.kind in _WITH_FOV, "sun_sensor.fov_half_angle_rad", self.fov_half_angle_rad,
                    f'none for sun_sensor.kind = {self.kind!r} (a field of view applies to "fine" and '
                    '"fine_faces" only)')
        check_perfect("sun_sensor", self.perfect)

    @property
    def sigma_rad(self) -> float:
        """[rad] The 1 sigma per transverse axis used (the class's when not given)."""
        if self.noise_sigma_rad is None:
            return SUN_SENSOR_SIGMA_DEFAULT_RAD[self.kind]
        return float(self.noise_sigma_rad)

    @property
    def fov_half_angle(self) -> float:
        """[rad] The half-cone field of view used (a unit's for "fine_faces"): pi, the whole sky, but for
        the fine sensors."""
        if self.kind not in _WITH_FOV:
            return math.pi
        return FINE_FOV_HALF_ANGLE_DEFAULT_RAD if self.fov_half_angle_rad is None \
            else float(self.fov_half_angle_rad)


class SunSensor:
    """A seeded Sun sensor.

    The measured direction is the true one through the mounting matrix,
    normalised, then turned by a small rotation whose rotation vector is
    sigma N(0, I3) (Rodrigues' formula). The part of the rotation along the
    line of sight does not move it, so the error has sigma about each
    transverse axis and its size is, to first order in sigma,
    Rayleigh-distributed (mean sigma sqrt(pi / 2)).

    Parameters
    ----------
    params : SunSensorParams
    rng : numpy.random.Generator
        6 normals at construction (the mounting; 36 for "fine_faces", six units in
        ``FACES_BODY`` order), 3 per ``read``, in eclipse and outside the field of
        view too; none when perfect.
    """

    def __init__(self, params: SunSensorParams, rng: np.random.Generator):
        self.params = params
        self._rng = rng
        self._sigma = params.sigma_rad
        half = params.fov_half_angle
        self._cos_fov = math.cos(half) if half < math.pi else None  # None: the whole sky
        boresights = FACES_BODY if params.kind == "fine_faces" else (params.boresight_body,)
        self.mountings = [draw_mounting(params, rng) for _ in boresights]  # (3, 3) each, per unit
        self.mounting = self.mountings[0]
        # Per unit: (boresight, mounting matrix row-major, whether it is the identity).
        self._units = [(b, m, m == IDENTITY9) for b, m in zip(boresights, map(as_floats9, self.mountings))]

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
            False in eclipse or outside the field of view.
        """
        perfect = self.params.perfect
        z = None if perfect else self._rng.standard_normal(3)
        if in_eclipse:
            return np.full(3, np.nan), False
        # On Python floats: np.cross and friends cost more than the arithmetic here.
        sx, sy, sz = (sun_dir_body.tolist() if type(sun_dir_body) is np.ndarray
                      else (float(v) for v in sun_dir_body))
        norm = math.sqrt(sx * sx + sy * sy + sz * sz)
        if not norm > 0.0:
            raise ValueError(f"sun sensor: sun_dir_body = {sun_dir_body!r} has no direction")
        sx, sy, sz = sx / norm, sy / norm, sz / norm
        units = self._units
        (bx, by, bz), m, identity = units[0] if len(units) == 1 else max(
            units, key=lambda u: u[0][0] * sx + u[0][1] * sy + u[0][2] * sz)  # the unit nearest the Sun
        if self._cos_fov is not None and bx * sx + by * sy + bz * sz < self._cos_fov:
            return np.full(3, np.nan), False
        if perfect:
            return np.array(sun_dir_body, dtype=float), True
        if not identity:
            sx, sy, sz = (m[0] * sx + m[1] * sy + m[2] * sz, m[3] * sx + m[4] * sy + m[5] * sz,
                          m[6] * sx + m[7] * sy + m[8] * sz)
            norm = math.sqrt(sx * sx + sy * sy + sz * sz)
            sx, sy, sz = sx / norm, sy / norm, sz / norm
        return np.array(_turn(sx, sy, sz, z.tolist(), self._sigma)), True


def _turn(sx: float, sy: float, sz: float, z, sigma: float) -> tuple[float, float, float]:
    """The unit vector s turned by the rotation vector sigma z (Rodrigues), renormalised."""
    zx, zy, zz = z
    px, py, pz = sigma * zx, sigma * zy, sigma * zz  # [rad] rotation vector
    angle = math.sqrt(px * px + py * py + pz * pz)
    if not angle > 0.0:
        return sx, sy, sz
    # Rodrigues: s' = s cos a + (k x s) sin a + k (k . s)(1 - cos a).
    kx, ky, kz = px / angle, py / angle, pz / angle
    c, sn = math.cos(angle), math.sin(angle)
    k_dot_s = (kx * sx + ky * sy + kz * sz) * (1.0 - c)
    sx, sy, sz = (sx * c + (ky * sz - kz * sy) * sn + kx * k_dot_s,
                  sy * c + (kz * sx - kx * sz) * sn + ky * k_dot_s,
                  sz * c + (kx * sy - ky * sx) * sn + kz * k_dot_s)
    # A rotation keeps the norm; renormalise only the rounding away.
    norm = math.sqrt(sx * sx + sy * sy + sz * sz)
    return sx / norm, sy / norm, sz / norm
