"""The flight software's navigation: its own ephemeris and its attitude determination.

Each control step ``OnboardNavigator.update`` looks up what the onboard
models say at the step's time (the field and the Sun in ECI, the orbit
frame O and its rate, from ``controllers.ephemeris.OnboardEphemeris``) and
hands them with the readings to the attitude determination
(``controllers.estimation.AttitudeDetermination``), which returns the
``Navigation`` the mode manager and the laws act on. Nothing here reads the
truth: the ephemeris was built from the state vector the ground uploaded
and the field coefficients the software carries.
"""

from __future__ import annotations

from controllers.base import Navigation, SensorReadings


class OnboardNavigator:
    """``update(readings, magnetometer_fresh) -> Navigation`` from the onboard models.

    Parameters
    ----------
    ephemeris
        ``row(t_s) -> i`` and ``rows`` (dict of arrays with ``b_eci_t`` [T],
        ``sun_eci`` (unit), ``q_oi_wxyz``, ``omega_oi_eci_rad_s`` [rad/s]).
    determination
        ``update(readings, b_ref_eci_t, sun_ref_eci, q_oi_wxyz,
        omega_oi_eci_rad_s, mag_valid=...) -> Navigation`` and ``reset()``.
    """

    def __init__(self, ephemeris, determination):
        self.ephemeris = ephemeris
        self.determination = determination

    def update(self, readings: SensorReadings, magnetometer_fresh: bool = True) -> Navigation:
        eph = self.ephemeris
        i = eph.row(readings.t_s)
        rows = eph.rows
        return self.determination.update(readings, rows["b_eci_t"][i], rows["sun_eci"][i], rows["q_oi_wxyz"][i],
                                         rows["omega_oi_eci_rad_s"][i], mag_valid=magnetometer_fresh)

    def reset(self) -> None:
        """Start the attitude determination over (``determination.reset()``)."""
        self.determination.reset()
