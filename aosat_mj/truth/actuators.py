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
from aosat_mj.keys import check_fields
from controllers.coil_command import _floats3, magnetorquer_dipole_from_torque, saturate_dipole

# ---------------------------------------------------------------- magnetorquers

# The flight software's coil driver (controllers.coil_command) turns commands into
# dipoles; re-exported here beside the hardware's torque m x B.
__all__ = ["magnetorquer_dipole_from_torque", "saturate_dipole"]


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
        check_fields("reaction_wheel", self)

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
