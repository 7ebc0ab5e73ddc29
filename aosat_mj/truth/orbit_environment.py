"""The environment along the orbit: orbit, field, Sun, shadow and air at the control instants.

None of it depends on the attitude, so it is computed vectorised, a chunk of
control steps at a time, from the tested pure functions of ``aosat_mj.truth.orbit``
and ``aosat_mj.truth.environment``, instead of once per step in Python.
"""

from __future__ import annotations

import math

import numpy as np

from aosat_mj.constants import OMEGA_EARTH_RAD_S, R_EARTH_EQ_M, SECONDS_PER_DAY
from aosat_mj.truth.environment import (
    air_velocity_relative_eci_m_s, atmosphere_density_kg_m3, decimal_year_from_jd, gmst_rad,
    in_eclipse_cylindrical, julian_date_from_iso, magnetic_field_eci_t, sun_direction_eci,
)
from aosat_mj.truth.geomagnetic import GeomagneticField
from aosat_mj.truth.orbit import OrbitElements, TwoBodyOrbit, omega_orbit_eci_rad_s, rot_orbit_to_eci
from aosat_mj.rotations import matrix_to_quat_wxyz


CHUNK = 4096  # control steps computed at a time, ahead of the loop


def orbit_elements(orbit) -> OrbitElements:
    """The ``[orbit]`` section's orbit at the epoch (circular unless ``orbit.eccentricity`` > 0)."""
    o = orbit
    elements = OrbitElements.circular(
        altitude_m=o.altitude_km * 1e3, inclination_rad=math.radians(o.inclination_deg),
        raan_rad=math.radians(o.raan_deg), arg_latitude_rad=math.radians(o.arg_latitude_deg))
    if o.eccentricity > 0:
        elements = OrbitElements(elements.semi_major_axis_m, o.eccentricity,
                                 elements.inclination_rad, elements.raan_rad,
                                 math.radians(o.arg_perigee_deg),
                                 math.radians(o.arg_latitude_deg - o.arg_perigee_deg))
    return elements


def orbit_period_s(orbit) -> float:
    """[s] the two-body period of the ``[orbit]`` section's orbit."""
    return TwoBodyOrbit(orbit_elements(orbit)).period_s


class OrbitEnvironment:
    """What the spacecraft meets along its analytic orbit, as a function of time only.

    ``rows`` holds the current chunk: arrays with a leading axis over control
    steps, keyed as ``at_times`` returns them; ``index(k)`` gives step k's row.

    Parameters
    ----------
    orbit, geomagnetic
        The ``[orbit]`` section (``aosat_mj.config.OrbitSection``) and the ``[geomagnetic]``
        one (``aosat_mj.truth.geomagnetic.FieldParams``).
    control_period_s
        [s] the period of the control steps.
    """

    def __init__(self, orbit, geomagnetic, control_period_s: float):
        self.orbit = TwoBodyOrbit(orbit_elements(orbit))
        self.jd0 = julian_date_from_iso(orbit.epoch_utc)
        self.gmst0_rad = gmst_rad(self.jd0)
        self.decimal_year = decimal_year_from_jd(self.jd0)
        # The truth field; its secular variation is taken at the epoch (a 10-day run moves it < 1 nT).
        self.field = GeomagneticField(geomagnetic)
        self.period_s = control_period_s
        self._chunk_start = -1
        self.rows: dict[str, np.ndarray] = {}

    def at_times(self, t_s: np.ndarray) -> dict[str, np.ndarray]:
        """Everything the loop needs at times ``t_s`` (N,) [s], as arrays with leading axis N.

        Keys: ``r_eci_m``, ``v_eci_m_s``, ``b_eci_t`` [T], ``sun_eci`` (unit),
        ``eclipse`` (bool), ``density_kg_m3``, ``v_rel_eci_m_s`` (air-relative),
        ``rot_oi`` (orbit frame to ECI), ``q_oi_wxyz`` and ``omega_oi_eci_rad_s``.
        """
        r, v = self.orbit.state_eci(t_s)
        b_eci = magnetic_field_eci_t(r, self.gmst0_rad + OMEGA_EARTH_RAD_S * t_s, self.decimal_year,
                                     self.field)
        sun = sun_direction_eci(self.jd0 + t_s / SECONDS_PER_DAY)
        rot_oi = rot_orbit_to_eci(r, v)
        return {
            "r_eci_m": r, "v_eci_m_s": v, "b_eci_t": b_eci, "sun_eci": sun,
            "eclipse": in_eclipse_cylindrical(r, sun),
            "density_kg_m3": atmosphere_density_kg_m3(np.linalg.norm(r, axis=1) - R_EARTH_EQ_M),
            "v_rel_eci_m_s": air_velocity_relative_eci_m_s(r, v), "rot_oi": rot_oi,
            "q_oi_wxyz": matrix_to_quat_wxyz(rot_oi), "omega_oi_eci_rad_s": omega_orbit_eci_rad_s(r, v),
        }

    def index(self, k: int) -> int:
        """Row of control step k (t = k T) in ``rows``, computing the next chunk when due."""
        start = k - k % CHUNK
        if start != self._chunk_start:
            self.rows = self.at_times(self.period_s * np.arange(start, start + CHUNK, dtype=float))
            self._chunk_start = start
        return k - start
