"""Nadir pointing on the wheel and the magnetorquers: body z to nadir, body x along the orbit normal.

Table 1 requirement 4 constrains body z only (within 5 deg of nadir), so the
rotation about z is free; this law chooses it so that the wheel's axis, body
x, lies along the orbit normal. Then the one wheel controls pitch, the
rotation that moves body z in the orbit plane, with the whole of its 4 mN m,
and the magnetorquers only roll and yaw, where the gravity gradient helps:
body z, the long axis, is the minimum-inertia axis, which the gradient pulls
to the local vertical. This is the wheel-in-pitch, magnetic roll-yaw
arrangement of small Earth-pointing spacecraft (Sidi, *Spacecraft Dynamics
and Control*, 1997, chapter 7; Wertz, *Spacecraft Attitude Determination and
Control*, 1978, section 18.3), here with the wheel held near rest rather
than biased:

- **Pitch** (about body x): the wheel, tau_rw = -kd_w (omega_x - r_x) with
  the rate reference r_x = -(kp_w / kd_w) theta_x.
- **Roll and yaw** (about body y, along-track, and body z): the
  magnetorquers, tau = -kd (omega - r), r = -(kp / kd) theta, realised as
  m = B x tau / |B|^2 by the coil driver (the part along B is lost and made
  up for as the field turns, twice an orbit).
- **Slew rate**: each rate reference is clipped to +-``max_slew_rate_rad_s``,
  so that a large error is taken out at a bounded rate. Inside the clip the
  law is the PD law -kp theta - kd omega; a slew never takes the spacecraft
  above the rest threshold the mode manager hands over at (0.01 rad/s).
- **Momentum management**: a magnetorquer torque -k_h J_w Omega about x
  keeps the wheel from accumulating what the disturbances give it.
- **Yaw let go while the wheel winds up**: where the field lies near body z
  (high magnetic latitude) the magnetorquers have no yaw authority, body x
  can leave the orbit normal, and the pitch loop then takes the orbit's
  rotation into the wheel, whose momentum stiffens roll and yaw against the
  magnetorquers. Above ``yaw_release_speed_rpm`` of wheel speed the law
  controls body z's direction only (the reduced attitude: the error is the
  rotation taking body z to nadir, n x z scaled to the angle, its x part on
  the wheel and its y part on the magnetorquers) and only damps the yaw rate;
  below ``yaw_hold_speed_rpm`` it holds yaw again. Requirement 4 constrains z
  alone, so nothing it asks for is given up.

A momentum bias on the wheel (the classic design's gyroscopic stiffness) is
not used: with per-axis roll and yaw PD laws the bias's gyroscopic coupling
turns each correction by 90 deg, and the pointing wandered by 15-140 deg
(docs/pointing.md); without it the law settles inside the cone.

The target frame T is the orbit frame O turned +90 deg about o3 (nadir):
body x = o2 (minus the orbit normal), body y = -o1, body z = o3. The errors
are the vector part of q_BT = q_TO* q_BO (twice it, scalar part taken >= 0:
the angle for small errors) and omega_BT = omega_BO. The law needs the
estimated attitude, as every pointing law does, and damps the rates alone
without one (``AD_NONE``).

Units: torques [N m], rates [rad/s], body axes B.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from controllers.base import AD_NONE, RAD_S_PER_RPM, ActuatorCommand, Navigation
from controllers.checks import (
    NON_NEGATIVE, POSITIVE, Bound, changed_first, check_bounds, given, non_negative, positive, reject, store_floats,
    xyz, xyz4,
)

_C45 = math.sqrt(0.5)  # cos 45 deg = sin 45 deg: q_TO = (c, 0, 0, c), +90 deg about o3


@dataclass(frozen=True)
class PointingGains:
    """Gains of the wheel-pitch pointing law (section ``pointing``).

    Defaults (why): pitch on the wheel with omega_n = 0.03 rad/s and
    zeta = 0.8 for J_xx = 0.035 kg m^2 (kp_w = J omega_n^2,
    kd_w = 2 zeta omega_n J): a 3.5-minute response, inside the wheel's
    4 mN m at 90 deg of error. Roll and yaw: chosen by simulation
    (docs/pointing.md) among 1e-6 to 3e-4 N m/rad; 1e-4 N m/rad and
    5e-3 N m s (a time constant kd/kp of 50 s) enter the cone from 90 deg
    off within 300 s and hold it to about 1 deg on the truth; they ask for
    more than the coils' ~1e-5 N m beyond about 6 deg, where the
    whole-vector scaling keeps the direction. k_h = 2e-3 1/s returns the
    wheel's momentum in about 8 minutes where the field allows. Yaw is let
    go above 1000 rpm and held again below 300 rpm: in the pointing Monte
    Carlo every run that kept the wheel below 650 rpm met requirement 4, and
    12 of the 13 that wound it past 2000 rpm met it with yaw let go
    (docs/pointing.md).
    """

    wheel_kp: float = 3.2e-5  # [N m per rad] pitch, wheel
    wheel_kd: float = 1.7e-3  # [N m s] pitch, wheel
    kp: float = 1e-4  # [N m per rad] roll and yaw, magnetorquers
    kd: float = 5e-3  # [N m s] roll and yaw, magnetorquers
    momentum_gain_per_s: float = 2e-3  # [1/s] k_h, the wheel's momentum management
    # [rad/s] largest rate reference per axis: sqrt(3) times it (6.9e-3 rad/s) stays below
    # the 0.01 rad/s at which de-tumble and de-spin hand over; a 90 deg slew takes 6.5 min.
    max_slew_rate_rad_s: float = 4e-3
    # [kg m^2] the rotor's inertia the software assumes; None: from [flight].
    wheel_inertia_kgm2: float | None = None
    yaw_release_speed_rpm: float = 1000.0  # [rpm] wheel speed above which yaw is let go
    yaw_hold_speed_rpm: float = 300.0  # [rpm] ... and below which it is held again

    _section: ClassVar[str] = "pointing"
    BOUNDS: ClassVar[dict[str, Bound]] = {
        "wheel_kp": non_negative("N m"), "wheel_kd": positive("N m s"), "kp": non_negative("N m"),
        "kd": positive("N m s"), "momentum_gain_per_s": NON_NEGATIVE, "max_slew_rate_rad_s": POSITIVE,
        "wheel_inertia_kgm2": POSITIVE, "yaw_release_speed_rpm": POSITIVE, "yaw_hold_speed_rpm": NON_NEGATIVE,
    }

    def __post_init__(self):
        s = self._section
        check_bounds(self, s)
        if not self.yaw_hold_speed_rpm <= self.yaw_release_speed_rpm:
            named, other = changed_first(self, ("yaw_hold_speed_rpm", "yaw_release_speed_rpm"))
            reject(s, named, getattr(self, named), "yaw_hold_speed_rpm <= yaw_release_speed_rpm "
                   f"({other} = {getattr(self, other)!r})")
        store_floats(self, ("wheel_kp", "wheel_kd", "kp", "kd", "momentum_gain_per_s", "max_slew_rate_rad_s",
                            "wheel_inertia_kgm2", "yaw_release_speed_rpm", "yaw_hold_speed_rpm"))


class WheelPitchPointing:
    """Body z to nadir, body x along the orbit normal: pitch on the wheel (module docstring).

    Returns a desired magnetorquer torque (roll, yaw, momentum management)
    and the wheel's torque on the bus (pitch). Its one state is whether yaw
    is let go (the wheel-speed hysteresis), ``yaw_free``.
    """

    __slots__ = ("gains", "_kh", "_wheel_ratio", "_ratio", "_slew", "_release", "_hold", "yaw_free")

    def __init__(self, gains: PointingGains = PointingGains()):
        self.gains = gains
        j_w = given(gains, "wheel_inertia_kgm2", "a moment > 0 kg m^2 (the wheel's rotor)")
        self._kh = gains.momentum_gain_per_s * j_w  # [N m s] per rad/s of wheel speed
        self._wheel_ratio = gains.wheel_kp / gains.wheel_kd  # [1/s] rate reference per rad
        self._ratio = gains.kp / gains.kd
        self._slew = gains.max_slew_rate_rad_s
        self._release = gains.yaw_release_speed_rpm * RAD_S_PER_RPM  # [rad/s]
        self._hold = gains.yaw_hold_speed_rpm * RAD_S_PER_RPM
        self.yaw_free = False

    def __call__(self, nav: Navigation, mode: str | None = None) -> ActuatorCommand:
        speed = abs(nav.wheel_speed_rad_s)
        self.yaw_free = speed >= self._hold if self.yaw_free else speed > self._release
        if self.yaw_free:
            return self._reduced(nav)
        qw, qx, qy, qz = xyz4(nav.q_bo_wxyz)
        # q_BT = q_TO* q_BO with q_TO = (c, 0, 0, c): a quarter turn about z.
        ew, ex, ey, ez = _C45 * (qw + qz), _C45 * (qx + qy), _C45 * (qy - qx), _C45 * (qz - qw)
        k = 2.0 if ew >= 0.0 else -2.0  # twice the vector part, the shorter rotation
        if nav.status == AD_NONE:
            k = 0.0
        slew = self._slew
        # Rate references -(kp / kd) theta, clipped to the slew rate [rad/s].
        cx = min(max(-self._wheel_ratio * k * ex, -slew), slew)
        cy = min(max(-self._ratio * k * ey, -slew), slew)
        cz = min(max(-self._ratio * k * ez, -slew), slew)
        return self._track(nav, cx, cy, cz)

    def _reduced(self, nav: Navigation) -> ActuatorCommand:
        """Body z to nadir alone: the wheel on the error's x part, the coils on its y part, yaw rate damped."""
        qw, qx, qy, qz = xyz4(nav.q_bo_wxyz)
        # Nadir o3 in body axes: the third row of R(q_BO), which takes B to O.
        nx, ny, nz = 2.0 * (qx * qz - qw * qy), 2.0 * (qy * qz + qw * qx), 1.0 - 2.0 * (qx * qx + qy * qy)
        s = math.hypot(nx, ny)
        angle = math.atan2(s, nz)  # [rad] from body z to nadir
        if nav.status == AD_NONE:
            ex = ey = 0.0
        elif s > 0.0:  # the rotation about n x z / |n x z| by the angle, which takes z onto n
            ex, ey = angle * ny / s, -angle * nx / s
        else:  # on nadir, or exactly opposite it: turn about x
            ex, ey = angle, 0.0
        slew = self._slew
        cx = min(max(-self._wheel_ratio * ex, -slew), slew)
        cy = min(max(-self._ratio * ey, -slew), slew)
        return self._track(nav, cx, cy, 0.0)  # yaw: the rate damped toward zero

    def _track(self, nav: Navigation, cx: float, cy: float, cz: float) -> ActuatorCommand:
        """Rate tracking of the references (cx, cy, cz) [rad/s] of omega_BO, with momentum management.

        Pitch on the wheel, -kd_w (omega_x - cx); roll and yaw on the
        magnetorquers, -kd (omega - c); -k_h J_w Omega about x.
        """
        g = self.gains
        wx, wy, wz = xyz(nav.omega_body_rad_s)
        ox, oy, oz = xyz(nav.omega_oi_body_rad_s)
        rx, ry, rz = wx - ox, wy - oy, wz - oz  # omega_BT = omega_BO [rad/s]
        tau = np.array((-self._kh * nav.wheel_speed_rad_s, -g.kd * (ry - cy), -g.kd * (rz - cz)))
        return ActuatorCommand(torque_body_nm=tau, wheel_torque_bus_nm=-g.wheel_kd * (rx - cx))

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.gains!r})"
