"""Actuator models: three magnetorquer coils and one reaction wheel.

Pure functions of floats and short arrays; the
simulator owns the state and calls them at the control rate (10-100 Hz for
hours), so the 3-vector functions work on Python floats rather than paying
NumPy's per-call overhead on length-3 arrays (``np.cross`` on two 3-vectors
costs several microseconds, the hand-written product a fraction of one).

Frames: ``body`` is the bus frame B (docs/physics.md section 2). Units are SI:
dipole [A m^2], field [T], torque [N m], wheel speed [rad/s] unless named
``_rpm``.

Sources: docs/physics.md section 6; the cross-product dipole law is the usual
projection of a desired torque onto the plane normal to B (e.g. Markley and
Crassidis, *Fundamentals of Spacecraft Attitude Determination and Control*,
2014, chapter 7).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from aosat_mj.constants import RAD_S_PER_RPM, WHEEL_MAX_SPEED_RPM, WHEEL_MAX_TORQUE_NM
from aosat_mj.errors import ConfigError

# ---------------------------------------------------------------- magnetorquers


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
            raise ConfigError(
                f"actuators.max_dipole_am2 = {max_dipole_am2!r} is not allowed: expected "
                "a dipole > 0 A m^2, or three of them (one per body axis)"
            )
    # "not (x > 0)" so that NaN fails too; inf is refused (no limit is not a limit).
    for lim in limits:
        if not (lim > 0.0 and math.isfinite(lim)):
            raise ConfigError(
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
    tx, ty, tz = _floats3(tau_desired_body_nm)
    bx, by, bz = _floats3(b_body_t)
    b2 = bx * bx + by * by + bz * bz
    if b2 == 0.0:
        return np.zeros(3)
    # B x tau / |B|^2
    mx = (by * tz - bz * ty) / b2
    my = (bz * tx - bx * tz) / b2
    mz = (bx * ty - by * tx) / b2
    return _scale_into_box(mx, my, mz, limits)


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


def magnetorquer_torque_body_nm(m_body_am2, b_body_t) -> np.ndarray:
    """Torque of a magnetic dipole in a field, tau = m x B.

    Parameters
    ----------
    m_body_am2 : array_like of shape (3,)
        Dipole, body axes [A m^2].
    b_body_t : array_like of shape (3,)
        Field, body axes [T].

    Returns
    -------
    ndarray of shape (3,)
        Torque on the spacecraft, body axes [N m]; always perpendicular to B.
        Source: the torque on a magnetic dipole (e.g. Griffiths,
        *Introduction to Electrodynamics*, Eq. 6.1).
    """
    mx, my, mz = _floats3(m_body_am2)
    bx, by, bz = _floats3(b_body_t)
    return np.array((my * bz - mz * by, mz * bx - mx * bz, mx * by - my * bx))


# ---------------------------------------------------------------- reaction wheel


@dataclass(frozen=True)
class ReactionWheelParams:
    """Reaction wheel on body x, Blue Canyon RWP015 class (docs/physics.md section 6).

    The rotor's axial inertia (2.39e-5 kg m^2 from 0.015 N m s at 6000 rpm)
    lives in the MJCF model, not here: these are the motor and bearing limits.
    """

    max_torque_nm: float = WHEEL_MAX_TORQUE_NM  # [N m] RWP015 class
    max_speed_rpm: float = WHEEL_MAX_SPEED_RPM  # [rpm] RWP015 class: 0.015 N m s at 6000 rpm
    # [N m] bearing Coulomb friction; off by default. docs/physics.md section 6 gives ~5e-5 N m
    # as typical for a wheel of this class.
    coulomb_friction_nm: float = 0.0
    viscous_friction_nm_per_rad_s: float = 0.0  # [N m / (rad/s)] off by default

    def __post_init__(self):
        # Written as "not (x > 0)" so that NaN fails too.
        checks = (
            ("max_torque_nm", self.max_torque_nm, self.max_torque_nm > 0,
             "a torque > 0 N m (finite)"),
            # At most 1e5 rpm: flywheel energy stores, the fastest rotors flown, spin at 60,000.
            ("max_speed_rpm", self.max_speed_rpm, 0 < self.max_speed_rpm <= 1e5,
             "a speed in (0, 1e5] rpm"),
            ("coulomb_friction_nm", self.coulomb_friction_nm, self.coulomb_friction_nm >= 0,
             "a torque >= 0 N m (finite)"),
            ("viscous_friction_nm_per_rad_s", self.viscous_friction_nm_per_rad_s,
             self.viscous_friction_nm_per_rad_s >= 0,
             "a coefficient >= 0 N m/(rad/s) (finite)"),
        )
        for name, value, ok, allowed in checks:
            if not (ok and math.isfinite(value)):
                raise ConfigError(
                    f"reaction_wheel.{name} = {value!r} is not allowed: expected {allowed}")

    @property
    def max_speed_rad_s(self) -> float:
        """Largest rotor speed relative to the bus [rad/s] (6000 rpm = 628.3 rad/s)."""
        return self.max_speed_rpm * RAD_S_PER_RPM


def wheel_motor_torque_nm(command_nm: float, wheel_speed_rad_s: float,
                          params: ReactionWheelParams) -> float:
    """Motor torque on the rotor about its axis, after the motor's limits.

    The command is clipped to +-``max_torque_nm``. At or past the speed limit
    (|w| >= max speed) a command that would speed the rotor up further in the
    direction it turns (command * w > 0) gives zero; one that slows it passes.
    The reaction on the bus is the negative of this torque (docs/physics.md
    section 6: the paper's tau_rw of Eq. 17 is the torque on the bus).

    Parameters
    ----------
    command_nm : float
        Commanded motor torque on the rotor [N m], about the wheel axis (body x).
    wheel_speed_rad_s : float
        Rotor speed relative to the bus [rad/s], about the same axis.
    params : ReactionWheelParams

    Returns
    -------
    float
        Motor torque on the rotor [N m]. NaN in gives NaN out, so that a bad
        command is caught by the simulator's NaN check rather than hidden.
    """
    limit = params.max_torque_nm
    torque = float(command_nm)
    # Comparisons, not min/max: min(limit, nan) would silently return the limit.
    if torque > limit:
        torque = limit
    elif torque < -limit:
        torque = -limit
    w = float(wheel_speed_rad_s)
    if abs(w) >= params.max_speed_rad_s and torque * w > 0.0:
        return 0.0
    return torque


def wheel_torque_within_headroom_nm(torque_nm: float, wheel_speed_rad_s: float,
                                    params: ReactionWheelParams, rotor_axial_kgm2: float,
                                    j_xx_kgm2: float, hold_s: float) -> float:
    """A motor torque on the rotor [N m], cut so that a hold of ``hold_s`` [s] stops at the
    speed limit instead of overshooting it.

    Relative to the bus, the rotor accelerates at tau (1/J_a + 1/(J_xx - J_a)), J_a the
    rotor's axial inertia and J_xx the spacecraft's about the wheel axis, so the most
    torque that keeps |w| <= max speed after the hold is headroom J_a (1 - J_a/J_xx) / T.
    """
    headroom = params.max_speed_rad_s - wheel_speed_rad_s * math.copysign(1.0, torque_nm)
    if headroom <= 1e-12 * params.max_speed_rad_s:  # at the limit, to rounding
        return 0.0
    ja = rotor_axial_kgm2
    limit = headroom * ja * (1 - ja / j_xx_kgm2) / hold_s
    return math.copysign(min(abs(torque_nm), limit), torque_nm)


def wheel_friction_torque_nm(wheel_speed_rad_s: float, params: ReactionWheelParams) -> float:
    """Bearing friction torque on the rotor, relative to the bus [N m].

    tau_f = -c sign(w) - b w, with c the Coulomb and b the viscous
    coefficient; zero at w = 0 (the static case is left out). The bus feels
    the negative. Applied explicitly, the Coulomb term chatters around w = 0
    with a period of one step; where the wheel must come to rest under
    friction, MuJoCo's implicit joint ``frictionloss`` is the better choice.

    Parameters
    ----------
    wheel_speed_rad_s : float
        Rotor speed relative to the bus [rad/s].
    params : ReactionWheelParams

    Returns
    -------
    float
        Friction torque on the rotor about its axis [N m].
    """
    w = float(wheel_speed_rad_s)
    if w > 0.0:
        coulomb = -params.coulomb_friction_nm
    elif w < 0.0:
        coulomb = params.coulomb_friction_nm
    else:
        coulomb = 0.0
    return coulomb - params.viscous_friction_nm_per_rad_s * w
