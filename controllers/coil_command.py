"""The coil driver's arithmetic: a desired torque or a dipole command into the coils' box.

The flight software realises its laws' commands here: a desired
magnetorquer torque tau_d becomes m = B x tau_d / |B|^2 with the field it
measures, and any dipole is scaled as a whole vector into the per-axis coil
limits it knows. On Python floats: this runs every control step, and
``np.cross`` on two 3-vectors costs several microseconds.

Frames: body axes B. Units: dipole [A m^2], field [T], torque [N m].
Source: the cross-product dipole law is the usual projection of a desired
torque onto the plane normal to B (Markley and Crassidis, *Fundamentals of
Spacecraft Attitude Determination and Control*, 2014, chapter 7).
"""

from __future__ import annotations

import math

import numpy as np

from controllers.base import ZERO3, ActuatorCommand
from controllers.coil_interference import CoilDutyCycle, CoilFieldCompensation


def _limits3(max_dipole_am2) -> tuple[float, float, float]:
    """Per-axis dipole limits [A m^2] from a scalar or a (3,) array, checked > 0."""
    if isinstance(max_dipole_am2, (int, float)) and not isinstance(max_dipole_am2, bool):
        lim = float(max_dipole_am2)
        limits = (lim, lim, lim)
    else:
        arr = np.asarray(max_dipole_am2, dtype=float)
        if arr.shape == ():
            limits = (float(arr),) * 3
        elif arr.shape == (3,):
            limits = tuple(arr.tolist())
        else:
            raise ValueError(
                f"actuators.max_dipole_am2 = {max_dipole_am2!r} is not allowed: expected "
                "a dipole > 0 A m^2, or three of them (one per body axis)"
            )
    # "not (x > 0)" so that NaN fails too; inf is refused (no limit is not a limit).
    for lim in limits:
        if not (lim > 0.0 and math.isfinite(lim)):
            raise ValueError(
                f"actuators.max_dipole_am2 = {max_dipole_am2!r} is not allowed: expected "
                "a dipole > 0 A m^2 (finite), scalar or one per body axis"
            )
    return limits


def _floats3(v) -> tuple[float, float, float]:
    """A 3-vector as three Python floats (fast for ndarrays, lists and tuples)."""
    if type(v) is np.ndarray:
        v = v.tolist()
    x, y, z = v
    return float(x), float(y), float(z)


def _scale_into_box(mx: float, my: float, mz: float, limits) -> np.ndarray:
    """Shrink (mx, my, mz) as a whole vector until no axis exceeds its limit.

    The scale factor is min(1, min_i lim_i / |m_i|), which keeps the direction.
    The final clip changes a component by at most one rounding step (the
    product ``s * m_i`` can land one ulp above ``lim_i``), so the limit holds
    exactly while the direction changes by ~1e-16 rad.
    """
    lx, ly, lz = limits
    scale = 1.0
    for m_i, lim in ((mx, lx), (my, ly), (mz, lz)):
        a = abs(m_i)
        if a * scale > lim:
            scale = lim / a
    if scale < 1.0:
        mx = min(max(mx * scale, -lx), lx)
        my = min(max(my * scale, -ly), ly)
        mz = min(max(mz * scale, -lz), lz)
    return np.array((mx, my, mz))


def magnetorquer_dipole_from_torque(tau_desired_body_nm, b_body_t, max_dipole_am2) -> np.ndarray:
    """Coil dipole that best produces a desired torque, within the coil limits.

    m = (B x tau_d) / |B|^2, then scaled as a whole vector (direction kept)
    so that no axis exceeds its limit (docs/physics.md section 6). The torque it
    gives, m x B = tau_d - (tau_d . B_hat) B_hat before saturation, is the
    part of tau_d perpendicular to B; the parallel part cannot be made by a
    magnetic dipole and is lost.

    Parameters
    ----------
    tau_desired_body_nm : array_like of shape (3,)
        Desired torque on the spacecraft, body axes [N m].
    b_body_t : array_like of shape (3,)
        Geomagnetic field, body axes [T].
    max_dipole_am2 : float or array_like of shape (3,)
        Largest dipole of each body-axis coil [A m^2], > 0.

    Returns
    -------
    ndarray of shape (3,)
        Commanded dipole, body axes [A m^2]. Zero when |B| = 0 (no NaN): with
        no field no torque can be made, so there is nothing to command.
    """
    limits = _limits3(max_dipole_am2)
    m = _dipole_across_field(tau_desired_body_nm, b_body_t)
    return np.zeros(3) if m is None else _scale_into_box(*m, limits)


def _dipole_across_field(tau_body_nm, b_body_t) -> tuple[float, float, float] | None:
    """B x tau / |B|^2, unsaturated; None where |B| = 0."""
    tx, ty, tz = _floats3(tau_body_nm)
    bx, by, bz = _floats3(b_body_t)
    b2 = bx * bx + by * by + bz * bz
    if b2 == 0.0:
        return None
    return (by * tz - bz * ty) / b2, (bz * tx - bx * tz) / b2, (bx * ty - by * tx) / b2


