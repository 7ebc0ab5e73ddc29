"""Two ways for the flight software to cope with the magnetorquers' field in the magnetometer.

The coils' field at the magnetometer is C m, m the dipole the coils carry
and C a 3x3 coupling matrix [T / (A m^2)], body axes. Either

- subtract it (``CoilFieldCompensation``): b = b_measured - C_cal m, with
  C_cal the coupling as calibrated on the ground (drive each coil in turn
  and read the magnetometer); what is left is (C - C_cal) m, the
  calibration error; or
- measure with the coils off (``CoilDutyCycle``): every ``cycle_steps``
  control steps, the last ``off_steps`` of them command no dipole, so that
  the readings that follow are clean; the laws use the last clean reading.
  This costs control authority (a fraction off_steps / cycle_steps of the
  time without torque) and the field's freshness (a clean reading is up to
  a cycle old).

Timing, at a control step k (period dt): the sensors are read, then the law
commands a dipole, held by the coils over the period from k to k + 1. The
magnetometer reading at step k therefore reflects the dipole held over
period k - 1, the one commanded at step k - 1. The coils carry nothing
before the first command, so the reading at step 0 is clean.

Flight software: NumPy and math only.
"""

from __future__ import annotations

import numpy as np

from controllers.checks import reject, xyz


class CoilFieldCompensation:
    """Subtracts the coils' calibrated field from the magnetometer: b = b_meas - C m.

    Parameters
    ----------
    coupling_t_per_am2 : array_like of shape (3, 3) or (9,) (row-major)
        C as the flight software has calibrated it [T / (A m^2)], body axes.
    """

    def __init__(self, coupling_t_per_am2):
        c = np.asarray(coupling_t_per_am2, dtype=float) if _numeric(coupling_t_per_am2) else None
        if c is None or c.size != 9 or c.shape not in ((3, 3), (9,)) or not np.all(np.isfinite(c)):
            shown = coupling_t_per_am2.tolist() if isinstance(coupling_t_per_am2, np.ndarray) \
                else coupling_t_per_am2  # one line: an array's repr breaks rows
            reject("coil_compensation", "coupling_t_per_am2", shown,
                   "a 3x3 matrix (or 9 numbers, row-major) of finite values in T/(A m^2)")
        self.coupling_t_per_am2 = c.reshape(3, 3).copy()
        self.coupling_t_per_am2.flags.writeable = False
        self._c = tuple(self.coupling_t_per_am2.reshape(9).tolist())

    def clean(self, b_meas_body_t, dipole_body_am2) -> np.ndarray:
        """The field with the coils' calibrated part removed [T], body axes (a new array).

        Parameters
        ----------
        b_meas_body_t : array_like of shape (3,)
            Magnetometer reading [T], body axes.
        dipole_body_am2 : array_like of shape (3,) or None
            Dipole the coils carried over the sample [A m^2] (the one
            commanded at the previous step); None: coils off.
        """
        return self.clean_and_field(b_meas_body_t, dipole_body_am2)[0]

    def clean_and_field(self, b_meas_body_t, dipole_body_am2) -> tuple[np.ndarray, np.ndarray | None]:
        """(``clean``'s reading (a new array), the field subtracted: C_cal m [T], body axes, or None
        with the coils off)."""
        x, y, z = xyz(b_meas_body_t)
        if dipole_body_am2 is None:
            return np.array((x, y, z)), None
        cx, cy, cz = self.field(dipole_body_am2)
        return np.array((x - cx, y - cy, z - cz)), np.array((cx, cy, cz))

    def field(self, dipole_body_am2) -> tuple[float, float, float]:
        """C_cal m [T], body axes: the coils' field as calibrated, for a dipole m (3,) [A m^2]."""
        mx, my, mz = xyz(dipole_body_am2)
        c = self._c
        return (c[0] * mx + c[1] * my + c[2] * mz, c[3] * mx + c[4] * my + c[5] * mz,
                c[6] * mx + c[7] * my + c[8] * mz)


class CoilDutyCycle:
    """A schedule over control steps with a coils-off window, and the last clean reading.

    Steps k with ``k % cycle_steps >= cycle_steps - off_steps`` are off: the
    dipole commanded there is forced to zero (``gate``). The reading at step
    k is clean when the dipole held over period k - 1 was zero: step k - 1
    was off, or k = 0 (``is_clean``). ``clean_reading`` keeps the last clean
    reading with its time. Example, ``cycle_steps = 5, off_steps = 1``:
    steps 4, 9, 14, ... are off and the readings at 0, 5, 10, 15, ... are
    clean; the coils act 80 % of the time.

    Parameters
    ----------
    cycle_steps : int
        Length of the cycle in control steps, >= 2.
    off_steps : int
        Steps of each cycle with the coils off, in [1, cycle_steps - 1].
    """

    def __init__(self, cycle_steps: int, off_steps: int = 1):
        if not _integer(cycle_steps) or cycle_steps < 2:
            reject("coil_duty_cycle", "cycle_steps", cycle_steps, "an integer >= 2 (control steps)")
        if not _integer(off_steps) or not 1 <= off_steps < cycle_steps:
            reject("coil_duty_cycle", "off_steps", off_steps,
                   f"an integer in [1, {cycle_steps - 1}] (less than coil_duty_cycle.cycle_steps)")
        self.cycle_steps = int(cycle_steps)
        self.off_steps = int(off_steps)
        self._first_off = self.cycle_steps - self.off_steps
        self._t_clean_s: float | None = None
        self._b_clean: np.ndarray | None = None

    @property
    def on_fraction(self) -> float:
        """Fraction of the control steps whose dipole the coils carry [-]."""
        return self._first_off / self.cycle_steps

    def is_off(self, step: int) -> bool:
        """True when the dipole commanded at ``step`` is forced to zero."""
        return step % self.cycle_steps >= self._first_off

    def is_clean(self, step: int) -> bool:
        """True when the reading at ``step`` saw no coil field (step - 1 was off, or step 0)."""
        return step == 0 or self.is_off(step - 1)

    def gate(self, step: int, dipole_body_am2):
        """The dipole to command at ``step``: zeros in the off window, else ``dipole_body_am2`` itself."""
        if self.is_off(step):
            return np.zeros(3)
        return dipole_body_am2

    def clean_reading(self, step: int, t_s: float, b_meas_body_t):
        """Keep the reading at ``step`` if clean; return the last clean one.

        Returns
        -------
        (t_s, b_body_t) : (float, ndarray of shape (3,)) or (None, None)
            Time [s] and field [T, body axes] of the last clean reading at
            or before ``step``; (None, None) before any (a schedule started
            on a step that is not clean).
        """
        if self.is_clean(step):
            b = np.array(b_meas_body_t, dtype=float)
            b.flags.writeable = False
            self._t_clean_s, self._b_clean = float(t_s), b
        return self._t_clean_s, self._b_clean


def _numeric(value) -> bool:
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError):
        return False
    return arr.dtype.kind in "iuf"


def _integer(value) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool)


__all__ = ["CoilDutyCycle", "CoilFieldCompensation"]
