"""B-dot de-tumble laws: damp the body rate with the magnetorquers alone.

Three laws share one idea, a dipole that opposes the change of the field
seen in body axes: ``BdotGyro`` (dB/dt from the gyro), ``BdotFiniteDifference``
(dB/dt from two magnetometer readings) and ``BdotBangBang`` (every coil at
full scale). The gain ``k`` of the proportional laws is derived by
``bdot_gain_avanzini`` from what the flight software knows of the orbit and
the inertia; the composition root (aosat_mj.flight_software) does it.
Sources: Avanzini and Giulietti (2012); Markley and Crassidis,
*Fundamentals of Spacecraft Attitude Determination and Control* (2014),
section 7.5.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from controllers.base import OFF_COMMAND, ActuatorCommand, Navigation
from controllers.checks import (
    NON_NEGATIVE, POSITIVE, Bound, check_bounds, check_positive, given, is_real, positive, reject, store_floats, xyz,
)

# Below this the magnetometer is not reading the geomagnetic field (22-50 uT
# at 400 km, docs/physics.md section 4): a B-dot law then commands zero.
MIN_FIELD_T = 1e-6  # [T]


def avanzini_rate(caller: str, mean_motion_rad_s: float, inclination_rad: float) -> float:
    """2 n (1 + sin xi_m) [1/s], the rate of Avanzini and Giulietti's gain; a bad input names ``caller``.

    ``bdot_gain_avanzini`` is this times J_min; the momentum laws' rate
    (``controllers.momentum.momentum_gain_per_s``) is this as it stands.
    """
    check_positive(caller, "mean_motion_rad_s", mean_motion_rad_s, "a mean motion > 0 rad/s")
    if not (is_real(inclination_rad) and 0.0 <= inclination_rad <= math.pi):
        reject(caller, "inclination_rad", inclination_rad, "an inclination in [0, pi] rad")
    return 2.0 * mean_motion_rad_s * (1.0 + math.sin(inclination_rad))


def bdot_gain_avanzini(mean_motion_rad_s: float, inclination_rad: float,
                       j_min_kgm2: float) -> float:
    """Quasi-minimum-time B-dot gain, k* = 2 n (1 + sin xi_m) J_min [N m s].

    Source: Avanzini and Giulietti, "Magnetic detumbling of a rigid
    spacecraft", J. Guidance, Control, and Dynamics 35(4), 2012, 1326-1334,
    for the law m = -(k / |B|) d(B/|B|)/dt; also Markley and Crassidis,
    "Fundamentals of Spacecraft Attitude Determination and Control" (2014),
    section 7.5. The gain is a damping coefficient: with the B-dot estimate
    dB/dt = -omega x B the torque m x B is -k omega_perp, omega_perp the part
    of the body rate across B, whatever |B| is. The laws here use the
    equivalent m = -(k / |B|^2) dB/dt (the two differ only by a dipole along
    B, which makes no torque), so this k is their gain as it stands.

    Parameters
    ----------
    mean_motion_rad_s : float
        Orbital mean motion n [rad/s], > 0.
    inclination_rad : float
        Inclination xi_m of the orbit to the geomagnetic equator [rad], in [0, pi].
    j_min_kgm2 : float
        Minimum principal moment of inertia [kg m^2], > 0.

    Returns
    -------
    float
        k* [N m s] (= kg m^2/s).
    """
    check_positive("bdot_gain_avanzini", "mean_motion_rad_s", mean_motion_rad_s,
                    "a mean motion > 0 rad/s")
    check_positive("bdot_gain_avanzini", "j_min_kgm2", j_min_kgm2, "a moment > 0 kg m^2")
    return avanzini_rate("bdot_gain_avanzini", mean_motion_rad_s, inclination_rad) * j_min_kgm2


@dataclass(frozen=True)
class BdotGains:
    """Gain and limits of the proportional B-dot laws (section ``bdot``).

    The law is m = -(k / |B|^2) dB/dt [A m^2], with |B| the magnitude of the
    current magnetometer reading. Then k is a damping coefficient in N m s:
    for dB/dt = -omega x B the torque is m x B = -k omega_perp before
    saturation, independent of the field strength; in the classic form
    m = -k' dB/dt the equivalent gain is k' = k / |B|^2 [A m^2 s/T], which
    is 3.0e4 A m^2 s/T at 30 uT and varies 5x along the orbit (22-50 uT).
    The dipole is saturated downstream (0.2 A m^2 per coil, whole vector).
    """

    # [N m s] None: not given, to be derived from what the flight software knows
    # (``bdot_gain_avanzini``; aosat_mj.flight_software does it from [flight]).
    # A law refuses None.
    k: float | None = None
    # [T] below it the reading is not the geomagnetic field: command zero
    # (22-50 uT at 400 km; guards the division by |B|^2 against a dead sensor).
    min_field_t: float = MIN_FIELD_T
    # [s] finite-difference variant only: a gap between samples longer than
    # this (a mode switch, lost samples) restarts the estimate instead of
    # differencing stale data. 10 control periods at 10 Hz; at 35 rpm a
    # difference is already meaningless past ~0.1 s (docs/physics.md section 10).
    max_sample_gap_s: float = 1.0

    _section: ClassVar[str] = "bdot"
    BOUNDS: ClassVar[dict[str, Bound]] = {"k": positive("N m s"), "min_field_t": NON_NEGATIVE,
                                          "max_sample_gap_s": POSITIVE}

    def __post_init__(self):
        check_bounds(self, self._section)
        store_floats(self, ("k", "min_field_t", "max_sample_gap_s"))


class BdotGyro:
    """B-dot with the gyro: m = (k / |B|^2) (omega_BI x B) [A m^2, body axes].

    In body axes dB/dt = -omega_BI x B + R_BI dB_ECI/dt; the second term
    (the field turning along the orbit, ~2 n |B|) is dropped, as is usual
    when the rate is high, so m = -(k / |B|^2) dB/dt = (k / |B|^2) omega x B
    (the "B-cross" law of Markley and Crassidis, section 7.5). Its torque is
    m x B = -k (omega - (omega . b) b), b = B / |B|: it never does positive
    work, omega . (m x B) <= 0. Uses the gyro rate omega_BI (the field is
    fixed in inertial space, not in the orbit frame) and the measured B.
    Wheel torque 0. Stateless. A field below ``min_field_t`` gives a zero
    dipole (no NaN); a NaN reading gives a NaN dipole, loudly.
    """

    __slots__ = ("gains", "_k", "_b2_min")

    def __init__(self, gains: BdotGains = BdotGains()):
        self.gains = gains
        self._k = given(gains, "k", "a gain > 0 N m s (e.g. bdot_gain_avanzini)")
        self._b2_min = gains.min_field_t * gains.min_field_t

    def __call__(self, nav: Navigation, mode: str | None = None) -> ActuatorCommand:
        bx, by, bz = xyz(nav.b_body_t)
        b2 = bx * bx + by * by + bz * bz
        if b2 < self._b2_min or b2 == 0.0:
            return OFF_COMMAND
        wx, wy, wz = xyz(nav.omega_body_rad_s)
        g = self._k / b2
        m = np.array((g * (wy * bz - wz * by), g * (wz * bx - wx * bz), g * (wx * by - wy * bx)))
        return ActuatorCommand(dipole_body_am2=m, wheel_torque_bus_nm=0.0)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.gains!r})"


class BdotFiniteDifference:
    """B-dot from the magnetometer alone: m = -(k / |B_2|^2) (B_2 - B_1) / (t_2 - t_1).

    dB/dt is the backward difference of two successive magnetometer
    readings (``b_body_t``) over the time between them (``t_s``); B_2 is the
    current reading. It includes the field's own turning along the orbit
    and lags the true derivative by half a sample (a phase lag of
    |omega| dt / 2, docs/physics.md section 10). Wheel torque 0.

    This law has memory: the previous reading. The first call after
    construction or ``reset()`` commands zero, as does a call after a gap
    longer than ``max_sample_gap_s`` or a non-increasing time (the estimate
    restarts from the current reading), and a field below ``min_field_t``
    (which also forgets the previous reading, so that a drop-out is never
    differenced). ``ModeController`` resets it on entering a mode.
    """

    __slots__ = ("gains", "_k", "_b2_min", "_max_gap_s", "_prev")

    def __init__(self, gains: BdotGains = BdotGains()):
        self.gains = gains
        self._k = given(gains, "k", "a gain > 0 N m s (e.g. bdot_gain_avanzini)")
        self._b2_min = gains.min_field_t * gains.min_field_t
        self._max_gap_s = gains.max_sample_gap_s
        self._prev: tuple[float, float, float, float] | None = None  # (t [s], B [T])

    def reset(self) -> None:
        """Forget the previous reading: the next call commands zero."""
        self._prev = None

    def __call__(self, nav: Navigation, mode: str | None = None) -> ActuatorCommand:
        t = float(nav.t_s)
        bx, by, bz = xyz(nav.b_body_t)
        b2 = bx * bx + by * by + bz * bz
        if b2 < self._b2_min or b2 == 0.0:
            self._prev = None
            return OFF_COMMAND
        prev = self._prev
        self._prev = (t, bx, by, bz)
        if prev is None:
            return OFF_COMMAND
        t1, px, py, pz = prev
        dt = t - t1
        if not 0.0 < dt <= self._max_gap_s:
            return OFF_COMMAND
        g = -self._k / (b2 * dt)
        m = np.array((g * (bx - px), g * (by - py), g * (bz - pz)))
        return ActuatorCommand(dipole_body_am2=m, wheel_torque_bus_nm=0.0)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.gains!r})"


@dataclass(frozen=True)
class BangBangBdotGains:
    """Limits of the bang-bang B-dot law (section ``bdot_bang_bang``)."""

    # [A m^2] per coil; None: not given, the coil limit the flight software assumes
    # (aosat_mj.flight_software takes it from [flight]). A law refuses None.
    max_dipole_am2: float | None = None
    min_field_t: float = MIN_FIELD_T  # [T] below it: command zero (see BdotGains)

    _section: ClassVar[str] = "bdot_bang_bang"
    BOUNDS: ClassVar[dict[str, Bound]] = {"max_dipole_am2": POSITIVE, "min_field_t": NON_NEGATIVE}

    def __post_init__(self):
        check_bounds(self, self._section)
        store_floats(self, ("max_dipole_am2", "min_field_t"))


class BdotBangBang:
    """Rate-independent B-dot: m_i = -m_max sign(dB/dt)_i = m_max sign(omega_BI x B)_i.

    dB/dt from the gyro as in ``BdotGyro``. Every coil at full scale with the
    sign that opposes dB/dt, so omega . (m x B) = -m_max sum_i |(omega x B)_i|
    <= 0. The standard alternative for fast tumbles (e.g. Markley and
    Crassidis, section 7.5); it chatters near zero rate, so it is a
    de-tumble law only. A zero component of omega x B gives a zero dipole on
    that axis. Stateless; wheel torque 0.
    """

    __slots__ = ("gains", "_m", "_b2_min")

    def __init__(self, gains: BangBangBdotGains = BangBangBdotGains()):
        self.gains = gains
        self._m = given(gains, "max_dipole_am2", "a dipole > 0 A m^2 (the coil limit)")
        self._b2_min = gains.min_field_t * gains.min_field_t

    def __call__(self, nav: Navigation, mode: str | None = None) -> ActuatorCommand:
        bx, by, bz = xyz(nav.b_body_t)
        if bx * bx + by * by + bz * bz < self._b2_min:
            return OFF_COMMAND
        wx, wy, wz = xyz(nav.omega_body_rad_s)
        cx = wy * bz - wz * by
        cy = wz * bx - wx * bz
        cz = wx * by - wy * bx
        m = self._m
        d = np.array((m * ((cx > 0.0) - (cx < 0.0)),
                      m * ((cy > 0.0) - (cy < 0.0)),
                      m * ((cz > 0.0) - (cz < 0.0))))
        return ActuatorCommand(dipole_body_am2=d, wheel_torque_bus_nm=0.0)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.gains!r})"