def saturate_dipole(m_body_am2, max_dipole_am2) -> np.ndarray:
    """A direct dipole command, scaled as a whole vector into the coil limits.

    Same scaling as ``magnetorquer_dipole_from_torque``: multiplied by
    min(1, min_i lim_i / |m_i|), so the direction (hence the direction of the
    torque m x B) is kept. For a B-dot law m = -k dB/dt, for example.

    Parameters
    ----------
    m_body_am2 : array_like of shape (3,)
        Dipole command, body axes [A m^2].
    max_dipole_am2 : float or array_like of shape (3,)
        Largest dipole of each body-axis coil [A m^2], > 0.

    Returns
    -------
    ndarray of shape (3,)
        Dipole within the limits, body axes [A m^2].
    """
    limits = _limits3(max_dipole_am2)
    mx, my, mz = _floats3(m_body_am2)
    return _scale_into_box(mx, my, mz, limits)




class CoilDriver:
    """The flight software's magnetorquer driver: commands into dipoles, and the coils' field out of the magnetometer.

    ``realise(command, b_body_t)`` turns a law's ``ActuatorCommand`` into one
    with the dipole the coils will carry: a desired torque through
    m = B x tau / |B|^2 with the field the software knows, any dipole scaled
    into ``max_dipole_am2``. The driver remembers that dipole, which the
    magnetometer reads over the next control period as C m
    (``controllers.coil_interference``).

    ``interference`` says how the software copes:

    - "compensate": ``clean`` subtracts C_cal m from the next reading, C_cal
      the software's calibration of the coupling (``CoilFieldCompensation``);
    - "duty_cycle": cycles of ``duty_cycle_steps`` control periods, the last
      with the coils off (``CoilDutyCycle``); the reading that follows is
      clean, the laws fly on it, and their command (dipole and wheel torque)
      is held over the cycle. ``fresh(k)`` says whether step k's reading is clean;
    - "none": the reading is taken as it is.
    """

    def __init__(self, max_dipole_am2, interference: str = "none", coupling_t_per_am2=None,
                 duty_cycle_steps: int = 10):
        if interference not in ("compensate", "duty_cycle", "none"):
            raise ValueError(f"flight.coil_interference = {interference!r} is not allowed: expected "
                             "'compensate', 'duty_cycle' or 'none'")
        self._limits = _limits3(max_dipole_am2)
        self.max_dipole_am2 = max_dipole_am2
        self.interference = interference
        self.compensation = (CoilFieldCompensation(coupling_t_per_am2) if interference == "compensate"
                             else None)
        self.duty_cycle = CoilDutyCycle(duty_cycle_steps) if interference == "duty_cycle" else None
        self.dipole_body_am2 = ZERO3  # [A m^2] what the coils carry now
        self.requested_body_am2 = ZERO3  # [A m^2] the laws' last dipole before the box (a torque's B x tau / |B|^2)
        self.held: ActuatorCommand | None = None  # the duty cycle's command, held over the cycle

    def clean(self, b_meas_body_t: np.ndarray) -> np.ndarray:
        """The reading less the coils' field as the software knows it ("compensate"), else as it is."""
        return self.clean_and_field(b_meas_body_t)[0]

    def clean_and_field(self, b_meas_body_t: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """(``clean``'s reading, the field it subtracted: C_cal m [T], body axes, or None when it
        subtracts nothing, the reading then returned as it is)."""
        if self.compensation is None or self.dipole_body_am2 is ZERO3:
            return b_meas_body_t, None
        return self.compensation.clean_and_field(b_meas_body_t, self.dipole_body_am2)

    def fresh(self, k: int) -> bool:
        """Whether the reading at control step k is free of the coils' field (as far as the software knows)."""
        return self.duty_cycle is None or self.duty_cycle.is_clean(k)

    def realise(self, command: ActuatorCommand, b_body_t: np.ndarray) -> ActuatorCommand:
        """The command with its dipole realised and within the coils' limits (and remembered)."""
        if command.torque_body_nm is not None:
            m = _dipole_across_field(command.torque_body_nm, b_body_t)
            self.requested_body_am2 = ZERO3 if m is None else np.array(m)
            dipole = np.zeros(3) if m is None else _scale_into_box(*m, self._limits)
        elif command.dipole_body_am2 is not None:
            mx, my, mz = _floats3(command.dipole_body_am2)
            if mx == 0.0 and my == 0.0 and mz == 0.0:  # coils off: nothing to realise
                self.dipole_body_am2 = self.requested_body_am2 = ZERO3
                return command
            self.requested_body_am2 = command.dipole_body_am2
            dipole = _scale_into_box(mx, my, mz, self._limits)
        else:
            dipole = self.requested_body_am2 = ZERO3
        self.dipole_body_am2 = dipole
        return ActuatorCommand(dipole_body_am2=dipole, wheel_torque_bus_nm=command.wheel_torque_bus_nm)

    def cycle(self, k: int, fly) -> ActuatorCommand:
        """The duty cycle's command at step k: ``fly()`` (the laws) on a fresh reading, held
        over the cycle, with the coils off in its last period."""
        if self.duty_cycle.is_clean(k) or self.held is None:
            self.held = fly()
        if self.duty_cycle.is_off(k):
            self.dipole_body_am2 = ZERO3
            return ActuatorCommand(dipole_body_am2=self.dipole_body_am2,
                                   wheel_torque_bus_nm=self.held.wheel_torque_bus_nm)
        self.dipole_body_am2 = self.held.dipole_body_am2
        return self.held
